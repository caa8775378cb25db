"""The report as a colleague opens it: Chromium, offline, headless.

Chromium comes from Debian's package (``make browser``). Without it the test fails, so a
machine that should run it cannot pass silently; outside CI, POTATODEM_SKIP_BROWSER=1 skips it.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from potatodem.report import write_report
from report_fixture import PARTS, SECTIONS, calibration_dir, pngs

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[1]
WIDTH, HEIGHT = 1280, 4000


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe:
        return exe
    if os.environ.get("POTATODEM_SKIP_BROWSER") == "1" and not os.environ.get("CI"):
        pytest.skip("POTATODEM_SKIP_BROWSER=1 and chromium is not installed")
    pytest.fail(
        "chromium is not on PATH: install it with 'make browser' (apt-get install chromium)"
        + ("" if os.environ.get("CI") else ", or set POTATODEM_SKIP_BROWSER=1 to skip this test")
    )


def headless(exe: str, tmp_path: Path, url: str, *args: str) -> subprocess.CompletedProcess:
    """Chromium without network: every host unresolvable and a proxy that does not answer, so
    anything the page needed from outside would be missing."""
    home = tmp_path / "chromium-home"
    home.mkdir(exist_ok=True)
    command = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-extensions",
        "--proxy-server=http://127.0.0.1:9",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--user-data-dir={home / 'profile'}",
        *args,
        url,
    ]
    env = {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config")}
    proc = subprocess.run(command, capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


class Page(HTMLParser):
    """The headings, section ids and images of a dumped DOM."""

    def __init__(self):
        super().__init__()
        self.h2: list[str] = []
        self.ids: list[str] = []
        self.images: list[dict] = []
        self.scripts = 0
        self._in_h2 = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "h2":
            self._in_h2 = True
            self.h2.append("")
        elif tag == "section" and "stage" in (attrs.get("class") or "").split():
            self.ids.append(attrs.get("id"))
        elif tag == "img":
            self.images.append(attrs)
        elif tag == "script":
            self.scripts += 1

    def handle_endtag(self, tag):
        if tag == "h2":
            self._in_h2 = False

    def handle_data(self, data):
        if self._in_h2:
            self.h2[-1] += data


def screenshot(exe: str, tmp_path: Path, url: str, path: Path, height: int = HEIGHT):
    from PIL import Image

    headless(exe, tmp_path, url, f"--screenshot={path}", f"--window-size={WIDTH},{height}")
    assert path.is_file(), f"chromium wrote no screenshot {path}"
    with Image.open(path) as im:
        return im.convert("RGB")


def distinct_colours(image) -> int:
    return len(image.getcolors(maxcolors=1 << 24))


def test_the_report_opens_offline_in_chromium(tmp_path):
    exe = chromium()
    folder = calibration_dir(tmp_path)
    report = write_report(folder)
    url = report.resolve().as_uri()

    page = Page()
    page.feed(headless(exe, tmp_path, url, "--dump-dom").stdout)
    assert [h.strip() for h in page.h2] == PARTS
    assert page.ids == SECTIONS
    assert page.scripts == 0
    assert len(page.images) == len(pngs(folder)) == 8
    for img in page.images:
        assert img["src"].startswith("data:image/png;base64,"), img["src"][:60]
        assert img.get("alt")

    shot = tmp_path / "report-screenshot.png"
    image = screenshot(exe, tmp_path, url, shot)
    assert image.size == (WIDTH, HEIGHT)
    assert distinct_colours(image) > 200, "the screenshot is blank"
    results = REPO / "potatodem-results"
    if results.is_dir():
        shutil.copyfile(shot, results / "report-screenshot.png")


def test_the_embedded_images_decode(tmp_path):
    """The whole page against a copy whose image data is removed: the pictures must add
    thousands of colours, which a broken image icon does not."""
    exe = chromium()
    report = write_report(calibration_dir(tmp_path))
    html = report.read_text(encoding="utf-8")
    broken = report.with_name("broken.html")
    broken.write_text(re.sub(r"base64,[A-Za-z0-9+/=]+", "base64,AAAA", html), encoding="utf-8")
    tall = 20000
    shown = screenshot(exe, tmp_path, report.resolve().as_uri(), tmp_path / "a.png", tall)
    bare = screenshot(exe, tmp_path, broken.resolve().as_uri(), tmp_path / "b.png", tall)
    assert distinct_colours(shown) > 2 * distinct_colours(bare) + 3000
