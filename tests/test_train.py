"""Training end to end on a tiny synthetic corpus: vae -> df -> ar, resume after an interrupt,
clear errors for an empty data folder, and DDP with 2 gloo processes (slow)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch

from core.model.bundle import load_bundle
from core.motion.io import Motion, save_motion
from core.motion.rotations import axis_angle_to_matrix
from core.motion.skeleton import REST_OFFSETS, pelvis_height

HOP, SR = 735, 22050
REPO = Path(__file__).resolve().parent.parent


def make_corpus(root: Path, n_clips: int = 4, seconds: float = 4.0, seed: int = 0) -> Path:
    """Random smooth dance-like motion (sums of sinusoids per joint) + clicky audio."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    (root / "motion").mkdir(exist_ok=True)
    (root / "audio").mkdir(exist_ok=True)
    T = int(seconds * 30)
    t = np.arange(T) / 30.0
    clips = []
    for i in range(n_clips):
        bpm = rng.uniform(90, 140)
        f = bpm / 60.0
        aa = np.zeros((T, 22, 3))
        for j in range(22):
            for a in range(3):
                aa[:, j, a] = 0.25 * rng.uniform(0, 1) * np.sin(2 * np.pi * f * rng.choice([0.5, 1, 2]) * t + rng.uniform(0, 6.3))
        rot = axis_angle_to_matrix(aa.astype(np.float32))
        root_pos = np.stack([0.3 * np.sin(0.3 * t + i), pelvis_height(REST_OFFSETS) + 0.03 * np.sin(2 * np.pi * f * t),
                             0.3 * np.cos(0.2 * t)], -1).astype(np.float32)
        m = Motion(rotations=rot, root=root_pos, offsets=REST_OFFSETS, audio=f"../audio/c{i}.wav")
        save_motion(root / "motion" / f"c{i}.npz", m)
        audio = 0.05 * rng.standard_normal(T * HOP).astype(np.float32)
        beat = (np.arange(T * HOP) / SR * f) % 1.0 < 0.05
        audio[beat] += 0.5
        sf.write(root / "audio" / f"c{i}.wav", audio, SR)
        clips.append({"id": f"c{i}", "motion": f"motion/c{i}.npz", "audio": f"audio/c{i}.wav",
                      "split": "val" if i == n_clips - 1 else "train", "style": "test", "seconds": seconds, "licence": "CC0"})
    (root / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "sr": SR, "source": "synth", "clips": clips}))
    return root


class FakeMusic:
    """Stand-in for core.audio encoders: frame RMS + onset + a fixed random projection (T, 6)."""

    dim = 6

    def encode_offline(self, audio: np.ndarray) -> np.ndarray:
        T = len(audio) // HOP
        fr = audio[: T * HOP].reshape(T, HOP)
        rms = np.sqrt((fr**2).mean(1))
        on = np.maximum(np.diff(rms, prepend=rms[:1]), 0)
        base = np.stack([rms, on], 1)
        W = np.random.default_rng(0).standard_normal((2, 4))
        return np.concatenate([base, np.tanh(base @ W)], 1).astype(np.float32)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_corpus(tmp_path_factory.mktemp("corpus"))


def test_tiny_end_to_end(corpus, tmp_path):
    from core.train.train import train_ar, train_df, train_vae

    out = tmp_path / "ckpt"
    rep = train_vae(corpus, out, preset="tiny", device="cpu", threads=None)
    assert rep["steps"] == 12 and np.isfinite(rep["val_loss"])
    for f in ("vae.safetensors", "vae.json", "feature_norm.safetensors", "latent_norm.safetensors",
              "train_vae/log.jsonl", "train_vae/report.json", "train_vae/loss.png", "train_vae/optimizer.safetensors"):
        assert (out / f).exists(), f
    rep = train_df(corpus, out, "librosa", preset="tiny", device="cpu", music_encoder=FakeMusic(), threads=None)
    assert rep["steps"] == 12 and np.isfinite(rep["val_loss"])
    assert list((out / "cache").glob("librosa-*/*.npy"))  # music features cached once
    rep = train_ar(corpus, out, "librosa", preset="tiny", device="cpu", music_encoder=FakeMusic(), threads=None)
    assert np.isfinite(rep["val_loss"])
    b = load_bundle(out)
    den = b.denoisers["librosa"]
    assert den.cfg.music_dim == 6 and den.cfg.music_encoder == "librosa" and b.ar is not None
    x = torch.randn(2, 5, den.cfg.latent_dim)
    v = den.velocity(x, torch.rand(2, 5), torch.randn(2, 5, 6), torch.tensor([True, False]))
    assert v.shape == x.shape and torch.isfinite(v).all()
    logs = [json.loads(x) for x in (out / "train_df_librosa/log.jsonl").read_text().splitlines()]
    assert any("val_loss" in r for r in logs) and any("loss" in r for r in logs)


def test_resume_after_interrupt_matches_uninterrupted(corpus, tmp_path):
    from core.train.train import train_vae

    a, b = tmp_path / "a", tmp_path / "b"
    train_vae(corpus, a, preset="tiny", device="cpu", threads=None)

    def stop(step):
        if step == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_vae(corpus, b, preset="tiny", device="cpu", callback=stop, threads=None)
    st = json.loads((b / "train_vae/state.json").read_text())
    assert st["step"] == 5 and not (b / "vae.safetensors").exists()
    rep = train_vae(corpus, b, preset="tiny", device="cpu", threads=None)
    assert rep["resumed_from"] == 5 and rep["steps"] == 12
    from safetensors.torch import load_file

    wa, wb = load_file(str(a / "vae.safetensors")), load_file(str(b / "vae.safetensors"))
    for k in wa:
        assert torch.allclose(wa[k], wb[k], atol=1e-6), k


def test_empty_data_folder_is_refused_with_a_clear_message(tmp_path):
    from core.train.train import train_vae

    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no index.json"):
        train_vae(tmp_path / "empty", tmp_path / "out", preset="tiny", device="cpu", threads=None)
    (tmp_path / "empty" / "index.json").write_text(json.dumps({"version": 1, "clips": []}))
    with pytest.raises(ValueError, match="lists no clips"):
        train_vae(tmp_path / "empty", tmp_path / "out", preset="tiny", device="cpu", threads=None)


def test_cli_train_vae(corpus, tmp_path):
    from discoforcing.cli import main

    assert main(["train", "vae", "--data", str(corpus), "--out", str(tmp_path / "o"), "--preset", "tiny", "--steps", "3",
                 "--device", "cpu", "--json"]) == 0
    assert main(["train", "df", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "o"), "--preset", "tiny"]) == 2


@pytest.mark.slow
def test_ddp_two_processes_gloo(corpus, tmp_path):
    out = tmp_path / "ddp"
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", "-m", "discoforcing",
           "train", "vae", "--data", str(corpus), "--out", str(out), "--preset", "tiny", "--device", "cpu"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240, cwd=REPO)
    assert r.returncode == 0, r.stderr[-3000:]
    st = json.loads((out / "train_vae/state.json").read_text())
    assert st["world"] == 2 and (out / "vae.safetensors").exists()


@pytest.mark.slow
def test_train_all_tiny_cli_with_real_music_encoders(corpus, tmp_path):
    """The documented one command, tiny preset, real core.audio encoders (VQ-PAE trained)."""
    from discoforcing.cli import main

    out = tmp_path / "all"
    assert main(["train", "all", "--data", str(corpus), "--out", str(out), "--preset", "tiny", "--device", "cpu"]) == 0
    b = load_bundle(out)
    assert set(b.denoisers) == {"vqpae", "librosa"} and b.ar is not None
    assert (out / "music.safetensors").exists()
    from core.train.train import rollout_done

    assert rollout_done(out, "vqpae")  # the recipe's rollout stage fine-tuned df_vqpae in place
    before = (out / "df_vqpae.safetensors").read_bytes()
    assert main(["train", "all", "--data", str(corpus), "--out", str(out), "--preset", "tiny", "--device", "cpu"]) == 0
    assert (out / "df_vqpae.safetensors").read_bytes() == before, "a finished recipe is skipped, not fine-tuned again"


def test_event_crops_end_just_after_the_music_stops_or_restarts():
    import numpy as np
    import torch

    from core.data.dataset import LatentCrops

    T, N = 200, 16
    z = [np.arange(T, dtype=np.float32)[:, None].repeat(2, 1)]  # the latent is its own frame index
    c = [np.zeros((T, 3), np.float32)]
    crops = LatentCrops(z, c, N, events=[np.array([120])], p_event=1.0, event_span=10)
    zz, _ = crops.sample(64, torch.Generator().manual_seed(0))
    newest = zz[:, -1, 0]
    assert ((newest >= 120) & (newest < 130)).all()  # every crop's newest token just after the event
    plain = LatentCrops(z, c, N, events=[np.array([120])], p_event=0.0)
    newest = plain.sample(256, torch.Generator().manual_seed(0))[0][:, -1, 0]
    assert ((newest < 120) | (newest >= 130)).any()


def test_crop_shares_draw_each_source_its_share():
    """With a recorded share, the recorded clips draw that share of the crops however long they
    are; without one, clips draw in proportion to their length. A share for a source that no
    clip has, or shares over 1, are clear errors."""
    import numpy as np
    import pytest
    import torch

    from core.data.dataset import LatentCrops

    N = 8
    z = [np.full((T, 1), i, np.float32) for i, T in enumerate((40, 40, 400))]  # the latent names its clip
    c = [np.zeros((len(x), 2), np.float32) for x in z]
    groups = ["synth", "synth", "recorded"]
    draw = lambda crops: crops.sample(4000, torch.Generator().manual_seed(0))[0][:, 0, 0].numpy()  # noqa: E731
    by_length = draw(LatentCrops(z, c, N))
    assert abs((by_length == 2).mean() - 393 / (393 + 2 * 33)) < 0.03
    half = draw(LatentCrops(z, c, N, groups=groups, shares={"recorded": 0.5}))
    assert abs((half == 2).mean() - 0.5) < 0.03 and abs((half == 0).mean() - 0.25) < 0.03
    with pytest.raises(ValueError, match="no training clip has that source"):
        LatentCrops(z, c, N, groups=["synth"] * 3, shares={"recorded": 0.5})
    with pytest.raises(ValueError, match="sum to at most 1"):
        LatentCrops(z, c, N, groups=groups, shares={"recorded": 0.7, "synth": 0.6})


def _tiny_df(corpus, out):
    from core.train.train import train_df, train_vae

    train_vae(corpus, out, preset="tiny", device="cpu", threads=None)
    train_df(corpus, out, "librosa", preset="tiny", device="cpu", music_encoder=FakeMusic(), threads=None)


def test_rollout_rows_are_own_history_and_a_seamless_corpus_window(corpus, tmp_path):
    """History = the model's free stream (not the corpus); window = the corpus's dynamics moved to
    start at the history's last token (offset fading by offset_decay per token)."""
    from core.data.dataset import load_corpus
    from core.model.checkpoint import load_module
    from core.train.rollout import RolloutConfig, RolloutPool

    out = tmp_path / "ck"
    _tiny_df(corpus, out)
    model = load_module(out / "df_librosa", kind="denoiser")
    N, W = model.cfg.max_tokens, model.cfg.window
    rng = np.random.default_rng(0)
    clips = load_corpus(corpus, ("train",))
    lat = [rng.standard_normal((len(c.features), model.cfg.latent_dim)).astype(np.float32) for c in clips]
    mus = [FakeMusic().encode_offline(np.zeros(len(c.features) * HOP, np.float32)) for c in clips]
    for decay in (1.0, 0.0):
        cfg = RolloutConfig(rows=2, streams=3, forced=3, free=10, min_free=8, every=2, reuse=1, offset_decay=decay)
        pool = RolloutPool(lat, mus, N, W, cfg)
        z, c, k, mask = pool.take(model, 2, torch.Generator().manual_seed(0))
        assert z.shape == (2, N, model.cfg.latent_dim) and c.shape[:2] == (2, N) and k.shape == (2, N)
        assert mask[:, N - W:].all() and not mask[:, :N - W].any()
        assert torch.allclose(k[:, N - W:], torch.arange(1, W + 1, dtype=torch.float32) / W)  # streaming window levels
        rows = pool.rows_z
        # which corpus crop each row came from is not kept; check the window against every crop position
        hist_last, win = rows[:, N - W - 1], rows[:, N - W:]
        found = 0
        for zc in lat:
            zc = torch.from_numpy(zc)
            for s in range(len(zc) - W):
                ref = zc[s:s + W]
                if decay == 1.0:  # offset constant: same frame-to-frame steps as the corpus
                    d = win - ref
                    ok = torch.isclose(d, d[:, :1].expand_as(d), atol=1e-5).all(-1).all(-1)
                else:  # offset gone at once: the corpus window itself
                    ok = torch.isclose(win, ref, atol=1e-6).all(-1).all(-1)
                found += int(ok.sum())
                if decay == 1.0 and ok.any():  # ...and the offset is the history's drift from the corpus
                    i = int(torch.nonzero(ok)[0])
                    assert torch.allclose(win[i] - ref, (hist_last[i] - zc[s - 1]).expand(W, -1), atol=1e-5)
        assert found >= len(rows)
        # the history is the model's own stream, not corpus latents
        corpus_tokens = torch.from_numpy(np.concatenate(lat))
        h = rows[:, :N - W].reshape(-1, rows.shape[-1])
        dist = torch.cdist(h, corpus_tokens).min(1).values
        assert (dist > 1e-3).float().mean() > 0.9


def test_rollout_finetune_writes_in_place_and_refuses_a_second_time(corpus, tmp_path):
    from core.model.checkpoint import read_meta
    from core.train.train import rollout_done, train_rollout

    out = tmp_path / "ck"
    _tiny_df(corpus, out)
    before = (out / "df_librosa.safetensors").read_bytes()
    assert not rollout_done(out, "librosa")
    rep = train_rollout(corpus, out, "librosa", preset="tiny", device="cpu", music_encoder=FakeMusic(), threads=None)
    assert rep["steps"] == 6 and np.isfinite(rep["val_loss"])
    assert rollout_done(out, "librosa") and "rollout" in read_meta(out / "df_librosa")
    assert (out / "train_df_librosa_rollout/base.safetensors").read_bytes() == before
    assert (out / "df_librosa.safetensors").read_bytes() != before
    logs = [json.loads(x) for x in (out / "train_df_librosa_rollout/log.jsonl").read_text().splitlines()]
    assert max(r.get("refills", 0) for r in logs) >= 1
    assert "librosa" in load_bundle(out).denoisers
    with pytest.raises(ValueError, match="already rollout fine-tuned"):
        train_rollout(corpus, out, "librosa", preset="tiny", device="cpu", music_encoder=FakeMusic(), threads=None)
    with pytest.raises(FileNotFoundError, match="no df_vqpae.json"):
        train_rollout(corpus, tmp_path / "empty_ck", "vqpae", preset="tiny", device="cpu", threads=None)


def test_rollout_refills_run_eager_and_trace_nothing(corpus, tmp_path, monkeypatch):
    """Each refill streams a fresh copy of the model; a TorchScript trace of every copy stays in
    memory for good (~0.5 GB per refill at the default size), so refills must not trace."""
    from core.model.checkpoint import load_module
    from core.train.rollout import RolloutConfig, RolloutPool

    out = tmp_path / "ck"
    _tiny_df(corpus, out)
    model = load_module(out / "df_librosa", kind="denoiser")
    traces = []
    real_trace = torch.jit.trace
    monkeypatch.setattr(torch.jit, "trace", lambda *a, **kw: traces.append(1) or real_trace(*a, **kw))
    N, W = model.cfg.max_tokens, model.cfg.window
    rng = np.random.default_rng(0)
    lat = [rng.standard_normal((60, model.cfg.latent_dim)).astype(np.float32) for _ in range(3)]
    mus = [FakeMusic().encode_offline(np.zeros(60 * HOP, np.float32)) for _ in range(3)]
    pool = RolloutPool(lat, mus, N, W, RolloutConfig(rows=2, streams=4, forced=3, free=10, min_free=8, every=2, reuse=1))
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        pool.refill(model, g)
    assert pool.refills == 3 and traces == []


def test_train_music_cli_with_the_tracker(corpus, tmp_path):
    """`train music --vqpae-tracker`: the VQ-PAE reads the beat tracker and runs channel 0 at its tempo."""
    from discoforcing.cli import main

    out = tmp_path / "m"
    assert main(["train", "music", "--data", str(corpus), "--out", str(out), "--preset", "tiny", "--steps", "3",
                 "--device", "cpu", "--vqpae-tracker"]) == 0
    cfg = json.loads((out / "music.json").read_text())["config"]
    assert cfg["tracker_input"] and cfg["tracker_tempo"] and cfg["tracker_refine"]


def test_train_all_fits_the_vae_on_its_own_corpus(corpus, tmp_path):
    """`train all --vae-data DIR`: the VAE and its feature normalizer are fitted on DIR's clips,
    not on --data's (the recipe keeps recorded clips out of the VAE)."""
    from core.data.dataset import load_corpus
    from core.motion.normalize import Normalizer
    from core.train.train import train_all

    small = make_corpus(tmp_path / "small", n_clips=3, seed=5)
    out = tmp_path / "ck"
    train_all(corpus, out, preset="tiny", device="cpu", encoders=(), with_ar=False, threads=None, vae_data=small)
    rep = json.loads((out / "train_vae/report.json").read_text())
    assert rep["clips"] == 2  # small's train split, where corpus has 3
    mean = Normalizer.load(out / "feature_norm.safetensors").mean
    feats = np.concatenate([c.features for c in load_corpus(small, ("train",))])
    assert np.allclose(mean, feats.mean(0), atol=1e-4)
