"""The console page in a real browser (Playwright driving the system's Chromium, no download):
a key and a (faked) gamepad move the vehicle in the documented direction; WebXR
emulated by iwer (a test asset) moves the end-effector target and then the tip.

Chromium is found on PATH as ``chromium`` (Debian: ``apt-get install chromium``);
without it (or without the playwright package) these tests are skipped with the
reason, or fail when ``AERIALMANIP_REQUIRE_BROWSER=1`` (CI sets it).
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.browser

LAUNCH_FLAGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-gpu-sandbox",
                "--disable-background-timer-throttling", "--disable-renderer-backgrounding"]
IWER = Path(__file__).parent / "assets" / "iwer" / "iwer.min.js"
WAIT_MS = 60_000  # generous: session time runs slower than the wall clock on a loaded machine


def _unavailable(reason: str):
    if os.environ.get("AERIALMANIP_REQUIRE_BROWSER") == "1":
        pytest.fail(f"{reason}, and AERIALMANIP_REQUIRE_BROWSER=1 requires the browser tests to run")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser():
    chromium = shutil.which("chromium")
    if chromium is None:
        _unavailable("headless Chromium not found on PATH (Debian: apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (pip install playwright; no browser download needed)")
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=LAUNCH_FLAGS)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.commands import CommandLimits
    from aerialmanip.live.session import LiveSession

    # A loaded machine stalls the browser's timers for longer than PX4's 0.5 s; these tests are
    # about where input moves the vehicle, so stale input fails safe only after 5 s here (the
    # timeout itself is tested on session time in test_live_commands.py).
    limits = CommandLimits(stale_timeout=5.0)
    session = LiveSession(record=tmp_path_factory.mktemp("teleop") / "rec", limits=limits, quiet=True)
    server = ConsoleServer(session, aerialmanip.load(), port=0)
    server.start()
    session.start()
    yield server
    server.stop()
    session.stop()


def open_console(browser, console, init_script: str | None = None):
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    if init_script:
        page.add_init_script(init_script)
    page.goto(console.url)
    page.wait_for_function("window.aerialmanipConsole && window.aerialmanipConsole.state !== null", timeout=WAIT_MS)
    page.mouse.click(500, 350)
    page.keyboard.press("t")  # take over: a page of an earlier test may still be the operator
    page.wait_for_function("window.aerialmanipConsole.state.operator === window.aerialmanipConsole.client", timeout=WAIT_MS)
    return page, errors


def state(page) -> dict:
    return page.evaluate("window.aerialmanipConsole.state")


def test_a_key_moves_the_vehicle_forward_and_the_hud_shows_it(browser, console):
    page, errors = open_console(browser, console)
    start = state(page)
    assert page.locator("canvas").count() >= 1  # MeshCat's viewer draws
    page.keyboard.down("w")  # W: forward along the heading (yaw 0: world +x)
    page.wait_for_function(f"window.aerialmanipConsole.state.p_WB[0] > {start['p_WB'][0] + 0.2}", timeout=WAIT_MS)
    moving = state(page)
    page.keyboard.up("w")
    assert moving["source"] == "keyboard" and moving["mode"] == "flying"
    assert abs(moving["p_WB"][1] - start["p_WB"][1]) < 0.05 and abs(moving["p_WB"][2] - start["p_WB"][2]) < 0.05
    assert page.locator("#mode").text_content() == "flying"
    assert "m/s" in page.locator("#hud-v").text_content()
    assert "W / S" in page.locator("#controls-table").text_content()
    # G works the gripper (a world's; this session has none, so it only refuses): the page sends it
    page.evaluate("""(() => { window.__sent = []; const send = WebSocket.prototype.send;
        WebSocket.prototype.send = function (data) { window.__sent.push(JSON.parse(data).type); return send.call(this, data); };
    })()""")
    page.keyboard.press("g")
    page.wait_for_function("window.__sent.includes('gripper_close')", timeout=WAIT_MS)
    page.close()
    assert errors == []


FAKE_GAMEPAD = """
window.__pad = {id: "fake standard gamepad", index: 0, connected: true, mapping: "standard", timestamp: 0,
                axes: [0, 0, 0, 0], buttons: Array.from({length: 17}, () => ({pressed: false, touched: false, value: 0}))};
navigator.getGamepads = () => [window.__pad, null, null, null];
"""


def test_a_gamepad_stick_moves_the_vehicle(browser, console):
    page, errors = open_console(browser, console, FAKE_GAMEPAD)
    start = state(page)
    page.evaluate("window.__pad.axes[2] = -1.0")  # right stick left: fly left (heading +y)
    page.wait_for_function(f"window.aerialmanipConsole.state.p_WB[1] > {start['p_WB'][1] + 0.2}", timeout=WAIT_MS)
    moving = state(page)
    page.evaluate("window.__pad.axes[2] = 0.0")
    assert moving["source"] == "gamepad"
    assert abs(moving["p_WB"][0] - start["p_WB"][0]) < 0.1
    page.close()
    assert errors == []


EMULATED_HEADSET = """
window.__xr = new IWER.XRDevice(IWER.metaQuest3);
window.__xr.installRuntime({forceInstall: true});
"""


def _enter_vr(browser, console):
    """A page with iwer's emulated headset, the operator, in VR with the controllers tracked."""
    if not IWER.is_file():
        pytest.fail(f"{IWER} is missing (the tests' copy of npm iwer@2.5.0)")
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.add_init_script(path=str(IWER))
    page.add_init_script(EMULATED_HEADSET)
    page.goto(console.url)
    page.wait_for_function("window.aerialmanipConsole && window.aerialmanipConsole.state !== null", timeout=WAIT_MS)
    page.keyboard.press("t")
    page.wait_for_function("window.aerialmanipConsole.state.operator === window.aerialmanipConsole.client", timeout=WAIT_MS)
    button = page.locator("#enter-vr")
    page.wait_for_function("!document.getElementById('enter-vr').disabled", timeout=WAIT_MS)
    assert button.text_content() == "Enter VR"
    button.click()
    page.wait_for_function("window.aerialmanipConsole.xrFrame && window.aerialmanipConsole.xrFrame.sources.some("
                           "s => s.handedness === 'right' && s.position)", timeout=WAIT_MS)
    assert button.text_content() == "Exit VR"
    return page, errors


def test_webxr_enter_vr_grip_and_move_the_hand_moves_the_tip_target_then_the_tip(browser, console):
    page, errors = _enter_vr(browser, console)
    # the user stands on the virtual ground, 1.5 m from the vehicle and facing it (XR -z), a ball on each controller
    vehicle_xr = page.evaluate("""(() => {
        const c = window.aerialmanipConsole, v = new MeshCat.THREE.Vector3();
        c.viewer.scene.updateMatrixWorld(true);
        c.viewer.scene_tree.find(["meshcat", "body_axes"]).object.getWorldPosition(v);
        return [v.x, v.y, v.z]; })()""")
    assert vehicle_xr == pytest.approx([0.0, state(page)["p_WB"][2], -1.5], abs=0.1)
    assert page.evaluate("window.aerialmanipConsole.xr.hands.right.visible")
    # the right thumbstick pushed forward flies where the headset looks (at first along W +y)
    start = state(page)
    page.evaluate("window.__xr.controllers.right.updateAxes('thumbstick', 0, -1)")
    page.wait_for_function(f"window.aerialmanipConsole.state.p_WB[1] > {start['p_WB'][1] + 0.15}", timeout=WAIT_MS)
    assert abs(state(page)["p_WB"][0] - start["p_WB"][0]) < 0.05
    assert state(page)["source"] == "xr"
    page.evaluate("window.__xr.controllers.right.updateAxes('thumbstick', 0, 0)")
    page.evaluate("window.__xr.controllers.right.updateButtonValue('squeeze', 1)")
    page.wait_for_function("window.aerialmanipConsole.xr.gripping", timeout=WAIT_MS)
    tip_before = page.evaluate("window.aerialmanipConsole.xr.tipOrigin")  # the tip where the grip closed
    # 10 cm to the right in the headset's space: +x of three.js, which is +x of W in MeshCat's scene
    page.evaluate("window.__xr.controllers.right.position.x += 0.1")
    page.wait_for_function("window.aerialmanipConsole.state.ee_target_W !== null && "
                           f"window.aerialmanipConsole.state.ee_target_W[0] > {tip_before[0] + 0.09}", timeout=WAIT_MS)
    target = state(page)["ee_target_W"]
    assert target == pytest.approx([tip_before[0] + 0.1, tip_before[1], tip_before[2]], abs=0.01)
    page.wait_for_function(f"window.aerialmanipConsole.state.p_ee_W[0] > {tip_before[0] + 0.08}", timeout=WAIT_MS)
    reached = state(page)
    assert reached["source"] == "xr" and reached["mode"] == "flying"
    assert abs(reached["p_ee_W"][2] - tip_before[2]) < 0.03
    # releasing the grip, then the XR session ends (the headset's menu; iwer's overlay covers the page): a failsafe
    page.evaluate("window.__xr.controllers.right.updateButtonValue('squeeze', 0)")
    page.evaluate("window.aerialmanipConsole.xr.session.end()")
    page.wait_for_function("window.aerialmanipConsole.state.mode === 'failsafe'", timeout=WAIT_MS)
    failed_at = state(page)["t"]
    page.wait_for_function(f"window.aerialmanipConsole.state.t > {failed_at + 1.0}", timeout=WAIT_MS)
    assert state(page)["mode"] == "failsafe"  # the idle page does not resume by itself: zeros are not fresh input
    page.close()
    assert errors == []


def _session_time_passes(console, seconds: float, timeout: float = 60.0) -> None:
    start = console.latest["t"]
    deadline = time.monotonic() + timeout  # a hang guard: the wait itself is in session time
    while console.latest["t"] < start + seconds and time.monotonic() < deadline:
        time.sleep(0.05)


def test_pages_that_close_leave_no_socket_errors_on_the_terminal(browser, console, caplog):
    # A browser as users run it: timers throttled, so a page reads its sockets lazily and
    # closes with unread state in them (the TCP reset that made asyncio print its line).
    plain = browser.browser_type.launch(executable_path=shutil.which("chromium"), args=LAUNCH_FLAGS[:3])
    try:
        with caplog.at_level(logging.WARNING, logger="asyncio"):
            for _ in range(3):  # before the fix, the second and third closes printed 7-15 lines each
                page, errors = open_console(plain, console)
                _session_time_passes(console, 0.5)
                page.close()
                assert errors == []
                _session_time_passes(console, 1.0)
    finally:
        plain.close()
    assert [record.getMessage() for record in caplog.records if record.name == "asyncio"] == []


def test_the_page_says_the_session_ended_when_it_stops(browser, tmp_path):
    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.session import LiveSession

    session = LiveSession(record=tmp_path / "rec", quiet=True)
    server = ConsoleServer(session, aerialmanip.load(), port=0)
    server.start()
    try:
        session.start()
        page, errors = open_console(browser, server)
    finally:
        saved = session.stop()  # the order of ``aerialmanip teleop`` when it stops
        server.stop()
    page.wait_for_function("document.getElementById('mode').textContent === 'stopped'", timeout=WAIT_MS)
    time.sleep(2.5)  # the page retries its socket every second: the server is gone, the page still says why
    assert page.locator("#mode").text_content() == "stopped"
    assert f"session ended: {saved['reason']}" in page.locator("#message").text_content()
    assert str(tmp_path / "rec") in page.locator("#message").text_content()
    page.close()
    assert errors == []


@pytest.fixture(scope="module")
def lan_consoles(tmp_path_factory):
    """One session served beyond loopback (0.0.0.0) twice: with --https, and plain http."""
    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.session import LiveSession

    session = LiveSession(record=tmp_path_factory.mktemp("teleop") / "lan", quiet=True)
    robot = aerialmanip.load()
    secure = ConsoleServer(session, robot, host="0.0.0.0", port=0, https=True, tls_dir=tmp_path_factory.mktemp("tls"),
                           log=lambda line: None)
    plain = ConsoleServer(session, robot, host="0.0.0.0", port=0, log=lambda line: None)
    secure.start()
    plain.start()
    session.start()
    yield secure, plain
    secure.stop()
    plain.stop()
    session.stop()


def test_a_headset_on_the_lan_gets_the_console_over_https_with_the_pinned_certificate(browser, lan_consoles):
    secure, _ = lan_consoles
    # Chromium told to trust exactly this certificate's key (what the user does by checking the fingerprint)
    pinned = browser.browser_type.launch(executable_path=shutil.which("chromium"),
                                         args=LAUNCH_FLAGS + [f"--ignore-certificate-errors-spki-list={secure.certificate.spki_sha256_base64()}"])
    try:
        page = pinned.new_page()
        errors = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        assert page.goto(secure.url.split("?")[0]).status == 403  # no token: refused
        assert page.goto(secure.url).status == 200
        page.wait_for_function("window.aerialmanipConsole && window.aerialmanipConsole.state !== null", timeout=WAIT_MS)
        assert page.evaluate("window.isSecureContext") and page.evaluate("location.protocol") == "https:"
        # secure, but no headset here: the page says so
        page.wait_for_function("window.aerialmanipConsole.vrUnavailable !== undefined", timeout=WAIT_MS)
        assert page.locator("#enter-vr").text_content() == "VR unavailable: no headset"
        page.close()
        assert errors == []
        # a browser that trusts nothing it was not told to refuses the certificate
        untrusting = browser.new_page()
        with pytest.raises(Exception, match="ERR_CERT"):
            untrusting.goto(secure.url)
        untrusting.close()
    finally:
        pinned.close()


def test_plain_http_on_a_lan_address_says_vr_needs_a_secure_context(browser, lan_consoles):
    from aerialmanip.console.server import lan_addresses

    _, plain = lan_consoles
    addresses = [address for address in lan_addresses() if ":" not in address]
    if not addresses:
        pytest.skip("this machine has no IPv4 address beyond loopback")
    page = browser.new_page()
    page.goto(f"http://{addresses[0]}:{plain.port}/?token={plain.token}")
    page.wait_for_function("window.aerialmanipConsole && window.aerialmanipConsole.state !== null", timeout=WAIT_MS)
    assert not page.evaluate("window.isSecureContext")
    assert page.locator("#enter-vr").text_content() == "VR unavailable: not a secure context"
    assert "--https" in page.locator("#enter-vr").get_attribute("title")
    page.close()


def test_a_browser_without_webxr_is_told_so(browser, console):
    page, errors = open_console(browser, console, "Object.defineProperty(navigator, 'xr', {value: undefined});")
    page.wait_for_function("window.aerialmanipConsole.vrUnavailable !== undefined", timeout=WAIT_MS)
    assert page.locator("#enter-vr").text_content() == "VR unavailable: no WebXR in this browser"
    assert page.locator("#enter-vr").is_disabled()
    page.close()
    assert errors == []


# -- the view, the VR panel, haptics and the start's progress (issue 19, section 3) ---------------

VIEW_OFFSET = """(() => {   // horizontal distance, m, from the view's centre (the orbit's target) to the drawn vehicle
    const c = window.aerialmanipConsole, v = new MeshCat.THREE.Vector3(), target = c.viewer.controls.target;
    c.viewer.scene.updateMatrixWorld(true);
    c.viewer.scene_tree.find(["meshcat", "body_axes"]).object.getWorldPosition(v);
    return Math.hypot(v.x - target.x, v.z - target.z); })()"""


def test_the_view_follows_the_vehicle_smoothly_and_offers_first_person_views(browser, console):
    page, errors = open_console(browser, console)
    start = state(page)
    page.keyboard.down("w")
    offsets = []
    deadline = time.monotonic() + WAIT_MS / 1000  # a hang guard: the flight is judged in session time
    while state(page)["p_WB"][0] < start["p_WB"][0] + 3.0 and time.monotonic() < deadline:
        offsets.append(page.evaluate(VIEW_OFFSET))
        page.wait_for_timeout(50)
    page.keyboard.up("w")
    assert state(page)["p_WB"][0] >= start["p_WB"][0] + 3.0
    # at 1 m/s the eased view trails by about its time constant (0.25 s) and a scene frame; the old
    # view re-centred only 2.5 m away, so over 3 m the vehicle drifted 2.5 m from the centre.  The
    # easing runs on the page's frames, the flight on session time: a stalled frame (CI measured
    # one, 0.81 m) lets a single sample trail further, so the trailing bound holds for nine in ten
    # samples and no sample comes near the old 2.5 m
    trailing = sorted(offsets)[int(0.9 * len(offsets)) - 1] if offsets else math.inf
    assert len(offsets) > 10 and trailing < 0.8 and max(offsets) < 1.5
    _first_person_views(page)
    page.close()
    assert errors == []


FIRST_PERSON = """(view) => {
    const c = window.aerialmanipConsole, THREE = MeshCat.THREE, select = document.getElementById("view");
    select.value = view; select.dispatchEvent(new Event("change"));
    c.viewer.render();
    const camera = new THREE.Vector3(), body = new THREE.Vector3(), s = c.state;
    c.viewer.camera.getWorldPosition(camera);
    c.viewer.scene_tree.find(["meshcat", "body_axes"]).object.getWorldPosition(body);
    const tip = c.viewer.scene_tree.find(["meshcat"]).object.localToWorld(new THREE.Vector3(...s.p_ee_W));
    return {to_body: camera.distanceTo(body), to_tip: camera.distanceTo(tip), view: c.view}; }"""


def _first_person_views(page) -> None:
    """From the body or the tool tip, and back to the orbit where it was."""
    orbit = page.evaluate("window.aerialmanipConsole.viewer.camera.position.toArray()")
    tip = page.evaluate(FIRST_PERSON, "tip")
    assert tip["view"] == "tip" and tip["to_tip"] < 0.02  # at the tip (the state is at most a frame newer)
    body = page.evaluate(FIRST_PERSON, "body")
    assert body["to_body"] == pytest.approx(0.354, abs=0.02)  # 0.35 m ahead of the body's centre, 5 cm up
    page.evaluate(FIRST_PERSON, "follow")
    assert page.evaluate("window.aerialmanipConsole.viewer.camera.position.toArray()") == pytest.approx(orbit, abs=0.05)


PANEL_IN_VIEW = """(() => {   // the VR panel: in the scene, shown, and where the headset's left eye sees it
    const c = window.aerialmanipConsole, panel = c.xr.panel, THREE = MeshCat.THREE;
    let node = panel.mesh, inScene = false;
    while (node) { if (node === c.viewer.scene) inScene = true; node = node.parent; }
    const eye = c.viewer.renderer.xr.getCamera().cameras[0], p = new THREE.Vector3();
    panel.mesh.getWorldPosition(p);
    const ndc = p.clone().project(eye);
    return {inScene: inScene, visible: panel.mesh.visible, ndc: [ndc.x, ndc.y, ndc.z], lines: panel.lines, draws: panel.draws}; })()"""


def _panel_line(page, name: str) -> str:
    return dict(page.evaluate("window.aerialmanipConsole.xr.panel.lines"))[name]


def _take_over_and_leave(console, page) -> None:
    """Another client takes control and leaves: the vehicle fails safe (as when the operator's link drops)."""
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{console.port}/ws", open_timeout=30) as ws:
        me = json.loads(ws.recv(timeout=30))["client"]
        ws.send('{"type": "takeover"}')
        deadline = time.monotonic() + 30  # hang guards; the waits are for the session's states
        while console.latest["operator"] != me and time.monotonic() < deadline:
            time.sleep(0.02)
        # the page hears that it no longer flies, and stops sending (else its next zeros take control back)
        page.wait_for_function(f"window.aerialmanipConsole.operator === '{me}'", timeout=WAIT_MS)
        _session_time_passes(console, 0.1)
        ws.send('{"type": "release"}')
        while console.latest["mode"] != "failsafe" and time.monotonic() < deadline:
            time.sleep(0.02)


SPY_ON_XR_HAPTICS = """(() => {
    window.__pulses = [];
    const session = window.aerialmanipConsole.xr.session;
    for (const source of session.inputSources) {
        const actuator = source.gamepad.hapticActuators[0];
        const pulse = actuator.pulse.bind(actuator);
        actuator.pulse = (value, duration) => { window.__pulses.push([source.handedness, value, duration]); return pulse(value, duration); };
    }
    return session.inputSources.length; })()"""


def test_the_vr_panel_follows_the_view_shows_the_mode_and_the_controllers_pulse_on_failsafe(browser, console):
    page, errors = _enter_vr(browser, console)
    panel = page.evaluate(PANEL_IN_VIEW)
    assert panel["inScene"] and panel["visible"]
    assert all(abs(x) < 1.0 for x in panel["ndc"][:2]) and -1.0 < panel["ndc"][2] < 1.0  # inside the eye's view
    names = [name for name, _ in panel["lines"]]
    assert names == ["mode", "who flies", "altitude", "speed", "held object", "contact force", "real-time factor"]
    lines = dict(panel["lines"])
    assert lines["who flies"].startswith("you fly") and lines["altitude"].endswith(" m")
    assert lines["held object"] == "-" and lines["contact force"] == "-"  # this session has no world to hold or touch
    # the panel changes with the mode: flying on the thumbstick, hold on Space (and why)
    page.evaluate("window.__xr.controllers.right.updateAxes('thumbstick', 0, -0.5)")
    page.wait_for_function("window.aerialmanipConsole.xr.panel.lines[0][1] === 'flying'", timeout=WAIT_MS)
    page.evaluate("window.__xr.controllers.right.updateAxes('thumbstick', 0, 0)")
    page.keyboard.press(" ")
    page.wait_for_function("window.aerialmanipConsole.xr.panel.lines[0][1].startsWith('hold: hold asked by')",
                           timeout=WAIT_MS)
    # the turn the session cannot keep up (its process not run for 0.3 s): the panel and the HUD say so
    import signal

    os.kill(console.session._process.pid, signal.SIGSTOP)
    time.sleep(0.3)
    os.kill(console.session._process.pid, signal.SIGCONT)
    page.wait_for_function("window.aerialmanipConsole.xr.panel.lines[6][1].endsWith('CANNOT KEEP UP')", timeout=WAIT_MS)
    assert page.locator("#behind").is_visible() and "cannot keep up" in page.locator("#behind").text_content()
    # a failsafe pulses both controllers' haptics
    assert page.evaluate(SPY_ON_XR_HAPTICS) == 2
    page.evaluate("window.__xr.controllers.right.updateAxes('thumbstick', 0, -0.5)")  # flying again
    page.wait_for_function("window.aerialmanipConsole.state.mode === 'flying'", timeout=WAIT_MS)
    page.evaluate("window.__xr.controllers.right.updateAxes('thumbstick', 0, 0)")
    assert page.evaluate("window.__pulses") == []
    _take_over_and_leave(console, page)
    page.wait_for_function("window.__pulses.length >= 2", timeout=WAIT_MS)
    assert sorted(page.evaluate("window.__pulses")) == [["left", 1.0, 250], ["right", 1.0, 250]]
    assert _panel_line(page, "mode").startswith("failsafe: the operator ws:")
    page.evaluate("window.aerialmanipConsole.xr.session.end()")
    page.close()
    assert errors == []


RUMBLE_GAMEPAD = FAKE_GAMEPAD + """
window.__rumbles = [];
window.__pad.vibrationActuator = {type: "dual-rumble", playEffect: (kind, effect) => {
    window.__rumbles.push([kind, effect.duration, effect.strongMagnitude, effect.weakMagnitude]); return Promise.resolve("complete"); }};
"""


def test_a_gamepad_rumbles_on_failsafe(browser, console):
    page, errors = open_console(browser, console, RUMBLE_GAMEPAD)
    page.evaluate("window.__pad.axes[3] = -0.5")  # fly, so that the failsafe is a change
    page.wait_for_function("window.aerialmanipConsole.state.mode === 'flying'", timeout=WAIT_MS)
    page.evaluate("window.__pad.axes[3] = 0.0")
    _take_over_and_leave(console, page)
    page.wait_for_function("window.__rumbles.length >= 1", timeout=WAIT_MS)
    assert page.evaluate("window.__rumbles") == [["dual-rumble", 250, 1.0, 1.0]]
    page.close()
    assert errors == []


def test_the_page_shows_the_start_s_progress_until_the_session_flies(browser, tmp_path):
    import threading

    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.session import START_STEPS, LiveSession

    session = LiveSession(record=tmp_path / "rec", quiet=True)
    server = ConsoleServer(session, aerialmanip.load(), port=0)
    server.start()
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    # every step the page is told, in order (the page's own handler draws them)
    page.add_init_script("""window.__steps = []; const Original = window.WebSocket;
        window.WebSocket = function (url) { const ws = new Original(url); ws.addEventListener("message", (event) => {
            if (typeof event.data === "string" && event.data.includes('"starting"')) window.__steps.push(JSON.parse(event.data)); });
            return ws; }; window.WebSocket.prototype = Original.prototype; window.WebSocket.OPEN = Original.OPEN;""")
    try:
        page.goto(server.url)  # served before the session starts
        page.wait_for_function("document.getElementById('mode').textContent === 'connecting' || "
                               "document.getElementById('mode').textContent === 'disconnected' || true", timeout=WAIT_MS)
        starter = threading.Thread(target=session.start, kwargs={"progress": server.progress})
        starter.start()
        page.wait_for_function("window.__steps.length >= 2", timeout=WAIT_MS)
        assert page.locator("#starting").is_visible()
        assert page.locator("#mode").text_content() == "starting"
        assert "starting..." in page.locator("#starting").text_content()
        page.wait_for_function("window.aerialmanipConsole.state !== null", timeout=WAIT_MS)
        starter.join(60)
        steps = page.evaluate("window.__steps")
        assert [step["stage"] for step in steps] == list(START_STEPS)[-len(steps):]
        assert page.evaluate("document.getElementById('starting-progress').value") == pytest.approx(
            steps[-1]["step"] / steps[-1]["steps"])
        assert not page.locator("#starting").is_visible()
        assert page.locator("#mode").text_content() == "hold"
    finally:
        session.stop()
        server.stop()
    page.close()
    assert errors == []
