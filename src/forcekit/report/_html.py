"""The reproduction report as one self-contained HTML page.

The page needs no network: its style is inline and its figures are the PNG
files beside it, referenced by relative paths.  Every piece of text is escaped.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape
from typing import Any
from urllib.parse import quote

from ._check_text import TALLY_LABELS, breakdown, natural_form, status_label, tally, verdict

__all__ = ["render_index"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 62rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.25rem; margin-top: 2.5rem; border-bottom: 1px solid #ccc; }
.summary { font-size: 1.1rem; padding: .6rem .9rem; border-radius: .3rem; }
.ok { background: #e6f4e6; } .bad { background: #fbe4e4; } .warn { background: #fdf3d7; }
.summary p, .summary ul { margin: .3rem 0; }
table { border-collapse: collapse; margin: 1rem 0; font-size: .92rem; }
th, td { border: 1px solid #ccc; padding: .3rem .6rem; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.pass { color: #176317; font-weight: 600; } td.fail { color: #a31515; font-weight: 600; }
td.nrep { color: #8a5a00; font-weight: 600; } td.skip { color: #555; font-weight: 600; }
.why { color: #333; } .toc ol { columns: 2; } .top { font-size: .85rem; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
.source { color: #555; font-style: italic; }
.notes { background: #f6f6f0; border-left: 3px solid #bbb; padding: .4rem .8rem; }
"""


_OUTCOME_CLASS = {"pass": ("pass", "pass"), "fail": ("fail", "FAIL"),
                  "not reproduced": ("nrep", "not reproduced"), "skipped": ("skip", "skipped")}


def _outcome(c: Mapping[str, Any]) -> str:
    """The outcome of a record; records of an older results.json have only ``passed``."""
    return str(c.get("outcome", "pass" if c.get("passed") else "fail"))


def _basis(c: Mapping[str, Any]) -> str:
    parts = []
    if c.get("source"):
        parts.append(f"<span class=source>{escape(str(c['source']))}</span>")
    if c.get("assumption"):
        parts.append(f"<span class=why>Assumption: {escape(str(c['assumption']))}</span>")
    if c.get("reason"):
        label = {"not-reproduced": "Not reproduced", "skipped": "Skipped",
                 "consistency": "Internal consistency"}.get(str(c.get("status")), "Reason")
        parts.append(f"<span class=why>{label}: {escape(str(c['reason']))}</span>")
    return "<br>".join(parts) or "&ndash;"


def _checks_table(checks: Sequence[Mapping[str, Any]]) -> str:
    if not checks:
        return "<p>This scenario has no checks.</p>"
    rows = []
    for c in checks:
        css, word = _OUTCOME_CLASS.get(_outcome(c), ("fail", _outcome(c)))
        text = c.get("text") or natural_form(c)
        rows.append(
            "<tr>"
            f"<td>{escape(str(c['id']))}</td><td>{escape(str(c.get('run', '')))}</td>"
            f"<td>{_natural(str(text))}</td>"
            f"<td>{escape(status_label(str(c.get('status', 'reproduced'))))}</td>"
            f"<td class={css}>{escape(word)}</td>"
            f"<td>{_basis(c)}</td>"
            "</tr>"
        )
    head = ("<tr><th>check</th><th>run</th><th>reproduced value and what it is held to</th>"
            "<th>class</th><th>result</th><th>source, assumption or reason</th></tr>")
    return f"<table>\n<thead>{head}</thead>\n<tbody>\n" + "\n".join(rows) + "\n</tbody>\n</table>"


def _natural(text: str) -> str:
    """The natural form with its comparison signs typeset."""
    return escape(text).replace("&lt;=", "&le;").replace("&gt;=", "&ge;").replace("+-", "&plusmn;")


def _banner(checks: Sequence[Mapping[str, Any]], n_scenarios: int) -> str:
    counts = tally(checks)
    kind, headline = verdict(counts)
    css = {"ok": "ok", "declared": "warn", "skipped": "warn", "fail": "bad"}[kind]
    items = "".join(f"<li>{counts[k]} {escape(label)}</li>" for k, label in TALLY_LABELS.items())
    skipped = [c for c in checks if c.get("status") == "skipped"]
    extra = ""
    if skipped:
        reasons = dict.fromkeys(str(c.get("reason", "")) for c in skipped)
        extra = ("<p>Skipped: " + "; ".join(
            f"{escape(str(c['scenario']))}: {escape(str(c['id']))}" for c in skipped) + ".</p>"
            + "".join(f"<p>{escape(r)}</p>" for r in reasons if r))
    return (f'<div class="summary {css}"><p><b>{escape(headline)}</b>, over {n_scenarios} '
            f"scenarios.</p><ul>{items}</ul>{extra}</div>")


def _contents(document: Mapping[str, Any], checks: Sequence[Mapping[str, Any]]) -> str:
    rows = []
    for sc in document["scenarios"]:
        name = str(sc["name"])
        own = [c for c in checks if c["scenario"] == name]
        counts = tally(own)
        summary = breakdown(counts, always_failed=False) if own else "no checks"
        rows.append(f'<li><a href="#{escape(name, quote=True)}">{escape(name)}</a>: '
                    f"{escape(str(sc['title']))} <span class=source>({escape(summary)})</span></li>")
    return '<nav class=toc><h2 id="contents">Contents</h2><ol>' + "".join(rows) + "</ol></nav>"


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
    checks = [{**c, "outcome": _outcome(c), "status": c.get("status", "reproduced")}
              for c in document["checks"]]
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>forcekit: reproduction of Henriksson 2000</title>",
        f"<style>{_STYLE}</style></head><body>",
        "<h1>Reproduction of <i>Observer-based Impedance Control in Robotics</i></h1>",
        _banner(checks, len(document["scenarios"])),
        "<p>Each scenario below re-runs a case study of D. Henriksson, <i>Observer-based "
        "Impedance Control in Robotics</i>, MSc thesis, Dept. of Automatic Control, Lund "
        "Institute of Technology, 2000, by simulation with forcekit, and compares the "
        "reproduced numbers with the thesis' own.</p>",
        f"<p class=source>forcekit {escape(str(document['forcekit_version']))}, generated "
        f"{escape(str(document['generated']))}.</p>",
        "<p>Each check is one of: <i>reproduced</i> (the thesis' number or claim as it stands), "
        "<i>reproduced under a stated assumption</i>, <i>internal consistency</i> (forcekit "
        "against its own model or a second computation; the thesis prints no such number) or "
        "<i>not reproduced</i> (declared, with the reason; its comparison is expected to fail "
        "and it is not counted as a pass); a check without its data is <i>skipped</i>.</p>",
        _contents(document, checks),
    ]
    for sc in document["scenarios"]:
        name = str(sc["name"])
        parts.append(f'<h2 id="{escape(name, quote=True)}">{escape(name)}: {escape(str(sc["title"]))}</h2>')
        if sc.get("source"):
            parts.append(f"<p class=source>Source: {escape(str(sc['source']))}</p>")
        if sc.get("notes"):
            parts.append(f"<p class=notes>{escape(str(sc['notes']))}</p>")
        for file_name in figures.get(name, ()):
            parts.append(f'<p><img src="{escape(quote(file_name), quote=True)}" '
                         f'alt="{escape(name, quote=True)}: {escape(str(sc["title"]), quote=True)}"></p>')
        parts.append(_checks_table([c for c in checks if c["scenario"] == name]))
        parts.append('<p class=top><a href="#contents">Contents</a></p>')
    parts.append("</body></html>\n")
    return "\n".join(parts)
