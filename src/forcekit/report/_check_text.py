"""How a check reads: its comparison in natural form, its record, and the tally of a report.

Every check is one of the statuses of :data:`forcekit.simulation.STATUSES`
(reproduced, reproduced under a stated assumption, an internal consistency,
not reproduced, skipped) and has one outcome (pass, fail, not reproduced,
skipped).  The terminal table, ``results.json`` and the HTML page all read the
same words from here.

Exit status of a report (``forcekit reproduce``; ``forcekit simulate`` uses the
first two): 0 when no check fails and none was skipped; 1 when a check fails; 3
when none fails but some could not be evaluated (their data are missing).  A
declared not-reproduced check is not a failure; it is counted on its own.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["comparison", "natural_form", "tally", "verdict", "breakdown", "exit_status", "status_label",
           "format_value", "EXIT_SKIPPED", "TALLY_LABELS"]

EXIT_SKIPPED = 3

#: Tally keys in the order the banner shows them, with their words.
TALLY_LABELS = {
    "reproduced": "reproduced",
    "assumption": "reproduced under a stated assumption",
    "consistency": "internal consistency (no thesis number)",
    "not-reproduced": "not reproduced (declared, with the reason)",
    "failed": "failed",
    "skipped": "skipped",
}

_STATUS_LABELS = {"reproduced": "reproduced", "assumption": "under an assumption",
                  "consistency": "internal consistency", "not-reproduced": "not reproduced",
                  "skipped": "skipped"}


def status_label(status: str) -> str:
    return _STATUS_LABELS.get(status, status)


def format_value(value: Any, unit: str = "") -> str:
    """``value`` with its unit; a ``"fraction"`` as a percentage; non-finite as text."""
    if value is None:
        return "-"
    try:
        x = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(x):
        return str(x)
    if unit == "fraction":
        return f"{100 * x:.4g} %"
    return f"{x:.6g} {unit}".rstrip() if unit not in ("", "1") else f"{x:.6g}"


def comparison(tolerance: Mapping[str, float], thesis: float | None) -> tuple[str, Any]:
    """(operator, bound): ``("<=", b)``, ``(">=", m)``, ``("in", [lo, hi])`` or
    ``("~", thesis)`` for a thesis value with rtol/atol."""
    lo = tolerance.get("min")
    hi = tolerance["bound"] if "bound" in tolerance else tolerance.get("max")
    if lo is not None and hi is not None:
        return "in", [float(lo), float(hi)]
    if hi is not None:
        return "<=", float(hi)
    if lo is not None:
        return ">=", float(lo)
    return "~", thesis


def _tolerance_text(tolerance: Mapping[str, float], unit: str) -> str:
    parts = []
    if "rtol" in tolerance:
        parts.append(f"{100 * float(tolerance['rtol']):g} %")
    if "atol" in tolerance:
        parts.append(format_value(tolerance["atol"], unit))
    return " + ".join(parts)


def natural_form(check: Any, *, le: str = "<=", ge: str = ">=", pm: str = "+-") -> str:
    """``"step_overshoot 8.24 % <= 20 %"``, ``"final.x3 8.49865 rad vs 8.5 rad +- 0.5 %"``.

    ``check`` is a :class:`~forcekit.simulation.CheckResult` or its record (a mapping).
    """
    get = check.get if isinstance(check, Mapping) else (lambda k, d=None: getattr(check, k, d))
    quantity, unit, value = str(get("quantity")), str(get("unit", "") or ""), get("value")
    tolerance = get("tolerance") or {}
    op, bound = comparison(tolerance, get("thesis"))
    shown = "not evaluated" if get("status") == "skipped" else format_value(value, unit)
    if op == "in":
        return f"{format_value(bound[0], unit)} {le} {quantity} {shown} {le} {format_value(bound[1], unit)}"
    if op == "<=":
        return f"{quantity} {shown} {le} {format_value(bound, unit)}"
    if op == ">=":
        return f"{quantity} {shown} {ge} {format_value(bound, unit)}"
    tol = _tolerance_text(tolerance, unit)
    return f"{quantity} {shown} vs {format_value(bound, unit)}" + (f" {pm} {tol}" if tol else "")


def tally(outcomes: Iterable[Any]) -> dict[str, int]:
    """Counts of a set of checks (CheckResults or records) by status, with failures apart.

    A failing check counts as failed, not in its class; ``total`` is every check.
    """
    counts = {key: 0 for key in TALLY_LABELS}
    total = 0
    for c in outcomes:
        total += 1
        outcome = c["outcome"] if isinstance(c, Mapping) else c.outcome
        status = c["status"] if isinstance(c, Mapping) else c.status
        counts["failed" if outcome == "fail" else status] += 1
    counts["total"] = total
    return counts


def verdict(counts: Mapping[str, int]) -> tuple[str, str]:
    """(kind, headline): kind is 'fail', 'skipped', 'declared' or 'ok'.

    "All checks pass" only when every check is evaluated and none is declared
    not reproduced; otherwise the headline says what is missing.
    """
    total = counts["total"]
    if counts["failed"]:
        return "fail", f"Some checks fail: {counts['failed']} of {total}"
    if counts["skipped"]:
        return "skipped", (f"No check fails, but {counts['skipped']} of {total} were skipped "
                           "(not evaluated)")
    if counts["not-reproduced"]:
        return "declared", (f"No check fails; {counts['not-reproduced']} of {total} are declared "
                            "not reproduced")
    return "ok", f"All checks pass: {total} of {total}"


def breakdown(counts: Mapping[str, int], *, always_failed: bool = True) -> str:
    """``"60 reproduced, 30 reproduced under a stated assumption, ..."``: zero counts are
    left out, except failed when ``always_failed``."""
    parts = [f"{counts[k]} {label}" for k, label in TALLY_LABELS.items()
             if counts[k] or (k == "failed" and always_failed)]
    return ", ".join(parts)


def exit_status(counts: Mapping[str, int]) -> int:
    """0 (no failure, nothing skipped), 1 (a check fails), 3 (none fails, some skipped)."""
    if counts["failed"]:
        return 1
    return EXIT_SKIPPED if counts["skipped"] else 0
