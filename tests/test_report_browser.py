"""The report page in a real browser: headless Chromium renders it offline.

Checks: no console error and no failed load, one table row per dump and one result row per
result, every image decoded (naturalWidth > 0), and a screenshot saved. Skipped (with the
reason) where Chromium is missing, unless VLRC_REQUIRE_BROWSER=1 (CI): then it fails.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from _result_sets import write_set
from vlrc_eval.protocols.report import ReportJob, run

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]

# Injected first in <head> of a copy of the page: records every error and console.error,
# and on load writes what the test checks into <pre id="vlrc-probe"> (read with --dump-dom).
PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  var t = e.target || {};
  window.__errors.push(e.message ? 'error: ' + e.message
                                 : 'failed to load: ' + (t.src || t.href || t.tagName));
}, true);
window.addEventListener('unhandledrejection', function (e) {
  window.__errors.push('unhandled rejection: ' + e.reason);
});
var __consoleError = console.error;
console.error = function () {
  window.__errors.push('console.error: ' + Array.prototype.join.call(arguments, ' '));
  __consoleError.apply(console, arguments);
};
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var probe = document.createElement('pre');
  probe.id = 'vlrc-probe';
  probe.textContent = JSON.stringify({
    errors: window.__errors,
    images: images.length,
    decoded: images.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length,
    table_rows: document.querySelectorAll('#paper-table tbody tr').length,
    result_rows: document.querySelectorAll('#results tbody tr.result-row').length
  });
  document.body.appendChild(probe);
});
</script>"""


NAMES = ("chromium", "chromium-browser")
FALLBACK = Path("/usr/bin/chromium")


def chromium() -> str:
    found = next((shutil.which(n) for n in NAMES if shutil.which(n)), None)
    if found is None and FALLBACK.exists():
        found = str(FALLBACK)
    if found is None:
        reason = ("headless Chromium is not installed (Debian: apt-get install -y chromium); "
                  "the report page was not rendered in a browser")
        if os.environ.get("VLRC_REQUIRE_BROWSER") == "1":
            pytest.fail(f"VLRC_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)
    return found


def browse(binary: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    profile.mkdir(parents=True, exist_ok=True)
    return subprocess.run([binary, *FLAGS, f"--user-data-dir={profile}", *args],
                          capture_output=True, text=True, timeout=120)


def test_without_chromium_skip_says_why_unless_required(monkeypatch, tmp_path):
    import sys

    module = sys.modules[__name__]
    monkeypatch.setattr(module, "NAMES", ("no-such-browser-here",))
    monkeypatch.setattr(module, "FALLBACK", tmp_path / "none")
    monkeypatch.delenv("VLRC_REQUIRE_BROWSER", raising=False)
    with pytest.raises(pytest.skip.Exception, match="apt-get install -y chromium"):
        chromium()
    monkeypatch.setenv("VLRC_REQUIRE_BROWSER", "1")
    with pytest.raises(pytest.fail.Exception, match="VLRC_REQUIRE_BROWSER=1 but headless"):
        chromium()


def load_probe(binary: str, profile: Path, page: Path) -> tuple[dict, str]:
    done = browse(binary, profile, "--virtual-time-budget=10000", "--dump-dom", page.as_uri())
    assert done.returncode == 0, done.stderr[-2000:]
    match = re.search(r'<pre id="vlrc-probe">(.*?)</pre>', done.stdout, re.S)
    assert match, f"the page did not finish loading: {done.stderr[-2000:]}"
    return json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&")), done.stderr


def test_the_probe_sees_a_broken_page(tmp_path):
    """The checks can fail: a broken image and a script error are reported."""
    binary = chromium()
    page = tmp_path / "broken.html"
    page.write_text("<!DOCTYPE html><html><head>" + PROBE + "</head><body>"
                    '<img src="data:image/png;base64,AAAA"><script>undefinedCall();</script>'
                    "</body></html>", encoding="utf-8")
    probe, _ = load_probe(binary, tmp_path / "profile", page)
    assert probe["images"] == 1 and probe["decoded"] == 0
    assert any("failed to load" in e for e in probe["errors"])
    assert any("undefinedCall" in e for e in probe["errors"])


def test_report_renders_in_headless_chromium(tmp_path):
    binary = chromium()
    results = write_set(tmp_path)
    page = tmp_path / "report.html"
    outcome = run(ReportJob(results=(results,), output=page))
    probed = tmp_path / "probed.html"
    html = page.read_text(encoding="utf-8")
    probed.write_text(html.replace("<head>", "<head>\n" + PROBE, 1), encoding="utf-8")
    probe, stderr = load_probe(binary, tmp_path / "profile-1", probed)
    assert probe["errors"] == []
    assert "Uncaught" not in stderr
    assert probe["table_rows"] == outcome.n_rows == 3
    assert probe["result_rows"] == outcome.n_results == 9
    assert probe["images"] == outcome.n_images and probe["decoded"] == probe["images"] > 0
    shot = tmp_path / "report.png"
    done = browse(binary, tmp_path / "profile-2", "--window-size=1280,1600",
                  "--hide-scrollbars", f"--screenshot={shot}", page.as_uri())
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    import cv2

    image = cv2.imread(str(shot))
    assert image is not None and image.shape[:2] == (1600, 1280)
    assert image.std() > 10  # not a blank page
