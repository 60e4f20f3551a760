"""The corpus writer: byte-identical, schema, splits, annotations, quality report, demo set."""
import json
from pathlib import Path

import numpy as np
import pytest

from core.data.corpus import LICENCE, make_demo_set, synth_corpus
from core.motion.fk import forward_kinematics
from core.motion.io import load_motion, validate

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus")
    rep = synth_corpus(out / "a", minutes=1.5, seed=5)
    return out, rep


def test_same_seed_byte_identical(corpus):
    out, _ = corpus
    synth_corpus(out / "b", minutes=1.5, seed=5, jobs=2)
    fa = sorted(p.relative_to(out / "a") for p in (out / "a").rglob("*") if p.is_file())
    fb = sorted(p.relative_to(out / "b") for p in (out / "b").rglob("*") if p.is_file())
    assert fa == fb and len(fa) > 3
    for p in fa:
        assert (out / "a" / p).read_bytes() == (out / "b" / p).read_bytes(), p


def test_index_and_files_follow_the_schema(corpus):
    import soundfile as sf

    out, rep = corpus
    d = out / "a"
    idx = json.loads((d / "index.json").read_text())
    assert idx["version"] == 1 and idx["fps"] == 30 and idx["sr"] == 22050 and idx["source"] == "synth"
    assert rep["clips"] == len(idx["clips"]) >= 3
    for c in idx["clips"]:
        assert c["split"] in ("train", "val", "test") and c["licence"] == LICENCE
        assert 20 <= c["seconds"] <= 40.5
        m = load_motion(d / c["motion"])
        with np.load(d / c["motion"], allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        validate(data, c["id"])
        fk = forward_kinematics(m.rotations.astype(np.float64), m.root.astype(np.float64), m.offsets.astype(np.float64))
        assert np.abs(fk - m.joints).max() < 1e-4
        assert m.beats.dtype == np.int64 and m.silence.shape[1] == 2
        T = len(m)
        for k in ("tempo", "energy", "section", "contact"):
            assert len(data[k]) == T
        assert abs(len(m) / 30 - c["seconds"]) < 1e-3
        y, sr = sf.read(d / c["audio"])
        assert sr == 22050 and y.ndim == 1 and abs(len(y) / sr - c["seconds"]) < 0.05
        assert (d / "motion" / m.audio).resolve() == (d / c["audio"]).resolve()


def test_splits_by_track():
    from core.data.corpus import _plan

    plan = _plan(30, 0, 1)
    splits = {p["split"] for p in plan}
    assert splits == {"train", "val", "test"}
    seeds = [p["track_seed"] for p in plan]
    assert len(set(seeds)) == len(seeds)  # every track (so every held-out track) is its own music


def test_quality_report(corpus):
    from core.data.quality import quality_report

    out, _ = corpus
    rep = quality_report(out / "a", beat_tracks=1)
    o = rep["overall"]
    assert o["bas"] >= 0.4 and o["penetration_share"] == 0.0 and o["fk_max_err_m"] < 1e-4
    assert o["tracks_beat_checked"] == 1 and rep["per_style"]


def test_demo_set(tmp_path):
    rep = make_demo_set(tmp_path, fmt="ogg")
    meta = json.loads((tmp_path / "tracks.json").read_text())
    events = {e["type"] for t in meta["tracks"] for e in t["events"]}
    assert {"tempo_change", "style_change", "silence"} <= events
    assert len(meta["tracks"]) == 5 and rep["bytes"] < 5_000_000
    shipped = json.loads((ROOT / "assets" / "demo" / "tracks.json").read_text())
    assert shipped == meta  # the committed demo set is what make_demo_set writes
    for t in meta["tracks"]:
        assert (ROOT / "assets" / "demo" / t["file"]).exists()
