"""The HTML report is self-contained and its images render.

Everywhere: every embedded image is a PNG that decodes (PIL) and is not blank; no external resource.
Where /usr/bin/chromium exists: headless Chromium opens the report, and the screenshot shows content.
"""
import base64
import io
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from flightwind_ros.analysis import report
from analysis_helpers import full_analysis

CHROMIUM = "/usr/bin/chromium"


@pytest.fixture(scope="module")
def html_report():
    return full_analysis()[1] / "report.html"


def _images(html: str):
    return re.findall(r'<img alt="([^"]*)" src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)


def test_every_embedded_image_decodes_and_has_content(html_report):
    html = html_report.read_text()
    imgs = _images(html)
    assert len(imgs) >= 10
    assert len(imgs) == html.count("<img")
    for alt, b64 in imgs:
        im = Image.open(io.BytesIO(base64.b64decode(b64)))
        im.load()
        assert im.format == "PNG"
        assert im.width >= 600 and im.height >= 200, alt
        a = np.asarray(im.convert("L"), dtype=float)
        # not blank: several distinct grey levels, and some dark ink (axes, text, lines) on the page
        assert a.std() > 5.0, alt
        assert (a < 128).mean() > 0.005, alt
        assert len(np.unique(a)) > 16, alt


def test_report_is_self_contained(html_report):
    html = html_report.read_text()
    assert not re.search(r'(src|href)="(?!data:)', html)  # no external file or URL
    assert "<script" not in html
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")


def test_table_and_flatten_helpers():
    rows = report.flatten_metrics({"a": {"b": 1.5, "_hidden": 2, "c": [1, 2]}, "d": "x", "e": np.arange(100).tolist()})
    assert ("a.b", 1.5) in rows and ("d", "x") in rows
    assert all(not k.startswith("a._") and k != "e" for k, _ in rows)
    t = report.table([("x", float("nan"), 3)], ["k", "v", "n"])
    assert "–" in t and '<td class="num">3</td>' in t


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="chromium not installed (apt-get install chromium)")
def test_headless_chromium_renders_the_report(html_report, tmp_path):
    shot = tmp_path / "shot.png"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--hide-scrollbars", "--window-size=1100,3000",
           f"--screenshot={shot}", html_report.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert shot.is_file()
    im = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert im.shape[0] == 3000 and im.shape[1] == 1100
    # the page shows text, tables and figures: plenty of non-white pixels, matplotlib's C0 blue among them
    nonwhite = (im.sum(axis=2) < 700).mean()
    assert nonwhite > 0.03
    blue = (np.abs(im[..., 0] - 31) < 25) & (np.abs(im[..., 1] - 119) < 25) & (np.abs(im[..., 2] - 180) < 25)
    assert blue.sum() > 200  # plotted lines of the embedded figures are on screen
    # in the browser, every image has decoded to its natural size (a broken image has naturalWidth 0):
    # a copy of the report with a load-time probe, read back with --dump-dom
    probe = tmp_path / "probe.html"
    probe.write_text(html_report.read_text().replace(
        "</body>", "<script>addEventListener('load',()=>{const i=[...document.images];"
                   "document.body.dataset.n=i.length;"
                   "document.body.dataset.broken=i.filter(x=>!(x.complete&&x.naturalWidth>0)).length;});"
                   "</script></body>"))
    dom_cmd = [c for c in cmd if not c.startswith("--screenshot") and not c.startswith("file:")]
    dom = subprocess.run(dom_cmd + ["--virtual-time-budget=5000", "--dump-dom", probe.as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    n = int(re.search(r'data-n="(\d+)"', dom.stdout).group(1))
    broken = int(re.search(r'data-broken="(\d+)"', dom.stdout).group(1))
    assert n == len(_images(html_report.read_text())) and broken == 0
