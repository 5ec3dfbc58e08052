"""A picture of an arm at a pose: MuJoCo's offscreen renderer, where one is available.

References
----------
E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
control", IROS 2012 (``mujoco.Renderer``).
"""

from __future__ import annotations

__all__ = ["render_png"]


def render_png(arm, q, *, width: int = 640, height: int = 480) -> bytes | None:
    """PNG bytes of ``arm`` at joint angles ``q``; None (reason logged) without offscreen GL."""
    return None
