"""Helpers shared by subcommands."""
from __future__ import annotations

import json
import sys
from typing import Any


def emit(result: dict[str, Any], as_json: bool) -> None:
    """Print a result: JSON on stdout with --json, otherwise one 'key: value' per line."""
    if as_json:
        json.dump(result, sys.stdout, indent=2, default=float)
        sys.stdout.write("\n")
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
