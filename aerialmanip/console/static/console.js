// The aerialmanip teleop console: MeshCat's viewer fed by /scene, the HUD fed by /ws,
// and the operator's inputs (keyboard, gamepad, WebXR) sent to /ws as protocol-1 messages.
// Documented in docs/teleop.md; the command model is aerialmanip/live/commands.py.
"use strict";

(function () {
  var PROTOCOL = 1;
  var SEND_PERIOD_MS = 33;          // inputs are sent at 30 Hz while this page flies
  var SPEED = { horizontal: 1.0, vertical: 0.5, yaw: 0.8, joint: 0.8 };  // m/s, rad/s at full input
  var SLOW = 0.3;                   // Shift
  var DEADZONE = 0.12;              // sticks
  var XR_CLUTCH_SCALE = 1.0;        // m of tip target per m of hand motion while the grip is held
  var FOLLOW_TAU = 0.25;            // s: the view follows the vehicle with this time constant (exponential)
  var HAPTIC = { failsafe: { intensity: 1.0, ms: 250 } };   // pulses on the controllers and gamepads

  var consoleState = {
    client: null, operator: null, state: null, latencyMs: null, keys: {}, lastSent: null,
    gamepad: null, xr: { session: null, gripping: false, gripOrigin: null, tipOrigin: null, target: null }
  };
  window.aerialmanipConsole = consoleState;

  // -- the 3D scene ------------------------------------------------------------------------
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  consoleState.viewer = viewer;
  // The page's query (?token=... when the console serves beyond loopback) goes with its sockets too.
  function origin(scheme) { return scheme + "//" + window.location.host; }
  function socketUrl(path) { return origin(wsScheme) + path + window.location.search; }
  var wsScheme = window.location.protocol === "https:" ? "wss:" : "ws:";

  function connectScene() {
    var scene = new WebSocket(socketUrl("/scene"));
    scene.binaryType = "arraybuffer";
    scene.onmessage = function (event) {
      var buffer = event.data, view = new DataView(buffer), offset = 0;
      while (offset + 4 <= buffer.byteLength) {
        var length = view.getUint32(offset, true);
        viewer.handle_command_bytearray(new Uint8Array(buffer, offset + 4, length));
        offset += 4 + length;
      }
    };
    scene.onclose = function () { setTimeout(connectScene, 1000); };
  }
  connectScene();

  // -- the protocol socket -------------------------------------------------------------------
  var socket = null;
  function connect() {
    socket = new WebSocket(socketUrl("/ws"));
    socket.onmessage = function (event) {
      var message = JSON.parse(event.data);
      if (message.type === "hello") { consoleState.client = message.client; consoleState.operator = message.operator; consoleState.ended = null; }
      else if (message.type === "starting") { showStarting(message); }
      else if (message.type === "state") {
        var before = consoleState.state;
        consoleState.state = message; consoleState.operator = message.operator; consoleState.starting = null;
        $("starting").hidden = true;
        showState(message);
        if (before && before.mode !== "failsafe" && message.mode === "failsafe") pulseHaptics("failsafe");
      }
      else if (message.type === "pong") { consoleState.latencyMs = performance.now() - message.id; }
      else if (message.type === "error") { showMessage(message.message); }
      else if (message.type === "stopped") { consoleState.ended = message; showEnded(); }
    };
    // After "stopped" the server closes: the page keeps saying why (and retries, for the next session).
    socket.onclose = function () { if (consoleState.ended) showEnded(); else showMode("disconnected"); setTimeout(connect, 1000); };
  }
  connect();
  function send(message) {
    if (socket && socket.readyState === WebSocket.OPEN) {
      message.protocol = PROTOCOL;
      socket.send(JSON.stringify(message));
      consoleState.lastSent = message;
    }
  }
  setInterval(function () { send({ type: "ping", id: performance.now() }); }, 1000);

  // -- HUD -------------------------------------------------------------------------------------
  function $(id) { return document.getElementById(id); }
  function vec(values, digits) {
    if (!values) return "-";
    return "(" + values.map(function (x) { return (x >= 0 ? " " : "") + x.toFixed(digits); }).join(", ") + ")";
  }
  function degrees(values) { return values.map(function (x) { return x * 180 / Math.PI; }); }
  function rpy(q) {   // quaternion (x, y, z, w) -> roll, pitch, yaw (rad), ZYX
    var x = q[0], y = q[1], z = q[2], w = q[3];
    var roll = Math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y));
    var pitch = Math.asin(Math.max(-1, Math.min(1, 2 * (w * y - z * x))));
    var yaw = Math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z));
    return [roll, pitch, yaw];
  }
  var messageTimer = null;
  function showMessage(text) {
    $("message").textContent = text;
    clearTimeout(messageTimer);
    messageTimer = setTimeout(function () { $("message").textContent = ""; }, 4000);
  }
  function showEnded() {
    var ended = consoleState.ended;
    showMode("stopped");
    clearTimeout(messageTimer);
    $("message").textContent = "session ended: " + ended.reason + "; recorded in " + ended.record;
  }
  // While the session builds (8-19 s on a cold, loaded machine), the page says so, step by step.
  function showStarting(message) {
    consoleState.starting = message;
    $("starting").hidden = false;
    $("starting-stage").textContent = message.stage + " (" + (message.step + 1) + "/" + message.steps + ", "
      + message.elapsed.toFixed(1) + " s)";
    $("starting-progress").value = message.step / message.steps;
    showMode("starting");
  }
  function showMode(mode) { var badge = $("mode"); badge.textContent = mode; badge.className = "badge " + mode; }
  function showState(s) {
    showMode(s.mode);
    $("control").textContent = whoFlies(s);
    $("mode-reason").textContent = s.mode_reason || "";
    var behind = $("behind");
    behind.hidden = s.keeping_up !== false;
    behind.textContent = s.keeping_up === false ? behindText(s) : "";
    $("hud-t").textContent = s.t.toFixed(2) + " s";
    $("hud-p").textContent = vec(s.p_WB, 3) + " m";
    $("hud-v").textContent = vec(s.v_W, 2) + " m/s";
    $("hud-att").textContent = vec(degrees(rpy(s.quat_WB)), 1) + " deg";
    $("hud-q").textContent = vec(degrees(s.q_arm), 1) + " deg";
    $("hud-ee").textContent = s.p_ee_W ? vec(s.p_ee_W, 3) + " m" : "-";
    $("hud-F").textContent = vec(s.F_hat_W, 2) + " / " + vec(s.F_true_W, 2) + " m/s\u00b2";
    $("hud-T").textContent = vec(s.T_hat_B, 2) + " / " + vec(s.T_true_B, 2) + " rad/s\u00b2";
    var rotors = $("hud-rotors");
    rotors.textContent = vec(s.rotor_thrusts, 2) + " N" + (s.rotor_saturated ? " SATURATED" : "");
    rotors.className = s.rotor_saturated ? "saturated" : "";
    $("hud-source").textContent = s.source || "-";
    $("hud-latency").textContent = consoleState.latencyMs === null ? "-" : consoleState.latencyMs.toFixed(1) + " ms round trip";
    if (consoleState.xr.panel) drawVrPanel(consoleState.xr.panel, s);
    $("hud-rtf").textContent = s.rtf.toFixed(3) + (s.keeping_up === false ? " CANNOT KEEP UP" : "") + " (lateness p50 " + s.lateness_p50_ms.toFixed(2) + " ms, p99 "
      + s.lateness_p99_ms.toFixed(2) + " ms, overruns " + s.overruns + ")";
  }

  function whoFlies(s) {
    var mine = s.operator && s.operator === consoleState.client;
    return mine ? "you fly (" + s.operator + ")" : s.operator ? s.operator + " flies: T to take over" : "nobody flies";
  }
  function behindText(s) {
    return "cannot keep up: running at " + s.rtf.toFixed(2) + "x real time";
  }

  // -- haptics ---------------------------------------------------------------------------------
  // A pulse on every controller (WebXR gamepads: hapticActuators[0].pulse) and every gamepad
  // (vibrationActuator.playEffect("dual-rumble"), or its pulse where that is what the browser has).
  function pulseActuators(pad, effect) {
    if (!pad) return false;
    var actuators = pad.hapticActuators;
    if (actuators && actuators.length && actuators[0] && typeof actuators[0].pulse === "function") {
      actuators[0].pulse(effect.intensity, effect.ms);
      return true;
    }
    var rumble = pad.vibrationActuator;
    if (rumble && typeof rumble.playEffect === "function") {
      rumble.playEffect("dual-rumble", { startDelay: 0, duration: effect.ms, weakMagnitude: effect.intensity, strongMagnitude: effect.intensity });
      return true;
    }
    if (rumble && typeof rumble.pulse === "function") { rumble.pulse(effect.intensity, effect.ms); return true; }
    return false;
  }
  function pulseHaptics(kind) {
    var effect = HAPTIC[kind], pulsed = 0, session = consoleState.xr.session;
    try {
      if (session) {
        for (var i = 0; i < session.inputSources.length; i++) if (pulseActuators(session.inputSources[i].gamepad, effect)) pulsed++;
      }
      var pads = navigator.getGamepads ? navigator.getGamepads() || [] : [];
      for (var n = 0; n < pads.length; n++) if (pads[n] && pads[n].connected && pulseActuators(pads[n], effect)) pulsed++;
    } catch (error) { showMessage("haptics: " + error); }
    consoleState.haptics = { kind: kind, pulsed: pulsed, t: consoleState.state ? consoleState.state.t : null };
  }

  // -- the view ----------------------------------------------------------------------------------
  // "follow": MeshCat's orbit view, its centre eased onto the vehicle (the scene's root is moved, so
  // the user's orbit is kept); "body" and "tip": first person, from the body's front or the tool tip.
  var viewSelect = $("view");
  consoleState.view = viewSelect.value;
  var orbitPose = null;
  viewSelect.addEventListener("change", function () {
    var camera = viewer.camera;
    if (consoleState.view === "follow") orbitPose = { position: camera.position.clone(), quaternion: camera.quaternion.clone() };
    consoleState.view = viewSelect.value;
    if (consoleState.view === "follow" && orbitPose) { camera.position.copy(orbitPose.position); camera.quaternion.copy(orbitPose.quaternion); }
    viewSelect.blur();   // the keys fly again
    viewer.set_dirty();
  });
  function sceneRoot() {
    var node = viewer.scene_tree.find(["meshcat"]);
    return node && node.object;
  }
  function bodyNode() {
    var node = viewer.scene_tree.find(["meshcat", "body_axes"]);
    return node && node.object;
  }
  var orbitUpdate = viewer.controls.update;
  viewer.controls.update = function () {
    if (consoleState.view !== "follow" && !consoleState.xr.session && placeFirstPerson()) return false;
    return orbitUpdate.apply(viewer.controls, arguments);
  };
  // The first-person camera's pose in three's world: from the body's front (the body's attitude, looking
  // along x_B) or from the tool tip (looking along the heading, 30 deg down).
  function placeFirstPerson() {
    var THREE = MeshCat.THREE, s = consoleState.state, root = sceneRoot(), body = bodyNode(), camera = viewer.camera;
    if (!s || !root || !body || !camera.parent) return false;
    viewer.scene.updateMatrixWorld(true);
    var world = new THREE.Matrix4();
    if (consoleState.view === "body") {
      // camera axes in B: x_C = -y_B, y_C = z_B, z_C = -x_B; 0.35 m ahead of the body's centre, 5 cm up
      var inBody = new THREE.Matrix4().makeBasis(new THREE.Vector3(0, -1, 0), new THREE.Vector3(0, 0, 1), new THREE.Vector3(-1, 0, 0));
      inBody.setPosition(0.35, 0, 0.05);
      var bodyPose = new THREE.Matrix4(), p = new THREE.Vector3(), q = new THREE.Quaternion(), scale = new THREE.Vector3();
      body.matrixWorld.decompose(p, q, scale);
      bodyPose.compose(p, q, new THREE.Vector3(1, 1, 1));
      world.multiplyMatrices(bodyPose, inBody);
    } else {
      if (!s.p_ee_W) return false;
      var yaw = rpy(s.quat_WB)[2], down = 30 * Math.PI / 180;
      var f = new THREE.Vector3(Math.cos(yaw) * Math.cos(down), Math.sin(yaw) * Math.cos(down), -Math.sin(down));
      var l = new THREE.Vector3(-Math.sin(yaw), Math.cos(yaw), 0);
      var inW = new THREE.Matrix4().makeBasis(l.clone().negate(), f.clone().cross(l), f.clone().negate());
      inW.setPosition(s.p_ee_W[0], s.p_ee_W[1], s.p_ee_W[2]);
      world.multiplyMatrices(root.matrixWorld, inW);
    }
    var local = new THREE.Matrix4().copy(camera.parent.matrixWorld).invert().multiply(world);
    local.decompose(camera.position, camera.quaternion, camera.scale);
    camera.updateMatrixWorld(true);
    return true;
  }
  var lastFrame = null;
  function followVehicle(now) {
    requestAnimationFrame(followVehicle);
    var dt = lastFrame === null ? 0 : Math.min(0.5, (now - lastFrame) / 1000);
    lastFrame = now;
    var s = consoleState.state, root = sceneRoot();
    if (!s || !root || consoleState.xr.session) return;
    // MeshCat's root holds the scene's offset in W (the server's initial framing): ease its x, y onto -p_WB.
    var k = 1 - Math.exp(-dt / FOLLOW_TAU);
    root.position.x += (-s.p_WB[0] - root.position.x) * k;
    root.position.y += (-s.p_WB[1] - root.position.y) * k;
    viewer.set_dirty();
  }
  requestAnimationFrame(followVehicle);

  // -- the status panel in VR --------------------------------------------------------------------
  // A panel 0.8 m ahead of the eyes and 0.14 m below, a child of the camera: three's XR manager puts
  // the camera (and its children) where the headset is, so it follows the view.
  var PANEL = { width: 0.46, height: 0.29, pixels: [640, 400], ahead: 0.8, below: 0.14 };
  function makeVrPanel() {
    var THREE = MeshCat.THREE, canvas = document.createElement("canvas");
    canvas.width = PANEL.pixels[0]; canvas.height = PANEL.pixels[1];
    var texture = new THREE.CanvasTexture(canvas);
    var mesh = new THREE.Mesh(new THREE.PlaneGeometry(PANEL.width, PANEL.height),
      new THREE.MeshBasicMaterial({ map: texture, transparent: true, depthTest: false, depthWrite: false }));
    mesh.renderOrder = 1000;   // drawn over the scene
    mesh.position.set(0, -PANEL.below, -PANEL.ahead);
    mesh.name = "aerialmanip-vr-panel";
    viewer.camera.add(mesh);
    return { mesh: mesh, canvas: canvas, texture: texture, lines: [], draws: 0 };
  }
  function panelLines(s) {
    function fixed(x, digits) { return typeof x === "number" && isFinite(x) ? x.toFixed(digits) : "-"; }
    var speed = s.v_W ? Math.hypot(s.v_W[0], s.v_W[1], s.v_W[2]) : null;
    return [
      ["mode", s.mode + (s.mode_reason ? ": " + s.mode_reason : "")],
      ["who flies", whoFlies(s)],
      ["altitude", fixed(s.p_WB[2], 2) + " m"],
      ["speed", fixed(speed, 2) + " m/s"],
      ["held object", s.held ? String(s.held) : "-"],   // held, contact_force_W: null outside a world
      ["contact force", s.contact_force_W ? fixed(Math.hypot.apply(null, s.contact_force_W), 1) + " N" : "-"],
      ["real-time factor", fixed(s.rtf, 2) + (s.keeping_up === false ? "  CANNOT KEEP UP" : "")]
    ];
  }
  var MODE_COLOURS = { flying: "#2e7d32", hold: "#1565c0", failsafe: "#c62828" };
  function drawVrPanel(panel, s) {
    var lines = panelLines(s), text = JSON.stringify(lines);
    if (text === panel.text) return;
    panel.text = text; panel.lines = lines; panel.draws++;
    var g = panel.canvas.getContext("2d"), w = panel.canvas.width, h = panel.canvas.height, row = h / (lines.length + 0.6);
    g.clearRect(0, 0, w, h);
    g.fillStyle = "rgba(20, 20, 20, 0.78)"; g.fillRect(0, 0, w, h);
    g.fillStyle = MODE_COLOURS[s.mode] || "#777"; g.fillRect(0, 0, 14, h);
    g.font = "bold " + Math.round(row * 0.55) + "px sans-serif"; g.textBaseline = "middle";
    lines.forEach(function (line, n) {
      var y = row * (n + 0.8);
      g.fillStyle = "#bbbbbb"; g.fillText(line[0], 30, y);
      g.fillStyle = n === 0 ? (MODE_COLOURS[s.mode] ? "#ffffff" : "#dddddd") : (n === 6 && s.keeping_up === false ? "#ffab40" : "#ffffff");
      g.fillText(line[1], 250, y, w - 265);
    });
    panel.texture.needsUpdate = true;
  }

  // -- keyboard -------------------------------------------------------------------------------
  var KEYS = {   // key -> [axis, sign]; axes: x, y, z (heading frame), yaw, j1, j2
    w: ["x", 1], s: ["x", -1], a: ["y", 1], d: ["y", -1], r: ["z", 1], f: ["z", -1],
    q: ["yaw", 1], e: ["yaw", -1], i: ["j1", 1], k: ["j1", -1], j: ["j2", 1], l: ["j2", -1]
  };
  window.addEventListener("keydown", function (event) {
    var key = event.key.toLowerCase();
    consoleState.keys.shift = event.shiftKey;
    if (key === " ") { stopSending(); send({ type: "hold" }); event.preventDefault(); return; }
    if (key === "t") { send({ type: "takeover" }); return; }
    if (key === "g") { toggleGripper(); return; }
    if (KEYS[key]) consoleState.keys[key] = true;
  });
  window.addEventListener("keyup", function (event) {
    consoleState.keys.shift = event.shiftKey;
    delete consoleState.keys[event.key.toLowerCase()];
  });
  window.addEventListener("blur", function () { consoleState.keys = {}; });
  function keyboardAxes() {
    var axes = { x: 0, y: 0, z: 0, yaw: 0, j1: 0, j2: 0 }, any = false;
    for (var key in consoleState.keys) {
      if (KEYS[key]) { axes[KEYS[key][0]] += KEYS[key][1]; any = true; }
    }
    var scale = consoleState.keys.shift ? SLOW : 1;
    for (var a in axes) axes[a] *= scale;
    return any ? axes : null;
  }

  // -- gamepad (standard mapping) -------------------------------------------------------------
  function dead(value) {
    if (typeof value !== "number" || !isFinite(value) || Math.abs(value) < DEADZONE) return 0;
    return value;
  }
  function buttonValue(pad, index) {
    var b = pad.buttons && pad.buttons[index];
    if (!b) return 0;
    var v = typeof b === "object" ? (typeof b.value === "number" ? b.value : (b.pressed ? 1 : 0)) : Number(b);
    return isFinite(v) ? v : 0;
  }
  var padButtonsBefore = {};
  function gamepadAxes() {
    if (!navigator.getGamepads) return null;
    var pads = navigator.getGamepads() || [];
    for (var n = 0; n < pads.length; n++) {
      var pad = pads[n];
      if (!pad || !pad.connected || !pad.axes || pad.axes.length < 4) continue;
      consoleState.gamepad = pad.id;
      // Mode 2: left stick climb (up) and yaw, right stick forward and sideways.
      var axes = { x: -dead(pad.axes[3]), y: -dead(pad.axes[2]), z: -dead(pad.axes[1]), yaw: -dead(pad.axes[0]),
                   j1: buttonValue(pad, 5) - buttonValue(pad, 4), j2: buttonValue(pad, 7) - buttonValue(pad, 6) };
      edge(pad, 0, function () { send({ type: "takeover" }); });
      edge(pad, 1, function () { stopSending(); send({ type: "hold" }); });
      edge(pad, 2, toggleGripper);   // X (xbox) / square: the gripper
      var any = false;
      for (var a in axes) if (Math.abs(axes[a]) > 0) any = true;
      return any ? axes : null;
    }
    return null;
  }
  // The gripper (in a world, docs/world.md): close on the object in reach, or open if holding one.
  function toggleGripper() {
    var held = consoleState.state && consoleState.state.held;
    send({ type: held ? "gripper_open" : "gripper_close" });
  }
  function edge(pad, index, action) {
    var pressed = buttonValue(pad, index) > 0.5, key = pad.index + ":" + index;
    if (pressed && !padButtonsBefore[key]) action();
    padButtonsBefore[key] = pressed;
  }

  // -- sending ---------------------------------------------------------------------------------
  function commandOf(axes, source) {
    return {
      type: "command", frame: "heading", source: source,
      velocity_W: [axes.x * SPEED.horizontal, axes.y * SPEED.horizontal, axes.z * SPEED.vertical],
      yaw_rate: axes.yaw * SPEED.yaw,
      arm_rate: [axes.j1 * SPEED.joint, axes.j2 * SPEED.joint]
    };
  }
  // While this page flies, it keeps sending (zeros when idle, like an RC transmitter), so the vehicle stays in
  // "flying". After a hold or a failsafe it sends nothing until there is input again: zeros are not fresh input.
  function flying() {
    return consoleState.operator && consoleState.operator === consoleState.client && !consoleState.stopped
      && consoleState.state && consoleState.state.mode === "flying";
  }
  function stopSending() { consoleState.stopped = true; }
  function tick() {
    if (document.hidden) return;   // a hidden page sends nothing: the session fails safe
    var xr = consoleState.xr;
    if (xr.session) {
      var xrAxes = xrInput();
      if (xrAxes || (xr.gripping && xr.target)) consoleState.stopped = false;
      if (xr.gripping && xr.target) { send({ type: "ee_target", p_W: xr.target, source: "xr" }); return; }
      if (xrAxes || flying()) { send(xrCommandOf(xrAxes || { x: 0, y: 0, z: 0, yaw: 0, j1: 0, j2: 0 })); }
      return;
    }
    var keyboard = keyboardAxes(), pad = gamepadAxes();
    if (keyboard || pad) consoleState.stopped = false;
    if (keyboard) send(commandOf(keyboard, "keyboard"));
    else if (pad) send(commandOf(pad, "gamepad"));
    else if (flying()) send(commandOf({ x: 0, y: 0, z: 0, yaw: 0, j1: 0, j2: 0 }, consoleState.lastSource || "keyboard"));
    consoleState.lastSource = keyboard ? "keyboard" : pad ? "gamepad" : consoleState.lastSource;
  }
  setInterval(tick, SEND_PERIOD_MS);

  // -- WebXR ------------------------------------------------------------------------------------
  var xrFrame = null;   // the latest XR frame's controller poses and view direction, read by tick()
  // In VR the right thumbstick flies where the user looks (forward and right of the headset's
  // horizontal heading, in W), not along the vehicle's heading: the pilot sees the vehicle from outside.
  function xrCommandOf(axes) {
    var forward = (xrFrame && xrFrame.forward_W) || [0, 1], right = [forward[1], -forward[0]];
    return {
      type: "command", frame: "world", source: "xr",
      velocity_W: [(axes.x * forward[0] - axes.y * right[0]) * SPEED.horizontal,
                   (axes.x * forward[1] - axes.y * right[1]) * SPEED.horizontal, axes.z * SPEED.vertical],
      yaw_rate: axes.yaw * SPEED.yaw, arm_rate: [0, 0]
    };
  }
  function xrInput() {
    var xr = consoleState.xr;
    if (!xrFrame) return null;
    var axes = { x: 0, y: 0, z: 0, yaw: 0, j1: 0, j2: 0 }, any = false;
    xrFrame.sources.forEach(function (source) {
      var pad = source.gamepad;
      if (!pad) return;
      // xr-standard: axes[2], axes[3] are the thumbstick; buttons[1] is the grip (squeeze).
      var sx = dead(pad.axes[2]), sy = dead(pad.axes[3]);
      if (source.handedness === "left") { axes.z += -sy; axes.yaw += -sx; }
      else { axes.x += -sy; axes.y += -sx; }
      if (sx || sy) any = true;
      if (source.handedness === "right") {
        // xr-standard buttons[0] is the trigger: it works the gripper (an edge, as the gamepad's button)
        var trigger = buttonValue(pad, 0) > 0.5;
        if (trigger && !xr.triggerBefore) toggleGripper();
        xr.triggerBefore = trigger;
        var grip = buttonValue(pad, 1) > 0.5;
        if (grip && !xr.gripping && source.position && consoleState.state && consoleState.state.p_ee_W) {
          xr.gripOrigin = source.position.slice();
          xr.tipOrigin = consoleState.state.p_ee_W.slice();
        }
        xr.gripping = grip && xr.gripOrigin !== null;
        if (!grip) { xr.gripOrigin = null; xr.target = null; }
        if (xr.gripping && source.position) {
          // The hand's displacement in the XR space, which is three.js's world (y up), mapped to W the way
          // MeshCat shows W in it (x_three = x_W, y_three = z_W, z_three = -y_W): the target moves as the hand does.
          var d = [source.position[0] - xr.gripOrigin[0], source.position[1] - xr.gripOrigin[1], source.position[2] - xr.gripOrigin[2]];
          var dW = [d[0], -d[2], d[1]];
          xr.target = [0, 1, 2].map(function (i) { return xr.tipOrigin[i] + XR_CLUTCH_SCALE * dW[i]; });
        }
      }
    });
    return any ? axes : null;
  }

  var vrButton = $("enter-vr");
  // Why VR is unavailable, said on the button (and its tooltip) rather than a bare greyed button.
  function vrUnavailable(reason, detail) {
    vrButton.disabled = true;
    vrButton.textContent = "VR unavailable: " + reason;
    vrButton.title = detail;
    consoleState.vrUnavailable = reason;
  }
  function setupXR() {
    if (!window.isSecureContext) {
      vrUnavailable("not a secure context", "WebXR needs https:// or http://localhost; this page is " + window.location.origin +
        ". Serve with --https, or forward the port (adb reverse tcp:PORT tcp:PORT, ssh -L): docs/teleop.md");
      return;
    }
    if (!navigator.xr || !navigator.xr.isSessionSupported) {
      vrUnavailable("no WebXR in this browser", "this browser has no navigator.xr: use Chrome or Edge (Windows, SteamVR), or the headset's browser");
      return;
    }
    navigator.xr.isSessionSupported("immersive-vr").then(function (supported) {
      if (!supported) {
        vrUnavailable("no headset", "the browser has WebXR but no immersive-vr device: connect the headset and start its runtime (SteamVR, OpenXR)");
        return;
      }
      vrButton.disabled = false;
      vrButton.textContent = "Enter VR";
      vrButton.title = "";
      consoleState.vrUnavailable = null;
    }).catch(function (error) { vrUnavailable("the check failed", String(error)); });
  }
  vrButton.addEventListener("click", function () {
    if (consoleState.xr.session) { consoleState.xr.session.end(); return; }
    navigator.xr.requestSession("immersive-vr", { optionalFeatures: ["local-floor"] }).then(startXR)
      .catch(function (error) { showMessage("cannot enter VR: " + error); });
  });
  // The headset's horizontal looking direction in W (unit 2-vector). XR space is three.js's (y up);
  // MeshCat shows W in it as x_three = x_W, y_three = z_W, z_three = -y_W.
  function viewForward(pose) {
    if (!pose) return null;
    var o = pose.transform.orientation;
    var f = new MeshCat.THREE.Vector3(0, 0, -1).applyQuaternion(new MeshCat.THREE.Quaternion(o.x, o.y, o.z, o.w));
    var x = f.x, y = -f.z, n = Math.hypot(x, y);
    return n > 1e-6 ? [x / n, y / n] : null;
  }
  // Put the user on the virtual ground (W z = 0 at the XR floor), 1.5 m from the vehicle, facing it
  // (the user looks along W +y at first).
  function placeUser() {
    var THREE = MeshCat.THREE, scene = viewer.scene;
    try {
      var vehicle = viewer.scene_tree.find(["meshcat", "body_axes"]).object, w = new THREE.Vector3();
      scene.updateMatrixWorld(true);
      vehicle.getWorldPosition(w);
      var height = consoleState.state ? consoleState.state.p_WB[2] : w.y;
      scene.position.set(scene.position.x - w.x, scene.position.y + height - w.y, scene.position.z - 1.5 - w.z);
    } catch (error) { showMessage("VR: could not place the view: " + error); }
  }
  function startXR(session) {
    var renderer = viewer.renderer, xr = consoleState.xr;
    xr.scenePosition = viewer.scene.position.clone();
    placeUser();
    var hands = {};
    ["left", "right"].forEach(function (side) {
      var ball = new MeshCat.THREE.Mesh(new MeshCat.THREE.SphereGeometry(0.025, 12, 8),
        new MeshCat.THREE.MeshBasicMaterial({ color: side === "right" ? 0xff6f00 : 0x1e88e5 }));
      ball.visible = false;
      viewer.scene.add(ball);   // drawn where the controller is: XR space mapped into the scene's frame
      hands[side] = ball;
    });
    xr.hands = hands;
    xr.panel = makeVrPanel();
    if (consoleState.state) drawVrPanel(xr.panel, consoleState.state);
    renderer.xr.enabled = true;
    renderer.xr.setReferenceSpaceType("local-floor");
    renderer.xr.setSession(session);
    xr.session = session;
    vrButton.textContent = "Exit VR";
    session.requestReferenceSpace("local-floor").catch(function () { return session.requestReferenceSpace("local"); })
      .then(function (space) { xr.space = space; });
    // While presenting, three.js's XR manager drives the frames: draw and read the controllers in them.
    renderer.setAnimationLoop(function (time, frame) {
      renderer.render(viewer.scene, viewer.camera);
      if (!frame || !xr.space) return;
      var sources = [];
      for (var i = 0; i < session.inputSources.length; i++) {
        var source = session.inputSources[i], entry = { handedness: source.handedness, gamepad: source.gamepad, position: null };
        var space = source.gripSpace || source.targetRaySpace, pose = space ? frame.getPose(space, xr.space) : null;
        if (pose) { var p = pose.transform.position; entry.position = [p.x, p.y, p.z]; }
        var hand = xr.hands[source.handedness];
        if (hand) {
          hand.visible = entry.position !== null;
          if (entry.position) hand.position.copy(viewer.scene.worldToLocal(new MeshCat.THREE.Vector3(p.x, p.y, p.z)));
        }
        sources.push(entry);
      }
      xrFrame = { sources: sources, forward_W: viewForward(frame.getViewerPose(xr.space)) };
      consoleState.xrFrame = xrFrame;
    });
    session.addEventListener("end", function () {
      // The XR session ending is a failsafe: the vehicle holds (PX4-like).
      stopSending();
      send({ type: "failsafe", reason: "XR session ended" });
      renderer.setAnimationLoop(null);
      Object.keys(xr.hands).forEach(function (side) { viewer.scene.remove(xr.hands[side]); });
      viewer.camera.remove(xr.panel.mesh);
      xr.panel.texture.dispose(); xr.panel = null;
      viewer.scene.position.copy(xr.scenePosition);
      xr.session = null; xrFrame = null; xr.gripping = false; xr.gripOrigin = null; xr.target = null;
      vrButton.textContent = "Enter VR";
    });
  }
  setupXR();
})();
