"""Reading a corpus directory's ``index.json`` (the clip format of CONTRIBUTING.md)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any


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
