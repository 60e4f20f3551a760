"""The product's one frame rate: motion, music features and the engine's tick all run at ``FPS``.

Music time is counted in these frames everywhere (DESIGN.md, "one master clock"); the audio
room's hop (``core.audio.io.HOP`` samples at ``SR``) is one such frame. The module imports
nothing, so the lightest part of any room can read it.
"""
from __future__ import annotations

FPS = 30  # frames per second
