"""The SMPL 22-joint body, rotation conversions, FK, and the 272-D motion representation.

Motion files and the one way a stream's frames become a ``Motion``: ``core.motion.io``
(``motion_from_frames``); mean joint speed: ``core.motion.speed``; the frame rate itself:
``core.timebase.FPS``.
"""
from core.motion.skeleton import JOINT_NAMES, PARENTS, NUM_JOINTS, REST_OFFSETS, rest_offsets
from core.motion.fk import forward_kinematics, global_rotations
from core.motion.rep272 import encode_272, decode_272, FEATURE_DIM

__all__ = [
    "JOINT_NAMES", "PARENTS", "NUM_JOINTS", "REST_OFFSETS", "rest_offsets",
    "forward_kinematics", "global_rotations", "encode_272", "decode_272", "FEATURE_DIM",
]
