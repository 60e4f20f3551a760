"""The page's readouts read right: the tempo is the beat tracker's (what beat lock uses),
steadied, within 4 % of librosa's offline tempo on steady songs or marked unsure; the Music line
gives the position in the song; a clipped upload gets a note, not an error."""
import warnings

import numpy as np
import pytest

from core.audio import HOP, SR
from core.audio.beat_tracker import BeatTracker
from core.audio.io import AudioClipWarning
from core.timebase import FPS
from studio.readouts import (TempoReading, TempoReadout, audio_notes, clock_text, readout_lines, song_position,
                             tempo_text, TickStats)

# Steady synthesized songs (the project's synthesizer, one style and tempo throughout) whose
# offline tempo librosa reads as the synthesizer made it, within 4 %: the one reference there is.
STEADY = [("house", 118), ("hiphop", 92), ("ballad", 70), ("breakbeat", 128), ("waltz", 96), ("house", 124)]


def steady_song(style: str, bpm: float, seconds: float = 30.0, seed: int = 3) -> np.ndarray:
    from core.data.synth import STYLES, spec_from_plan, synthesize_track

    bars = int(np.ceil(seconds * bpm / 60.0 / STYLES[style].meter)) + 1
    return synthesize_track(spec_from_plan(seed, seconds, [(style, bpm, bars, "verse")]), seconds).audio[:int(seconds * SR)]


@pytest.mark.parametrize("style,bpm", STEADY)
def test_the_tempo_readout_is_librosas_tempo_or_says_unsure(style, bpm):
    import librosa

    y = steady_song(style, bpm)
    ref = float(np.atleast_1d(librosa.beat.beat_track(y=y, sr=SR, hop_length=HOP)[0])[0])
    assert abs(ref / bpm - 1) < 0.04, f"librosa reads {ref:.1f} for a {bpm}-bpm song: not a steady reference"
    tracker, readout = BeatTracker(lag=13), TempoReadout()
    said, raw = [], []
    for i in range(len(y) // HOP):
        tracker.step(y[i * HOP:(i + 1) * HOP])
        readout.add(tracker.state.bpm, tracker.song_start)  # what the studio feeds it, frame by frame
        if i >= 5 * FPS:
            said.append(readout.read())
            raw.append(abs(tracker.state.bpm / ref - 1) < 0.04)
    right = np.mean([r is not None and (not r.sure or abs(r.bpm / ref - 1) < 0.04) for r in said])
    sure = np.mean([r is not None and r.sure for r in said])
    print(f"{style} {bpm}: librosa {ref:.1f}; the tracker's raw tempo right {np.mean(raw):.2f}; the readout right or "
          f"unsure {right:.2f}, sure {sure:.2f}")
    assert right >= 0.9, f"{style} {bpm}: the readout is wrong and sure {1 - right:.0%} of the time"
    # and it is not unsure for nothing: where the tracker holds the tempo, the readout says it
    assert sure >= 0.3 or np.mean(raw) < 0.7, f"{style} {bpm}: the readout is sure only {sure:.0%} of the time"


def test_the_tempo_readout_steadies_a_flicker_and_doubts_a_jump():
    r = TempoReadout()
    for i in range(20 * FPS):  # a 92-bpm song read on whole frames: 90 and 94.7 in turn
        r.add(90.0 if (i // 7) % 3 else 94.7, song_start=0)
    got = r.read()
    assert got.sure and abs(got.bpm - 92.0) < 1.5 and tempo_text(got) == "about  92 beats per minute"
    for _ in range(4 * FPS):  # the tracker moves to another metrical level
        r.add(61.5, song_start=0)
    got = r.read()
    assert not got.sure and got.low < 62 < 90 < got.high
    assert tempo_text(got) == "unsure ( 62– 95 bpm)"
    r.add(120.0, song_start=900)  # a new song: it listens again
    assert r.read() is None and tempo_text(None) == "listening…"


def test_the_tempo_texts_are_one_length():
    # the panel must not re-wrap while a number changes: one length for every figure of a kind
    sure = {len(tempo_text(TempoReading(b, True, b, b))) for b in (60.0, 99.4, 100.0, 199.0)}
    unsure = {len(tempo_text(TempoReading(b, False, lo, hi))) for b, lo, hi in ((90, 61, 124), (150, 99, 180))}
    assert len(sure) == 1 and len(unsure) == 1


class _Switch:
    def __init__(self, seconds: float, kind: str = "switch") -> None:
        self.seconds, self.kind = seconds, kind


def test_the_music_readout_says_where_in_the_song_it_is():
    events = [_Switch(0.0), _Switch(2300.0), _Switch(2330.0, "mute")]
    assert song_position(2357.0, events, 36.0) == pytest.approx(21.0)  # 57 s in, a 36-s song looped once
    assert song_position(2357.0, events, None) == pytest.approx(57.0)
    assert song_position(5.0, [], 36.0) is None
    assert clock_text(83.9) == "1:23" and clock_text(None) == "–:––"

    lines = _lines( music_time_s=2357.0, song_s=21.0, song_len_s=36.0, tempo=TempoReading(136.0, True, 135, 137))
    music = next(x for x in lines if x.startswith("**Music**"))
    assert music.startswith("**Music** 0:21 of 0:36 · loud") and "2357" not in music
    assert "**Tempo** about 136 beats per minute" in lines


def _lines(**kw):
    class F:
        tempo_bpm = 0.0

    ticks = TickStats()
    for i in range(kw.pop("ticks", 0)):
        ticks.add(i, 3.0 + (i % 50))
    base = dict(fps=30, metrics={}, ticks=ticks, latency_s=0.433, latency_frames=13, sound_delay_s=None, priority="",
                muted=False, level_db=-10.0, music_time_s=12.0, events=[], song_s=None, song_len_s=None, tempo=None)
    base.update(kw)
    return readout_lines(kw.pop("frame", F()), **{k: v for k, v in base.items() if k != "frame"})


def test_the_readouts_keep_one_shape_so_the_panel_does_not_move():
    from studio.readouts import READOUT_LINES

    cases = [
        _lines(frame=None),
        _lines(ticks=3000, priority="normal (real-time scheduling refused: Operation not permitted)",
               sound_delay_s=0.433, song_s=5999.0, song_len_s=5999.0, tempo=TempoReading(199.4, False, 61.0, 199.0),
               metrics={"ik_ms_p50": 12.3, "sim_rtf": 150.0, "sim_delay_s": 0.5, "frames_dropped": 3, "physics": 1.0,
                        "falls": 12, "tracking_error_rad": 0.5, "root_distance_m_mean": 1.5},
               events=[(1000.0, "a song with a very long name indeed.wav"), (3599.0, "🎤 microphone")]),
        _lines(muted=True, priority="real-time (SCHED_RR 10)"),
        _lines(level_db=-90.0, tempo=TempoReading(92.0, True, 90.0, 95.0)),
    ]
    labels = [[x.split("**")[1] for x in c] for c in cases]
    for c in cases:
        assert len(c) == READOUT_LINES, c
        for line in c:  # short enough not to wrap in the panel (about 55 characters of its font)
            assert len(line.replace("**", "")) <= 52, line
    assert all(lab == labels[0] for lab in labels), "the same lines in the same order whatever they say"


def test_a_clipped_file_gets_a_note_not_an_error():
    from core.audio import load_audio

    hot = np.clip(1.6 * np.sin(2 * np.pi * 220 * np.arange(SR) / SR), -1, 1).astype(np.float32)
    import io

    import soundfile as sf

    buf = io.BytesIO()
    sf.write(buf, hot, SR, format="WAV", subtype="FLOAT")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AudioClipWarning)
        load_audio(buf.getvalue())
    note = audio_notes([w.message for w in caught])
    assert note.startswith("Note:") and "clipped" in note
    assert audio_notes([UserWarning("something else")]) == ""
