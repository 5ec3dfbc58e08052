"""A picture of an arm at a pose: MuJoCo's offscreen renderer, where one is available.

Offscreen OpenGL needs EGL (a GPU or Mesa's EGL) or OSMesa; without either,
:func:`render_png` returns None and logs why (logger ``forcekit.multibody``), so
a report shows the picture where it can and never depends on it.  The backend is
the one ``MUJOCO_GL`` names, else EGL, else OSMesa, chosen per call (MuJoCo
otherwise fixes it when it is first imported).

References
----------
E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
control", IROS 2012 (``mujoco.Renderer``).
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import struct
import zlib

import numpy as np

from .._core.errors import ParameterError

__all__ = ["render_png", "png_bytes"]

_log = logging.getLogger("forcekit.multibody")
_BACKENDS = ("egl", "osmesa")
#: The modules whose ``GLContext`` ``mujoco.Renderer`` reads (newer and older MuJoCo).
_GL_MODULES = ("mujoco.rendering.classic.gl_context", "mujoco.gl_context")

#: Why the last call returned None ("" after a picture).
last_failure = ""


def png_bytes(pixels: np.ndarray) -> bytes:
    """An RGB image (height, width, 3) of uint8 as PNG bytes (no compression library beyond zlib)."""
    px = np.ascontiguousarray(pixels, dtype=np.uint8)
    if px.ndim != 3 or px.shape[2] != 3:
        raise ParameterError(f"pixels of shape {px.shape}: expected (height, width, 3)")
    h, w, _ = px.shape
    raw = b"".join(b"\x00" + px[i].tobytes() for i in range(h))      # filter 0 per row

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


@contextlib.contextmanager
def _gl_context(cls):
    """``mujoco.Renderer`` creating its context with ``cls`` for the duration."""
    swapped = []
    for name in _GL_MODULES:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue
        swapped.append((mod, getattr(mod, "GLContext", None)))
        mod.GLContext = cls
    try:
        yield
    finally:
        for mod, old in swapped:
            mod.GLContext = old


def _order() -> list[str]:
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    return list(dict.fromkeys([b for b in (chosen, *_BACKENDS) if b in ("egl", "osmesa", "glfw")]))


def render_png(arm, q, *, width: int = 640, height: int = 480) -> bytes | None:
    """PNG bytes of ``arm`` (and its board) at joint angles ``q`` (rad), seen from the side.

    Parameters
    ----------
    arm : Arm
    q : array_like (n,)
        Link angles; flexible joints' motors are put at the same angles.
    width, height : int
        Pixels (16 to 4096).

    Returns
    -------
    bytes or None
        None when no offscreen OpenGL backend works here; the reasons are logged
        (warning, logger ``forcekit.multibody``) and kept in ``last_failure``.

    References
    ----------
    Todorov et al. 2012.
    """
    global last_failure
    import mujoco

    for name, val in (("width", width), ("height", height)):
        if isinstance(val, bool) or not isinstance(val, int) or not 16 <= val <= 4096:
            raise ParameterError(f"{name} = {val!r}: expected a whole number of pixels in 16..4096")
    q = np.asarray(q, dtype=float)
    if q.shape != (arm.n_joints,) or not np.all(np.isfinite(q)):
        raise ParameterError(f"q = {q.tolist()!r}: expected {arm.n_joints} finite joint angles (rad)")
    model = mujoco.MjModel.from_xml_string(arm.xml)          # a copy: its framebuffer is resized
    model.vis.global_.offwidth = max(width, int(model.vis.global_.offwidth))
    model.vis.global_.offheight = max(height, int(model.vis.global_.offheight))
    data = mujoco.MjData(model)
    for names in (arm.joints, arm.motor_joints or ()):
        for j, angle in zip(names, q):
            data.qpos[model.jnt_qposadr[arm.joint_id(j)]] = angle
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    tool = data.site_xpos[arm.site_id(arm.tool_site)]
    camera.lookat[:] = 0.5 * tool + np.array([0.0, 0.0, 0.3])
    camera.distance = 2.2 * max(float(np.linalg.norm(tool)), 0.5)
    camera.azimuth, camera.elevation = -125.0, -20.0
    reasons = []
    for backend in _order():
        try:
            cls = importlib.import_module(f"mujoco.{backend}").GLContext
        except Exception as exc:                # ImportError, OSError: the library is missing
            reasons.append(f"{backend}: {type(exc).__name__}: {exc}")
            continue
        renderer = None
        try:
            with _gl_context(cls):
                renderer = mujoco.Renderer(model, height, width)
            renderer.update_scene(data, camera=camera)
            pixels = renderer.render()
        except Exception as exc:                # no display, no driver, no context
            reasons.append(f"{backend}: {type(exc).__name__}: {exc}")
            continue
        finally:
            if renderer is not None:
                with contextlib.suppress(Exception):
                    renderer.close()
        last_failure = ""
        return png_bytes(pixels)
    last_failure = "no offscreen OpenGL backend works here (" + "; ".join(reasons) + ")"
    _log.warning("render_png: %s", last_failure)
    return None
