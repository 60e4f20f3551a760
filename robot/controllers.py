"""A physics controller for the reports and the CLI: a tracker (``robot.sim.POLICIES``) and
whether the pelvis harness is on.

Specs on the command line: ``NAME`` or ``NAME:harness`` / ``NAME:no-harness``. A bare name
takes the tracker's usual setting: the model-based trackers (``id``, ``pd``, ``pd_gravity``)
need the harness, the learned ``twist2`` stands on its own feet.
"""
from __future__ import annotations

from dataclasses import dataclass

from robot.sim import POLICIES, Policy

LEARNED = ("twist2",)


@dataclass(frozen=True)
class Controller:
    """``policy``: a ``POLICIES`` key; ``harness``: the pelvis weld on."""

    policy: str
    harness: bool

    @property
    def label(self) -> str:
        """E.g. ``"twist2, no harness"`` (the rows of the reports)."""
        return f"{self.policy}, {'harness' if self.harness else 'no harness'}"

    def make(self) -> Policy:
        """A fresh policy object (``robot.twist2.Twist2Error`` if its ONNX file is bad)."""
        return POLICIES[self.policy]()


DEFAULT_CONTROLLER = Controller("id", True)


def parse_controller(spec: str, no_harness: bool = False) -> Controller:
    """``NAME[:harness|:no-harness]``; ``no_harness`` turns the harness off for a bare name."""
    name, _, opt = spec.strip().partition(":")
    if name not in POLICIES:
        raise ValueError(f"unknown tracker {name!r}: choose from {sorted(POLICIES)}")
    if opt not in ("", "harness", "no-harness"):
        raise ValueError(f"{spec!r}: the option after ':' must be 'harness' or 'no-harness'")
    harness = (name not in LEARNED and not no_harness) if opt == "" else opt == "harness"
    return Controller(name, harness)
