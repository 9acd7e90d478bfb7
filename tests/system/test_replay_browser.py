"""A run's replay.html in a real browser: headless Chromium, offline, driven by Playwright.

One short run (Short, the disc starting 3 cm in front of its first waypoint,
3.6 s: first contact at about 2.7 s) writes its replay; the page is opened
from disk with every request outside the page blocked and recorded, and
checked: it loads without the network, its animation lasts the run's
simulated time, it opens on the camera aimed at the disc and the wall
(grinding.diagrams.meshcat_view.CameraPose), and at the contact time the disc
is drawn where the wall's face is (its pixels, found by hiding it and
comparing two screenshots) and the contact force arrow is drawn (seen
through the spindle). Debian's
``chromium`` (``sudo apt-get install -y chromium``) and Playwright for Python (the
``test`` extra) are needed; without either the tests are skipped, saying which.
"""

import importlib.util
import io
import os
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

from grinding.config import LoadScenario
from grinding.diagrams.meshcat_view import CameraPose
from grinding.evaluation.run import RunScenario
from grinding.model.cell_model import WallFacePose

CHROMIUM = Path(os.environ.get("GRINDING_CHROMIUM", "/usr/bin/chromium"))
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
WIDTH, HEIGHT = 1280, 960
DISC = "drake/illustration/tool/tool/tool/disc_visual"
CONTACT_FORCES = "drake/contact_forces/hydroelastic"
START_M = 0.03  # the disc's start in front of the wall


def _SkipReason() -> str | None:
    if importlib.util.find_spec("playwright") is None:
        return "Playwright for Python is not installed (pip install -e '.[test]')"
    if not CHROMIUM.is_file():
        return f"no Chromium at {CHROMIUM}: sudo apt-get install -y chromium"
    return None


pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(_SkipReason() is not None, reason=str(_SkipReason()))]

# The page's helpers: the scene node at a path, the animation at a time, the
# projection of Drake world points (z up) to pixels, two frames rendered.
HELPERS = """
window.grindingTest = {
  node(path) {
    let node = viewer.scene_tree;
    for (const name of path.split('/')) { node = node.children[name]; if (!node) return null; }
    return node;
  },
  async frames() {
    viewer.set_dirty();
    await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
  },
  async show(t, hidden) {
    viewer.animator.pause();
    viewer.animator.seek(t);
    for (const [path, visible] of Object.entries(hidden)) {
      this.node(path).object.visible = visible;
    }
    await this.frames();
  },
  project(points) {
    viewer.scene.updateMatrixWorld(true);
    viewer.camera.updateMatrixWorld(true);
    const c = viewer.renderer.domElement;
    return points.map(p => {
      const v = viewer.scene.localToWorld(new MeshCat.THREE.Vector3(...p));
      v.project(viewer.camera);
      return [(v.x + 1) / 2 * c.clientWidth, (1 - v.y) / 2 * c.clientHeight];
    });
  },
  worldPosition(path) {  // in Drake's world frame (z up)
    viewer.scene.updateMatrixWorld(true);
    const v = this.node(path).object.getWorldPosition(new MeshCat.THREE.Vector3());
    return viewer.scene.worldToLocal(v).toArray();
  },
};
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    s = LoadScenario(name="Short",
                     overrides=["camera.enabled=false", f"task.start_distance_m={START_M}"])
    out = tmp_path_factory.mktemp("replay")
    metrics, log = RunScenario(s, out_dir=out, figures=False, progress=False, duration_s=3.6)
    # The contact is in the replay, with time to draw it (about 2.7 s).
    assert 1.0 < metrics["first_contact_time_s"] < 3.6 - 0.3
    return s, metrics, log, out / "replay.html"


@pytest.fixture(scope="module")
def browser_page(run):
    from playwright.sync_api import sync_playwright

    requests, blocked, sockets = [], [], []

    def route(r):
        if urlparse(r.request.url).scheme in ("file", "data", "blob"):
            r.continue_()
        else:
            blocked.append(r.request.url)
            r.abort()

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        context = browser.new_context(viewport={"width": WIDTH, "height": HEIGHT},
                                      offline=True)
        page = context.new_page()
        page.route("**/*", route)
        page.on("request", lambda r: requests.append(r.url))
        page.on("websocket", lambda ws: sockets.append(ws.url))
        page.goto(run[3].as_uri())
        page.wait_for_function("() => window.viewer && viewer.animator.duration > 0",
                               timeout=60_000)
        page.evaluate(HELPERS)
        yield page, requests, blocked, sockets
        browser.close()


def _Screenshot(page) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)


def _Pixels(page, t: float, path: str) -> np.ndarray:
    """(N, 2) pixel (x, y) where the object at ``path`` is drawn at time ``t``."""
    page.evaluate("([t, path]) => grindingTest.show(t, {[path]: true})", [t, path])
    shown = _Screenshot(page)
    page.evaluate("([t, path]) => grindingTest.show(t, {[path]: false})", [t, path])
    hidden = _Screenshot(page)
    page.evaluate("([t, path]) => grindingTest.show(t, {[path]: true})", [t, path])
    ys, xs = np.nonzero(np.abs(shown - hidden).max(axis=2) > 30)
    return np.column_stack([xs, ys])


def test_the_replay_loads_offline_and_lasts_the_run(run, browser_page):
    _, metrics, _, _ = run
    page, requests, blocked, sockets = browser_page
    assert blocked == [] and sockets == []
    assert {urlparse(u).scheme for u in requests} <= {"file", "data", "blob"}, requests
    duration = page.evaluate("() => viewer.animator.duration")
    # Recorded at 64 frames per second: the last frame within one of the run's end.
    assert abs(duration - metrics["sim_time_s"]) <= 1.0 / 64 + 1e-9, duration


def test_the_replay_opens_on_the_disc_and_the_wall(run, browser_page):
    s = run[0]
    page = browser_page[0]
    camera, target = CameraPose(s)
    # Meshcat's y-up world: (x, z, -y) of Drake's z-up one.
    position = page.evaluate("() => viewer.camera.position.toArray()")
    aim = page.evaluate("() => viewer.controls.target.toArray()")
    np.testing.assert_allclose(position, [camera[0], camera[2], -camera[1]], atol=1e-9)
    np.testing.assert_allclose(aim, [target[0], target[2], -target[1]], atol=1e-9)


def test_at_contact_the_disc_is_drawn_on_the_wall(run, browser_page):
    s, metrics, log, _ = run
    page = browser_page[0]
    X_WP = WallFacePose(s.wall)
    n_W = X_WP.rotation().matrix()[:, 2]
    x, y = s.task.waypoints_m[0]
    on_wall = X_WP.multiply([x, y, 0.0])
    wall_px, off_px = np.array(page.evaluate(
        "points => grindingTest.project(points)",
        [on_wall.tolist(), (on_wall + 0.01 * n_W).tolist()]))
    cm_px = np.linalg.norm(off_px - wall_px)  # a centimetre off the wall, in pixels
    assert cm_px > 5  # the camera is near enough to tell

    t_contact = metrics["first_contact_time_s"] + 0.05
    # The animation is the run's: the disc where the log has it.
    i = np.searchsorted(log["t"], t_contact)
    page.evaluate("t => grindingTest.show(t, {})", t_contact)
    disc_W = np.array(page.evaluate(f"() => grindingTest.worldPosition('{DISC}')"))
    # disc_visual's origin is the disc's centre, half its thickness behind the face.
    half = s.tool.disc_thickness_m / 2
    np.testing.assert_allclose(disc_W, log["p"][i] + half * n_W, atol=2e-3)

    at_contact = _Pixels(page, t_contact, DISC)
    at_start = _Pixels(page, 0.0, DISC)
    assert len(at_contact) > 1500 and len(at_start) > 1500  # the disc is large in the view
    # At contact the disc's pixels are centred on the wall's face at the first
    # waypoint (within the disc's half thickness and a few mm of tracking);
    # at the start, 3 cm in front of it, they are not.
    assert np.linalg.norm(at_contact.mean(axis=0) - wall_px) < 1.0 * cm_px
    assert np.linalg.norm(at_start.mean(axis=0) - wall_px) > 2.0 * cm_px


def test_the_contact_force_is_drawn_at_contact(run, browser_page):
    metrics = run[1]
    page = browser_page[0]
    names = page.evaluate(
        f"() => Object.keys(grindingTest.node('{CONTACT_FORCES}').children)")
    assert len(names) == 1, names  # the disc on the wall
    arrow = f"{CONTACT_FORCES}/{names[0]}"
    t_contact = metrics["first_contact_time_s"] + 0.3
    visible = "path => grindingTest.node(path).object.visible"
    page.evaluate("t => grindingTest.show(t, {})", 0.0)
    assert page.evaluate(visible, arrow) is False
    page.evaluate("t => grindingTest.show(t, {})", t_contact)
    assert page.evaluate(visible, arrow) is True
    assert len(_Pixels(page, t_contact, arrow)) > 50  # drawn, not only in the tree


# The README's picture of the cell: this test's screenshot at the first
# contact. GRINDING_UPDATE_PICTURE=1 writes it into docs/images/ (then commit it).
PICTURE = Path(__file__).resolve().parents[2] / "docs" / "images" / "cell.png"


def test_the_cells_picture_shows_the_arm_the_disc_and_the_wall(run, browser_page, tmp_path):
    from PIL import Image

    _, metrics, _, _ = run
    page = browser_page[0]
    t = metrics["first_contact_time_s"] + 0.1
    disc = _Pixels(page, t, DISC)
    assert len(disc) > 500, "the disc is not in the picture"
    image = _Screenshot(page)
    # Not a blank page: the scene covers much of it in many shades.
    assert len(np.unique(image.reshape(-1, 3) // 16, axis=0)) > 50
    picture = tmp_path / "cell.png"
    Image.fromarray(image.astype(np.uint8)).resize((WIDTH // 2, HEIGHT // 2)).save(picture)
    if os.environ.get("GRINDING_UPDATE_PICTURE"):
        PICTURE.parent.mkdir(parents=True, exist_ok=True)
        PICTURE.write_bytes(picture.read_bytes())
    assert PICTURE.is_file(), f"no {PICTURE}: run this test with GRINDING_UPDATE_PICTURE=1"
