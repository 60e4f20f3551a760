"""Beat lock: the causal beat tracker finds a click track's beats, the re-timed stream slows into
those beats without drifting, the hold stands the body still in silence, and switched off the
stage is the paper's stream unchanged."""
import numpy as np
import pytest

from core.audio import HOP, SR
from core.audio.beat_tracker import BeatTracker
from core.motion.beat_lock import BeatLock, BeatLockParams, blend_rotations
from core.motion.fk import forward_kinematics
from core.motion.skeleton import REST_OFFSETS
from core.timebase import FPS


def clicks(bpm: float, seconds: float, offset_s: float = 0.1, seed: int = 0) -> np.ndarray:
    """Kick-like clicks (a decaying 60 Hz burst) at ``bpm``, over faint noise."""
    rng = np.random.default_rng(seed)
    y = 0.01 * rng.standard_normal(int(seconds * SR)).astype(np.float32)
    burst = (np.sin(2 * np.pi * 60 * np.arange(2000) / SR) * np.exp(-np.arange(2000) / 400)).astype(np.float32)
    for t in np.arange(offset_s, seconds - 0.1, 60.0 / bpm):
        i = int(t * SR)
        y[i:i + len(burst)] += 0.8 * burst[: len(y) - i]
    return y


def track(audio: np.ndarray, lag: int = 13, **kw) -> tuple[list, BeatTracker]:
    tr = BeatTracker(lag=lag, **kw)
    states = [tr.step(audio[i * HOP:(i + 1) * HOP]) for i in range(len(audio) // HOP)]
    return states, tr


@pytest.mark.parametrize("bpm", [90.0, 128.0, 150.0])
def test_the_tracker_finds_a_click_tracks_tempo_and_beats(bpm):
    y = clicks(bpm, 12.0)
    states, _ = track(y)
    late = [s for s in states if s.frame > 6 * FPS]
    tempo = np.median([s.bpm for s in late])
    assert abs(tempo / bpm - 1) < 0.04 or abs(tempo / (bpm / 2) - 1) < 0.04, tempo  # the tempo or half of it
    truth = (0.1 + np.arange(0, 12, 60.0 / bpm)) * FPS
    beats = np.array([s.frame for s in late if s.beat])
    assert len(beats) >= 5
    # the reported beats lie within 2 frames of a click (one may still be settling)
    off = np.min(np.abs(beats[:, None] - truth[None, :]), axis=1)
    assert np.mean(off <= 2.0) >= 0.8, off


def test_a_fast_tempo_is_read_finer_than_the_frame_grid():
    # 185 bpm is 9.7 frames a beat: the autocorrelation's peak snaps to 10 frames (180 bpm)
    # unless the period is refined on its multiples, and the beats then drift 0.3 frames a beat
    y = clicks(185.0, 12.0)
    tempo = {}
    for refine in (False, True):
        states, _ = track(y, refine=refine)
        tempo[refine] = float(np.median([s.bpm for s in states if s.frame > 6 * FPS]))
    assert abs(tempo[True] / 185.0 - 1) < 0.015, tempo
    assert abs(tempo[False] / 185.0 - 1) > 0.02, tempo  # what the frame grid alone gives


def test_the_tracker_is_causal_and_hears_silence_ahead():
    y = clicks(120.0, 8.0)
    z = y.copy()
    cut = 5 * FPS
    z[cut * HOP:] = 0.0
    sa, _ = track(y)
    sb, tb = track(z)
    assert sa[:cut] == sb[:cut]  # the audio after the cut changes nothing before it
    assert tb.silent(cut + 2, 4, -50.0) and not tb.silent(cut - 20, 4, -50.0)


def _switch(new_song: bool, a_bpm: float = 90.0, b_bpm: float = 140.0, **kw) -> tuple[list, int]:
    """The tracker's states over 10 s of clicks at ``a_bpm`` then 10 s at ``b_bpm`` (told of the
    switch with ``new_song``), and the switch's frame."""
    a, b = clicks(a_bpm, 10.0), clicks(b_bpm, 10.0, offset_s=0.23, seed=1)
    y = np.concatenate([a, b])
    switch = len(a) // HOP
    tr = BeatTracker(lag=13, **kw)
    states = []
    for i in range(len(y) // HOP):
        if new_song and i == switch:
            tr.new_song()
        states.append(tr.step(y[i * HOP:(i + 1) * HOP]))
    return states, switch


def _relock_frames(new_song: bool, a_bpm: float = 90.0, b_bpm: float = 140.0) -> tuple[int | None, list]:
    """Frames after a switch from a click track at ``a_bpm`` to one at ``b_bpm`` until the tracker's
    tempo stays within 4 % of B's (or half of it) and its reported beats lie on B's clicks."""
    states, switch = _switch(new_song, a_bpm, b_bpm)
    ok = [abs(s.bpm / b_bpm - 1) < 0.04 or abs(2 * s.bpm / b_bpm - 1) < 0.04 for s in states]
    for i in range(switch, len(ok)):
        if all(ok[i:]):
            return i - switch, states[switch:]
    return None, states[switch:]


def test_told_of_a_new_song_the_tracker_hears_its_tempo_within_three_seconds():
    told, states = _relock_frames(True)
    untold, _ = _relock_frames(False)
    assert told is not None and told <= 3 * FPS, told
    assert untold is None or untold > told  # the 8-s window of the old song holds it back
    # and it beats on B's clicks (13 frames behind the audio head, shown frames after the switch)
    truth = (0.23 + np.arange(0, 10, 60.0 / 140.0)) * FPS
    beats = np.array([s.frame - 10 * FPS for s in states if s.beat and s.frame >= 10 * FPS + 4 * FPS])
    off = np.min(np.abs(beats[:, None] - truth[None, :]), axis=1)
    assert len(beats) >= 8 and np.mean(off <= 2.0) >= 0.8, off


def _first_on_click_run(b_bpm: float = 140.0, **kw) -> int | None:
    """Frames after a switch from 90 bpm clicks to ``b_bpm`` clicks until the first of three
    reported beats in a row that each lie within 2 frames of a click of the new track."""
    states, switch = _switch(True, 90.0, b_bpm, **kw)
    beats = [s.frame - switch for s in states if s.beat and s.frame >= switch]
    truth = (0.23 + np.arange(0, 10, 60.0 / b_bpm)) * FPS
    on = np.min(np.abs(np.array(beats)[:, None] - truth[None, :]), axis=1) <= 2
    return next((beats[i] for i in range(len(on) - 2) if on[i:i + 3].all()), None)


def test_a_new_songs_beat_path_is_rescored_at_its_new_tempo():
    # from 1 s of the new song its tempo is read on the comb of its multiples, and the beat path
    # over what has been heard of the song is recomputed at that tempo, so the reported beats are
    # on the new clicks from the first; the settings before (2 s, one lag, the path as the old
    # tempo left it) take two seconds
    assert _first_on_click_run() <= 10
    assert _first_on_click_run(comb=0, rescore=False, min_new_s=2.0) >= 45


def test_without_a_switch_the_new_song_options_change_nothing():
    # the comb, the rescored path and the 1-s start act only in a new song's first 8 s; the
    # stream's start is one (fresh_start, the default) unless the tracker is told otherwise
    y = clicks(128.0, 12.0)
    a, _ = track(y, fresh_start=False)
    b, _ = track(y, comb=0, rescore=False, min_new_s=2.0, fresh_start=False)
    assert a == b
    c, _ = track(y)
    d, _ = track(y, comb=0, rescore=False, min_new_s=2.0)
    assert c != d and c != a


def test_frames_before_a_switch_keep_the_old_songs_beats():
    y = clicks(120.0, 6.0)
    tr = BeatTracker(lag=13)
    for i in range(len(y) // HOP):
        tr.step(y[i * HOP:(i + 1) * HOP])
    before = [tr.phase_at(f) for f in range(tr.frame - 12, tr.frame - 3)]
    tr.new_song()
    assert [tr.phase_at(f) for f in range(tr.frame - 12, tr.frame - 3)] == before


@pytest.mark.parametrize("settle", [0, 3])
def test_a_new_songs_tempo_is_adopted_once_its_estimates_agree(settle):
    tr = BeatTracker(lag=13, min_new_s=1.0, settle=settle)
    y = clicks(120.0, 9.0)
    for i in range(3 * FPS):
        tr.step(y[i * HOP:(i + 1) * HOP])
    old = tr._period
    tr.new_song()
    script = iter([20.0, 12.0, 30.0, 15.0, 15.2, 15.1, 9.0, 15.0] + [15.0] * 100)
    tr._tempo_period = lambda: tr._period if tr.frame - tr._song_start + 1 < tr.min_new else next(script)
    periods = []
    for i in range(3 * FPS, 6 * FPS):
        tr.step(y[i * HOP:(i + 1) * HOP])
        if tr.frame % 4 == 0 and tr.frame - tr._song_start + 1 >= tr.min_new:
            periods.append(tr._period)
    if settle == 0:  # every estimate is taken as it comes
        assert periods[:8] == [20.0, 12.0, 30.0, 15.0, 15.2, 15.1, 9.0, 15.0]
    else:  # the old tempo holds until three in a row agree within 4 %; an outlier is not taken
        assert periods[:8] == [old, old, old, old, old, 15.1, 15.1, 15.1]


def _pose(t: float) -> dict:
    """A pose that swings the arms at a constant speed (rotation angle linear in t)."""
    rot = np.tile(np.eye(3), (22, 1, 1))
    a = 0.05 * t
    c, s = np.cos(a), np.sin(a)
    for j in (16, 17, 18, 19):
        rot[j] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    root = np.array([0.01 * t, 0.9, 0.0])
    joints = forward_kinematics(rot, root, REST_OFFSETS)
    return {"rotations": rot.astype(np.float32), "root": root.astype(np.float32), "joints": joints.astype(np.float32),
            "offsets": REST_OFFSETS.astype(np.float32), "features": np.zeros(272, np.float32), "joints_decoded": None,
            "latent": np.zeros(4, np.float32)}


def _run_lock(params: BeatLockParams, n: int, period: float = 20.0, silent=lambda i: False):
    bl = BeatLock(params)
    out = []
    for i in range(n):
        shown = i - params.delay
        r = bl.push(_pose(float(i)), i, (shown / period) % 1.0, silent(shown), period)
        if r is not None:
            out.append(r)
    return out


def test_locked_playback_slows_into_each_beat_and_does_not_drift():
    period = 20.0
    out = _run_lock(BeatLockParams(depth=0.7, min_hit_s=0.5), 400, period)
    assert [i for i, _ in out] == list(range(0, 400 - 3))  # one pose per shown frame, delay 3
    speed = np.array([np.linalg.norm(b["joints"] - a["joints"], axis=-1).mean() for (_, a), (_, b) in zip(out, out[1:])])
    phase = (np.arange(len(speed)) / period) % 1.0
    near = speed[(phase < 0.1) | (phase > 0.9)][10:].mean()
    mid = speed[(phase > 0.4) & (phase < 0.6)][10:].mean()
    assert near < 0.5 * mid
    # the re-timed position stays within what is buffered: the root tracks the shown frame
    for i, p in out[50:]:
        assert abs(float(p["root"][0]) - 0.01 * i) < 0.01 * 12
    # joints stay the FK of rotations and root
    i, p = out[123]
    assert np.allclose(forward_kinematics(p["rotations"], p["root"], REST_OFFSETS), p["joints"], atol=1e-5)


def test_hold_stands_still_in_silence_and_dances_again_after():
    silent = lambda f: 100 <= f < 160
    out = dict(_run_lock(BeatLockParams(depth=0.0, hold=True), 260, silent=silent))
    step = lambda f: float(np.abs(out[f + 1]["joints"] - out[f]["joints"]).max())
    assert step(90) > 1e-4
    # at rest within ease_in frames of the silence: standing at ease, only breathing (under a
    # millimetre a frame), where the dance swung the arms by centimetres
    assert all(step(f) < 1e-3 for f in range(121, 158))
    assert step(185) > 1e-4  # and moving again once the music is back


def test_off_is_the_papers_stream():
    p = BeatLockParams()
    assert not p.active and p.latency_frames == 0
    assert BeatLockParams(depth=0.6).latency_frames == 3


def test_blend_rotations_stays_a_rotation():
    rng = np.random.default_rng(0)
    q = np.linalg.qr(rng.standard_normal((22, 3, 3)))[0]
    q *= np.sign(np.linalg.det(q))[:, None, None]
    r = blend_rotations(np.tile(np.eye(3), (22, 1, 1)), q, 0.3)
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-9) and np.allclose(np.linalg.det(r), 1.0)


def _clock_error(bl: BeatLock, phase: float, period: float) -> float:
    """How far (in beats of ``period``) the lock's hit clock is from the nearest tracker beat
    one frame after ``phase`` (the clock has taken this frame's step)."""
    since = (bl._h % 1.0) * bl._H
    return abs(((since - (phase * period + 1.0)) / period + 0.5) % 1.0 - 0.5)


def test_fresh_after_a_switch_the_beat_clock_takes_the_new_phase_at_once():
    """For the first seconds of a new song (``fresh``), a ``fresh_gain`` of 1 puts the lock's
    beat clock on the tracker's phase in one frame, and the hit rate m changes without the
    steady state's second of waiting; without ``fresh`` the clock closes the same gap slowly."""
    def clock_after(fresh: bool) -> tuple[float, int]:
        bl = BeatLock(BeatLockParams(depth=0.9, fresh_gain=1.0))
        for i in range(60):  # 20-frame beats, phase 0 at frame 0
            bl.push(_pose(float(i)), i, ((i - 3) / 20.0) % 1.0, False, 20.0)
        for i in range(60, 63):  # a new song: 8-frame beats, half a beat away from the old clock
            bl.push(_pose(float(i)), i, ((i - 3 + 4) / 8.0) % 1.0, False, 8.0, i - 60 if fresh else None)
        return _clock_error(bl, ((i - 3 + 4) / 8.0) % 1.0, 8.0), bl._m

    err_fresh, m_fresh = clock_after(True)
    err_slow, m_slow = clock_after(False)
    assert err_fresh < 0.02 < err_slow
    assert m_fresh == 2 and m_slow == 1  # 8 frames = 0.27 s < min_hit_s: every other beat, at once
    # and fresh_gain None (the default) is the steady-state lock whatever the engine says
    assert BeatLockParams().fresh_gain is None


def test_an_octave_reading_of_the_tempo_leaves_the_hits_in_place():
    """A tracker that reads a fast song at its beat and then at its half (170 <-> 85 bpm, the
    first seconds after a switch) moves m with the period: the hit period and the hit clock
    stay, in the steady state too, so the body keeps hitting the same beats. (The first half-
    tempo reading may pick the other parity of beats than the hits had: the clock then moves
    to it once; from then on the readings agree.)"""
    bl = BeatLock(BeatLockParams(depth=0.9))
    hits = []
    for i in range(240):
        if (i // 40) % 2 == 0:  # every 10 frames a beat, hit every other one
            phase, period = ((i - 3) / 10.0) % 1.0, 10.0
        else:  # the same song read at half tempo: the beats of even parity only
            phase, period = ((i - 3) / 20.0) % 1.0, 20.0
        bl.push(_pose(float(i)), i, phase, False, period)
        if i >= 40:  # from the first reading at half tempo on (m = 2 was taken after a second)
            assert abs(bl._H - 20.0) < 1e-9 and bl._m == (2 if period == 10.0 else 1)
        if i >= 120:  # the PLL has closed that move by then (gain 0.15 per frame)
            hits.append(bl._h)
    # after the first half-tempo reading the clock advances one hit per 20 frames through every
    # later octave flip, and sits on the tracker's beats
    assert np.allclose(np.diff(hits), 1.0 / 20.0, atol=1e-4)
    assert _clock_error(bl, phase, period) < 1e-3
