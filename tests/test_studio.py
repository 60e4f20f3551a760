"""The studio without a browser: uploads, playback, recording, the demo script, the error panel."""
from __future__ import annotations

import io
import time

import numpy as np
import pytest
import soundfile as sf

from core.motion.io import load_motion
from studio.audio import SR
from studio.uploads import MAX_BYTES, UploadError, accept_upload, check_upload, sanitize_filename
from _util import free_port, wait_for


def wav_bytes(seconds: float = 1.0, freq: float = 440.0) -> bytes:
    t = np.arange(int(seconds * SR)) / SR
    buf = io.BytesIO()
    sf.write(buf, (0.3 * np.sin(2 * np.pi * freq * t)).astype(np.float32), SR, format="WAV")
    return buf.getvalue()


# --------------------------------------------------------------------------- uploads
@pytest.mark.parametrize("name, expected", [
    ("song.wav", "song.wav"),
    ("../../etc/passwd.wav", "passwd.wav"),
    ("..\\..\\windows\\evil.mp3", "evil.mp3"),
    ("/abs/path/track.flac", "track.flac"),
    (".hidden.ogg", "hidden.ogg"),
    ("..", "upload"),
    ("", "upload"),
    ("my song (live)!.wav", "my song _live__.wav"),
    ("a\x00b.wav", "ab.wav"),
])
def test_sanitize_filename_strips_folders_and_odd_characters(name, expected):
    assert sanitize_filename(name) == expected


def test_upload_with_path_components_stays_in_the_folder(tmp_path):
    folder = tmp_path / "uploads"
    track = accept_upload("../../../outside.wav", wav_bytes(), folder)
    assert track.path.parent == folder.resolve()
    assert not (tmp_path / "outside.wav").exists()
    assert list(tmp_path.iterdir()) == [folder]
    assert track.uploaded and len(track.samples()) == SR


def test_uploads_refuse_wrong_type_big_files_and_corrupt_audio(tmp_path):
    with pytest.raises(UploadError, match="not a music file"):
        accept_upload("notes.txt", b"hello", tmp_path)
    with pytest.raises(UploadError, match="200 MB"):
        check_upload("huge.wav", MAX_BYTES + 1)
    with pytest.raises(UploadError, match="empty"):
        check_upload("empty.wav", 0)
    with pytest.raises(UploadError, match="could not be read as audio"):
        accept_upload("broken.wav", b"RIFF\x24\x00\x00\x00WAVEfmt garbage" * 10, tmp_path)
    assert list(tmp_path.iterdir()) == []  # nothing refused was written


def test_same_name_uploads_do_not_overwrite(tmp_path):
    a = accept_upload("x.wav", wav_bytes(freq=300), tmp_path)
    b = accept_upload("x.wav", wav_bytes(freq=600), tmp_path)
    assert a.path != b.path and a.path.exists() and b.path.exists()


# --------------------------------------------------------------------------- playback
def test_playback_follows_the_clock_and_holds_still_when_muted():
    from core.audio.clock import VirtualClock
    from studio.playback import MotionPlayback, procedural_take
    from studio.audio import HOP

    clock = VirtualClock()
    pb = MotionPlayback(procedural_take(seconds=4), clock=clock)
    frames = []
    pb.subscribe(frames.append)
    pb.start()
    try:
        clock.advance(10 * HOP)
        assert wait_for(lambda: len(frames) >= 3)
        a = frames[-1].joints.copy()
        clock.advance(10 * HOP)
        assert wait_for(lambda: pb.latest().joints is not a and np.abs(pb.latest().joints - a).max() > 1e-3)
        controls, warnings = pb.set_controls(muted=True, guidance=99.0)
        assert controls.muted and controls.guidance == 6.0 and warnings  # clamped, with a warning
        n = len(frames)
        clock.advance(10 * HOP)
        assert wait_for(lambda: len(frames) > n + 2)
        still = np.stack([f.joints for f in frames[n + 1 :]])
        assert np.abs(still - still[0]).max() < 1e-6
    finally:
        pb.stop()


def test_recorder_exports_a_valid_motion_file(tmp_path):
    from studio.playback import Frame, procedural_take
    from studio.recorder import Recorder, motion_npz_bytes, robot_npz_bytes

    take = procedural_take(seconds=1)
    rec = Recorder()
    rec.start({"seed": 3})
    for t in range(len(take)):
        rec.add(Frame(index=t, music_time_s=t / 30, joints=take.joints[t], rotations=take.rotations[t], root=take.root[t],
                      offsets=take.offsets, features=take.features[t], energy=0.1, beat_phase=0.0, tempo_bpm=120.0,
                      tick_ms=1.0, timings={}, events=()))
    assert rec.stop() == len(take)
    p = tmp_path / "take.npz"
    p.write_bytes(motion_npz_bytes(rec.motion()))
    m = load_motion(p)
    assert len(m) == len(take) and m.meta["seed"] == 3
    np.testing.assert_allclose(m.joints, take.joints, atol=1e-5)
    z = np.load(io.BytesIO(robot_npz_bytes({"qpos": np.zeros((5, 36)), "joint_names": ["a"] * 29})))
    assert z["qpos"].shape == (5, 36) and int(z["fps"]) == 50


# --------------------------------------------------------------------------- the demo script
def test_demo_picks_contrasting_tracks_and_runs_its_script():
    from studio.demo import DemoRunner, Step, pick_tracks
    from studio.tracks import Track

    slow, fast = Track("slow", "funk", 90.0), Track("fast", "techno", 150.0)
    mid = Track("mid", "funk", 110.0)
    a, b = pick_tracks([slow, mid, fast])
    assert {a.name, b.name} == {"slow", "fast"}
    mine = Track("mine", uploaded=True)
    assert pick_tracks([slow, fast, mine])[0] is mine
    log = []
    done = []
    r = DemoRunner(lambda t: log.append(("play", t.name)), lambda m: log.append(("mute", m)), on_done=lambda: done.append(1))
    r.start((Step(0.0, "track", slow), Step(0.05, "track", fast), Step(0.1, "mute"), Step(0.15, "unmute"), Step(0.2, "end")))
    assert wait_for(lambda: bool(done), timeout=3)
    assert [x for x in log if x[0] == "play"] == [("play", "slow"), ("play", "fast")]
    assert log[-2:] == [("mute", True), ("mute", False)]


def test_the_transition_demo_is_measured_and_the_dance_re_locks_on_the_new_track():
    from studio.demo import measure_relock

    r = measure_relock(seeds=[0])  # the shipped checkpoint and demo tracks, the studio's engine
    assert r["runs"] == 1 and r["beats_until_mute"] >= 6, r
    row = r["per_seed"][0]
    # on the new track's beats within 3 of them (seed 0; 3 of 6 seeds never were, within the
    # 6 s before the mute, before the tracker was told of the switch: docs/experiments/switch-relock.md)
    assert row["realign_beats"] is not None and row["realign_beats"] <= 3, r


# --------------------------------------------------------------------------- the app, headless
@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    from studio.app import Studio, StudioConfig

    s = Studio(StudioConfig(port=free_port(), sound=False, folder=tmp_path_factory.mktemp("studio")))
    yield s
    s.close()


def test_error_panel_shows_errors_from_every_thread(studio):
    studio.source.errors.append("engine: boom from the engine thread")
    studio._error("audio", RuntimeError("the audio thread failed"))
    assert wait_for(lambda: "boom from the engine thread" in studio.gui.errors.content, timeout=3)
    assert "the audio thread failed" in studio.gui.errors.content
    n = studio.stage.frames_shown
    assert wait_for(lambda: studio.stage.frames_shown > n + 5, timeout=3)  # the rest keeps running


def test_corrupt_upload_is_refused_and_the_music_keeps_playing(studio):
    playing = studio.current
    assert studio.upload("broken.mp3", b"ID3" + bytes(range(256)) * 40) is None
    assert "refused" in studio.gui.music_note.content
    assert studio.current is playing
    n = studio.stage.frames_shown
    assert wait_for(lambda: studio.stage.frames_shown > n + 5, timeout=3)
    assert studio.upload("../../escape.wav", wav_bytes()) is not None
    assert studio.current.name == "escape"
    assert (studio.folder / "uploads" / "escape.wav").exists()


def test_a_control_change_reaches_the_source_without_a_restart(studio):
    lo, hi = studio.source.control_ranges["guidance"]
    warns = studio.set_control("guidance", hi + 10)
    assert studio.source.controls.guidance == hi and warns
    assert studio.gui.warnings.visible
    studio.set_control("guidance", lo + 0.5)
    assert studio.source.controls.guidance == pytest.approx(lo + 0.5)


# --------------------------------------------------------------------------- scene poses
def test_pose_writer_sends_what_the_setters_send_and_only_what_moved():
    import viser

    from studio.poses import PoseWriter

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        sent: list = []
        api = server.scene
        real = api._queue_scene_message
        api._queue_scene_message = lambda m: (sent.append(m), real(m))[1]

        def bones(name: str) -> list:
            return list(api.add_mesh_skinned(
                name, np.random.default_rng(0).random((6, 3)).astype(np.float32), np.array([[0, 1, 2]]),
                bone_wxyzs=np.tile([1.0, 0, 0, 0], (5, 1)), bone_positions=np.zeros((5, 3)),
                skin_weights=np.full((6, 5), 0.2)).bones)

        def record(writer: PoseWriter, q: np.ndarray, p: np.ndarray) -> list:
            sent.clear()
            writer.write(q, p)
            return [(type(m).__name__, getattr(m, "bone_index", m.name[-1]),
                     np.round(getattr(m, "wxyz", getattr(m, "position", None)), 12).tolist()) for m in sent]

        rng = np.random.default_rng(1)
        for a, b in ((bones("/a"), bones("/b")), ([api.add_frame(f"/a{i}") for i in range(3)],
                                                 [api.add_frame(f"/b{i}") for i in range(3)])):
            setters, fast = PoseWriter(a), PoseWriter(b)
            assert fast.fast, "this viser's internals are the ones studio.poses knows (else it uses the setters)"
            setters.fast = False
            n = len(a)
            q, p = np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros((n, 3))
            for step in range(4):
                q, p = q.copy(), p.copy()
                q[step % n] = rng.standard_normal(4)
                q[step % n] /= np.linalg.norm(q[step % n])
                p[(step + 1) % n] = rng.standard_normal(3)
                want, got = record(setters, q, p), record(fast, q, p)
                assert got == want and len(got) == 2
                assert np.allclose([h.wxyz for h in b], q) and np.allclose([h.position for h in b], p)
            assert record(fast, q, p) == [], "an unchanged pose sends nothing"
    finally:
        server.stop()
