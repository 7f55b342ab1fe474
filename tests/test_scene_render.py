"""scene.html rendered by headless Chromium shows the robots; an empty scene does not.

Chromium renders WebGL without a GPU through SwiftShader (``--use-angle=swiftshader``
with ``--enable-unsafe-swiftshader``); the host resolver maps every name to
nothing, so a page that needed the network would fail to render.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from test_scene import short_copy

from nhpbc.cli import main
from nhpbc.viz.meshcat_ import PALETTE
from nhpbc.viz.scene import SceneRecording, draw_scene

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (apt-get install -y chromium)"
)


def screenshot(page, folder):
    """Render ``page`` at 800 x 600 and return the pixels [600, 800, 3]."""
    from PIL import Image

    png = folder / "shot.png"
    command = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--user-data-dir={folder / 'profile'}",
        f"--screenshot={png}",
        "--window-size=800,600",
        "--virtual-time-budget=1500",
        page.resolve().as_uri(),
    ]
    _run_chromium(command, png)
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def _run_chromium(command, png, attempts=3, timeout=60):
    """Run headless Chromium until it has written ``png``.

    Headless Chromium now and then writes its screenshot and then does not
    exit (seen once in CI: a 120 s timeout). A written screenshot counts; a
    hung run without one is killed, with its whole process group, and retried.
    """
    import os
    import signal

    for attempt in range(attempts):
        png.unlink(missing_ok=True)
        process = subprocess.Popen(
            command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
        )
        try:
            _, stderr = process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            if png.exists() and png.stat().st_size > 0:
                return
            continue
        if process.returncode == 0 and png.exists():
            return
        if attempt == attempts - 1:
            raise AssertionError(f"chromium failed ({process.returncode}): {stderr[-2000:]!r}")
    raise AssertionError(f"chromium wrote no screenshot in {attempts} attempts of {timeout} s")


def robot_pixels(pixels, color):
    """Pixels of the central region whose hue is that of ``color`` (any shading)."""
    center = pixels[60:540, 80:720]  # the camera looks at the scene's centre
    target = np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255], dtype=float)
    target_direction = target - target.mean()
    offsets = center - center.mean(axis=2, keepdims=True)
    chroma = np.linalg.norm(offsets, axis=2)
    cosine = (offsets @ target_direction) / (chroma * np.linalg.norm(target_direction) + 1e-9)
    return int(np.count_nonzero((chroma > 40) & (cosine > 0.97)))


def looks_like_the_robots(pixels):
    """Not blank, and the orange and green robots (agents 2 and 3) are both visible."""
    if np.ptp(pixels) < 30:
        return False
    return all(robot_pixels(pixels, PALETTE[i]) > 150 for i in (1, 2))


@pytest.fixture(scope="module")
def formation_page(tmp_path_factory):
    folder = tmp_path_factory.mktemp("formation")
    path = short_copy("ddr_formation.yaml", folder, 1.0)
    out = folder / "out"
    assert main(["run", str(path), "-o", str(out), "--quiet", "--no-figures"]) in (0, 1)
    return out / "scene.html"


def test_scene_shows_the_robots(formation_page, tmp_path):
    pixels = screenshot(formation_page, tmp_path)
    assert looks_like_the_robots(pixels)


def test_empty_scene_fails_the_same_check(tmp_path):
    recording = SceneRecording()
    draw_scene(recording.visualizer(), [], np.linspace(0.0, 1.0, 11), {})
    page = tmp_path / "empty.html"
    page.write_text(recording.static_html(), encoding="utf-8")
    pixels = screenshot(page, tmp_path)
    assert np.ptp(pixels) >= 30  # it rendered (the background and grid) ...
    assert not looks_like_the_robots(pixels)  # ... but there are no robots
