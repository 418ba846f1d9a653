"""The report looked at as a person would: rendered by headless Chromium, the screenshot is not blank and its
figures loaded (the page paints far more than the same page with every figure blanked out)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").is_file() else None)
pytestmark = [pytest.mark.browser, pytest.mark.skipif(CHROMIUM is None, reason="no chromium installed")]
WIDTH, HEIGHT = 1200, 2000


def screenshot(page: Path, out: Path) -> np.ndarray:
    """Grey levels (0-255) of the page as Chromium draws it in a WIDTH x HEIGHT window."""
    assert CHROMIUM is not None
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={out.parent / (out.stem + '-profile')}", f"--screenshot={out}",
           f"--window-size={WIDTH},{HEIGHT}", page.resolve().as_uri()]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    return grey_levels(out)


def grey_levels(png: Path) -> np.ndarray:
    """A PNG as grey levels 0-255 (matplotlib reads PNGs as floats in [0, 1])."""
    return mpimg.imread(png)[..., :3].mean(axis=-1) * 255


def inked(grey: np.ndarray) -> float:
    """Share of pixels that are not (near) white."""
    return float((grey < 235).mean())


def test_the_report_renders_with_its_figures(finished_run: Path, tmp_path: Path) -> None:
    report = tmp_path / "report"
    shutil.copytree(finished_run / "report", report)
    # the same page with every figure replaced by a white PNG of its size: the layout is identical, so whatever
    # differs between the two screenshots is what the figures themselves paint
    blank = tmp_path / "blank"
    shutil.copytree(report, blank)
    pngs = sorted(blank.glob("*.png"))
    assert pngs
    for png in pngs:
        height, width = mpimg.imread(png).shape[:2]
        mpimg.imsave(png, np.ones((height, width, 3)))

    shot = screenshot(report / "index.html", tmp_path / "page.png")
    bare = screenshot(blank / "index.html", tmp_path / "bare.png")
    assert shot.shape == (HEIGHT, WIDTH)
    assert inked(bare) > 0.01, "the page shows its text and tables"
    assert inked(shot) > inked(bare) + 0.05, (inked(shot), inked(bare))
    differs = np.abs(shot.astype(int) - bare.astype(int)) > 40
    assert differs.mean() > 0.05, "the figures drew into the page"
    rows = np.flatnonzero(differs.any(axis=1))
    assert rows.size > HEIGHT // 4, "more than one figure is visible in the window"
