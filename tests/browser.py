"""Headless Chromium for the report tests: render a page, read what its scripts did, take a screenshot."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no Chromium on this machine (.ci/run installs Debian's chromium; `apt-get install chromium`)")


def render(page: Path, screenshot: Path | None = None, height: int = 3800) -> tuple[int, list[str]]:
    """(the number of traces with data the page reports once its plots have drawn, the console lines the page
    logged, failed loads included); with ``screenshot``, also a PNG of the page at 1280 px wide. The browser has
    no network: every request goes to a closed port."""
    exe = browser()
    # every network request goes to a closed port: a page that needs the network logs a failed load
    common = [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--virtual-time-budget=20000",
              "--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=<-loopback>"]
    run = subprocess.run(common + ["--enable-logging=stderr", "--v=0", "--dump-dom", page.resolve().as_uri()],
                         capture_output=True, text=True, timeout=120)
    ready = re.search(r'data-plots-ready="(\d+)"', run.stdout)
    console = [line for line in run.stderr.splitlines() if "CONSOLE" in line]
    if screenshot is not None:
        subprocess.run(common + [f"--window-size=1280,{height}", f"--screenshot={screenshot.resolve()}",
                                 page.resolve().as_uri()], capture_output=True, timeout=120, check=True)
    return (int(ready.group(1)) if ready else -1), console
