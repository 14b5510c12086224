"""Render a page in headless Chromium and read back what the page did: whether every image
loaded, and every error it raised or logged.

No extra package: the page is copied with a small probe script inserted first in its
``<head>`` (before the report's Content-Security-Policy, so the probe may run while the report
itself may not script). The probe records image states, script errors, failed resources and
CSP violations into ``<div id="selftest">``; ``--dump-dom`` returns the DOM after the virtual
time budget. Chromium's own console lines (``--enable-logging=stderr``) are read as well.
"""

from __future__ import annotations

import html
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)

PROBE = """<script>
(function () {
  var errs = [];
  window.addEventListener('error', function (e) {
    var t = e.target;
    if (t && t !== window && t.tagName) {
      errs.push('resource failed: <' + t.tagName.toLowerCase() + '> ' +
                String(t.src || t.href || '').slice(0, 80));
    } else {
      errs.push('script error: ' + (e.message || e));
    }
  }, true);
  window.addEventListener('unhandledrejection', function (e) {
    errs.push('unhandled rejection: ' + e.reason);
  });
  document.addEventListener('securitypolicyviolation', function (e) {
    errs.push('CSP violation: ' + e.violatedDirective + ' ' + e.blockedURI);
  });
  var ce = console.error;
  console.error = function () {
    errs.push('console.error: ' + Array.prototype.join.call(arguments, ' '));
    ce.apply(console, arguments);
  };
  function record() {
    var imgs = document.images, ok = 0, bad = [];
    for (var i = 0; i < imgs.length; i++) {
      if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; } else { bad.push(imgs[i].alt); }
    }
    var d = document.getElementById('selftest');
    if (!d) { d = document.createElement('div'); d.id = 'selftest'; document.body.appendChild(d); }
    d.setAttribute('data-state', document.readyState);
    d.setAttribute('data-images', imgs.length);
    d.setAttribute('data-images-ok', ok);
    d.setAttribute('data-bad', bad.join('|'));
    d.setAttribute('data-errors', errs.join('\\n'));
  }
  document.addEventListener('DOMContentLoaded', function () { record(); setInterval(record, 50); });
  window.addEventListener('load', record);
})();
</script>"""

_CONSOLE = re.compile(r":(?:INFO|WARNING|ERROR):CONSOLE[^\]]*\] (.*)$", re.MULTILINE)


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class PageResult:
    state: str  # document.readyState at the dump ("complete" once everything loaded)
    images: int
    images_ok: int
    bad_images: list[str]
    errors: list[str]  # from the probe
    console: list[str]  # Chromium's console lines (every level: a clean page logs none)
    dom: str


def render(page: Path, budget_ms: int = 5000, timeout_s: float = 60.0) -> PageResult:
    exe = chromium()
    assert exe, "no chromium"
    with tempfile.TemporaryDirectory(prefix="sinsnav-chromium-") as tmp:
        probed = Path(tmp) / "page.html"
        text = page.read_text(encoding="utf-8")
        assert "<head>" in text, f"{page} has no <head>"
        probed.write_text(text.replace("<head>", "<head>" + PROBE, 1), encoding="utf-8")
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp}/profile",
            "--enable-logging=stderr",
            "--v=0",
            f"--virtual-time-budget={budget_ms}",
            "--dump-dom",
            probed.as_uri(),
        ]
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout_s, check=False
        )  # a failed run shows in the assertion below
    dom = proc.stdout
    m = re.search(r'<div id="selftest"([^>]*)>', dom)
    assert m, (
        f"the page never ran its probe (chromium exit {proc.returncode}); stderr tail:\n"
        + proc.stderr[-2000:]
    )
    attrs = {k: html.unescape(v) for k, v in re.findall(r'data-([\w-]+)="([^"]*)"', m.group(1))}
    return PageResult(
        state=attrs.get("state", ""),
        images=int(attrs.get("images", 0)),
        images_ok=int(attrs.get("images-ok", 0)),
        bad_images=[b for b in attrs.get("bad", "").split("|") if b],
        errors=[e for e in attrs.get("errors", "").split("\n") if e],
        console=_CONSOLE.findall(proc.stderr),
        dom=dom,
    )


def screenshot(
    page: Path, png: Path, width: int = 1100, height: int = 1400, timeout_s: float = 60.0
) -> None:
    exe = chromium()
    assert exe, "no chromium"
    with tempfile.TemporaryDirectory(prefix="sinsnav-chromium-") as tmp:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp}/profile",
            "--hide-scrollbars",
            f"--window-size={width},{height}",
            "--virtual-time-budget=3000",
            f"--screenshot={png}",
            page.resolve().as_uri(),
        ]
        subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=True)
