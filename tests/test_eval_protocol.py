"""The streaming evaluation protocol on a hand-written corpus and a small randomly initialised
checkpoint: generated files carry the GT beats, responsiveness and the long horizon return
finite numbers, the AR baseline streams, and bad corpora fail with clear errors."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch

from core.audio import HOP, SR
from core.engine import Controls
from core.timebase import FPS

DZ = 8


# ----------------------------------------------------------------------------------- fixtures
def click_track(seconds: float, bpm: float, seed: int = 0, silence: tuple[float, float] | None = None):
    """A click on every beat plus a little noise; returns (audio, beat frames)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * SR)
    audio = 0.01 * rng.standard_normal(n).astype(np.float32)
    period = 60.0 / bpm
    times = np.arange(0.05, seconds - 0.05, period)
    click = (np.exp(-np.arange(400) / 60.0) * np.sin(2 * np.pi * 1800 * np.arange(400) / SR)).astype(np.float32)
    for t in times:
        i = int(t * SR)
        audio[i:i + len(click)] += 0.6 * click[: n - i]
    beats = np.round(times * FPS).astype(np.int64)
    if silence is not None:
        a, b = int(silence[0] * SR), int(silence[1] * SR)
        audio[a:b] = 0.0
        beats = beats[(beats < silence[0] * FPS) | (beats >= silence[1] * FPS)]
    return audio, beats


def bouncing_motion(n: int, beats: np.ndarray, seed: int = 0):
    """A body that bobs and swings its arms once per beat (GT-like motion, beats annotated)."""
    from core.motion.io import Motion
    from core.motion.rotations import axis_angle_to_matrix
    from core.motion.skeleton import REST_OFFSETS, pelvis_height

    rng = np.random.default_rng(seed)
    t = np.arange(n)
    phase = np.interp(t, beats, np.arange(len(beats)), left=0, right=len(beats)) if len(beats) > 1 else t / 15.0
    rot = np.tile(np.eye(3, dtype=np.float32), (n, 22, 1, 1))
    aa = np.zeros((n, 22, 3))
    s = np.sin(2 * np.pi * phase)
    aa[:, 16, 2] = -1.0 + 0.5 * s  # shoulders
    aa[:, 17, 2] = 1.0 - 0.5 * s
    aa[:, 18, 1] = 0.4 * s + 0.05 * rng.standard_normal(n)
    aa[:, 1, 0] = 0.2 * np.maximum(s, 0)
    aa[:, 0, 1] = 0.3 * np.sin(2 * np.pi * phase / 8)
    rot = axis_angle_to_matrix(aa).astype(np.float32)
    root = np.zeros((n, 3), np.float32)
    root[:, 1] = pelvis_height(REST_OFFSETS) - 0.04 * (1 - np.cos(2 * np.pi * phase)) / 2
    root[:, 0] = 0.1 * np.sin(2 * np.pi * phase / 4)
    return Motion(rotations=rot, root=root, offsets=REST_OFFSETS, beats=beats, meta={"fixture": True})


def make_corpus(root: Path, spec=(("train", 100, 8.0), ("train", 140, 8.0), ("test", 90, 9.0),
                                  ("test", 160, 9.0), ("test", 120, 9.0)), audio: bool = True) -> Path:
    """A corpus directory in the index.json format, written by hand (clip ids c0, c1, ...)."""
    from core.motion.io import save_motion

    (root / "motion").mkdir(parents=True, exist_ok=True)
    (root / "audio").mkdir(exist_ok=True)
    clips = []
    for i, (split, bpm, sec) in enumerate(spec):
        a, beats = click_track(sec, bpm, seed=i)
        m = bouncing_motion(int(sec * FPS), beats, seed=i)
        cid = f"c{i}"
        if audio:
            sf.write(root / "audio" / f"{cid}.wav", a, SR)
        save_motion(root / "motion" / f"{cid}.npz", m)
        clips.append({"id": cid, "motion": f"motion/{cid}.npz", "audio": f"audio/{cid}.wav" if audio else None,
                      "split": split, "style": "click", "seconds": sec})
    (root / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "sr": SR, "source": "synth", "clips": clips}))
    return root


def _perturb(m, s=0.05):
    with torch.no_grad():
        for p in m.parameters():
            p.add_(s * torch.randn_like(p))
    return m.eval()


def make_bundle(with_ar: bool = True):
    """A small randomly initialised checkpoint (both denoisers, optionally the AR baseline)."""
    from core.audio.encoder import make_encoder
    from core.model.ar_baseline import ARBaseline, ARConfig
    from core.model.bundle import Bundle
    from core.model.denoiser import Denoiser, DenoiserConfig
    from core.model.vae import MotionVAE, VAEConfig
    from core.motion.normalize import Normalizer

    torch.manual_seed(0)
    vae = _perturb(MotionVAE(VAEConfig(latent_dim=DZ, channels=32, enc_layers=1, dec_dilations=(1, 2))), 0.01)
    dens = {}
    for kind in ("librosa", "vqpae"):
        dim = make_encoder(kind).dim
        dens[kind] = _perturb(Denoiser(DenoiserConfig(latent_dim=DZ, music_dim=dim, music_encoder=kind, d_model=32,
                                                      n_layers=1, n_heads=2, max_tokens=24)))
    ar = None
    if with_ar:
        ar = _perturb(ARBaseline(ARConfig(latent_dim=DZ, music_dim=make_encoder("librosa").dim, music_encoder="librosa",
                                          hidden=32, n_layers=1)), 0.02)
    norm = Normalizer(np.zeros(272, np.float32), np.ones(272, np.float32))
    return Bundle(vae=vae, normalizer=norm, latent_mean=torch.zeros(DZ), latent_std=torch.ones(DZ),
                  denoisers=dens, music_checkpoint_dir=None, ar=ar)


@pytest.fixture(scope="module")
def bundle():
    return make_bundle()


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_corpus(tmp_path_factory.mktemp("corpus"))


# ----------------------------------------------------------------------------------- tests
def test_generate_split_writes_valid_clips_with_gt_beats(bundle, corpus, tmp_path):
    from core.eval.evaluate import evaluate_dirs
    from core.data.index import corpus_clips
    from core.eval.protocol import generate_split, link_reference, timing_of
    from core.eval.tracks import load_track
    from core.motion.io import load_motion

    paths = generate_split(corpus, "test", tmp_path / "pred", bundle, Controls(encoder="librosa", window=6),
                           max_clips=2, seconds_cap=3.0, seed=3)
    assert [p.name for p in paths] == ["c2.npz", "c3.npz"]
    for i, (p, clip) in enumerate(zip(paths, corpus_clips(corpus, "test"))):
        m = load_motion(p)
        gt = load_track(clip)
        assert len(m) == 90 and np.isfinite(m.joints).all()
        assert np.array_equal(m.beats, gt.beats[gt.beats < 90]) and len(m.beats) > 2
        assert m.meta["seed"] == 3 + i and m.meta["latency_frames"] == 6 + 3 and len(m.meta["tick_ms"]) == 90
        assert m.meta["controls"]["encoder"] == "librosa"
        assert (p.parent / m.audio).resolve() == clip.audio.resolve()
    # same seed, same clip, same frames (the protocol is deterministic)
    again = generate_split(corpus, "test", tmp_path / "again", bundle, Controls(encoder="librosa", window=6),
                           max_clips=1, seconds_cap=3.0, seed=3)
    assert np.array_equal(load_motion(again[0]).joints, load_motion(paths[0]).joints)
    ref, used = link_reference(corpus, "train", tmp_path / "ref")
    assert used == "train" and len(list(ref.iterdir())) == 2
    res = evaluate_dirs(tmp_path / "pred", ref)
    assert res["bas"] is not None and res["n_pred_clips"] == 2
    t = timing_of(paths)
    assert t["latency_frames"] == 6 + 3 and t["tick_ms_p50"] > 0


def test_ar_baseline_streams_through_the_same_protocol(bundle, corpus, tmp_path):
    from core.eval.ablations import ARStream, ar_factory
    from core.eval.protocol import generate_split
    from core.motion.io import load_motion

    paths = generate_split(corpus, "test", tmp_path / "ar", bundle, Controls(), max_clips=1, seconds_cap=2.0,
                           stream_factory=ar_factory)
    m = load_motion(paths[0])
    assert len(m) == 60 and m.meta["runner"] == "ARStream" and m.meta["latency_frames"] == 1
    assert np.isfinite(m.joints).all()
    with pytest.raises(ValueError, match="no AR baseline"):
        ARStream(make_bundle(with_ar=False))


def test_responsiveness_returns_keys_and_finite_numbers(bundle, corpus):
    from core.eval.responsiveness import Script, responsiveness

    script = Script(play_s=2.0, mute_s=1.5, resume_s=1.5, switch_s=2.0)
    r = responsiveness(bundle, corpus, Controls(encoder="librosa", window=4), n_trials=2, seed=1, script=script,
                       return_joints=True)
    for key in ("stop_s", "restart_s", "realign_beats", "realign_s", "bas_before", "bas_after"):
        assert set(r[key]) >= {"mean", "median", "n", "n_never", "per_trial"} and len(r[key]["per_trial"]) == 2
        for v in r[key]["per_trial"] + [r[key]["mean"], r[key]["median"]]:
            assert v is None or np.isfinite(v)
    assert r["events_frames"] == {"mute": 60, "resume": 105, "switch": 150, "end": 210}
    assert len(r["speed_curves"]) == 2 and len(r["speed_curves"][0]) == 210 and np.isfinite(r["speed_curves"]).all()
    t0, t1 = r["trials"]
    assert t0["track_a"] != t0["track_b"] and t0["tempo_ratio"] >= 1.15 and t0["dancing_level_mps"] > 0
    for t in (t0, t1):
        assert t["gt_dancing_level_mps"] > 0 and t["muted_speed_mps"] >= 0
        assert t["dancing_level_over_gt"] == pytest.approx(t["dancing_level_mps"] / t["gt_dancing_level_mps"])
        assert t["muted_speed_ratio"] == pytest.approx(t["muted_speed_mps"] / t["dancing_level_mps"])
    assert set(r["stop_s_gt_level"]) >= {"mean", "n_never", "per_trial"}
    assert {t0["track_a"], t1["track_a"]} == {"c2", "c3"}
    assert r["joints"][0].shape == (210, 22, 3) and r["latency_frames"] == 4 + 3  # window + beat lock
    json.dumps({k: v for k, v in r.items() if k != "joints"})  # JSON-ready


def test_responsiveness_takes_the_switch_target_from_val_when_test_has_one_track(bundle, tmp_path):
    from core.eval.responsiveness import Script, responsiveness

    c = make_corpus(tmp_path / "c", spec=(("train", 100, 3.0), ("val", 150, 3.0), ("test", 90, 3.0)))
    r = responsiveness(bundle, c, Controls(encoder="librosa", window=4), n_trials=1,
                       script=Script(play_s=1.0, mute_s=0.5, resume_s=0.5, switch_s=1.0))
    assert r["trials"][0]["track_a"] == "c2" and r["trials"][0]["track_b"] == "c1"
    assert any("val split" in w for w in r["warnings"])


def test_long_horizon_blocks(bundle, corpus):
    from core.eval.long_horizon import long_horizon

    r = long_horizon(bundle, corpus, minutes=0.2, block_minutes=0.05, switch_s=4.0,
                     controls=Controls(encoder="librosa", window=4))
    assert r["n_frames"] == 360 and len(r["blocks"]) == 4 and r["n_switches"] == 2
    for b in r["blocks"]:
        for k in ("root_height_mean", "speed_mean", "pct_within_limits", "floor_penetration_pct",
                  "max_joint_from_root_m", "tick_ms_p50", "tick_ms_p99", "music_pct"):
            assert np.isfinite(b[k]), k
        assert isinstance(b["exploded"], bool)
        assert b["bas"] is None or 0 <= b["bas"] <= 1
    assert len(r["speed_per_s"]) == 12


def test_imported_corpus_without_beats_and_absolute_audio_paths(bundle, tmp_path):
    """AIST++/FineDance imports: no annotated beats (tracked from the audio), absolute audio paths."""
    from core.eval.protocol import generate_split
    from core.motion.io import load_motion, save_motion

    c = make_corpus(tmp_path / "imp", spec=(("test", 120, 4.0), ("test", 150, 4.0)))
    index = json.loads((c / "index.json").read_text())
    for e in index["clips"]:
        e["audio"] = str((c / e["audio"]).resolve())
        m = load_motion(c / e["motion"])
        m.beats = None
        save_motion(c / e["motion"], m)
    (c / "index.json").write_text(json.dumps(index))
    paths = generate_split(c, "test", tmp_path / "pred", bundle, Controls(encoder="librosa", window=4),
                           max_clips=1, seconds_cap=2.0)
    m = load_motion(paths[0])
    assert m.meta["beats_source"].startswith("librosa") and len(m.beats) >= 2


def test_engine_refuses_an_encoder_the_checkpoint_lacks(corpus, tmp_path):
    from core.eval.protocol import generate_split

    b = make_bundle(with_ar=False)
    del b.denoisers["vqpae"]
    with pytest.raises(ValueError, match="no diffusion model for music encoder 'vqpae'"):
        generate_split(corpus, "test", tmp_path / "x", b, Controls(encoder="vqpae"))


def test_bad_corpora_are_clear_errors(bundle, tmp_path):
    from core.eval.protocol import generate_split
    from core.eval.responsiveness import responsiveness

    with pytest.raises(FileNotFoundError, match="no such corpus"):
        generate_split(tmp_path / "missing", "test", tmp_path / "o", bundle)
    with pytest.raises(FileNotFoundError, match="no index.json"):
        generate_split(tmp_path, "test", tmp_path / "o", bundle)
    only_train = make_corpus(tmp_path / "train_only", spec=(("train", 100, 2.0),))
    with pytest.raises(ValueError, match=r"no clips in split \['test'\] \(splits present: \['train'\]\)"):
        generate_split(only_train, "test", tmp_path / "o", bundle)
    mute = make_corpus(tmp_path / "no_audio", spec=(("test", 100, 2.0), ("test", 150, 2.0)), audio=False)
    with pytest.raises(ValueError, match="has audio"):
        generate_split(mute, "test", tmp_path / "o", bundle)
    one = make_corpus(tmp_path / "one", spec=(("test", 100, 2.0),))
    with pytest.raises(ValueError, match="at least two tracks with audio"):
        responsiveness(bundle, one)
    gone = make_corpus(tmp_path / "gone", spec=(("test", 100, 2.0),))
    (gone / "audio" / "c0.wav").unlink()
    with pytest.raises(FileNotFoundError, match="c0.wav"):
        generate_split(gone, "test", tmp_path / "o", bundle)


def test_energy_profile_free_vs_teacher_forced(bundle, corpus):
    from core.eval.energy import energy_profile, gt_latents
    from core.data.index import corpus_clips
    from core.eval.engines import make_engine

    ctl = Controls(encoder="librosa", window=4)
    r = energy_profile(bundle, corpus, seconds=4.0, block_s=1.0, seeds=(0,), max_clips=2, controls=ctl)
    assert r["clips"] == 2 and r["block_start_s"] == [0.0, 1.0, 2.0, 3.0]
    for k in ("gt_mps", "free_mps", "teacher_forced_mps"):
        assert len(r[k]) == 4 and np.isfinite(r[k]).all() and min(r[k]) >= 0, k
    assert r["gt_mps"] != r["free_mps"] and r["free_mps"] != r["teacher_forced_mps"]
    assert np.isfinite(r["free_late_over_gt"]) and np.isfinite(r["teacher_forced_late_over_gt"])
    for k in ("free", "teacher_forced"):
        assert len(r["latent_spread_over_gt"][k]) == 4 and min(r["latent_spread_over_gt"][k]) > 0, k
    for k in ("gt", "free", "teacher_forced"):
        assert len(r["latent_roughness"][k]) == 4 and 0 < min(r["latent_roughness"][k]) < 2.5, k

    # teacher forcing puts the clip's own latents into every clean buffer slot
    clip = corpus_clips(corpus, "test")[0]
    z = gt_latents(bundle, clip)
    eng = make_engine(bundle, ctl)
    for _ in range(30):
        eng.tick()
    eng.sampler.force_history(z)
    s = eng.sampler
    first = s.newest - s.x.shape[1] + 1
    clean = torch.nonzero((s.k == 0).all(0)).flatten().tolist()
    assert clean and all(torch.equal(s.x[0, p], z[first + p]) for p in clean if first + p >= 0)


def test_energy_stream_is_in_music_time_like_generate(bundle, corpus):
    """The diagnostic's curve starts at music frame 0, not with the start-up window's poses."""
    from core.audio.sources import ArraySource
    from core.eval.energy import _stream
    from core.data.index import corpus_clips
    from core.eval.engines import make_engine
    from core.eval.tracks import load_track
    from core.eval.streaming import mean_joint_speed
    from core.generate import generate

    ctl = Controls(encoder="librosa", window=4, seed=2)
    audio = load_track(corpus_clips(corpus, "test")[0]).audio[: 60 * HOP]
    speed, _ = _stream(bundle, audio, 60, ctl, None, 0)
    frames, _ = generate(make_engine(bundle, ctl), [ArraySource(audio, name="a")], 2.0)
    assert [f.index for f in frames] == list(range(60))
    np.testing.assert_array_equal(speed, mean_joint_speed(np.stack([f.joints for f in frames]).astype(np.float64)))


def test_latent_spread_and_roughness_tell_a_smooth_stream_from_noise():
    from core.eval.energy import latent_roughness, latent_spread

    rng = np.random.default_rng(0)
    noise = rng.standard_normal((3000, 32))
    assert latent_roughness(noise) == pytest.approx(np.sqrt(3), rel=0.03)  # |d2| / |d1| of white noise
    t = np.arange(300)[:, None] / 30.0
    smooth = np.sin(2 * np.pi * 1.0 * t + np.arange(32)[None])  # 1 Hz at 30 frames/s
    assert latent_roughness(smooth) == pytest.approx(2 * np.sin(np.pi / 30), rel=0.05)
    assert latent_spread(2.0 * noise) == pytest.approx(2.0, rel=0.03)
    assert np.isnan(latent_roughness(np.ones((10, 4))))


def test_energy_profile_refuses_bad_blocks(bundle, corpus):
    from core.eval.energy import energy_profile

    with pytest.raises(ValueError, match="block_s"):
        energy_profile(bundle, corpus, seconds=1.0, block_s=2.0, controls=Controls(encoder="librosa"))
    with pytest.raises(ValueError, match="long enough"):
        energy_profile(bundle, corpus, seconds=4.0, block_s=1.0, offset_s=30.0, seeds=(0,),
                       controls=Controls(encoder="librosa", window=4))


def test_noise_level_sweep_scores_the_vae_at_level_0_and_the_denoiser_above(bundle, corpus):
    from core.eval.timing import noise_level_sweep

    kw = dict(levels=(0.0, 1.0), seconds=6.0, max_clips=2, encoder="librosa", steps_per_unit=2)
    r = noise_level_sweep(bundle, corpus, seed=0, **kw)
    assert r["clips"] == 2 and r["window"] + r["history"] == bundle.denoisers["librosa"].cfg.max_tokens
    lo, hi = r["levels"]
    for row in (lo, hi):
        assert 0 <= row["hit_depth"] <= 1 and 0 <= row["stop_on_beat"] <= 1 and row["stop_depth"] >= 0
    # level 0 is the decoded ground truth: no noise is drawn, so the seed does not matter
    r2 = noise_level_sweep(bundle, corpus, seed=5, **kw)
    assert r2["levels"][0] == lo and r2["levels"][1] != hi
    assert noise_level_sweep(bundle, corpus, seed=0, **kw) == r  # seeded
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        noise_level_sweep(bundle, corpus, levels=(1.5,), encoder="librosa")
    with pytest.raises(ValueError, match="df_nope"):
        noise_level_sweep(bundle, corpus, encoder="nope")


def test_stop_after_silence_times_the_dancer_the_vae_and_both_streams(bundle, tmp_path):
    from core.eval.timing import STOP_MODES, stop_after_silence
    from core.motion.io import Motion, save_motion

    # one test clip: 5 s of music, a 2.5 s silence in which the dancer freezes, 1.5 s of music
    root = make_corpus(tmp_path / "c", spec=(("train", 100, 4.0),))
    a, beats = click_track(9.0, 120, seed=1, silence=(5.0, 7.5))
    b = bouncing_motion(9 * FPS, beats, seed=1)
    s0 = 5 * FPS
    rot, rt = b.rotations.copy(), b.root.copy()
    rot[s0:], rt[s0:] = rot[s0], rt[s0]
    m = Motion(rotations=rot, root=rt, offsets=b.offsets, beats=beats, silence=np.array([[s0, int(7.5 * FPS)]]))
    sf.write(root / "audio" / "s.wav", a, SR)
    save_motion(root / "motion" / "s.npz", m)
    index = json.loads((root / "index.json").read_text())
    index["clips"].append({"id": "s", "motion": "motion/s.npz", "audio": "audio/s.wav", "split": "test",
                           "style": "click", "seconds": 9.0})
    (root / "index.json").write_text(json.dumps(index))

    ctl = Controls(encoder="librosa", window=4)
    r = stop_after_silence(bundle, root, split="test", controls=ctl, history_s=4.0)
    assert r["n"] == 1 and set(r["within_1s"]) == set(STOP_MODES)
    ev = r["events"][0]
    assert ev["clip"] == "s" and ev["silence_frame"] == s0
    # frozen from the silence on: still from the next frame (the speed is a backward difference)
    assert ev["gt"] == pytest.approx(1 / FPS) and r["within_1s"]["gt"] == 1
    for k in ("vae", "teacher_forced", "free"):
        assert ev[k] is None or 0.0 <= ev[k] <= 2.0, k
    assert stop_after_silence(bundle, root, split="test", controls=ctl, history_s=4.0) == r  # seeded
    with pytest.raises(ValueError, match="no silence"):
        stop_after_silence(bundle, root, split="test", controls=ctl, min_silence_s=3.0, history_s=4.0)
    with pytest.raises(ValueError, match="min_music_s"):
        stop_after_silence(bundle, root, split="test", controls=ctl, min_music_s=1.0)
