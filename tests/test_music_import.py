"""Recorded songs as corpus clips: finding songs (stems, duplicates, sound effects), licences,
offline annotation (a beat where there is one, none in noise or speech-like sound), the
importer's corpus and quality report, and the recorded-music scores."""
import json

import numpy as np
import pytest
import soundfile as sf

from core.data.music_analysis import annotate
from core.data.music_import import import_music, split_of
from core.data.quality import beat_fmeasure
from core.data.songs import MIN_SONG_S, find_songs, licence_of, load_song
from core.data.synth import SR, spec_from_plan, synthesize_track

DEP5 = """Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/
Upstream-Name: Some Game

Files: *
Copyright: 2011 Someone
License: GPL-2+

Files: debian/*
Copyright: 2013 Someone else
License: MIT
"""
PROSE_CC = """The songs are Copyright (c) 2009 El Senator and are licenced under the terms of the
Creative Commons Attribution ShareAlike licence 3.0: ..."""
PROSE_GPL = """This program is free software; you can redistribute it and/or modify it under the terms of
the GNU General Public License as published by the Free Software Foundation; either version 2 of
the License, or (at your option) any later version."""


def _track(seed: int, bpm: float, seconds: float, style: str = "house") -> np.ndarray:
    bars = int(np.ceil(seconds * bpm / 60 / 4)) + 1
    return synthesize_track(spec_from_plan(seed, seconds, [(style, bpm, bars, "drop")])).audio


def _speechlike(seconds: float, seed: int = 0) -> np.ndarray:
    """Syllable-like bursts (voiced tone + noise) at irregular times, with pauses: no beat."""
    rng = np.random.default_rng(seed)
    y = np.zeros(int(seconds * SR))
    t = 0.0
    while t < seconds - 1:
        n = int(rng.uniform(0.08, 0.35) * SR)
        s = int(t * SR)
        tt = np.arange(n) / SR
        syl = 0.5 * np.sin(2 * np.pi * rng.uniform(100, 220) * tt) + 0.3 * rng.standard_normal(n)
        y[s:s + n] += syl * np.hanning(n) * rng.uniform(0.3, 1.0)
        t += n / SR + rng.exponential(0.15) + (rng.uniform(0.3, 0.9) if rng.random() < 0.15 else 0.0)
    return (0.5 * y / np.abs(y).max()).astype(np.float32)


def test_licence_of_copyright_files():
    assert licence_of(DEP5) == "GPL-2+"
    assert licence_of(PROSE_CC) == "CC-BY-SA-3.0"
    assert licence_of(PROSE_GPL) == "GPL-2+"
    assert licence_of("All rights reserved.") == "unknown"


def test_find_songs_mixes_stems_drops_copies_and_effects(tmp_path):
    a = _track(1, 120, 22.0)
    b = _track(2, 96, 22.0, "hiphop")
    col = tmp_path / "collection"
    (col / "band" / "first").mkdir(parents=True)
    sf.write(col / "band" / "first" / "song.ogg", 0.5 * a, SR)
    sf.write(col / "band" / "first" / "guitar.ogg", 0.5 * b, SR)
    sf.write(col / "second.wav", b, SR)
    (col / "de").mkdir()
    sf.write(col / "de" / "second.wav", b, SR)  # a byte-identical copy (one per language)
    sf.write(col / "click.wav", b[: SR], SR)  # a one-second sound effect
    songs = find_songs([col])
    assert [s.id for s in songs] == ["collection__first", "collection__second"]
    stems = songs[0]
    assert stems.stems and [f.name for f in stems.files] == ["song.ogg", "guitar.ogg"]
    mix, full, start = load_song(stems)
    assert start == 0.0 and abs(full - 22.0) < 0.05
    mid, full, start = load_song(songs[1], max_seconds=10.0)  # only the middle is decoded
    assert abs(len(mid) - 10 * SR) < SR // 100 and abs(start - 6.0) < 0.05
    k = int(start * SR)
    assert np.abs(mid[SR:-SR] - b[k + SR:k + len(mid) - SR]).max() < 2e-3  # the same samples as the song
    assert abs(len(mix) - len(a)) < SR // 100
    ref = 0.5 * a + 0.5 * b
    ref = ref * min(1.0, 0.99 / np.abs(ref).max())
    n = min(len(mix), len(ref))
    assert np.corrcoef(mix[:n], ref[:n])[0, 1] > 0.98  # both stems are in the mix (Vorbis is lossy)
    assert all(s.licence.startswith("unknown") for s in songs)
    assert find_songs([col], licence="CC-BY-4.0")[0].licence == "CC-BY-4.0"
    with pytest.raises(FileNotFoundError, match="nowhere"):
        find_songs([tmp_path / "nowhere"])
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(ValueError, match="not an audio file"):
        find_songs([tmp_path / "notes.txt"])
    assert MIN_SONG_S > 1.0


def test_annotate_finds_the_beat_of_music_and_none_in_noise_or_speech():
    tr = synthesize_track(spec_from_plan(5, 24.0, [("house", 124, 14, "drop")]))
    an = annotate(tr.audio)
    assert an.has_beat and not an.reason
    assert abs(an.bpm - 124) / 124 < 0.04
    assert beat_fmeasure(tr.beat_times, an.beat_times) > 0.9
    assert (an.beat_in_bar == 0).sum() >= len(an.beat_times) // 4 - 1
    assert an.tempo.max() > 0 and an.energy.max() <= 1.0 and an.sections
    assert all(s.get("style") for s in an.sections if s["name"] != "silence")
    rng = np.random.default_rng(0)
    for name, y in (("noise", (0.3 * rng.standard_normal(24 * SR)).astype(np.float32)),
                    ("speech", _speechlike(24.0))):
        an = annotate(y)
        assert not an.has_beat, name
        assert "pulse" in an.reason or "beats" in an.reason, (name, an.reason)
        assert len(an.beat_times) == 0 and an.bpm == 0.0 and not (an.tempo > 0).any()
    with pytest.raises(ValueError, match="too short"):
        annotate(np.zeros(SR // 2, np.float32))


def test_style_from_hearing():
    from core.data.music_analysis import style_from_hearing

    assert style_from_hearing(0.0, 0.8, 3.0) == "ballad"  # no beat: calm
    assert style_from_hearing(124.0, 0.2, 1.2) == "ballad"  # a quiet passage
    assert style_from_hearing(124.0, 0.8, 3.0) == "house"
    assert style_from_hearing(172.0, 0.9, 3.0) == "dnb"
    assert style_from_hearing(92.0, 0.8, 3.0) == "hiphop"


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    root = tmp_path_factory.mktemp("music")
    for pkg, songs in (("rockpack", ((11, 150, "dnb"), (12, 128, "house"))), ("chillpack", ((13, 96, "hiphop"),))):
        for seed, bpm, style in songs:
            (root / pkg).mkdir(exist_ok=True)
            sf.write(root / pkg / f"song{seed}.wav", _track(seed, bpm, 12.0, style), SR)
    sf.write(root / "chillpack" / "talk.wav", _speechlike(12.0, seed=3), SR)
    out = root / "corpus"
    rep = import_music([root / "rockpack", root / "chillpack"], out, test_packages=("rockpack",), seed=0,
                       min_seconds=5.0)
    return root, out, rep


def test_import_music_writes_a_corpus_with_licences_and_a_quality_report(imported):
    root, out, rep = imported
    index = json.loads((out / "index.json").read_text())
    clips = {c["id"]: c for c in index["clips"]}
    assert set(clips) == {"rockpack__song11_d0", "rockpack__song12_d0", "chillpack__song13_d0", "chillpack__talk_d0"}
    assert {c["split"] for c in clips.values() if c["package"] == "rockpack"} == {"test"}
    assert {c["split"] for c in clips.values() if c["package"] == "chillpack"} <= {"train", "val"}
    for c in clips.values():
        assert c["source"] == "recorded" and c["licence"].startswith("unknown") and c["package"] in c["licence"]
        assert (out / c["audio"]).exists() and (out / c["motion"]).exists()
    talk = clips["chillpack__talk_d0"]
    assert talk["beat"] is False and "pulse" in talk["no_beat_reason"]
    assert rep["no_beat"] == ["chillpack__talk_d0"]
    assert rep["quality"]["no_beat"][0]["id"] == "chillpack__talk_d0"
    assert rep["quality"]["no_beat"][0]["dancer_mean_speed_ms"] < 0.1
    assert rep["quality"]["overall"]["stillness_pass"]  # the standing dancer is not a failed silence
    with np.load(out / talk["motion"]) as z:
        assert len(z["beats"]) == 0 and len(z["beat_times"]) == 0
        joints = z["joints"]
    assert np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean() * 30 < 0.1  # the dancer stands
    with np.load(out / clips["rockpack__song11_d0"]["motion"]) as z:
        assert len(z["beats"]) > 20 and {"tempo", "energy", "section", "style_id", "contact"} <= set(z.files)
        assert abs(clips["rockpack__song11_d0"]["bpm"] - 150) / 150 < 0.04
    q = rep["quality"]["overall"]
    assert q["clips"] == 4 and q["bas"] > 0.5 and q["skate_share"] < 0.05
    assert set(rep["quality"]["per_package"]) == {"rockpack", "chillpack"}
    assert split_of(find_songs([root / "rockpack"], min_seconds=5.0)[0], ("rockpack",)) == "test"


def test_import_music_refuses_to_overwrite_and_appends(imported, tmp_path):
    root, out, _ = imported
    with pytest.raises(FileExistsError, match="--append"):
        import_music([root / "chillpack"], out, test_packages=(), min_seconds=5.0)
    base = tmp_path / "synth"
    base.mkdir()
    (base / "index.json").write_text(json.dumps({"version": 1, "source": "synth", "generator": {"name": "x"},
                                                 "clips": [{"id": "s0_t00000_d0", "split": "train"}]}))
    rep = import_music([root / "chillpack"], base, test_packages=(), append=True, max_songs=1, min_seconds=5.0)
    index = json.loads((base / "index.json").read_text())
    assert rep["clips"] == 1 and len(index["clips"]) == 2 and index["sources"] == ["recorded", "synth"]
    assert "s0_t00000_d0" in {c["id"] for c in index["clips"]}


def test_recorded_scores_own_beats_above_chance(imported):
    from core.eval.recorded import middle_excerpts, score_motion

    _, out, _ = imported
    ex = middle_excerpts(out, "test", seconds=9.0)
    assert [e.id for e in ex] == ["rockpack__song11_d0", "rockpack__song12_d0"]
    assert all(e.frames == 270 and e.dancer is not None and len(e.beats) > 10 for e in ex)
    s = score_motion([e.dancer for e in ex], ex)
    o = s["overall"]
    assert o["songs"] == 2 and o["bas"] > o["bas_chance"] and o["gain"] > 0.1
    assert set(s["per_tempo_band"]) == {"> 135 bpm", "100-135 bpm"}
    assert s["per_package"]["rockpack"]["songs"] == 2
    assert 0 <= o["hit_depth"] <= 1 and 0 <= o["stop_on_beat"] <= 1
    with pytest.raises(ValueError, match="no recorded clips"):
        middle_excerpts(out, "nosuchsplit")


def test_cli_import_music(tmp_path, capsys):
    from discoforcing.cli import main

    sf.write(tmp_path / "one.wav", _track(21, 110, 21.0), SR)
    rc = main(["data", "import-music", "--src", str(tmp_path / "one.wav"), "--out", str(tmp_path / "c"),
               "--licence", "CC0-1.0", "--test-packages", "", "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0 and rep["clips"] == 1 and rep["licences"] == ["CC0-1.0 (files)"]
    rc = main(["data", "import-music", "--src", str(tmp_path / "missing.wav"), "--out", str(tmp_path / "d")])
    assert rc != 0 and "missing.wav" in capsys.readouterr().err


def test_probe_rows_from_excerpts_and_song_tempo(imported, tmp_path):
    from core.audio.encoder import make_encoder
    from core.audio.probe import _split_rows, score_rows
    from core.eval.recorded import _excerpt_corpus, middle_excerpts, song_tempo

    _, out, _ = imported
    ex = middle_excerpts(out, "test", seconds=9.0)
    root = _excerpt_corpus({"train": ex[:1], "test": ex[1:]}, tmp_path / "ex")
    enc = make_encoder("librosa")
    tr, te = _split_rows(enc, root, ("train",)), _split_rows(enc, root, ("test",))
    res = score_rows(enc, tr, te)
    assert 0 <= res["phase_err"] <= 0.5 and res["n_test_frames"] > 150
    st = song_tempo(enc, ex)
    assert st["songs"] == 2 and abs(st["within_4pct"] + st["octave"] + st["other"] - 1) < 1e-6
    assert {r["id"] for r in st["per_song"]} == {e.id for e in ex}


def test_beat_tracker_probe_follows_a_songs_beats():
    from core.audio import HOP
    from core.data.quality import track_beats
    from core.eval.recorded import Excerpt, beat_tracker_probe

    def excerpt(seed, bpm, style):
        y = _track(seed, bpm, 20.0, style)
        tempo, bt = track_beats(y, SR)
        beats = np.unique(np.round(bt * 30).astype(np.int64))
        return Excerpt(f"{style}{bpm}", "pkg", "CC0-1.0", y[: len(y) // HOP * HOP], 0, beats, float(tempo))

    res = beat_tracker_probe([excerpt(12, 128, "house"), excerpt(13, 96, "hiphop")], lag=13)
    assert res["songs"] == 2 and res["lag_frames"] == 13 and res["within_4pct"] == 1.0, res["per_song"]
    # the phase of the shown frame is near librosa's offline beats (chance is 0.25)
    assert res["phase_err"] < 0.1, res


def test_fetch_and_eval_recorded_refuse_bad_input(tmp_path, capsys):
    from core.data.songs import fetch_packages
    from discoforcing.cli import main

    with pytest.raises(ValueError, match="unknown music package"):
        fetch_packages(["no-such-music"], tmp_path)
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "index.json").write_text(json.dumps({"version": 1, "clips": []}))
    rc = main(["eval", "recorded", "--data", str(tmp_path / "c")])
    assert rc != 0 and "no recorded clips" in capsys.readouterr().err


def test_causal_beat_times_follow_the_beat_and_are_causal():
    from core.audio import HOP
    from core.audio.beat_tracker import causal_beat_times

    tr = synthesize_track(spec_from_plan(5, 20.0, [("house", 124, 12, "drop")]))
    y = tr.audio[: len(tr.audio) // HOP * HOP]
    bt = causal_beat_times(y, lag=13)
    late = bt[bt > 4.0]
    # after a few seconds every beat is within a frame of the synthesizer's exact beat
    near = np.abs(late[:, None] - tr.beat_times[None, :]).min(1)
    assert len(late) > 25 and np.median(near) < 1.5 / 30, np.median(near)
    # beats read lag frames behind the head do not move when later audio changes
    cut = 12 * SR
    other = y.copy()
    other[cut:] = np.random.default_rng(0).standard_normal(len(y) - cut).astype(np.float32) * 0.3
    b2 = causal_beat_times(other, lag=13)
    tau = cut / SR - 14 / 30  # the last frame shown before the changed audio is heard
    np.testing.assert_allclose(bt[bt < tau - 0.2], b2[b2 < tau - 0.2])
    with pytest.raises(ValueError, match="lag"):
        causal_beat_times(y, lag=-1)


def test_annotate_dances_on_the_trackers_beats_when_asked():
    tr = synthesize_track(spec_from_plan(7, 20.0, [("house", 120, 11, "drop")]))
    off = annotate(tr.audio)
    an = annotate(tr.audio, dance_beats="tracker", lag=13)
    assert an.has_beat and an.tracker.startswith("core.audio.beat_tracker.causal_beat_times (lag 13")
    np.testing.assert_array_equal(an.extra["offline_beat_times"], off.beat_times)
    assert abs(len(an.beat_times) - len(off.beat_times)) <= 3 and an.tempo.max() > 0
    assert beat_fmeasure(tr.beat_times, an.beat_times) > 0.85
    # whether there is a beat is still librosa's call: speech gets none either way
    sp = annotate(_speechlike(20.0), dance_beats="tracker", lag=13)
    assert not sp.has_beat and len(sp.beat_times) == 0 and sp.reason
    with pytest.raises(ValueError, match="dance_beats"):
        annotate(tr.audio, dance_beats="madmom")
    with pytest.raises(ValueError, match="lag"):
        annotate(tr.audio, dance_beats="tracker")


def test_import_music_on_the_trackers_beats(tmp_path):
    sf.write(tmp_path / "one.wav", _track(21, 110, 21.0), SR)
    rep = import_music([tmp_path / "one.wav"], tmp_path / "c", test_packages=(), min_seconds=5.0,
                       dance_beats="tracker", lag=13)
    idx = json.loads((tmp_path / "c" / "index.json").read_text())
    assert idx["generator"]["dance_beats"] == "tracker" and idx["clips"][0]["dance_beats"] == "tracker"
    q = rep["quality"]["overall"]
    assert q["clips"] == 1 and 0 < q["bas_offline_beats"] <= 1 and 0 < q["bas"] <= 1
    z = np.load(tmp_path / "c" / idx["clips"][0]["motion"])
    assert len(z["offline_beat_times"]) > 20 and len(z["beats"]) > 20
    with pytest.raises(ValueError, match="dance_beats"):
        import_music([tmp_path / "one.wav"], tmp_path / "d", dance_beats="nope")
    with pytest.raises(ValueError, match="lag"):
        import_music([tmp_path / "one.wav"], tmp_path / "d", dance_beats="tracker")
    # the command reads the engine's latency for the lag
    from core.eval.recorded import tracker_lag
    from discoforcing.cli import main

    assert main(["data", "import-music", "--src", str(tmp_path / "one.wav"), "--out", str(tmp_path / "e"),
                 "--test-packages", "", "--dance-beats", "tracker"]) == 0
    z = np.load(next((tmp_path / "e" / "motion").glob("*.npz")), allow_pickle=False)
    assert "offline_beat_times" in z and len(z["beats"]) > 20
    assert f"(lag {tracker_lag()} frames)" in json.loads(str(z["meta"]))["beat_tracker"]


def test_steady_beat_grid_evens_whole_frame_and_replaced_beats():
    from core.data.music_analysis import steady_beat_grid

    # a 10.5-frame beat on whole frames, one beat re-placed a third of a beat early, then a gap
    iv = np.r_[[10, 11] * 12, 7, 14, [10, 11] * 6, 60, [10, 11] * 6] / 30.0
    b = np.r_[0.0, np.cumsum(iv)]
    s = steady_beat_grid(b)
    assert len(s) == len(b) and np.all(np.diff(s) > 0)
    d = np.diff(s) * 30
    gap = int(np.argmax(d))
    assert d[gap] > 50  # the gap is kept, not spread over the grid's beats
    steady = np.r_[d[2:gap - 2], d[gap + 3:-2]]  # away from the grid's ends
    assert np.abs(steady - 10.5).max() < 1.1, np.round(d, 2)  # raw: 7 and 14 frames
    assert np.abs(np.diff(d[4:20])).max() < 0.2  # 10, 11, 10, 11 becomes 10.5 each
    # the level and, away from the re-placed beat, the phase stay the tracker's
    assert np.median(np.abs(s - b)) < 0.5 / 30
    np.testing.assert_array_equal(steady_beat_grid(b[:2]), b[:2])


def test_annotate_dances_on_a_steady_grid_of_the_trackers_beats():
    # 124 bpm: 14.52 frames a beat, so the raw beats alternate 14 and 15 frames
    tr = synthesize_track(spec_from_plan(7, 20.0, [("house", 124, 11, "drop")]))
    raw = annotate(tr.audio, dance_beats="tracker", lag=13)
    an = annotate(tr.audio, dance_beats="steady", lag=13)
    assert an.has_beat and "steady grid" in an.tracker
    np.testing.assert_array_equal(an.extra["offline_beat_times"], raw.extra["offline_beat_times"])
    assert len(an.beat_times) == len(raw.beat_times) and beat_fmeasure(tr.beat_times, an.beat_times) > 0.85
    late = lambda b: np.diff(b[b > 4.0])  # the tracker's first seconds find the beat
    assert np.std(late(an.beat_times)) < 0.5 * np.std(late(raw.beat_times))
    with pytest.raises(ValueError, match="steady.*lag"):
        annotate(tr.audio, dance_beats="steady")
