"""Reading a corpus directory's ``index.json``: the one place that parses it.

A corpus is ``index.json`` (``{"version", "fps", "sr", "source", "clips": [...]}``), the motion
files ``motion/<id>.npz`` and, for clips with music, an audio file. Each clip entry has at least
``id`` and ``motion``; ``split`` (default "train"), ``audio``, ``style`` and ``seconds`` are
optional, and the writers add more (``bpm``, ``track``, ...), kept in :attr:`CorpusClip.entry`.
Paths in an entry are relative to the corpus directory or absolute.

- :func:`read_index`: the parsed index, with clear errors for what is missing or malformed.
- :func:`corpus_clips`: the clips of one or more splits as :class:`CorpusClip` (paths resolved).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence


def read_index(corpus_dir: str | Path) -> dict[str, Any]:
    """The parsed ``index.json`` of a corpus, with a clear error for a missing directory, a
    missing or malformed index, or an index without a ``clips`` list."""
    d = Path(corpus_dir)
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: no such corpus directory")
    idx = d / "index.json"
    if not idx.is_file():
        raise FileNotFoundError(f"{d}: no index.json (not a corpus directory; make one with `discoforcing data synth`)")
    try:
        index = json.loads(idx.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{idx}: not valid JSON ({e})") from e
    if not isinstance(index, dict) or not isinstance(index.get("clips"), list):
        raise ValueError(f"{idx}: expected an object with a 'clips' list")
    return index


@dataclass(frozen=True)
class CorpusClip:
    """One clip of a corpus index, paths resolved."""

    id: str
    split: str
    motion: Path
    audio: Path | None
    style: str = ""
    seconds: float = 0.0
    entry: dict[str, Any] = field(default_factory=dict, compare=False, hash=False, repr=False)  # as written

    @property
    def safe_id(self) -> str:
        """The id as a file name (characters other than letters, digits, ``-_.`` become ``_``)."""
        return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in self.id)


def _resolve(corpus: Path, p: str | None) -> Path | None:
    if not p:
        return None
    q = Path(p)
    return q if q.is_absolute() else corpus / q


def corpus_clips(corpus_dir: str | Path, split: str | Sequence[str] | None = "test", require_audio: bool = True) -> list[CorpusClip]:
    """The clips of ``split`` (a name, several, or None = all), in index order.

    With ``require_audio`` only clips with an audio file are kept, and a listed audio file that
    is missing is an error; without it, audio paths are resolved but not checked (a motion-only
    use of a corpus whose music has moved). An empty split, a split without any audio (with
    ``require_audio``) or an entry without ``id`` / ``motion`` raise a clear error."""
    corpus = Path(corpus_dir)
    index = read_index(corpus)
    splits = None if split is None else ({split} if isinstance(split, str) else set(split))
    entries = index["clips"]
    chosen = [e for e in entries if splits is None or e.get("split", "train") in splits]
    if not chosen:
        present = sorted({str(e.get("split", "train")) for e in entries})
        raise ValueError(f"{corpus}: no clips in split {sorted(splits or [])} (splits present: {present or 'none'})")
    out = []
    for e in chosen:
        if not isinstance(e, dict) or "motion" not in e or "id" not in e:
            raise ValueError(f"{corpus}/index.json: clip entry {e!r} lacks 'id' or 'motion'")
        audio = _resolve(corpus, e.get("audio"))
        if require_audio and audio is not None and not audio.is_file():
            raise FileNotFoundError(f"{corpus}: audio file {audio} of clip {e['id']!r} is missing")
        out.append(CorpusClip(str(e["id"]), str(e.get("split", "train")), _resolve(corpus, e["motion"]), audio,
                              str(e.get("style", "")), float(e.get("seconds", 0.0) or 0.0), dict(e)))
    if require_audio:
        with_audio = [c for c in out if c.audio is not None]
        if not with_audio:
            raise ValueError(f"{corpus}: none of the {len(out)} clips in split {sorted(splits or ['all'])} has audio; "
                             f"the streaming protocol needs the music")
        out = with_audio
    return out
