"""Motion-primitive tokens (one diffusion token per R frames): the stacking, the engine's
R-frame cadence (one frame per tick, latency window x R, causality, live window and encoder
changes), the checkpoint checks, and a tiny training run."""
import numpy as np
import pytest
import torch

from core.audio import HOP
from core.audio.clock import VirtualClock
from core.audio.program import AudioProgram
from core.audio.sources import ArraySource
from core.engine import Controls, Engine
from core.model.denoiser import Denoiser, DenoiserConfig
from core.model.primitives import stack_clips, stack_frames, tile_token, unstack_token
from core.model.vae import MotionVAE, VAEConfig
from core.motion.normalize import Normalizer
from tests.test_engine import music, small_bundle

DZ, R = 8, 3


def test_stacking_puts_r_consecutive_frames_in_one_token_and_back():
    x = np.arange(11 * 2).reshape(11, 2)
    t = stack_frames(x, 3)
    assert t.shape == (3, 6) and t[1].tolist() == x[3:6].reshape(-1).tolist()  # the partial tail is dropped
    assert stack_frames(x, 3, phase=2)[0].tolist() == x[2:5].reshape(-1).tolist()
    assert np.array_equal(unstack_token(t, 3).reshape(-1, 2), x[:9])
    assert torch.equal(tile_token(torch.tensor([1.0, 2.0]), 3), torch.tensor([1.0, 2.0] * 3))
    assert np.array_equal(stack_frames(x, 1), x)
    with pytest.raises(ValueError, match="phase"):
        stack_frames(x, 3, phase=3)


def test_clips_are_stacked_once_per_grid_phase_with_events_at_their_tokens():
    z, c = [np.random.default_rng(0).standard_normal((20, 4))], [np.ones((22, 5))]
    zs, cs, es = stack_clips(z, c, 4, [np.array([0, 9, 19])])
    assert len(zs) == len(cs) == len(es) == 4
    assert zs[1].shape == (4, 16) and np.array_equal(zs[1][0], z[0][1:5].reshape(-1))  # music cut to the motion's 20
    assert cs[0].shape == (5, 20)
    # frame 9 lies in token 2 of phase 0 ([8, 12)) and in token 1 of phase 3 ([7, 11)); frame 0 is before phase 1's grid
    assert es[0].tolist() == [0, 2, 4] and es[1].tolist() == [2, 4] and es[3].tolist() == [1, 4]
    zv, _, ev = stack_clips(z, c, 4, all_phases=False)
    assert len(zv) == 1 and ev is None


@pytest.fixture(scope="module")
def bundle():
    return small_bundle(frames_per_token=R, max_tokens=16)


def engine_for(bundle, audio, **controls):
    return Engine(bundle, program=AudioProgram(ArraySource(audio)), clock=VirtualClock(),
                  controls=Controls(**{"encoder": "librosa", "window": 4, **controls}))


def test_the_engine_steps_once_per_token_and_shows_one_frame_per_tick(bundle):
    e = engine_for(bundle, music(4.0))
    per_tick = [[f.index for f in e.tick()] for _ in range(60)]
    assert e.frames_per_token == R and e.latency_frames == 4 * R
    shown = [i for t in per_tick for i in t]
    assert shown == list(range(shown[0], shown[0] + len(shown)))  # every frame, in order
    assert all(len(t) == 1 for t in per_tick[R:])  # after start-up: exactly one a tick
    # steady state: tick t shows frame t + 1 - latency (frame f is on screen latency frames after its music)
    assert per_tick[-1] == [59 + 1 - e.latency_frames]
    f = e.latest()
    assert f.latent.shape == (DZ,) and f.joints.shape == (22, 3)


def test_primitive_frames_before_tau_do_not_change_when_later_audio_changes(bundle):
    a = music(4.0, 0)
    b = a.copy()
    tau = 61  # the middle of a token: the token's earlier frames must not see the change either
    b[(tau + 1) * HOP:] = music(4.0, 1)[(tau + 1) * HOP:]
    ea, eb = engine_for(bundle, a), engine_for(bundle, b)
    fa = [[f for f in ea.tick()] for _ in range(110)]
    fb = [[f for f in eb.tick()] for _ in range(110)]
    for x, y in zip(fa[:tau + 1], fb[:tau + 1]):  # everything ticks 0..tau emitted
        assert len(x) == len(y) and all(np.array_equal(p.joints, q.joints) for p, q in zip(x, y))
    later = [(p, q) for x, y in zip(fa[tau + 1:], fb[tau + 1:]) for p, q in zip(x, y)]
    assert any(not np.array_equal(p.joints, q.joints) for p, q in later)


def test_window_and_encoder_change_mid_token_keep_every_frame_in_order(bundle):
    e = engine_for(bundle, music(8.0))
    frames = e.run_offline(40)
    e.set_controls(window=2)  # shorter: a burst of frames, then one a tick again
    frames += e.run_offline(21)
    assert e.tau % R != 0  # the encoder switch lands in the middle of a token
    e.set_controls(encoder="vqpae", window=5)
    frames += e.run_offline(40)
    idx = [f.index for f in frames]
    assert idx == list(range(idx[0], idx[0] + len(idx)))
    assert e.controls.encoder == "vqpae" and e.sampler.dc == bundle.denoisers["vqpae"].cfg.music_dim
    assert all(np.isfinite(f.joints).all() for f in frames)


def test_a_bundle_refuses_a_token_size_that_is_not_r_frames_or_mixed_r(tmp_path):
    from core.model.bundle import load_bundle
    from core.model.checkpoint import CheckpointError, save_module, save_tensors

    d = tmp_path / "ck"
    d.mkdir()
    save_module(d / "vae", MotionVAE(VAEConfig(latent_dim=DZ, channels=16, enc_layers=1, dec_dilations=(1,))), "vae")
    Normalizer(np.zeros(272, np.float32), np.ones(272, np.float32)).save(d / "feature_norm.safetensors")
    save_tensors(d / "latent_norm.safetensors", {"mean": torch.zeros(DZ), "std": torch.ones(DZ)})

    def den(R_, dz, enc):
        save_module(d / f"df_{enc}", Denoiser(DenoiserConfig(latent_dim=dz, music_dim=R_ * 4, music_encoder=enc, d_model=16,
                                                             n_layers=1, n_heads=2, max_tokens=8, frames_per_token=R_)),
                    "denoiser")

    den(2, 2 * DZ, "vqpae")
    assert load_bundle(d).denoisers["vqpae"].cfg.frames_per_token == 2
    den(2, DZ, "vqpae")
    with pytest.raises(CheckpointError, match="frames per token"):
        load_bundle(d)
    den(2, 2 * DZ, "vqpae")
    den(1, DZ, "librosa")
    with pytest.raises(CheckpointError, match="frames per token"):
        load_bundle(d)


def test_a_tiny_primitive_df_trains_and_streams(tmp_path):
    import core.train.train as T
    from core.model.bundle import load_bundle
    from tests.test_train import FakeMusic, make_corpus

    corpus = make_corpus(tmp_path / "corpus", n_clips=3)
    out = tmp_path / "ck"
    T.train_vae(corpus, out, preset="tiny", device="cpu", threads=None)
    rep = T.train_df(corpus, out, "librosa", preset="tiny", device="cpu", music_encoder=FakeMusic(), threads=None,
                     frames_per_token=2)
    assert np.isfinite(rep["val_loss"])
    b = load_bundle(out)
    m = b.denoisers["librosa"]
    assert m.cfg.frames_per_token == 2 and m.cfg.latent_dim == 2 * b.vae.cfg.latent_dim and m.cfg.music_dim == 12
    with pytest.raises(ValueError, match="one token per frame"):
        T.train_df(corpus, tmp_path / "x", "librosa", preset="tiny", device="cpu", music_encoder=FakeMusic(),
                   threads=None, vae_dir=out, frames_per_token=2, intensity=True)
