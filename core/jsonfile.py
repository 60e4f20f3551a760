"""Reading the JSON files that sit beside checkpoints and corpora, with an error that names
the file."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_json(path: str | Path, error: type[Exception] = ValueError) -> Any:
    """The parsed content of ``path``; ``error`` naming the file where it is not valid JSON
    (a missing file raises ``FileNotFoundError``; callers that know what the file is for check
    first and say so)."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise error(f"{path}: not valid JSON ({e})") from e
