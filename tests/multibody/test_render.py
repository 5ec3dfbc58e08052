"""render_png: a PNG where offscreen OpenGL works, else None with the reason; never required."""

from __future__ import annotations

import logging
import zlib

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import irb2000_arm, render_png
from forcekit.multibody import _render


def test_a_picture_or_the_reason_why_not(caplog):
    arm = irb2000_arm()
    with caplog.at_level(logging.WARNING, logger="forcekit.multibody"):
        png = render_png(arm, arm.home, width=64, height=48)
    if png is None:
        assert _render.last_failure and "render_png" in caplog.text
    else:
        assert png.startswith(b"\x89PNG\r\n\x1a\n") and _render.last_failure == ""
        assert int.from_bytes(png[16:20], "big") == 64 and int.from_bytes(png[20:24], "big") == 48
    with pytest.raises(ParameterError, match="3 finite joint angles"):
        render_png(arm, [0.0], width=64, height=48)
    with pytest.raises(ParameterError, match="width"):
        render_png(arm, arm.home, width=5, height=48)


def test_png_bytes_round_trip():
    px = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    png = _render.png_bytes(px)
    idat = png[png.index(b"IDAT") + 4:png.index(b"IEND") - 8]
    raw = zlib.decompress(idat)
    assert raw == b"\x00" + px[0].tobytes() + b"\x00" + px[1].tobytes()
