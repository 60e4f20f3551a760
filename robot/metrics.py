"""Robot-side metrics, accumulated while the simulator runs.

Definitions (all honest about what they measure):

- ``tracking_error_rad``: mean |q - q_ref| over the 29 joints and every 200 Hz control step
  (physics); 0 in kinematic mode, where the reference is played exactly.
- ``torque_saturation``: share of (joint, control step) pairs where the PD torque asked for
  reached the joint's torque limit and was clipped (physics).
- ``limit_hits``: number of times a joint arrives within 0.01 rad of (or beyond) one of its
  limits (onsets, counted per joint).
- ``foot_slip_m``: total horizontal distance (both feet summed) that a foot moves between two
  consecutive 50 Hz samples while it is in contact in both (contact = its lowest collision
  point within 2 cm of the floor); ``foot_slip_m_per_s`` divides by the clip length.
- ``self_collisions``: contacts between robot collision geoms of two different robot bodies,
  summed over 50 Hz samples (a contact sample = one MuJoCo contact in one sample). MuJoCo
  never generates contacts between a body and its parent, nor for the XML's ``<exclude>``
  pairs (elbow/wrist-pitch, pelvis/hip-roll: joint neighbours whose capsules overlap by
  construction), so every counted contact is a real overlap of the capsule model; the
  adjacent-pair filter here only re-states MuJoCo's. ``self_collision_samples``: samples
  with at least one; ``self_collision_depth_max_m``: deepest overlap; ``self_collision_pairs``:
  counts per geom pair. ``reference_self_collisions`` (physics): the same count on the
  reference pose itself at each sample, so the rest (``self_collisions`` minus it, roughly)
  comes from the tracking error, not from the retargeted motion.
- ``penetration_max_m``: deepest point of robot collision geometry below the floor.
- ``harness_force_n_mean``: mean magnitude of the pelvis weld's constraint force (N) over
  control steps with the harness on (read from ``data.efc_force``); 0 when it is off. It
  counts push and pull alike (the weld also pushes down when the legs over-extend).
  ``harness_lift_n_mean``: the signed mean of the vertical force the weld applies to the
  robot (> 0 holds it up); ``harness_weight_share`` = that / the robot's weight (327 N),
  i.e. the share of the weight the harness carried on average. ``harness_moment_nm_mean``:
  mean magnitude of the weld's moment on the pelvis (balance help: the centre of mass
  outside the support, a tilt the feet cannot hold).
- ``root_distance_m_mean`` / ``_max`` (physics): horizontal distance between the robot's pelvis
  and the tracked reference's, per 50 Hz sample (after a fall reset too): how far off the
  avatar's path the robot dances.
- ``falls``: see ``robot.sim`` (the pelvis dropping below ``FALL_HEIGHT_FRACTION`` of the
  reference pelvis height, or the torso tilting past 60 degrees); ``instabilities``: resets
  after NaN / huge accelerations / MuJoCo warnings.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

CONTACT_HEIGHT_M = 0.02
LIMIT_MARGIN_RAD = 0.01


@dataclass
class RobotMetrics:
    """Accumulators; ``summary()`` returns the JSON-ready figures."""

    n_control: int = 0
    track_err_sum: float = 0.0
    sat_count: int = 0
    sat_total: int = 0
    limit_hits: int = 0
    foot_slip_m: float = 0.0
    self_collisions: int = 0
    penetration_max_m: float = 0.0
    harness_force_sum: float = 0.0
    harness_steps: int = 0
    harness_lift_sum: float = 0.0
    harness_moment_sum: float = 0.0
    falls: int = 0
    instabilities: int = 0
    n_samples: int = 0
    sample_dt: float = 0.02
    weight_n: float = 0.0  # the robot's weight (N), for harness_weight_share
    _at_limit: np.ndarray | None = None
    _feet_prev: np.ndarray | None = None
    _contact_prev: np.ndarray | None = None
    self_collision_samples: int = 0
    self_collision_depth_max_m: float = 0.0
    reference_self_collisions: int = 0
    self_collision_pairs: dict[str, int] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    root_dist_sum: float = 0.0
    root_dist_max: float = 0.0
    root_samples: int = 0

    def control(self, q: np.ndarray, q_ref: np.ndarray, tau_asked: np.ndarray, tau_limit: np.ndarray) -> None:
        """One 200 Hz control step (physics)."""
        self.n_control += 1
        self.track_err_sum += float(np.abs(q - q_ref).sum()) / len(q)
        self.sat_count += int(np.count_nonzero(np.abs(tau_asked) >= tau_limit))
        self.sat_total += len(tau_limit)

    def harness(self, force_n: float, lift_n: float = 0.0, moment_nm: float = 0.0) -> None:
        self.harness_force_sum += force_n
        self.harness_lift_sum += lift_n
        self.harness_moment_sum += moment_nm
        self.harness_steps += 1

    def sample(self, q: np.ndarray, lower: np.ndarray, upper: np.ndarray, feet_xy: np.ndarray,
               feet_low: np.ndarray, self_contacts: int | list[tuple[str, str, float]], lowest: float,
               reference_contacts: list[tuple[str, str, float]] | None = None) -> None:
        """One 50 Hz sample of the robot state (both modes). ``self_contacts``: a count, or
        the list of (geom, geom, depth m) from ``robot.metrics.self_contacts``."""
        self.n_samples += 1
        at = (q <= lower + LIMIT_MARGIN_RAD) | (q >= upper - LIMIT_MARGIN_RAD)
        prev = np.zeros_like(at) if self._at_limit is None else self._at_limit
        self.limit_hits += int(np.count_nonzero(at & ~prev))
        self._at_limit = at
        contact = feet_low < CONTACT_HEIGHT_M
        if self._feet_prev is not None:
            both = contact & self._contact_prev
            step = np.linalg.norm(feet_xy - self._feet_prev, axis=1)
            self.foot_slip_m += float(step[both].sum())
        self._feet_prev = feet_xy.copy()
        self._contact_prev = contact
        if isinstance(self_contacts, (int, np.integer)):
            n = int(self_contacts)
        else:
            n = len(self_contacts)
            for a, b, depth in self_contacts:
                key = f"{a}|{b}"
                self.self_collision_pairs[key] = self.self_collision_pairs.get(key, 0) + 1
                self.self_collision_depth_max_m = max(self.self_collision_depth_max_m, float(depth))
        self.self_collisions += n
        self.self_collision_samples += int(n > 0)
        if reference_contacts is not None:
            self.reference_self_collisions += len(reference_contacts)
        self.penetration_max_m = max(self.penetration_max_m, -lowest)

    def root(self, distance_m: float) -> None:
        """One 50 Hz sample (physics) of the horizontal pelvis distance to the reference's."""
        self.root_dist_sum += distance_m
        self.root_dist_max = max(self.root_dist_max, distance_m)
        self.root_samples += 1

    def break_continuity(self) -> None:
        """After a reset the next sample starts a new track (no slip across the jump)."""
        self._feet_prev = None
        self._contact_prev = None

    def summary(self) -> dict[str, float | int]:
        seconds = self.n_samples * self.sample_dt
        return {
            "tracking_error_rad": self.track_err_sum / self.n_control if self.n_control else 0.0,
            "torque_saturation": self.sat_count / self.sat_total if self.sat_total else 0.0,
            "limit_hits": int(self.limit_hits),
            "foot_slip_m": float(self.foot_slip_m),
            "foot_slip_m_per_s": float(self.foot_slip_m / seconds) if seconds else 0.0,
            "self_collisions": int(self.self_collisions),
            "self_collision_samples": int(self.self_collision_samples),
            "self_collision_depth_max_m": float(self.self_collision_depth_max_m),
            "reference_self_collisions": int(self.reference_self_collisions),
            "self_collision_pairs": dict(sorted(self.self_collision_pairs.items(), key=lambda kv: -kv[1])),
            "penetration_max_m": float(self.penetration_max_m),
            "harness_force_n_mean": self.harness_force_sum / self.harness_steps if self.harness_steps else 0.0,
            "harness_lift_n_mean": self.harness_lift_sum / self.harness_steps if self.harness_steps else 0.0,
            "harness_weight_share": (self.harness_lift_sum / self.harness_steps / self.weight_n
                                     if self.harness_steps and self.weight_n else 0.0),
            "harness_moment_nm_mean": self.harness_moment_sum / self.harness_steps if self.harness_steps else 0.0,
            "root_distance_m_mean": self.root_dist_sum / self.root_samples if self.root_samples else 0.0,
            "root_distance_m_max": float(self.root_dist_max),
            "falls": int(self.falls),
            "instabilities": int(self.instabilities),
            "seconds": float(seconds),
        }


def adjacent_body_pairs(m: mujoco.MjModel) -> set[tuple[int, int]]:
    """Unordered (parent, child) body pairs."""
    return {tuple(sorted((b, int(m.body_parentid[b])))) for b in range(1, m.nbody)}


def self_contacts(m: mujoco.MjModel, d: mujoco.MjData, adjacent: set[tuple[int, int]]) -> list[tuple[str, str, float]]:
    """Contacts in ``d`` between geoms of two different, non-adjacent robot bodies, as
    (geom name, geom name, overlap depth m) with the names in a stable order."""
    out = []
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        if b1 == 0 or b2 == 0 or b1 == b2:
            continue
        if tuple(sorted((b1, b2))) in adjacent:
            continue
        a, b = sorted((m.geom(c.geom1).name, m.geom(c.geom2).name))
        out.append((a, b, float(-c.dist)))
    return out


def count_self_contacts(m: mujoco.MjModel, d: mujoco.MjData, adjacent: set[tuple[int, int]]) -> int:
    """Contacts in ``d`` between geoms of two different, non-adjacent robot bodies."""
    return len(self_contacts(m, d, adjacent))
