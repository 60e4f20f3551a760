"""The beat-tracker table: its measures on known beat sequences, and a tracker on a click track."""
import numpy as np
import pytest

from core.audio.io import HOP, SR
from core.eval.recorded import Excerpt
from core.eval.tracker_score import (beat_scores, discoforcing_beats, lock_time, lock_time_aml, score_tracker,
                                     table_markdown, tracker_table)
from core.timebase import FPS

pytest.importorskip("mir_eval")


def test_measures_on_known_sequences():
    ref = np.arange(0.5, 30.0, 0.5)
    assert beat_scores(ref, ref) == {"f_measure": 1.0, "cmlt": 1.0, "amlt": 1.0}
    off = beat_scores(ref + 0.25, ref)  # the off-beat: no F, no CMLt, full AMLt
    assert off["f_measure"] == 0.0 and off["cmlt"] == 0.0 and off["amlt"] > 0.95
    double = beat_scores(np.arange(0.5, 30.0, 0.25), ref)
    assert double["cmlt"] == 0.0 and double["amlt"] > 0.95
    late = beat_scores(ref + 0.1, ref)  # 100 ms late: outside the 70-ms window
    assert late["f_measure"] == 0.0


def test_lock_time():
    ref = np.arange(0.5, 20.0, 0.5)
    est = np.concatenate([[1.13, 1.77], ref[ref >= 3.0] + 0.02])  # two wrong beats, then on the beat from 3 s
    assert lock_time(est, ref) == pytest.approx(3.02)
    assert lock_time(ref + 0.25, ref) is None  # never at the reference's level
    assert lock_time_aml(ref + 0.25, ref) == pytest.approx(0.75)  # the off-beat level locks at once
    assert lock_time(ref[:3], ref) is None  # fewer beats than a lock needs


def _clicks(bpm: float, seconds: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(seconds * FPS) * HOP
    x = 0.003 * rng.standard_normal(n)
    for b in np.arange(0.1, seconds, 60.0 / bpm):
        i = int(b * SR)
        x[i:i + 300] += 0.6 * np.hanning(300)[: len(x[i:i + 300])]
    return x.astype(np.float32)


def test_tracker_locks_on_clicks_and_after_a_switch():
    """The project's tracker on a 120-bpm click track locks within seconds and then stays on the
    beat; after a switch to 150 bpm clicks (told of it) it locks again, sooner."""
    a, b = _clicks(120.0, 12.0, 0), _clicks(150.0, 12.0, 1)
    ex = [Excerpt(f"s{k}", "p", "x", au, 0, np.round(np.arange(0.1, 12.0, 60.0 / bpm) * FPS).astype(np.int64), bpm)
          for k, (au, bpm) in enumerate(((a, 120.0), (b, 150.0)))]
    res = score_tracker("discoforcing", discoforcing_beats, ex, lag=13, lead_s=6.0)
    o = res["overall"]
    assert o["f_measure"] > 0.75 and o["cmlt"] > 0.6
    assert o["lock_s"] is not None and o["lock_s"] < 8.0
    assert o["switch_lock_s"] is not None and o["switch_lock_s"] < 4.0
    md = table_markdown(tracker_table(ex, 13, trackers=("librosa_offline",), switches=False))
    assert "| librosa_offline | 2 | 1.000 | 1.000 | 1.000 |" in md


def test_unknown_tracker_and_aubio_without_interpreter():
    with pytest.raises(ValueError, match="unknown tracker"):
        tracker_table([], 13, trackers=("beatroot",))
    with pytest.raises(ValueError, match="aubio_python"):
        tracker_table([], 13, trackers=("aubio",))


def test_fresh_start_locks_sooner_on_clicks():
    """The stream's start read as a new song (the default): on 150-bpm clicks the tracker locks in
    about 2 s; read through an 8-s window of mostly zeros it holds 120 bpm for seconds."""
    y = _clicks(150.0, 12.0)
    ref = np.arange(0.1, 12.0, 0.4)
    fresh = lock_time(discoforcing_beats(y, 13), ref)
    old = lock_time(discoforcing_beats(y, 13, params={"fresh_start": False}), ref)
    assert fresh is not None and fresh < 3.0
    assert old is None or old > fresh + 2.0
