"""The passivity study's figure: Re Y(jw) over frequency and the Nyquist-like curve of Y(jw).

References
----------
J. E. Colgate and N. Hogan, "Robust control of dynamically interacting systems",
*Int. J. Control* 48(1):65-88, 1988 (passive: Y(jw) in the closed right half plane).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_admittance"]


def plot_admittance(curves, *, title: str = "Driving-point admittance Y(jw)"):
    """Left: Re Y(jw) against w (symmetric log scale; below zero the loop gives energy away),
    the worst point of each law marked.  Right: Y(jw) in the complex plane (Re Y >= 0 passive)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 5.5))
    FigureCanvasAgg(fig)
    left, right = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    laws: dict[str, str] = {}                   # one colour per law, whatever the lever arm
    for c in curves:
        law = str(c["label"]).split(", lever arm")[0]
        first = law not in laws
        color = laws.setdefault(law, f"C{len(laws) % 10}")
        style = "-" if c.get("lever_arm", 0.0) == 0 else "--"
        w, re, im = np.asarray(c["w"]), np.asarray(c["re"]), np.asarray(c["im"])
        left.plot(w, re, style, color=color, lw=1.2, label=law if first else None)
        w0, m0 = c["worst"]
        if np.isfinite(w0) and np.isfinite(m0) and w0 > 0:
            left.plot([w0], [m0], "o", color=color, ms=4)
        right.plot(re, im, style, color=color, lw=1.0)
    for ax in (left, right):
        ax.axhline(0.0, color="k", lw=0.6) if ax is left else ax.axvline(0.0, color="k", lw=0.6)
        ax.grid(True, which="both", alpha=0.3)
    left.set_xscale("log")
    left.set_yscale("symlog", linthresh=1e-3)
    left.set_xlabel("Frequency w (rad/s)")
    left.set_ylabel("Re Y(jw) (rad/(N s))")
    right.set_xscale("symlog", linthresh=1e-3)
    right.set_yscale("symlog", linthresh=1e-3)
    right.set_xlabel("Re Y(jw) (rad/(N s))")
    right.set_ylabel("Im Y(jw) (rad/(N s))")
    right.set_title("Y(jw), w > 0 (passive: right of the axis)", fontsize=9)
    left.legend(fontsize=6, loc="lower left")
    fig.suptitle(title + " (solid: lever arm 0; dashed: the force also on the arm)", fontsize=10)
    fig.tight_layout()
    return fig
