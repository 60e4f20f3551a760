"""Music encoders: causality (bit for bit), streaming == offline, checkpoints, training, probe, CLI."""
import json

import numpy as np
import pytest
import torch

from core.audio import HOP, SR, make_encoder
from core.audio.librosa_features import DIM as LIBROSA_DIM, SL_TEMPO, LibrosaStream
from core.audio.synthetic import click_track, write_click_corpus
from core.audio.vqpae import VQPAE, VQPAEConfig
from core.audio.vqpae_encoder import CONFIG_NAME, VQPAEEncoder, load_checkpoint, save_checkpoint


@pytest.fixture(scope="module")
def music():
    x, _ = click_track(120.0, 6.0, seed=1)
    return x


@pytest.fixture(scope="module")
def vq():
    return VQPAEEncoder(seed=0)  # untrained, fixed seed


@pytest.mark.parametrize("kind", ["librosa", "vqpae"])
def test_causality_bit_for_bit(kind, music, vq):
    enc = vq if kind == "vqpae" else make_encoder("librosa")
    tau = 90  # frames
    other = music.copy()
    other[(tau + 1) * HOP :] = np.random.default_rng(5).uniform(-1, 1, len(music) - (tau + 1) * HOP)
    a, b = enc.encode_offline(music), enc.encode_offline(other)
    assert a.shape == b.shape == (len(music) // HOP, enc.dim) and a.dtype == np.float32
    assert np.array_equal(a[: tau + 1], b[: tau + 1])  # rows <= tau see audio < (tau+1)*HOP only
    assert not np.allclose(a[tau + 1 :], b[tau + 1 :])  # and the later rows do react
    s1, s2 = enc.stream(), enc.stream()
    r1 = s1.push(music[: (tau + 1) * HOP])
    r2 = s2.push(other[: (tau + 1) * HOP])
    assert np.array_equal(r1, r2)


def test_librosa_streaming_equals_offline_exactly(music):
    enc = make_encoder("librosa")
    off = enc.encode_offline(music)
    s = enc.stream()
    rows = np.stack([s.step(music[i * HOP : (i + 1) * HOP]) for i in range(len(off))])
    assert np.array_equal(rows, off)
    assert off.shape[1] == LIBROSA_DIM == 38


def test_vqpae_streaming_matches_offline(music, vq):
    off = vq.encode_offline(music)
    s = vq.stream()
    rows = np.stack([s.step(music[i * HOP : (i + 1) * HOP]) for i in range(len(off))])
    assert np.abs(rows - off).max() <= 1e-5  # float32 rounding; codes identical
    d = vq.model.cfg.vq_dim
    assert np.array_equal(np.abs(rows[:, :d] - off[:, :d]) > 1e-4, np.zeros_like(rows[:, :d], bool))
    r = s.readout()
    assert set(r) >= {"bpm", "phase", "energy"} and 0 <= r["phase"] < 1


def test_step_rejects_wrong_length(vq):
    with pytest.raises(ValueError, match="HOP"):
        vq.stream().step(np.zeros(100))
    with pytest.raises(ValueError, match="HOP"):
        LibrosaStream().step(np.zeros(HOP + 1))


def test_partial_last_hop_is_zero_padded(vq):
    x = np.zeros(HOP * 10 + 5, np.float32)
    assert vq.encode_offline(x).shape[0] == 11 and make_encoder("librosa").encode_offline(x).shape[0] == 11


def test_librosa_tempo_and_phase_on_clicks():
    x, beats = click_track(128.0, 10.0, seed=0, offset=0.25)
    s = LibrosaStream()
    rows = s.push(x[: len(x) // HOP * HOP])
    bpm = 120 * 2 ** rows[120:, SL_TEMPO]
    assert np.mean(np.abs(bpm / 128 - 1) < 0.04) > 0.9
    fr = (beats * 30).round().astype(int)
    peaks = np.nonzero(rows[:, 2])[0]
    assert len(peaks) >= 0.8 * len(beats)
    r = s.readout()
    assert abs(r["bpm"] - 128) < 5 and 0 <= r["phase"] < 1
    # phase readout at frames just after a beat is near 0
    s2 = LibrosaStream()
    ph = []
    for i in range(fr[-3] + 2):
        s2.step(x[i * HOP : (i + 1) * HOP])
        if i - 1 in set(fr[8:]):
            ph.append(s2.readout()["phase"])
    err = np.abs((np.array(ph) - 1 / (60 * 30 / 128) + 0.5) % 1 - 0.5)
    assert np.median(err) < 0.15


def test_vqpae_per_tick_cost_is_small(vq, music):
    import time

    s = vq.stream()
    ts = []
    for i in range(150):
        t0 = time.perf_counter()
        s.step(music[i * HOP : (i + 1) * HOP])
        ts.append(time.perf_counter() - t0)
    assert np.median(ts) < 0.01  # budget is 2 ms; loose here because the test machine is shared


def test_checkpoint_roundtrip_and_validation(tmp_path, music):
    torch.manual_seed(3)
    cfg = VQPAEConfig(hidden=16, latent=8, vq_dim=8, n_codebooks=2, codebook_size=8, pae_channels=2,
                      pae_window=16, decoder_hidden=16, dilations=(1, 2))
    model = VQPAE(cfg)
    save_checkpoint(model, tmp_path / "ck")
    enc = make_encoder("vqpae", tmp_path / "ck")
    assert enc.dim == 8 + 4 * 2 + 1  # RVQ code, 4 per periodic channel, loudness
    assert np.array_equal(enc.encode_offline(music), VQPAEEncoder(model).encode_offline(music))
    meta = json.loads((tmp_path / "ck" / CONFIG_NAME).read_text())
    meta["config"]["latent"] = 12
    (tmp_path / "ck" / CONFIG_NAME).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="do not match.*encoder"):
        load_checkpoint(tmp_path / "ck")
    meta["config"]["bogus"] = 1
    (tmp_path / "ck" / CONFIG_NAME).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="unknown keys"):
        load_checkpoint(tmp_path / "ck")
    with pytest.raises(FileNotFoundError, match="music.json"):
        load_checkpoint(tmp_path / "nothing")
    with pytest.raises(ValueError, match="unknown music encoder"):
        make_encoder("mfcc")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return write_click_corpus(tmp_path_factory.mktemp("corpus"), n_clips=6, seconds=6.0, seed=0)


def test_train_tiny_and_probe(tmp_path, corpus):
    from core.audio.probe import compare_encoders
    from core.train.music import train_music

    m = train_music(corpus, tmp_path / "ck", preset="tiny", steps=6, progress=False)
    assert (tmp_path / "ck" / "music.safetensors").exists() and (tmp_path / "ck" / "music_metrics.json").exists()
    assert np.isfinite(m["val_recon"]) and m["steps"] == 6
    assert m["train_beat"] is not None and np.isfinite(m["train_beat"])  # the click corpus has beats: anchored
    enc = make_encoder("vqpae", tmp_path / "ck")
    assert enc.dim == m["dim"]
    res = compare_encoders(corpus, tmp_path / "ck")
    for k in ("librosa", "vqpae"):
        r = res[k]
        assert 0 <= r["phase_err"] <= 0.5 and 0 <= r["tempo_within_4pct"] <= 1 and r["n_test_frames"] > 0
    assert res["librosa"]["phase_err"] < 0.2  # the baseline reads the beat of a click track


def test_cli_features_and_probe(tmp_path, corpus, capsys):
    import soundfile as sf

    from discoforcing.cli import main

    x, _ = click_track(100.0, 3.0)
    sf.write(tmp_path / "a.wav", x, 44100)  # declared 44.1 kHz: 1.5 s, resampled on entry
    out = tmp_path / "f.npy"
    assert main(["music", "features", "--audio", str(tmp_path / "a.wav"), "--out", str(out)]) == 0
    f = np.load(out)
    assert f.shape[1] == 38 and f.shape[0] == 45
    assert main(["music", "features", "--audio", str(tmp_path / "a.wav"), "--encoder", "vqpae",
                 "--out", str(out), "--json"]) == 0
    assert np.load(out).shape[1] == 65  # the shipped VQ-PAE: 32 + 4 x 8 + loudness
    from core.audio import load_audio
    from core.model.bundle import DEFAULT_CHECKPOINT_DIR

    shipped = make_encoder("vqpae", DEFAULT_CHECKPOINT_DIR).encode_offline(load_audio(tmp_path / "a.wav"))
    assert np.array_equal(np.load(out), shipped)  # the trained encoder, not a random one
    (tmp_path / "bad.wav").write_text("hello")
    assert main(["music", "features", "--audio", str(tmp_path / "bad.wav"), "--out", str(out)]) == 2
    capsys.readouterr()
    assert main(["music", "probe", "--data", str(corpus), "--encoder", "librosa", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["librosa"]["dim"] == 38


def test_vqpae_pulse_band_frequency_streams_like_offline_and_reads_a_click_tempo(music):
    """The default (shipped) periodic frequency (Hann, zero padding, band, sharpened weights,
    log2 feature): streaming == offline, and a channel that is a pure 2 Hz pulse reads 2 Hz."""
    import torch

    from core.audio.vqpae import PeriodicHead

    cfg = VQPAEConfig()
    torch.manual_seed(0)
    enc = VQPAEEncoder(VQPAE(cfg))
    off = enc.encode_offline(music)
    s = enc.stream()
    rows = np.stack([s.step(music[i * HOP : (i + 1) * HOP]) for i in range(len(off))])
    assert np.abs(rows - off).max() <= 1e-5
    head = PeriodicHead(cfg).double()
    t = np.arange(cfg.pae_window) / 30.0
    for hz in (1.3, 2.0, 2.9):  # 78, 120, 174 bpm: sub-bin accuracy well inside 4 %
        win = torch.from_numpy(np.sin(2 * np.pi * hz * t + 0.3))[None, None]
        assert abs(float(head.frequency(win)) / hz - 1) < 0.01


def test_beat_anchor_loss_only_on_annotated_windows():
    import torch

    from core.audio.vqpae import VQPAE, VQPAEConfig

    torch.manual_seed(0)
    cfg = VQPAEConfig(hidden=16, latent=8, vq_dim=8, n_codebooks=1, codebook_size=8, pae_channels=2,
                      pae_window=16, decoder_hidden=8, dilations=(1, 2), beat_weight=1.0)
    model = VQPAE(cfg)
    mel = torch.randn(2, cfg.n_mels, cfg.receptive_frames + 4)
    ends = torch.full((2, 3), cfg.receptive_frames, dtype=torch.long)
    bpm, phase = torch.full((2, 3), 120.0), torch.zeros(2, 3)
    base, st0 = model.loss(mel, ends)
    none_valid, st1 = model.loss(mel, ends, (bpm, phase, torch.zeros(2, 3, dtype=torch.bool)))
    anchored, st2 = model.loss(mel, ends, (bpm, phase, torch.ones(2, 3, dtype=torch.bool)))
    assert "beat" not in st0 and "beat" not in st1 and float(none_valid) == pytest.approx(float(base))
    assert st2["beat"] > 0 and float(anchored) == pytest.approx(float(base) + st2["beat"], rel=1e-5)
    anchored.backward()  # the anchor trains the encoder's periodic channel 0
    assert model.pae.proj.weight.grad[0].abs().sum() > 0


def test_a_config_with_the_retired_beat_phase_or_silence_gate_loads_only_where_they_are_off():
    base = VQPAEConfig().to_dict()
    old = {**base, "beat_phase": False, "beat_phase_amp": 0.0, "silence_gate": False, "silence_floor": -1.45}
    assert VQPAEConfig.from_dict(old) == VQPAEConfig()
    for key in ("beat_phase", "silence_gate"):
        with pytest.raises(ValueError, match=f"{key}=True.*did not ship"):
            VQPAEConfig.from_dict({**old, key: True})


def test_the_numpy_stream_equals_the_torch_module_on_the_shipped_weights():
    """The live tick runs the VQ-PAE in NumPy (``core.audio.vqpae_stream``, for speed); on the
    shipped checkpoint, over a demo track with a mute, it gives the torch module's rows (float64
    inference on both) and, in float32, the rows the module gives in float32 up to rounding."""
    import copy
    from pathlib import Path

    from core.audio import load_audio
    from core.audio.vqpae_stream import VQPAEStream

    root = Path(__file__).resolve().parents[1]
    ckpt, track = root / "assets" / "checkpoints" / "default", root / "assets" / "demo" / "house_drop.ogg"
    if not (ckpt / CONFIG_NAME).exists() or not track.exists():
        pytest.skip("the shipped checkpoint or demo track is absent")
    model = load_checkpoint(ckpt)
    audio = load_audio(track)[: 10 * SR].copy()
    audio[6 * SR: 7 * SR] = 0.0  # a mute: the loudness channel and the fading periodic state
    n = len(audio) // HOP
    s = VQPAEStream(model)
    rows = np.stack([s.step(audio[i * HOP: (i + 1) * HOP]) for i in range(n)])
    ref = copy.deepcopy(model).double().encode_audio(audio)[:n]
    v = model.cfg.vq_dim
    assert np.abs(rows - ref).max() <= 1e-5
    assert np.array_equal(rows[:, :v], ref[:, :v])  # the same RVQ codes on every frame
    ref32 = model.encode_audio(audio)[:n]  # the float32 module: its atan2 phase rounds differently
    assert np.abs(rows - ref32).max() <= 1e-3


@pytest.mark.parametrize("tracker_tempo", [False, True])
def test_the_beat_trackers_channels_as_input_stay_causal_and_stream_like_offline(music, tracker_tempo):
    # with tracker_tempo, the encoder's tracker also refines its period (the recipe's --vqpae-tracker)
    # tracker_input: the causal beat tracker's phase and tempo beside the log-mel; the NumPy
    # twin runs its own tracker per tick, the torch module reads it over the whole stream
    from dataclasses import replace

    torch.manual_seed(0)
    enc = VQPAEEncoder(model=VQPAE(replace(VQPAEConfig(), tracker_input=True, tracker_tempo=tracker_tempo,
                                           tracker_refine=tracker_tempo)))
    assert enc.model.encoder.inp.in_channels == enc.model.cfg.n_mels + 3
    tau = 90
    other = music.copy()
    other[(tau + 1) * HOP :] = np.random.default_rng(5).uniform(-1, 1, len(music) - (tau + 1) * HOP)
    a, b = enc.encode_offline(music), enc.encode_offline(other)
    assert np.array_equal(a[: tau + 1], b[: tau + 1]) and not np.allclose(a[tau + 1 :], b[tau + 1 :])
    s = enc.stream()
    rows = np.stack([s.step(music[i * HOP : (i + 1) * HOP]) for i in range(len(a))])
    assert np.abs(rows - a).max() <= 1e-5
    # the tracker channels reach c_t: the same audio without them encodes differently
    torch.manual_seed(0)
    plain = VQPAEEncoder(model=VQPAE(VQPAEConfig()))
    assert not np.allclose(plain.encode_offline(music), a)
    if tracker_tempo:  # channel 0's tempo is the tracker's, on both paths
        from core.audio.beat_tracker import track_channels

        want = 120.0 * 2.0 ** track_channels(music, refine=True)[2]
        assert np.allclose(enc.tempo_readout(a), want[: len(a)], rtol=1e-6)
        assert abs(s.readout()["bpm"] - want[len(a) - 1]) < 1e-6 * want[len(a) - 1]


def test_the_trackers_tempo_needs_the_trackers_input():
    from dataclasses import replace

    for f in ("tracker_tempo", "tracker_refine"):
        with pytest.raises(ValueError, match=f"{f} needs tracker_input"):
            VQPAE(replace(VQPAEConfig(), **{f: True}))


def test_train_tiny_with_the_tracker_as_input(tmp_path, corpus):
    from core.train.music import train_music

    m = train_music(corpus, tmp_path / "ck", preset="tiny", steps=4, progress=False, config={"tracker_input": True})
    assert np.isfinite(m["val_recon"]) and m["train_beat"] is not None
    enc = make_encoder("vqpae", tmp_path / "ck")
    assert enc.model.cfg.tracker_input and enc.dim == m["dim"]
    x, _ = click_track(120.0, 4.0, seed=2)
    assert np.abs(np.stack([enc.stream().push(x)])[0] - enc.encode_offline(x)).max() <= 1e-5


def test_a_new_song_reaches_the_encoders_own_tracker():
    from dataclasses import replace

    torch.manual_seed(0)
    enc = VQPAEEncoder(model=VQPAE(replace(VQPAEConfig(), tracker_input=True)))
    a, _ = click_track(90.0, 10.0, seed=1)
    b, _ = click_track(150.0, 6.0, seed=2)
    told, untold = enc.stream(), enc.stream()
    for s in (told, untold):
        s.push(a[: len(a) // HOP * HOP])
    told.new_song()
    r1, r2 = told.push(b[: len(b) // HOP * HOP]), untold.push(b[: len(b) // HOP * HOP])
    assert not np.allclose(r1, r2)  # the told tracker starts a new beat path and tempo window
    bpm = told._tracker.state.bpm
    assert min(abs(bpm / 150 - 1), abs(bpm / 75 - 1)) < 0.04, bpm  # and reads the new song's tempo
    assert enc.stream().new_song() is None and VQPAEEncoder(seed=0).stream().new_song() is None  # no-op without
