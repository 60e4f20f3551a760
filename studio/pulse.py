"""A private PulseAudio server with two null sinks: a sound card for machines that have none.

``PulseNullSinks`` starts ``pulseaudio`` in its own runtime folder (nothing of the user's
session is touched) with

- ``studio_out``: the default sink, where the studio plays (record it from ``studio_out.monitor``);
- ``mic_in``: a sink whose monitor is the default source, so what is played into it
  (``play(path)``) is what a program hears from "the microphone".

While it runs, ``PULSE_SERVER`` and ``PULSE_RUNTIME_PATH`` point at it, so ALSA's default
device (Debian's ``libasound2-plugins``) and through it PortAudio and ``sounddevice`` use it.
``stop()`` ends the daemon by its process id and restores the environment.

    with PulseNullSinks(tmp_dir) as pa:   # PulseAudioMissing where the binaries are absent
        pa.play("song.ogg")                # into the microphone
        pa.record(seconds=5)               # what the studio played
"""
from __future__ import annotations

import os
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

OUT_SINK = "studio_out"
MIC_SINK = "mic_in"


def _end(proc: subprocess.Popen) -> None:
    """Stop a child process: politely, then by force after 5 s."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)


class PulseAudioMissing(RuntimeError):
    """PulseAudio (``pulseaudio``, ``pactl``, ``paplay``, ``parec``) is not installed here."""


def missing_tools() -> list[str]:
    return [t for t in ("pulseaudio", "pactl", "paplay", "parec") if shutil.which(t) is None]


class PulseNullSinks:
    def __init__(self, folder: str | Path) -> None:
        gone = missing_tools()
        if gone:
            raise PulseAudioMissing(f"PulseAudio is not installed ({', '.join(gone)} missing: Debian packages "
                                    "pulseaudio, pulseaudio-utils, alsa-utils, libasound2-plugins)")
        self.folder = Path(folder).resolve()
        self.socket = self.folder / "native"
        self.proc: subprocess.Popen | None = None
        self._saved: dict[str, str | None] = {}
        self._players: list[subprocess.Popen] = []

    # ------------------------------------------------------------------ lifecycle
    def env(self) -> dict[str, str]:
        return {"PULSE_SERVER": f"unix:{self.socket}", "PULSE_RUNTIME_PATH": str(self.folder),
                "PULSE_STATE_PATH": str(self.folder / "state"), "PULSE_COOKIE": str(self.folder / "cookie")}

    def start(self, timeout: float = 15.0) -> "PulseNullSinks":
        self.folder.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, **self.env(), "HOME": str(self.folder)}
        cmd = ["pulseaudio", "-n", "--daemonize=no", "--exit-idle-time=-1", "--use-pid-file=no", "--disable-shm",
               "--log-target=file:" + str(self.folder / "pulse.log"),
               "-L", f"module-native-protocol-unix socket={self.socket} auth-anonymous=1",
               "-L", f"module-null-sink sink_name={OUT_SINK} rate=48000 channels=2",
               "-L", f"module-null-sink sink_name={MIC_SINK} rate=48000 channels=2"]
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if self.proc.poll() is not None:
                err = self.proc.stderr.read().decode(errors="replace") if self.proc.stderr else ""
                log = (self.folder / "pulse.log").read_text(errors="replace")[-800:] if (self.folder / "pulse.log").exists() else ""
                raise RuntimeError(f"pulseaudio exited with {self.proc.returncode}: {err.strip()} {log.strip()}")
            if self.socket.exists() and self._pactl("info", check=False).returncode == 0:
                break
            time.sleep(0.1)
        else:
            self.stop()
            raise RuntimeError(f"pulseaudio did not come up within {timeout:.0f} s")
        self._pactl("set-default-sink", OUT_SINK)
        self._pactl("set-default-source", f"{MIC_SINK}.monitor")
        for k, v in self.env().items():
            self._saved.setdefault(k, os.environ.get(k))
            os.environ[k] = v
        return self

    def stop(self) -> None:
        for p in self._players:
            if p.poll() is None:
                p.terminate()
        self._players.clear()
        if self.proc is not None:
            _end(self.proc)
        self.proc = None
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        self._saved.clear()

    def __enter__(self) -> "PulseNullSinks":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _pactl(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        env = {**os.environ, **self.env()}
        r = subprocess.run(["pactl", *args], env=env, capture_output=True, text=True, timeout=10)
        if check and r.returncode != 0:
            raise RuntimeError(f"pactl {' '.join(args)}: {r.stderr.strip()}")
        return r

    # ------------------------------------------------------------------ sound in and out
    def play(self, path: str | Path, sink: str = MIC_SINK) -> subprocess.Popen:
        """Play an audio file into ``sink`` (the microphone by default); returns the player."""
        env = {**os.environ, **self.env()}
        p = subprocess.Popen(["paplay", f"--device={sink}", str(path)], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self._players.append(p)
        return p

    def recorder(self, rate: int = 22050, source: str = f"{OUT_SINK}.monitor") -> "Recording":
        return Recording(self, rate, source)


class Recording:
    """``parec`` on a source, read on a thread; every chunk stamped with ``time.time()`` on
    arrival. ``capture_times()`` maps sample n to the wall time it was captured (the lower
    envelope of arrival time minus duration: a chunk can arrive late, never early)."""

    def __init__(self, pa: PulseNullSinks, rate: int, source: str) -> None:
        self.rate = int(rate)
        env = {**os.environ, **pa.env()}
        self.proc = subprocess.Popen(["parec", f"--device={source}", "--raw", "--format=float32le", "--channels=1",
                                      f"--rate={self.rate}", "--latency-msec=5"], env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, bufsize=0)
        self._chunks: list[np.ndarray] = []
        self._stamps: list[tuple[int, float]] = []  # (samples so far, arrival time)
        self._n = 0
        self._buf = b""
        self._thread = threading.Thread(target=self._read, name="parec-reader", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        out = self.proc.stdout
        while True:
            b = out.read(4096) if out is not None else b""
            t = time.time()
            if not b:
                return
            self._buf += b
            k = len(self._buf) // 4 * 4
            if k:
                x = np.frombuffer(self._buf[:k], dtype="<f4").copy()
                self._buf = self._buf[k:]
                self._chunks.append(x)
                self._n += len(x)
                self._stamps.append((self._n, t))

    def stop(self) -> tuple[np.ndarray, float]:
        """(samples, wall time of sample 0)."""
        _end(self.proc)
        self._thread.join(timeout=5)
        x = np.concatenate(self._chunks) if self._chunks else np.zeros(0, np.float32)
        st = np.asarray(self._stamps, np.float64).reshape(-1, 2)
        t0 = float(np.min(st[:, 1] - st[:, 0] / self.rate)) if len(st) else float("nan")
        return x, t0
