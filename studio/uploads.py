"""The user's own music files: refuse what is not audio, store what is, never outside our folder.

``accept_upload(name, content, folder)`` checks size and type, decodes the bytes (a corrupt
file is refused before anything is written), and stores the file under a sanitised name
inside ``folder``. Every refusal is an ``UploadError`` whose message is shown on the page.
"""
from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np

from studio.audio import SR, load_audio
from studio.tracks import Track

MAX_BYTES = 200 * 1024 * 1024
AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".mp3")


class UploadError(ValueError):
    """An upload that was refused; the message is for the person who uploaded it."""


def studio_dir() -> Path:
    """The studio's own folder (``$DISCOFORCING_STUDIO_DIR``, else a per-user temp folder)."""
    d = os.environ.get("DISCOFORCING_STUDIO_DIR")
    return Path(d) if d else Path(tempfile.gettempdir()) / f"discoforcing-studio-{os.getuid() if hasattr(os, 'getuid') else 'user'}"


def sanitize_filename(name: str) -> str:
    """A plain file name: no folders (``/`` or ``\\``), no leading dots, safe characters only."""
    base = re.split(r"[\\/]", str(name))[-1]
    base = base.replace("\x00", "")
    base = re.sub(r"[^A-Za-z0-9._ -]", "_", base).strip(" .")
    base = base.lstrip(".-")
    if not base:
        base = "upload"
    stem, dot, suffix = base.rpartition(".")
    if dot and len(base) > 100:
        base = stem[: 100 - len(suffix) - 1] + "." + suffix
    return base[:100]


def check_upload(name: str, size: int) -> str:
    """The sanitised name, or ``UploadError`` for a wrong type or a file over 200 MB."""
    safe = sanitize_filename(name)
    if size > MAX_BYTES:
        raise UploadError(f"{safe}: {size / 2**20:.0f} MB is over the 200 MB limit.")
    if size == 0:
        raise UploadError(f"{safe}: the file is empty.")
    if not safe.lower().endswith(AUDIO_SUFFIXES):
        raise UploadError(f"{safe}: not a music file; upload WAV, FLAC, OGG or MP3.")
    return safe


def accept_upload(name: str, content: bytes, folder: Path) -> Track:
    """Check, decode and store an upload; returns its ``Track`` (samples already decoded)."""
    safe = check_upload(name, len(content))
    try:
        samples = load_audio(bytes(content))
    except Exception as e:
        raise UploadError(f"{safe}: could not be read as audio ({e}).") from e
    if len(samples) < SR // 10 or not np.any(samples):
        raise UploadError(f"{safe}: the audio is too short or silent.")
    folder = Path(folder).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    path = (folder / safe).resolve()
    if path.parent != folder:  # belt and braces: sanitize_filename already forbids this
        raise UploadError(f"{safe}: refused (the name points outside the upload folder).")
    stem, k = path.stem, 2
    while path.exists():
        path = folder / f"{stem}-{k}{path.suffix}"
        k += 1
    path.write_bytes(content)
    return Track(name=Path(safe).stem, path=path, uploaded=True, _samples=samples)
