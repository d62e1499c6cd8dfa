// prehension web viewer: a Canvas 2-D perspective wireframe renderer fed by the
// gateway's WebSocket (/ws). No library, no network access beyond this page's own
// server. World frame: metres, Z up (docs/protocol.md). Messages: see docs/web_viewer.md.
"use strict";
(function () {
  const PALETTE = ["#4ea1ff", "#ffb000", "#c678dd", "#56d4c8", "#f78c6c", "#e5e07b", "#ff79c6", "#9aa5ff"];
  const COLORS = {
    background: "#15181d", grid: "#262b33", sensor: "#8a8f98", active: "#ff3b30",
    object: "#6ad46a", label: "#d7dae0",
  };
  const FOV = 50 * Math.PI / 180;
  const NEAR = 0.05;

  const state = { models: {}, postures: {}, scene: null, events: [], gateway: null };
  const stats = {
    messages: 0, postures: 0, draws: 0, postureRate: 0, drawRate: 0,
    latencyMs: null, gatewayLatencyMs: null, captureLatencyMs: null, connected: false,
    seq: {},
  };
  const params = new URLSearchParams(location.search);
  const num = (key, fallback) => {
    const v = parseFloat(params.get(key));
    return Number.isFinite(v) ? v : fallback;
  };
  const camera = {
    yaw: num("yaw", 25) * Math.PI / 180,   // eye direction around Z, from +X
    pitch: num("pitch", 15) * Math.PI / 180,
    dist: num("dist", 0), target: [0, 0, 1], fitted: false,
  };
  if (params.get("target")) {
    const t = params.get("target").split(",").map(Number);
    if (t.length === 3 && t.every(Number.isFinite)) { camera.target = t; camera.fitted = true; }
  }
  if (camera.dist > 0) camera.fitted = camera.fitted || !!params.get("target");
  if (!(camera.dist > 0)) camera.dist = 4;

  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const el = (id) => document.getElementById(id);
  let dirty = true;

  // ---- messages -------------------------------------------------------------

  // Base64 of little-endian float32 (the gateway's form of posture arrays).
  function f4(b64) {
    const bin = atob(b64);
    const dv = new DataView(new ArrayBuffer(bin.length));
    for (let i = 0; i < bin.length; i++) dv.setUint8(i, bin.charCodeAt(i));
    const out = new Float32Array(bin.length >> 2);
    for (let i = 0; i < out.length; i++) out[i] = dv.getFloat32(4 * i, true);
    return out;
  }

  function onMessage(msg) {
    stats.messages++;
    switch (msg.type) {
      case "model":
        state.models[msg.actor] = msg;
        break;
      case "posture": {
        msg.joints = f4(msg.joints);
        msg.sensors = f4(msg.sensors);
        state.postures[msg.actor] = msg;
        stats.postures++;
        stats.seq[msg.actor] = msg.seq;
        const now = Date.now();
        const smooth = (old, v) => (old === null ? v : old + 0.1 * (v - old));
        stats.latencyMs = smooth(stats.latencyMs, now - msg.t_ns / 1e6);
        stats.gatewayLatencyMs = smooth(stats.gatewayLatencyMs, (msg.t_gw_ns - msg.t_ns) / 1e6);
        if (msg.source) stats.captureLatencyMs = smooth(stats.captureLatencyMs, now - msg.source.t_capture_ns / 1e6);
        break;
      }
      case "scene":
        state.scene = msg;
        break;
      case "event":
        state.events.push(msg);
        if (state.events.length > 6) state.events.shift();
        renderEvents();
        break;
      case "gateway":
        state.gateway = msg;
        break;
      default:
        return;
    }
    if (!camera.fitted && msg.type === "posture") fit();
    dirty = true;
  }

  let retry = 500;
  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.onopen = () => { stats.connected = true; retry = 500; setStatus(); };
    ws.onmessage = (e) => {
      let msg;
      try { msg = JSON.parse(e.data); } catch (err) { return; }
      onMessage(msg);
    };
    ws.onclose = () => {
      stats.connected = false; setStatus();
      setTimeout(connect, retry);
      retry = Math.min(retry * 2, 5000);
    };
  }

  function setStatus() {
    const s = el("status");
    s.textContent = stats.connected ? "live" : "disconnected";
    s.className = "status " + (stats.connected ? "on" : "off");
  }

  // ---- actors and colours ---------------------------------------------------

  function visibleActors() {
    const known = Object.keys(state.postures);
    if (state.scene) return state.scene.actors.filter((a) => state.postures[a]);
    return known.sort();
  }

  function actorColor(name) {
    const order = state.scene ? state.scene.actors : Object.keys(state.postures).sort();
    const i = order.indexOf(name);
    return PALETTE[(i < 0 ? 0 : i) % PALETTE.length];
  }

  // ---- camera and projection -----------------------------------------------

  function eyeBasis() {
    const cp = Math.cos(camera.pitch), sp = Math.sin(camera.pitch);
    const dir = [cp * Math.cos(camera.yaw), cp * Math.sin(camera.yaw), sp];
    const t = camera.target;
    const eye = [t[0] + camera.dist * dir[0], t[1] + camera.dist * dir[1], t[2] + camera.dist * dir[2]];
    const f = [-dir[0], -dir[1], -dir[2]];
    let r = [f[1], -f[0], 0];  // f x Z
    const rn = Math.hypot(r[0], r[1]) || 1;
    r = [r[0] / rn, r[1] / rn, 0];
    const u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
    return { eye, f, r, u };
  }

  let view = null;  // {eye, f, r, u, cx, cy, focal}
  function project(p) {
    const d0 = p[0] - view.eye[0], d1 = p[1] - view.eye[1], d2 = p[2] - view.eye[2];
    const z = d0 * view.f[0] + d1 * view.f[1] + d2 * view.f[2];
    if (z < NEAR) return null;
    const x = d0 * view.r[0] + d1 * view.r[1] + d2 * view.r[2];
    const y = d0 * view.u[0] + d1 * view.u[1] + d2 * view.u[2];
    return [view.cx + view.focal * x / z, view.cy - view.focal * y / z, z];
  }

  function fit() {
    let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const add = (x, y, z) => {
      lo = [Math.min(lo[0], x), Math.min(lo[1], y), Math.min(lo[2], z)];
      hi = [Math.max(hi[0], x), Math.max(hi[1], y), Math.max(hi[2], z)];
    };
    for (const name of visibleActors()) {
      const j = state.postures[name].joints;
      for (let i = 0; i + 2 < j.length; i += 3) add(j[i], j[i + 1], j[i + 2]);
      const m = state.models[name];
      if (m) add(m.base[3], m.base[7], m.base[11]);
    }
    if (state.scene) for (const o of state.scene.objects) if (o.pose) add(o.pose[3], o.pose[7], o.pose[11]);
    if (!Number.isFinite(lo[0])) return;
    camera.target = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
    const radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) + 0.15;
    camera.dist = Math.max(0.5, 1.0 * radius / Math.sin(FOV / 2));
    camera.fitted = true;
    dirty = true;
  }

  // ---- geometry helpers -----------------------------------------------------

  function apply(m, p) {  // 4x4 row-major pose times point
    return [m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
            m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
            m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11]];
  }

  function mul(a, b) {
    const out = new Array(16);
    for (let i = 0; i < 4; i++) for (let j = 0; j < 4; j++) {
      out[4 * i + j] = a[4 * i] * b[j] + a[4 * i + 1] * b[4 + j] + a[4 * i + 2] * b[8 + j] + a[4 * i + 3] * b[12 + j];
    }
    return out;
  }

  function flatPose(p) {  // a composite part's pose: 16 numbers or 4 rows
    if (!Array.isArray(p)) return null;
    const flat = p.flat();
    return flat.length === 16 && flat.every(Number.isFinite) ? flat : null;
  }

  function segment(a, b) {
    const pa = project(a), pb = project(b);
    if (!pa || !pb) return;
    ctx.moveTo(pa[0], pa[1]);
    ctx.lineTo(pb[0], pb[1]);
  }

  function polyline(points, closed) {
    for (let i = 0; i + 1 < points.length; i++) segment(points[i], points[i + 1]);
    if (closed && points.length > 2) segment(points[points.length - 1], points[0]);
  }

  function ring(m, radius, z, axis) {  // a circle in the local plane normal to `axis`
    const pts = [];
    for (let k = 0; k < 24; k++) {
      const a = 2 * Math.PI * k / 24, c = radius * Math.cos(a), s = radius * Math.sin(a);
      const local = axis === 2 ? [c, s, z] : axis === 1 ? [c, z, s] : [z, c, s];
      pts.push(apply(m, local));
    }
    polyline(pts, true);
  }

  function box(m, lo, hi) {
    const c = [];
    for (let i = 0; i < 8; i++) c.push(apply(m, [i & 1 ? hi[0] : lo[0], i & 2 ? hi[1] : lo[1], i & 4 ? hi[2] : lo[2]]));
    const edges = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]];
    for (const [a, b] of edges) segment(c[a], c[b]);
  }

  function positive(v, fallback) { return Number.isFinite(v) && v > 0 ? v : fallback; }

  // Adds the wireframe of one shape to the current path; returns false if unknown.
  function shapePath(shape, p, m, item, depth) {
    p = p || {};
    switch (shape) {
      case "cube": {
        const h = positive(p.size, 0.05) / 2;
        box(m, [-h, -h, -h], [h, h, h]);
        return true;
      }
      case "box": {
        const e = Array.isArray(p.extents) && p.extents.length === 3 ? p.extents : [0.1, 0.1, 0.1];
        box(m, e.map((v) => -v / 2), e.map((v) => v / 2));
        return true;
      }
      case "sphere": {
        const r = positive(p.radius, 0.05);
        ring(m, r, 0, 2); ring(m, r, 0, 1); ring(m, r, 0, 0);
        return true;
      }
      case "cylinder":
      case "frustum": {
        const hh = positive(p.height, 0.1) / 2;
        const rb = shape === "cylinder" ? positive(p.radius, 0.05) : positive(p.bottom_radius, 0.05);
        const rt = shape === "cylinder" ? rb : (Number.isFinite(p.top_radius) && p.top_radius >= 0 ? p.top_radius : rb);
        ring(m, rb, -hh, 2);
        if (rt > 0) ring(m, rt, hh, 2);
        for (let k = 0; k < 6; k++) {
          const a = 2 * Math.PI * k / 6;
          segment(apply(m, [rb * Math.cos(a), rb * Math.sin(a), -hh]), apply(m, [rt * Math.cos(a), rt * Math.sin(a), hh]));
        }
        return true;
      }
      case "mesh": {
        const g = (item && item.mesh) || {};
        if (g.vertices && g.edges) {
          const v = g.vertices, e = g.edges;
          for (let k = 0; k + 1 < e.length; k += 2) {
            const a = 3 * e[k], b = 3 * e[k + 1];
            segment(apply(m, [v[a], v[a + 1], v[a + 2]]), apply(m, [v[b], v[b + 1], v[b + 2]]));
          }
        } else if (g.bounds) {
          box(m, g.bounds[0], g.bounds[1]);
        } else {
          const s = 0.05;  // only a path was sent: mark the pose
          segment(apply(m, [-s, 0, 0]), apply(m, [s, 0, 0]));
          segment(apply(m, [0, -s, 0]), apply(m, [0, s, 0]));
          segment(apply(m, [0, 0, -s]), apply(m, [0, 0, s]));
        }
        return true;
      }
      case "composite": {
        if (depth > 8 || !item || !Array.isArray(item.parts)) return false;
        for (const part of item.parts) {
          const pm = flatPose(part.pose);
          shapePath(part.shape, part.params, pm ? mul(m, pm) : m, part, depth + 1);
        }
        return true;
      }
      default:
        return false;
    }
  }

  // ---- drawing ----------------------------------------------------------------

  function drawGrid() {
    const cx = Math.round(camera.target[0]), cy = Math.round(camera.target[1]);
    ctx.strokeStyle = COLORS.grid;
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let k = -6; k <= 6; k++) {
      segment([cx + k * 0.5, cy - 3, 0], [cx + k * 0.5, cy + 3, 0]);
      segment([cx - 3, cy + k * 0.5, 0], [cx + 3, cy + k * 0.5, 0]);
    }
    ctx.stroke();
  }

  function label(p, text, color) {
    const q = project(p);
    if (!q) return;
    ctx.fillStyle = color;
    ctx.fillText(text, q[0] + 6, q[1] - 6);
  }

  function drawObjects() {
    if (!state.scene) return;
    ctx.font = "11px system-ui, sans-serif";
    for (const o of state.scene.objects) {
      if (!o.pose) continue;
      ctx.strokeStyle = COLORS.object;
      ctx.lineWidth = o.held_by ? 2.5 : 1.5;
      ctx.beginPath();
      const known = shapePath(o.shape, o.params, o.pose, o, 0);
      if (!known) box(o.pose, [-0.03, -0.03, -0.03], [0.03, 0.03, 0.03]);
      ctx.stroke();
      label([o.pose[3], o.pose[7], o.pose[11]], o.name + (o.held_by ? " (" + o.held_by + ")" : ""), COLORS.object);
    }
  }

  function drawActor(name) {
    const posture = state.postures[name], model = state.models[name];
    const color = actorColor(name);
    const j = posture.joints;
    const k = j.length / 3;
    const joint = (i) => [j[3 * i], j[3 * i + 1], j[3 * i + 2]];
    ctx.lineCap = "round";
    if (model && model.joint_parents.length === k) {
      if (model.base && k > 0) {  // a thin stand from the root to the floor point
        ctx.strokeStyle = color; ctx.lineWidth = 1; ctx.setLineDash([4, 4]);
        ctx.beginPath(); segment(joint(0), [model.base[3], model.base[7], model.base[11]]); ctx.stroke();
        ctx.setLineDash([]);
      }
      ctx.strokeStyle = color;
      ctx.lineWidth = 3;
      ctx.beginPath();
      model.joint_parents.forEach((p, i) => { if (p >= 0) segment(joint(p), joint(i)); });
      ctx.stroke();
    }
    const s = posture.sensors;
    ctx.lineWidth = 1;
    for (let i = 0; 4 * i + 3 < s.length; i++) {
      const q = project([s[4 * i], s[4 * i + 1], s[4 * i + 2]]);
      if (!q) continue;
      const r = Math.max(1.5, view.focal * s[4 * i + 3] / q[2]);
      ctx.beginPath();
      ctx.arc(q[0], q[1], r, 0, 2 * Math.PI);
      if (posture.active[i]) { ctx.fillStyle = COLORS.active; ctx.fill(); }
      else { ctx.strokeStyle = COLORS.sensor; ctx.stroke(); }
    }
    // What each hand holds: a dashed line from its hand center to the object.
    if (model && state.scene) {
      for (const side of ["left", "right"]) {
        const h = posture.hands && posture.hands[side];
        if (!h || !h.object) continue;
        const o = state.scene.objects.find((x) => x.name === h.object);
        const hc = model.joint_names.indexOf((side === "left" ? "l_" : "r_") + "hand_center");
        if (!o || !o.pose || hc < 0 || hc >= k) continue;
        ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.setLineDash([3, 3]);
        ctx.beginPath(); segment(joint(hc), [o.pose[3], o.pose[7], o.pose[11]]); ctx.stroke();
        ctx.setLineDash([]);
      }
    }
    if (model && k > 2) label(joint(2), name, color);
  }

  function draw() {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = COLORS.background;
    ctx.fillRect(0, 0, w, h);
    view = Object.assign(eyeBasis(), { cx: w / 2, cy: h / 2, focal: (h / 2) / Math.tan(FOV / 2) });
    drawGrid();
    drawObjects();
    ctx.font = "12px system-ui, sans-serif";
    for (const name of visibleActors()) drawActor(name);
    stats.draws++;
  }

  // ---- HUD ----------------------------------------------------------------------

  const fmt = (v) => (v === null ? "–" : v.toFixed(1) + " ms");

  let hudAt = 0;
  function renderHud(now) {
    el("posture-count").textContent = String(stats.postures);
    document.title = "prehension viewer · " + stats.postures + " postures";
    if (now - hudAt < 200) return;  // the rest changes slowly: 5 refreshes a second
    hudAt = now;
    el("posture-rate").textContent = stats.postureRate.toFixed(0);
    el("draw-rate").textContent = stats.drawRate.toFixed(0);
    el("latency").textContent = fmt(stats.latencyMs) + (stats.gatewayLatencyMs === null ? "" : " (at gateway " + fmt(stats.gatewayLatencyMs) + ")");
    el("capture-latency").textContent = fmt(stats.captureLatencyMs);
    const g = state.gateway;
    if (g) {
      const dropped = Object.values(g.dropped || {}).reduce((a, b) => a + b, 0);
      el("gateway").textContent = g.received + " in · " + dropped + " dropped · " + g.clients + " tab(s)";
    }
    const box = el("actors");
    box.textContent = "";
    for (const name of visibleActors()) {
      const p = state.postures[name];
      const row = document.createElement("div");
      row.className = "actor";
      const sw = document.createElement("span");
      sw.className = "sw"; sw.style.background = actorColor(name);
      const m = state.models[name];
      // Bones need the model's joint tree, with one parent per posture joint.
      const note = !m ? " · no model yet" : m.joint_parents.length * 3 !== p.joints.length ? " · model/posture mismatch" : "";
      row.append(sw, name + " · seq " + p.seq + note);
      const hands = document.createElement("div");
      hands.className = "hands";
      hands.textContent = ["right", "left"].filter((s) => p.hands && p.hands[s]).map((s) => {
        const h = p.hands[s];
        return s + ": " + h.phase + (h.object ? " " + h.object : "") + (h.strategy ? " (" + h.strategy + ")" : "");
      }).join(" · ");
      row.append(hands);
      box.append(row);
    }
  }

  function renderEvents() {
    const box = el("events");
    box.textContent = "";
    for (const e of state.events) {
      const d = e.details || {};
      const row = document.createElement("div");
      row.textContent = new Date(e.t_ns / 1e6).toLocaleTimeString() + "  " + e.kind +
        (d.actor ? " " + d.actor : "") + (d.object ? " " + d.object : "");
      box.append(row);
    }
  }

  // ---- interaction ----------------------------------------------------------

  let drag = null;
  canvas.addEventListener("pointerdown", (e) => {
    drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan && view) {
      const s = camera.dist / view.focal;
      for (let i = 0; i < 3; i++) camera.target[i] += s * (-dx * view.r[i] + dy * view.u[i]);
    } else {
      camera.yaw -= dx * 0.01;
      camera.pitch = Math.max(-1.5, Math.min(1.5, camera.pitch + dy * 0.01));
    }
    camera.fitted = true;
    dirty = true;
  });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    camera.dist = Math.max(0.2, Math.min(100, camera.dist * Math.exp(e.deltaY * 0.001)));
    dirty = true;
  }, { passive: false });
  canvas.addEventListener("dblclick", fit);
  window.addEventListener("keydown", (e) => { if (e.key === "f" || e.key === "F") fit(); });
  window.addEventListener("resize", () => { dirty = true; });

  // ---- loop -----------------------------------------------------------------------

  let windowStart = performance.now(), windowPostures = 0, windowDraws = 0;
  function frame() {
    if (dirty) { dirty = false; draw(); }
    const now = performance.now();
    if (now - windowStart >= 1000) {
      stats.postureRate = (stats.postures - windowPostures) * 1000 / (now - windowStart);
      stats.drawRate = (stats.draws - windowDraws) * 1000 / (now - windowStart);
      windowStart = now; windowPostures = stats.postures; windowDraws = stats.draws;
    }
    renderHud(now);
    requestAnimationFrame(frame);
  }

  window.prehensionViewer = { state, stats, camera, fit };
  setStatus();
  connect();
  requestAnimationFrame(frame);
})();
