"""The animation a run writes, checked in a real browser (headless
Chromium): the link is drawn where it should be, and it moves."""

import json
import re
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from drake_ofnmpc.browser import find_chromium, screenshot
from drake_ofnmpc.cli import main

needs_chromium = pytest.mark.skipif(
    find_chromium() is None,
    reason="headless Chromium not found: install Debian's `chromium` package",
)


def orange(png):
    """Mask of the link's colour (diffuse 1.0, 0.55, 0.0, shaded)."""
    img = mpimg.imread(png)[..., :3]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 0.6) & (g > 0.25) & (g < 0.75) & (b < 0.25) & (r - g > 0.2)


def blue(png):
    img = mpimg.imread(png)[..., :3]
    return (img[..., 2] > 0.55) & (img[..., 0] < 0.3)


def test_run_writes_a_self_contained_animation(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--set", "duration=0.3", "--out", str(out)]) == 0
    html = (out / "animation.html").read_text()
    assert len(html) > 100_000 and "<script" in html
    # self-contained: no script, style or image tag loads from a URL
    assert not re.search(r"<(script|img|iframe)[^>]*\bsrc=[\"']?(https?:)?//", html)
    assert not re.search(r"<link[^>]*\bhref=[\"']?(https?:)?//", html)
    s = json.loads((out / "summary.json").read_text())
    assert 0 < s["animation_wall_s"] < s["run_wall_s"]
    assert (
        main(
            [
                "run",
                "--set",
                "duration=0.05",
                "--no-animation",
                "--out",
                str(tmp_path / "n"),
            ]
        )
        == 0
    )
    assert not (tmp_path / "n" / "animation.html").exists()


@needs_chromium
def test_animation_draws_the_arm_and_moves(tmp_path):
    """Two screenshots of the page at different times: the rotor disc (blue)
    is drawn, the link (orange) is drawn below the rotor's centre (it hangs
    within ±90° of the downward vertical along the whole run), and the two
    frames differ, so a blank or frozen page fails."""
    out = tmp_path / "run"
    assert main(["run", "--set", "duration=2.0", "--out", str(out)]) == 0
    a = orange(screenshot(out / "animation.html", tmp_path / "a.png", 200))
    b = orange(screenshot(out / "animation.html", tmp_path / "b.png", 900))
    disc = blue(tmp_path / "a.png")
    assert disc.sum() > 2000, "the rotor is not drawn"
    cy = np.nonzero(disc)[0].mean()  # image row of the rotor's centre
    for m in (a, b):
        assert m.sum() > 1000, "the link is not drawn"
        rows = np.nonzero(m)[0]
        assert np.median(rows) > cy, "the link is not below the rotor axis"
    moved = np.logical_xor(a, b).sum()
    assert moved > 200, "the link did not move between the two instants"


def green(png):
    """Mask of the second link's colour (diffuse 0.2, 0.7, 0.3, shaded)."""
    img = mpimg.imread(png)[..., :3]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (g > 0.35) & (r < 0.3) & (b < 0.4) & (g - r > 0.15)


@needs_chromium
def test_two_link_animation_draws_both_links_and_moves(tmp_path):
    """The two-link arm's page: link 1 (orange) and link 2 (green) are
    drawn, link 2 hangs below link 1's joint (both links hang within ±90°
    of the downward vertical over the run), and the frames at two instants
    differ."""
    out = tmp_path / "arm"
    assert (
        main(
            [
                "run",
                "--scenario",
                "two_link",
                "--set",
                "duration=1.0",
                # a given level: the subject is the drawing, and this skips
                # the arm's terminal certificate (~10 s)
                "--set",
                "controller.terminal_alpha=0.2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    pa, pb = tmp_path / "a.png", tmp_path / "b.png"
    screenshot(out / "animation.html", pa, 100)
    screenshot(out / "animation.html", pb, 800)
    for png in (pa, pb):
        o, g = orange(png), green(png)
        assert o.sum() > 1000, "link 1 is not drawn"
        assert g.sum() > 1000, "link 2 is not drawn"
        top = np.nonzero(o)[0].min()  # joint 1 is link 1's highest point
        assert np.median(np.nonzero(g)[0]) > top, "link 2 is not below joint 1"
    moved = np.logical_xor(orange(pa), orange(pb)).sum()
    assert moved > 200, "the arm did not move between the two instants"


def test_meshcat_serves_live(tmp_path):
    """`ofnmpc run --meshcat` prints the URL and serves the page while it
    runs (in real time)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "drake_ofnmpc",
            "run",
            "--meshcat",
            "--no-animation",
            "--set",
            "duration=4",
            "--out",
            str(tmp_path / "live"),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = None
    t0 = time.time()
    while url is None and time.time() - t0 < 60:
        line = proc.stderr.readline()
        if "Meshcat at " in line:
            url = line.split("Meshcat at ", 1)[1].strip()
    assert url and url.startswith("http://localhost:")
    page = urllib.request.urlopen(url, timeout=10).read()
    assert b"<html" in page.lower() or b"<!doctype" in page.lower()
    assert proc.poll() is None  # still running: live, not after the fact
    proc.communicate(timeout=120)
    assert proc.returncode == 0


@needs_chromium
def test_animation_shows_the_time_and_which_copy_is_the_estimate(tmp_path):
    """The page's overlay, read from the DOM headless Chromium renders: a
    time readout that Meshcat's animation clock has moved off its initial
    0.00 s and that lies within the run, and, under output feedback only,
    the legend of the true and estimated copies."""
    from drake_ofnmpc.browser import rendered_dom

    of, sf = tmp_path / "of", tmp_path / "sf"
    argv = ["run", "--set", "duration=1.0"]
    assert main([*argv, "--scenario", "output_feedback", "--out", str(of)]) == 0
    assert main([*argv, "--scenario", "state_feedback", "--out", str(sf)]) == 0
    dom = rendered_dom(of / "animation.html", 600)
    m = re.search(r'id="ofnmpc-time">t = (\d+\.\d\d) s<', dom)
    assert m, "no time readout"
    assert 0.0 < float(m.group(1)) <= 1.0 + 0.01  # one frame per δ = 0.01 s
    assert "opaque: true state · translucent: estimate" in dom
    dom_sf = rendered_dom(sf / "animation.html", 600)
    assert 'id="ofnmpc-time"' in dom_sf and "ofnmpc-legend" not in dom_sf


# ------------------------------------------------ a user system's geometry
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "mismatch"


def _chain3_geometry(**kw):
    from drake_ofnmpc.systems.config import GeometryConfig

    base = dict(
        model_file=str(EXAMPLE / "chain3.urdf"),
        positions=[[0, 0, 1, 0, 0], [1, 0, 0, 0, 0]],
    )
    return GeometryConfig(**{**base, **kw})


def test_the_geometry_map_puts_each_state_on_its_joint():
    """q of each copy, read back by MultibodyPlant from the scene's full q,
    is positions · X for the true copy and positions · X̂ for the estimate;
    the estimate is drawn at alpha 0.3, the true copy opaque."""
    from drake_ofnmpc.studies.experiments import shared_meshcat
    from drake_ofnmpc.systems.visualization import AnimationScene

    g = _chain3_geometry()
    scene = AnimationScene(shared_meshcat(), estimate=True, drawing=g)
    X = np.array([0.3, -1.0, 0.7, 2.0, 5.0])
    Xhat = np.array([-0.2, 4.0, 0.1, -3.0, 9.0])
    q = scene.positions(X, Xhat)
    P = np.asarray(g.positions, float)
    plant = scene.plant
    np.testing.assert_array_equal(plant.GetPositionsFromArray(scene.true, q), P @ X)
    np.testing.assert_array_equal(plant.GetPositionsFromArray(scene.est, q), P @ Xhat)
    names = plant.GetPositionNames(scene.true, add_model_instance_prefix=False)
    assert list(names) == ["rotor_joint_q", "pendulum_joint_q"]  # the map's rows
    inspector = scene.scene_graph.model_inspector()
    for inst, alpha in ((scene.true, 1.0), (scene.est, 0.3)):
        for body in plant.GetBodyIndices(inst):
            for gid in plant.GetVisualGeometriesForBody(plant.get_body(body)):
                props = inspector.GetIllustrationProperties(gid)
                assert props.GetProperty("phong", "diffuse").a() == alpha


def test_a_geometry_that_does_not_fit_is_refused_before_the_run(tmp_path):
    from drake_ofnmpc.systems.diagrams import check_buildable
    from drake_ofnmpc.systems.scenario import load_scenario

    y = EXAMPLE / "scenario.yaml"
    sc = load_scenario(str(y))
    assert Path(sc.geometry.model_file) == EXAMPLE / "chain3.urdf"  # the file's folder
    sc.geometry.positions = [[0, 0, 1, 0, 0]]  # the model has two positions
    with pytest.raises(ValueError, match=r"positions has 1 rows: the model .* has 2 "):
        check_buildable(sc)
    for bad, needle in (
        (dict(model_file=str(tmp_path / "none.urdf")), "existing .sdf or .urdf"),
        (dict(model_file=str(y)), "existing .sdf or .urdf"),  # a YAML file
        (dict(positions=[]), "must be a list of rows of 5 numbers"),
        (dict(positions=[[0, 0, 1, 0]]), "must have 5 entries, not 4"),
    ):
        with pytest.raises(ValueError, match=re.escape(needle)):
            _chain3_geometry(**bad).validate(5)
    two = load_scenario("two_link")
    two.geometry = _chain3_geometry()
    with pytest.raises(ValueError, match="plant TwoLink brings its own geometry"):
        two.validate()


def test_a_user_systems_run_writes_its_animation(tmp_path):
    out = tmp_path / "chain3"
    argv = ["run", "--scenario", str(EXAMPLE / "scenario.yaml")]
    assert main([*argv, "--set", "duration=0.5", "--out", str(out)]) == 0
    html = (out / "animation.html").read_text()
    assert len(html) > 100_000 and "opaque: true state" in html  # the legend


@needs_chromium
def test_a_user_systems_animation_draws_its_model_and_moves(tmp_path):
    """chain3's page: the rotor (blue) and the pendulum (orange) are drawn,
    and the pendulum's pixels differ between two instants."""
    out = tmp_path / "chain3"
    argv = ["run", "--scenario", str(EXAMPLE / "scenario.yaml")]
    assert main([*argv, "--set", "duration=2.0", "--out", str(out)]) == 0
    pa, pb = tmp_path / "a.png", tmp_path / "b.png"
    screenshot(out / "animation.html", pa, 100)
    screenshot(out / "animation.html", pb, 1500)
    for png in (pa, pb):
        assert blue(png).sum() > 500, "the rotor is not drawn"
        assert orange(png).sum() > 500, "the pendulum is not drawn"
    moved = np.logical_xor(orange(pa), orange(pb)).sum()
    assert moved > 100, "the pendulum did not move between the two instants"
