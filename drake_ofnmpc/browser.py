"""Renders a page (e.g. a run's animation.html) in headless Chromium and
saves a screenshot: how the tests check that the animation is drawn, and
how the README's screenshot is made (`python -m drake_ofnmpc.browser
PAGE.html OUT.png [MS]`). Chromium is Debian's `chromium` package; nothing
here needs the network (the page is self-contained and opened from disk)."""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "chrome")

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",  # WebGL in software: no GPU needed
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
)


def find_chromium() -> str | None:
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(page, png, virtual_time_ms: int = 1000, size=(800, 600), timeout=120):
    """Loads `page` from disk and saves a PNG after `virtual_time_ms` of the
    page's (virtual) time — the animation plays from load, so two budgets
    show two instants of it. Raises RuntimeError if Chromium is missing or
    fails."""
    exe = find_chromium()
    if exe is None:
        raise RuntimeError(
            "headless Chromium not found: install Debian's `chromium` package"
        )
    png = Path(png).resolve()
    with tempfile.TemporaryDirectory() as profile:
        p = subprocess.run(
            [
                exe,
                *FLAGS,
                f"--user-data-dir={profile}",
                f"--window-size={size[0]},{size[1]}",
                f"--virtual-time-budget={int(virtual_time_ms)}",
                f"--screenshot={png}",
                Path(page).resolve().as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=timeout,
            env={**os.environ, "HOME": profile},
        )
    if p.returncode != 0 or not png.exists():
        raise RuntimeError(f"chromium failed ({p.returncode}): {p.stderr[-300:]}")
    return png


def rendered_dom(page, virtual_time_ms: int = 1000, timeout=120) -> str:
    """The page's DOM after `virtual_time_ms` of its (virtual) time, as
    headless Chromium serialises it (what the page's scripts have written
    by then). Raises RuntimeError if Chromium is missing or fails."""
    exe = find_chromium()
    if exe is None:
        raise RuntimeError(
            "headless Chromium not found: install Debian's `chromium` package"
        )
    with tempfile.TemporaryDirectory() as profile:
        p = subprocess.run(
            [
                exe,
                *FLAGS,
                f"--user-data-dir={profile}",
                f"--virtual-time-budget={int(virtual_time_ms)}",
                "--dump-dom",
                Path(page).resolve().as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=timeout,
            env={**os.environ, "HOME": profile},
        )
    if p.returncode != 0 or not p.stdout:
        raise RuntimeError(f"chromium failed ({p.returncode}): {p.stderr[-300:]}")
    return p.stdout


if __name__ == "__main__":
    page, out = sys.argv[1], sys.argv[2]
    ms = int(sys.argv[3]) if len(sys.argv) > 3 else 1000
    print(screenshot(page, out, ms))
