"""The report as one self-contained HTML page: inline CSS, PNG figures as base64 data URIs, no
script and no external resource (its Content-Security-Policy forbids both, so a browser would
refuse anything else and say so)."""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from typing import Any

from .checks import Check
from .figures import Figure

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;
max-width:1020px;padding:16px 20px 40px;color:#1b1b1b;line-height:1.4}
h1{font-size:1.5em;margin:0.2em 0}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid
#ddd;padding-bottom:3px}
.meta{color:#555;font-size:0.9em}
table{border-collapse:collapse;width:100%;font-size:0.9em}
td,th{border-bottom:1px solid #e4e4e4;padding:4px 6px;text-align:left;vertical-align:top}
th{background:#f4f4f4}
.badge{display:inline-block;min-width:3.2em;text-align:center;border-radius:3px;
padding:1px 6px;font-weight:600;font-size:0.85em;color:#fff}
.pass{background:#2e7d32}.warn{background:#e69500}.fail{background:#c62828}
.na{background:#9e9e9e}
.overall{font-size:1.1em;margin:0.6em 0}
.crit{color:#666;font-size:0.85em}
figure{margin:1.4em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:0.9em;color:#333;margin-top:4px}
ul.notes li{font-size:0.9em}
code{font-size:0.9em}
"""


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _badge(status: str) -> str:
    cls = "na" if status == "n/a" else status
    return f'<span class="badge {cls}">{_e(status.upper())}</span>'


def _checks_table(checks: Sequence[Check]) -> str:
    rows = []
    for c in checks:
        rows.append(
            f'<tr id="check-{_e(c.key)}" data-status="{_e(c.status)}"><td>{_badge(c.status)}'
            f'</td><td><b>{_e(c.title)}</b><br><span class="crit">{_e(c.criterion)}</span>'
            f"</td><td>{_e(c.value)}</td><td>"
            + (f'<b class="reason">fails: {_e(c.reason)}</b><br>' if c.reason else "")
            + f"{_e(c.detail)}</td></tr>"
        )
    return (
        "<table><thead><tr><th>verdict</th><th>check</th><th>measured</th>"
        "<th>meaning</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>"
    )


def _numbers_table(numbers: Sequence[tuple[str, str]]) -> str:
    return (
        "<table><tbody>"
        + "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in numbers)
        + "</tbody></table>"
    )


def _figure(f: Figure) -> str:
    data = base64.b64encode(f.png).decode("ascii")
    return (
        f'<figure id="fig-{_e(f.key)}"><img src="data:image/png;base64,{data}" '
        f'width="{f.width}" height="{f.height}" alt="{_e(f.title)}">'
        f"<figcaption><b>{_e(f.title)}.</b> {_e(f.caption)}</figcaption></figure>"
    )


def render(
    *,
    name: str,
    meta: Sequence[tuple[str, str]],
    overall: str,
    checks: Sequence[Check],
    numbers: Sequence[tuple[str, str]],
    figures: Sequence[Figure],
    skipped: Sequence[tuple[str, str]],
    notes: Sequence[str],
) -> str:
    """The page. ``meta``/``numbers``: (label, value) rows; ``skipped``: (figure, reason)."""
    toc = " · ".join(f'<a href="#fig-{_e(f.key)}">{_e(f.title)}</a>' for f in figures)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{_e(CSP)}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>sinsnav report: {_e(name)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>sinsnav report: {_e(name)}</h1>",
        '<div class="meta">' + "<br>".join(f"{_e(k)}: {_e(v)}" for k, v in meta) + "</div>",
        (
            f'<p class="overall" id="overall" data-status="{_e(overall)}">Overall verdict: '
            f"{_badge(overall)} (the worst of the checks below)</p>"
        ),
        '<h2 id="verdicts">Verdicts</h2>',
        _checks_table(checks),
        '<h2 id="numbers">Key numbers</h2>',
        _numbers_table(numbers),
        '<h2 id="figures">Figures</h2>',
        f'<p class="meta">{toc}</p>',
        *(_figure(f) for f in figures),
    ]
    if skipped:
        parts.append('<h2 id="skipped">Figures not drawn</h2><ul class="notes">')
        parts += [f"<li><b>{_e(k)}</b>: {_e(why)}</li>" for k, why in skipped]
        parts.append("</ul>")
    if notes:
        parts.append('<h2 id="notes">Notes</h2><ul class="notes">')
        parts += [f"<li>{_e(n)}</li>" for n in notes]
        parts.append("</ul>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
