"""The figure of the ``sampled-loop`` study: certified k ranges beside the limits."""

from __future__ import annotations

from typing import Any

__all__ = ["plot_k_ranges"]


def plot_k_ranges(rows, *, k: float, k_max: float, title: str = "Certified k ranges"):
    """Per loop: the continuous and the sampled certified ranges (bars, log k), the contact
    cell's limits (Hurwitz, spectral radius) and the simulated boundary (markers), and k."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = list(rows)
    fig = Figure(figsize=(10.0, 1.2 + 1.1 * len(rows)), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    labels = []
    for i, r in enumerate(rows):
        y = len(rows) - 1 - i
        labels.append((y, r["loop"]))
        for dy, key, colour, name in ((0.15, "continuous k range", "0.55", "continuous certified"),
                                      (-0.15, "sampled k range", "black", "sampled certified")):
            rng: Any = r.get(key)
            if rng and rng[1] is not None:
                ax.barh(y + dy, rng[1] - rng[0], left=rng[0], height=0.25, color=colour,
                        label=name if i == 0 else None)
        for key, marker, name in (("continuous Hurwitz limit", "|", "continuous Hurwitz limit"),
                                  ("sampled spectral limit", "x", "sampled spectral-radius limit"),
                                  ("simulated boundary", "v", "simulated boundary")):
            value = r.get(key)
            if value is not None:
                ax.plot([value], [y], marker=marker, color="tab:red" if key == "simulated boundary" else "black",
                        markersize=9, linestyle="none", label=name if i == 0 else None)
    ax.axvline(k, color="0.5", linestyle=":", linewidth=0.8, label=f"k = {k:g}")
    ax.set_xscale("log")
    ax.set_xlim(0.8, k_max * 1.2)
    ax.set_yticks([y for y, _ in labels], [text for _, text in labels])
    ax.set_xlabel("Contact stiffness k (N/rad)")
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    return fig
