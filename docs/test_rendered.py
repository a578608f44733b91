"""The built documentation renders in a browser with no network (run by ``make docs``).

Opens the index, an API page and a tutorial in headless Chromium with every host name
unresolvable, so a page that needed a CDN would show it: each page's screenshot must be a
real page (not blank), its DOM must hold the text it is built from, and the tutorial's math
must be typeset by the MathJax shipped in ``_static``. The screenshots are kept beside the site
(``_screenshots/``) for a person to look at.

    python -m pytest docs/test_rendered.py   # after sphinx-build -b html docs build/docs/html
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

SITE = Path(
    os.environ.get(
        "POWERASSIST_DOCS_HTML", Path(__file__).resolve().parents[1] / "build" / "docs" / "html"
    )
).resolve()
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
OFFLINE = ["--host-resolver-rules=MAP * ~NOTFOUND"]  # no host resolves: offline
PAGES = {
    "index": ("index.html", ["powerassist", "Getting started", "API reference"]),
    "api": (
        "api/generated/powerassist.analysis.loops.html",
        ["open_loop", "OpenLoop", "gain_limit"],
    ),
    "tutorial": (
        "tutorials/own_loop.html",
        ["Your own power-assist loop in 15 minutes", "K_max ="],
    ),
}

pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium)"
)


def _chromium(*args: str) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", *OFFLINE, *args]
    # headless Chromium with --virtual-time-budget now and then never exits (seen in the tests'
    # screenshots at load ~5): one more try; a page that cannot render fails both
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    except subprocess.TimeoutExpired:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


@pytest.fixture(scope="module")
def site() -> Path:
    if not (SITE / "index.html").is_file():
        pytest.fail(f"no built site at {SITE}: run make docs (or sphinx-build) first")
    return SITE


@pytest.mark.parametrize("page", PAGES)
def test_page_renders(site, page):
    from PIL import Image

    path, texts = PAGES[page]
    shots = site / "_screenshots"
    shots.mkdir(exist_ok=True)
    png = shots / f"{page}.png"
    png.unlink(missing_ok=True)
    url = (site / path).as_uri()
    shot = _chromium(
        f"--screenshot={png}", "--window-size=1280,1000", "--virtual-time-budget=15000", url
    )
    assert png.is_file(), shot.stderr[-2000:]
    with Image.open(png) as im:
        colours = im.convert("RGB").resize((160, 125)).getcolors(maxcolors=100000)
    assert colours is not None and len(colours) > 20, "the screenshot is (nearly) blank"
    dom = _chromium("--dump-dom", "--virtual-time-budget=15000", url).stdout
    for text in texts:
        assert text in dom, (page, text)
    if page == "tutorial":
        assert dom.count("<mjx-container") >= 5  # math typeset offline by the shipped MathJax
        assert "<img" in dom  # the executed notebook's figures
