"""Configuration fields of experiments that did not ship.

The code of those experiments is gone (commit a132f4e has it; the records in ``docs/`` give
their figures), but checkpoints written before may still carry their fields. A config class
lists them in ``RETIRED`` with the value that is the shipped behaviour (None: any value, the
field only acted together with another retired one); loading drops them there and refuses,
by name, a checkpoint that used one, since this code would run it differently from how it
was trained.
"""
from __future__ import annotations

from typing import Any


def drop_retired(cls: type, d: dict[str, Any], error: type[Exception] = ValueError) -> dict[str, Any]:
    """``d`` without the keys ``cls.RETIRED`` names; ``error`` where one holds a non-shipped value."""
    retired: dict[str, Any] = getattr(cls, "RETIRED", {})
    for k, neutral in retired.items():
        if k in d and neutral is not None and d[k] != neutral:
            raise error(f"config for {cls.__name__} uses {k}={d[k]!r}, an experiment option that did not "
                        "ship and is no longer in the code (commit a132f4e has it)")
    return {k: v for k, v in d.items() if k not in retired}
