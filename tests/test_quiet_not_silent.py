"""Quiet is not silent: the tracker calls a frame silent only far below the song's own level."""
import numpy as np

from core.audio.beat_tracker import SILENCE_REL_DB, BeatTracker
from core.audio.io import HOP, SR
from core.timebase import FPS


def _music(seconds: float, dbfs: float, seed: int = 0) -> np.ndarray:
    """Clicks over noise at an RMS of about ``dbfs``."""
    rng = np.random.default_rng(seed)
    n = int(seconds * FPS) * HOP
    x = rng.standard_normal(n)
    for b in np.arange(0.1, seconds, 0.5):
        i = int(b * SR)
        x[i:i + 400] += 6.0 * np.hanning(400)[: len(x[i:i + 400])]
    return x / np.sqrt(np.mean(x ** 2)) * 10 ** (dbfs / 20.0)


def _run(y: np.ndarray, switch_at: int | None = None) -> BeatTracker:
    tr = BeatTracker(lag=0)
    for t in range(len(y) // HOP):
        if switch_at is not None and t == switch_at:
            tr.new_song()
        tr.step(y[t * HOP:(t + 1) * HOP])
    return tr


def test_a_quiet_recording_is_not_silent():
    tr = _run(_music(6.0, -56.0))  # below the old -50 dBFS line throughout
    f = tr.frame - 10
    assert tr.silent(f, 4, -50.0, relative_db=None)  # the old, absolute rule stopped the body
    assert not tr.silent(f, 4, -50.0)  # the song's own level says it is music


def test_a_soft_passage_is_not_silent_but_a_gap_is():
    loud, soft, gap = _music(5.0, -12.0), _music(3.0, -45.0, 1), np.zeros(2 * FPS * HOP)
    tr = _run(np.concatenate([loud, soft, gap]))
    end = tr.frame
    soft_frame = end - 2 * FPS - FPS  # a second before the gap: in the soft passage
    assert not tr.silent(soft_frame, 4, -50.0)  # -45 dBFS is above -50 and within 40 dB of the song
    assert tr.silent(end - 10, 4, -50.0)  # digital silence is silent


def test_passage_far_below_the_song_is_silent():
    # 50 dB under a loud song: more than SILENCE_REL_DB below its level, and below -50 dBFS
    loud, faint = _music(5.0, -8.0), _music(2.0, -8.0 - SILENCE_REL_DB - 12.0, 1)
    tr = _run(np.concatenate([loud, faint]))
    assert tr.silent(tr.frame - 10, 4, -50.0)


def test_a_new_song_that_opens_silent_is_silent():
    loud = _music(4.0, -10.0)
    y = np.concatenate([loud, np.zeros(2 * FPS * HOP)])
    tr = _run(y, switch_at=len(loud) // HOP)  # the level restarts at the switch
    assert tr.silent(tr.frame - 10, 4, -50.0)


def test_still_in_music_counts_stretches_where_the_body_stops_while_music_plays():
    from core.eval.recorded import still_in_music

    rng = np.random.default_rng(0)
    T = 6 * FPS
    t = np.arange(T) / FPS
    joints = np.zeros((T, 22, 3))
    joints[..., 1] = 0.1 * np.sin(2 * np.pi * 2.0 * t)[:, None] + 0.01 * rng.standard_normal((T, 22))
    audio = _music(6.0, -20.0)
    assert still_in_music(joints, audio) == 0
    stopped = joints.copy()
    stopped[2 * FPS:4 * FPS] = stopped[2 * FPS]  # two seconds standing still in the music
    assert still_in_music(stopped, audio) >= 3
    quiet = audio.copy()
    quiet[2 * FPS * HOP:4 * FPS * HOP] = 0.0  # standing still in a gap is what a hold should do
    assert still_in_music(stopped, quiet) <= 2  # only the windows that straddle the gap's edges
