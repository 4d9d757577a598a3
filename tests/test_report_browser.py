"""report.html drawn by headless Chromium (skipped where Chromium is not installed)."""

import shutil
import subprocess
import sys

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars"]


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not installed")
def test_report_html_draws_its_figures(tmp_path):
    from PIL import Image

    out = tmp_path / "plan"
    p = subprocess.run([sys.executable, "-m", "hybrid_planner", "plan", "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    shot = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                    "--window-size=1280,6000", f"--screenshot={shot}",
                    (out / "report.html").as_uri()], capture_output=True, timeout=120)
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    # The refined track is drawn in #d62728 and the threat discs in #fdd / #fec: both must be
    # on the page, so the inline SVG figures were rendered (offline, nothing fetched).
    red = (np.abs(img - [214, 39, 40]).sum(axis=2) < 60).sum()
    disc = (np.abs(img - [255, 221, 221]).sum(axis=2) < 12).sum()
    assert red > 500, red
    assert disc > 5000, disc
    dom = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile2'}", "--dump-dom",
                          (out / "report.html").as_uri()], capture_output=True, text=True, timeout=120)
    assert dom.stdout.count("<svg") >= 5


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not installed")
def test_the_3d_reports_waypoint_hover_shows_amsl_and_agl(tmp_path):
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "plan"
    p = subprocess.run([sys.executable, "-m", "hybrid_planner", "plan",
                        str(root / "scenarios" / "jacksboro.toml"), "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    dom = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom",
                          (out / "report.html").as_uri()], capture_output=True, text=True, timeout=120)
    # What the browser shows on hovering a waypoint of the map: its SVG title.
    tips = re.findall(r'<g id="wp-(\d+)" class="wp"><title>([^<]*)</title>', dom.stdout)
    assert len(tips) >= 20
    for _, text in tips:
        assert re.search(r"-?\d+\.\d m AMSL, -?\d+\.\d m AGL", text), text
