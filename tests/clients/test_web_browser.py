"""End to end: a real PUB publisher of synthetic protocol messages, the gateway as a real
``python -m prehension view web`` process, and headless Chromium driven through the
Chrome DevTools Protocol (over the websockets client). Checks pixels of screenshots and
the page's posture counter.

Skipped, with the reason, when /usr/bin/chromium is missing (``.ci/install-chromium.sh``
installs it).
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
import urllib.request

import numpy as np
import pytest

from tests.clients.test_web_gateway import free_port, start_gateway, stop_process

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="chromium not installed (.ci/install-chromium.sh)"),
]

BACKGROUND = (0x15, 0x18, 0x1D)
ANN = (0x4E, 0xA1, 0xFF)  # first actor in the scene's list
BOB = (0xFF, 0xB0, 0x00)
ACTIVE = (0xFF, 0x3B, 0x30)
OBJECT = (0x6A, 0xD4, 0x6A)
WIDTH, HEIGHT = 800, 600


class Browser:
    """Headless Chromium with one page, driven over CDP. Always ``close()`` it."""

    def __init__(self) -> None:
        from websockets.sync.client import connect

        self.profile = tempfile.mkdtemp(prefix="prehension-chromium-")
        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--disable-extensions", "--disable-dev-shm-usage", "--remote-debugging-address=127.0.0.1",
             "--remote-debugging-port=0", f"--user-data-dir={self.profile}",
             f"--window-size={WIDTH},{HEIGHT}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            start_new_session=True)  # its own process group: close() ends its helpers too
        try:
            port = self._devtools_port()
            deadline = time.monotonic() + 10
            while True:
                pages = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5))
                pages = [p for p in pages if p.get("type") == "page"]
                if pages or time.monotonic() > deadline:
                    break
                time.sleep(0.1)
            self._ws_context = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
            self.ws = self._ws_context.__enter__()
            self._id = 0
            self.call("Emulation.setDeviceMetricsOverride",
                      width=WIDTH, height=HEIGHT, deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.close()
            raise

    def _devtools_port(self) -> int:
        # Chromium prints "DevTools listening on ws://127.0.0.1:PORT/devtools/browser/..."
        found: list[int] = []

        def read() -> None:
            for line in self.proc.stderr:
                if "DevTools listening on ws://" in line and not found:
                    found.append(int(line.split("ws://", 1)[1].split("/", 1)[0].rsplit(":", 1)[1]))

        threading.Thread(target=read, daemon=True).start()
        deadline = time.monotonic() + 20
        while not found:
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("chromium did not start its DevTools endpoint")
            time.sleep(0.05)
        return found[0]

    def call(self, method: str, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + 15
        while True:
            reply = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def screenshot(self) -> np.ndarray:
        """(HEIGHT, WIDTH, 3) uint8 RGB of the page as drawn now."""
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def wait_for(self, expression: str, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.1)
        raise AssertionError(f"page never satisfied {expression!r}")

    def close(self) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self._ws_context.__exit__(None, None, None)
        finally:
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(timeout=5)
            try:  # renderer and zygote processes of this browser only (its group)
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            for _ in range(3):
                shutil.rmtree(self.profile, ignore_errors=True)
                if not os.path.exists(self.profile):
                    break
                time.sleep(0.2)


def project(points: np.ndarray, yaw_deg: float, pitch_deg: float, target, dist: float) -> np.ndarray:
    """(n, 2) pixel positions of world points (n, 3), with the page's camera model
    (docs/web_viewer.md: eye on a sphere about the target, 50 degree vertical FOV)."""
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    direction = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
    eye = np.asarray(target) + dist * direction
    f = -direction
    r = np.array([f[1], -f[0], 0.0]) / np.hypot(f[0], f[1])
    u = np.cross(r, f)
    d = np.asarray(points) - eye
    focal = (HEIGHT / 2) / np.tan(np.radians(25))
    z = d @ f
    return np.stack([WIDTH / 2 + focal * (d @ r) / z, HEIGHT / 2 - focal * (d @ u) / z], axis=1)


def colour_mask(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> np.ndarray:
    return (np.abs(img.astype(int) - np.array(rgb)) <= tol).all(axis=-1)


@pytest.fixture
def live_viewer():
    """(browser, http_port, gateway process) with a synthetic stream published at 30 Hz."""
    from prehension.clients.web.synthetic import publish

    server_port, http_port = free_port(), free_port()
    stop = threading.Event()
    publisher = threading.Thread(target=publish, args=(f"tcp://127.0.0.1:{server_port}", 25.0),
                                 kwargs={"rate_hz": 30.0, "stop": stop}, daemon=True)
    publisher.start()
    gateway = browser = None
    try:
        gateway = start_gateway(server_port, http_port)
        browser = Browser()
        yield browser, http_port, gateway
    finally:
        stop.set()
        if browser is not None:
            browser.close()
        if gateway is not None:
            stop_process(gateway)
        publisher.join(timeout=5)


def test_page_draws_actors_and_objects_and_updates_live(live_viewer):
    browser, http_port, gateway = live_viewer
    # Camera fixed by the URL: looking from +X toward the actors, so +Y (bob) is on
    # the right; the target is shifted toward ann so that the HUD does not cover her.
    browser.call("Page.navigate", url=f"http://127.0.0.1:{http_port}/?yaw=0&pitch=10&target=0.4,-0.4,1.1&dist=3.6")
    # both actors' models and postures in, and a frame drawn since (a loaded box may
    # deliver one actor's model a moment after the other's postures)
    browser.wait_for("window.prehensionViewer && window.prehensionViewer.stats.postures >= 10"
                     " && Object.keys(window.prehensionViewer.state.models).length >= 2"
                     " && Object.keys(window.prehensionViewer.stats.seq).length >= 2")
    draws = int(browser.evaluate("window.prehensionViewer.stats.draws"))
    browser.wait_for(f"window.prehensionViewer.stats.draws > {draws}")
    first_count = int(browser.evaluate("document.getElementById('posture-count').textContent"))
    first = browser.screenshot()
    time.sleep(0.6)
    second = browser.screenshot()
    stats = browser.evaluate("JSON.stringify(window.prehensionViewer.stats)")
    stats = json.loads(stats)
    later_count = int(browser.evaluate("document.getElementById('posture-count').textContent"))

    assert first.shape == (HEIGHT, WIDTH, 3)
    # Most of the picture is background, and the actors are drawn in their colours.
    assert colour_mask(first, BACKGROUND, 6).mean() > 0.5
    ann, bob = colour_mask(first, ANN, 30), colour_mask(first, BOB, 30)
    assert ann.sum() > 500 and bob.sum() > 500, (ann.sum(), bob.sum())
    # ann stands at y = -0.6 and bob at +0.6: seen from +X, ann is left of bob.
    ann_x, bob_x = np.nonzero(ann)[1].mean(), np.nonzero(bob)[1].mean()
    assert ann_x + 100 < bob_x, (ann_x, bob_x)
    # Each spine (pelvis to neck, which the arms never move) is drawn where the
    # camera model puts it.
    from prehension.clients.web.synthetic import SyntheticStream

    stream = SyntheticStream()
    for posture, mask in zip(stream.postures(0.0), (ann, bob)):
        spine = posture.joints[[0, 1]].mean(axis=0)
        x, y = project(spine[None], 0, 10, (0.4, -0.4, 1.1), 3.6)[0].round().astype(int)
        assert mask[y - 4:y + 5, x - 4:x + 5].any(), (posture.actor, x, y)
    # The actors are upright: their pixels span a good part of the height.
    rows = np.nonzero(ann)[0]
    assert rows.max() - rows.min() > HEIGHT / 5
    assert colour_mask(first, OBJECT, 30).sum() > 200  # table, ball, cone, ...
    # The arms move: the two screenshots differ where the actors are.
    changed = (np.abs(first.astype(int) - second.astype(int)).sum(axis=-1) > 60)
    assert changed.sum() > 300, changed.sum()
    # Posture updates arrive: the counter in the DOM and the per-actor seq grow.
    assert later_count > first_count
    assert set(stats["seq"]) == {"ann", "bob"}
    assert stats["latencyMs"] is not None and stats["latencyMs"] < 1000
    assert stats["captureLatencyMs"] is not None
    title = browser.evaluate("document.title")
    assert "postures" in title


def test_touching_sensors_are_drawn_red(live_viewer):
    browser, http_port, _ = live_viewer
    browser.call("Page.navigate", url=f"http://127.0.0.1:{http_port}/?yaw=0&pitch=10&target=0.4,0,1.1&dist=2.4")
    browser.wait_for("window.prehensionViewer && window.prehensionViewer.stats.postures >= 5")
    # The synthetic hands close once per 2 s period; fingertips touch while closed.
    deadline = time.monotonic() + 6
    best = 0
    while time.monotonic() < deadline:
        touching = browser.evaluate(
            "Object.values(window.prehensionViewer.state.postures).some(p => p.active.some(a => a))")
        if touching:
            best = max(best, int(colour_mask(browser.screenshot(), ACTIVE, 30).sum()))
            if best > 30:
                break
        time.sleep(0.1)
    assert best > 30, best


def test_two_tabs_watch_at_once(live_viewer):
    browser, http_port, _ = live_viewer
    second = Browser()
    try:
        url = f"http://127.0.0.1:{http_port}/"
        browser.call("Page.navigate", url=url)
        second.call("Page.navigate", url=url)
        for b in (browser, second):
            b.wait_for("window.prehensionViewer && window.prehensionViewer.stats.postures >= 10")
        clients = browser.wait_for("window.prehensionViewer.state.gateway && "
                                   "window.prehensionViewer.state.gateway.clients >= 2 && "
                                   "window.prehensionViewer.state.gateway.clients")
        assert clients == 2
    finally:
        second.close()


def test_orbit_camera_follows_drag_and_wheel(live_viewer):
    browser, http_port, _ = live_viewer
    browser.call("Page.navigate", url=f"http://127.0.0.1:{http_port}/?yaw=0&pitch=10&target=0.4,0,1.1&dist=3.6")
    browser.wait_for("window.prehensionViewer && window.prehensionViewer.stats.postures >= 5")
    before = browser.evaluate("JSON.stringify(window.prehensionViewer.camera)")
    before = json.loads(before)
    mouse = dict(button="left", clickCount=1)
    browser.call("Input.dispatchMouseEvent", type="mousePressed", x=600, y=300, buttons=1, **mouse)
    browser.call("Input.dispatchMouseEvent", type="mouseMoved", x=650, y=320, buttons=1, button="left")
    browser.call("Input.dispatchMouseEvent", type="mouseMoved", x=700, y=340, buttons=1, button="left")
    browser.call("Input.dispatchMouseEvent", type="mouseReleased", x=700, y=340, buttons=0, **mouse)
    browser.call("Input.dispatchMouseEvent", type="mouseWheel", x=600, y=300, deltaX=0, deltaY=200)
    after = json.loads(browser.evaluate("JSON.stringify(window.prehensionViewer.camera)"))
    # 100 px right turns the eye by -1 rad about Z, 40 px down raises it by 0.4 rad;
    # a 200-step wheel moves it out by e^0.2.
    assert after["yaw"] == pytest.approx(before["yaw"] - 1.0, abs=1e-6)
    assert after["pitch"] == pytest.approx(before["pitch"] + 0.4, abs=1e-6)
    assert after["dist"] == pytest.approx(before["dist"] * np.exp(0.2), rel=1e-6)
    assert after["target"] == before["target"]
