"""Headless Chromium for the tests that look at HTML pages (the report, Meshcat replays)."""

import os
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
    "--disable-quic",
    "--hide-scrollbars",
]


@pytest.fixture(scope="session")
def screenshot():
    """``screenshot(page, png, width, height, *flags) -> RGB array`` of a page in Chromium.

    Skips where Chromium is not installed, and fails in CI, whose set-up (the Makefile)
    installs it.
    """
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing in CI: the Makefile's setup installs it")
        pytest.skip("chromium is not installed (apt-get install chromium)")

    def take(page, png, width: int, height: int, *flags) -> np.ndarray:
        from PIL import Image

        # Headless Chromium with --virtual-time-budget on a page that animates (a Meshcat
        # replay) now and then never exits: seen once in 120 s at load ~5, where the same call
        # takes 2-8 s. That is the browser's scheduler, not the page: one more try with a fresh
        # profile; a page that really cannot draw fails both.
        for attempt in range(2):
            profile = tempfile.mkdtemp(prefix="powerassist_chromium_")  # fresh, unshared
            try:
                _run_chromium(exe, profile, png, width, height, page, flags)
                break
            except subprocess.TimeoutExpired:
                if attempt:
                    raise
            finally:
                shutil.rmtree(profile, ignore_errors=True)
        return np.asarray(Image.open(png).convert("RGB"), dtype=float)

    return take


def _run_chromium(exe, profile, png, width, height, page, flags):
    subprocess.run(
        [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            *flags,
            f"--window-size={width},{height}",
            f"--screenshot={png}",
            page.as_uri(),
        ],
        capture_output=True,
        timeout=90,
        check=True,
    )
