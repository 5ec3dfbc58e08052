"""The reproduction report as one self-contained HTML page.

The page needs no network: its style is inline and its figures are the PNG
files beside it, referenced by relative paths.  Every piece of text is escaped.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from html import escape
from typing import Any
from urllib.parse import quote

__all__ = ["render_index"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 62rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.25rem; margin-top: 2.5rem; border-bottom: 1px solid #ccc; }
.summary { font-size: 1.1rem; padding: .6rem .9rem; border-radius: .3rem; }
.ok { background: #e6f4e6; } .bad { background: #fbe4e4; }
table { border-collapse: collapse; margin: 1rem 0; font-size: .92rem; }
th, td { border: 1px solid #ccc; padding: .3rem .6rem; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.pass { color: #176317; font-weight: 600; } td.fail { color: #a31515; font-weight: 600; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
.source { color: #555; font-style: italic; }
.notes { background: #f6f6f0; border-left: 3px solid #bbb; padding: .4rem .8rem; }
"""


def _number(value: Any) -> str:
    if value is None:
        return "&ndash;"
    if isinstance(value, str):  # non-finite values are stored as text in results.json
        return escape(value)
    value = float(value)
    return escape(f"{value:.6g}") if math.isfinite(value) else escape(str(value))


def _tolerance(tolerance: Mapping[str, Any], after: Any = None) -> str:
    parts = []
    if "rtol" in tolerance:
        parts.append(f"rtol {float(tolerance['rtol']) * 100:g} %")
    if "atol" in tolerance:
        parts.append(f"atol {float(tolerance['atol']):g}")
    if "bound" in tolerance:
        parts.append(f"&le; {escape(format(float(tolerance['bound']), 'g'))}")
    if "min" in tolerance and "max" in tolerance:
        parts.append(f"in [{escape(format(float(tolerance['min']), 'g'))}, "
                     f"{escape(format(float(tolerance['max']), 'g'))}]")
    if after is not None:
        parts.append(f"for t &ge; {escape(format(float(after), 'g'))} s")
    return ", ".join(parts) or "&ndash;"


def _checks_table(checks: Sequence[Mapping[str, Any]]) -> str:
    if not checks:
        return "<p>This scenario has no checks.</p>"
    rows = []
    for c in checks:
        verdict = ("pass", "pass") if c["passed"] else ("fail", "FAIL")
        rows.append(
            "<tr>"
            f"<td>{escape(str(c['id']))}</td><td>{escape(str(c.get('run', '')))}</td>"
            f"<td><code>{escape(str(c['quantity']))}</code></td>"
            f"<td class=num>{_number(c['value'])}</td><td class=num>{_number(c['thesis'])}</td>"
            f"<td>{_tolerance(c['tolerance'], c.get('after'))}</td>"
            f"<td class={verdict[0]}>{verdict[1]}</td>"
            f"<td class=source>{escape(str(c['source']))}</td>"
            "</tr>"
        )
    head = ("<tr><th>check</th><th>run</th><th>quantity</th><th>reproduced</th><th>thesis</th>"
            "<th>tolerance</th><th>result</th><th>source</th></tr>")
    return f"<table>\n<thead>{head}</thead>\n<tbody>\n" + "\n".join(rows) + "\n</tbody>\n</table>"


def render_index(document: Mapping[str, Any], figures: Mapping[str, Sequence[str]]) -> str:
    """The HTML page of a reproduction.

    Parameters
    ----------
    document : mapping
        The content of ``results.json`` (version, time, checks, scenarios).
    figures : mapping
        Scenario name -> PNG file names (relative to the page).

    Returns
    -------
    str
    """
    checks = list(document["checks"])
    n_pass = sum(1 for c in checks if c["passed"])
    ok = bool(document["passed"])
    verdict = "All checks pass" if ok else "Some checks fail"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>forcekit: reproduction of Henriksson 2000</title>",
        f"<style>{_STYLE}</style></head><body>",
        "<h1>Reproduction of <i>Observer-based Impedance Control in Robotics</i></h1>",
        f'<p class="summary {"ok" if ok else "bad"}">{verdict}: {n_pass} of {len(checks)} checks '
        f"within tolerance, over {len(document['scenarios'])} scenarios.</p>",
        "<p>Each scenario below re-runs a case study of D. Henriksson, <i>Observer-based "
        "Impedance Control in Robotics</i>, MSc thesis, Dept. of Automatic Control, Lund "
        "Institute of Technology, 2000, by simulation with forcekit, and compares the "
        "reproduced numbers with the thesis' own.</p>",
        f"<p class=source>forcekit {escape(str(document['forcekit_version']))}, generated "
        f"{escape(str(document['generated']))}.</p>",
    ]
    for sc in document["scenarios"]:
        name = str(sc["name"])
        parts.append(f'<h2 id="{escape(name, quote=True)}">{escape(name)}: {escape(str(sc["title"]))}</h2>')
        parts.append(f"<p class=source>Source: {escape(str(sc['source']))}</p>")
        if sc.get("notes"):
            parts.append(f"<p class=notes>{escape(str(sc['notes']))}</p>")
        for file_name in figures.get(name, ()):
            parts.append(f'<p><img src="{escape(quote(file_name), quote=True)}" '
                         f'alt="{escape(name, quote=True)}: {escape(str(sc["title"]), quote=True)}"></p>')
        parts.append(_checks_table([c for c in checks if c["scenario"] == name]))
    parts.append("</body></html>\n")
    return "\n".join(parts)
