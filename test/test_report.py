"""`report` as a person reads it: report.html opened from the disk in headless Chromium (the
Debian package; .ci/run installs it) renders without errors, a figure per charge, every image
decoded; report.md holds the same tables."""

from __future__ import annotations

import base64
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
from matplotlib import image

from ladle_twin_ros.resources import bag_path

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
CHROMIUM = shutil.which("chromium")
# as root, no sandbox; no background traffic (this machine reaches no other host)
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync")


class _Figures(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.figures: list[str] = []
        self.images: list[str] = []
        self.tables = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "figure" and a.get("class") == "charge":
            self.figures.append(str(a.get("id")))
        elif tag == "img":
            self.images.append(str(a.get("src")))
        elif tag == "table":
            self.tables += 1


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    proc = subprocess.run([*CLI, "report", str(bag_path("shift_1")), str(bag_path("charge_1")), "--out", str(out)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    return out


def test_the_html_page_holds_a_figure_per_charge_and_the_tables(report: Path) -> None:
    page = _Figures()
    page.feed((report / "report.html").read_text(encoding="utf-8"))
    names = [f"shift_1_charge_{k}" for k in (1, 2, 3, 4)] + ["charge_1"]
    assert page.figures == names
    assert page.tables == 2  # the set's Tables 3-4, the shift's table
    for src in page.images:  # embedded: the page reads without its folder
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    md = (report / "report.md").read_text()
    assert "## shift_1: 4 charges" in md and all(f"({n}_charge.png)" in md for n in names)
    assert all((report / f"{n}_fig14.png").exists() for n in names)


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not installed (Debian package chromium; .ci/run installs it)")
def test_the_html_report_renders_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    assert CHROMIUM is not None
    url = (report / "report.html").as_uri()
    profile = tmp_path / "profile"
    dom = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--enable-logging=stderr",
                          "--v=0", "--dump-dom", url], capture_output=True, text=True, timeout=120, check=False)
    assert dom.returncode == 0, dom.stderr[-2000:]
    page_errors = [line for line in dom.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line]
    assert not page_errors, page_errors
    rendered = _Figures()
    rendered.feed(dom.stdout)  # the DOM as Chromium built it
    assert len(rendered.figures) == 5 and len(rendered.images) == 5
    shot = tmp_path / "report.png"
    proc = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--window-size=1200,2400",
                           f"--screenshot={shot}", url], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0 and shot.exists(), proc.stderr[-2000:]
    pixels = image.imread(shot)[..., :3]
    ink = (pixels.mean(axis=2) < 0.9).mean()  # tables, axes and curves on white
    assert ink > 0.03, ink
