"""The music synthesizer: determinism, styles, audible beats, ground truth."""
import numpy as np
import pytest

from core.data.synth import FPS, HOP, SR, STYLES, random_spec, spec_from_plan, synthesize_track


def test_same_seed_same_track():
    a, b = synthesize_track(11, 12.0), synthesize_track(11, 12.0)
    assert a.audio.tobytes() == b.audio.tobytes()
    assert np.array_equal(a.beat_times, b.beat_times) and a.events == b.events
    assert synthesize_track(12, 12.0).audio.tobytes() != a.audio.tobytes()


def test_styles_and_tempo_ranges():
    assert len(STYLES) >= 6
    assert STYLES["waltz"].meter == 3
    for name, st in STYLES.items():
        assert 60 <= st.bpm[0] <= st.bpm[1] <= 180
        spec = random_spec(5, 20.0, name, p_tempo=0, p_style=0, p_silence=0, p_cut=0)
        assert {s.style for s in spec.segments} == {name}
        assert all(st.bpm[0] <= s.bpm <= st.bpm[1] for s in spec.segments)
    assert STYLES["house"].bpm == (118, 128) and STYLES["dnb"].bpm[0] >= 160


def test_ground_truth_shapes_and_frames():
    tr = synthesize_track(3, 15.0)
    T = 15 * FPS
    assert tr.audio.shape == (T * HOP,) and tr.audio.dtype == np.float32 and SR == HOP * FPS
    for a in (tr.tempo, tr.energy, tr.section, tr.style, tr.meter):
        assert a.shape == (T,)
    assert np.array_equal(tr.beats, np.round(tr.beat_times * FPS))
    assert set(tr.downbeat_times) <= set(tr.beat_times)
    assert np.all(np.diff(tr.beat_times) > 0)
    assert np.abs(tr.audio).max() <= 1.0


@pytest.mark.parametrize("style", ["house", "hiphop", "waltz"])
def test_beats_sit_on_percussive_onsets(style):
    """Every annotated beat has a hit: energy just after the beat sample jumps over just before."""
    spec = spec_from_plan(1, 12.0, [(style, STYLES[style].bpm[0] + 2, 12, "drop")])
    tr = synthesize_track(spec)
    x = tr.audio.astype(np.float64)
    ok = []
    for t in tr.beat_times[1:-1]:
        i = int(round(t * SR))
        after = np.mean(x[i:i + 256] ** 2)
        before = np.mean(x[i - 400:i - 40] ** 2)
        ok.append(after > 1.5 * before)
    assert np.mean(ok) >= 0.9


def test_transitions_and_silence_ground_truth():
    spec = spec_from_plan(2, 24.0, [("house", 124, 4, "verse"), ("silence", 2.0), ("hiphop", 92, 3.5, "drop"),
                                    ("house", 110, 4, "drop")])
    tr = synthesize_track(spec)
    types = [e["type"] for e in tr.events]
    assert types == ["silence", "resume", "style_change"]
    (a, b), = tr.silence
    assert b - a == 2 * FPS
    assert np.all(tr.audio[a * HOP:b * HOP] == 0)
    assert not np.any((tr.beats >= a) & (tr.beats < b))
    assert np.all(tr.tempo[a:b] == 0) and np.all(tr.energy[a:b] == 0)
    assert set(np.unique(tr.tempo[tr.tempo > 0]).round(1)) == {124.0, 92.0, 110.0}


def test_librosa_finds_the_beats():
    from core.data.quality import beat_fmeasure, track_beats

    tr = synthesize_track(spec_from_plan(4, 16.0, [("house", 122, 10, "drop")]))
    tempo, est = track_beats(tr.audio)
    assert beat_fmeasure(tr.beat_times, est) >= 0.8
    assert abs(tempo - 122) < 6
