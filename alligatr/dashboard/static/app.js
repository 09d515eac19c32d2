// alligatr dashboard: draws the frames the server pushes; sends the operator's commands.
// Plain JavaScript, no library, nothing fetched from outside this server.
"use strict";

const SENSOR_COLORS = ["rgba(11,83,148,0.13)", "rgba(27,120,55,0.16)", "rgba(179,88,6,0.14)"];
const CHI2_95 = Math.sqrt(5.991); // the 95 % ellipse of a 2-D normal, in standard deviations

let layout = null;
let KIND_COLORS = {}; // each kind's colour, from the layout (the report's and the plots')
let last = null;
let phaseColor = {};
let received = [];
let ended = false;

const $ = (id) => document.getElementById(id);

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function fmt(v, digits) {
  if (v === null || v === undefined) return "-";
  if (typeof v === "boolean") return v ? "true" : "false";
  if (typeof v === "number") return v.toFixed(digits === undefined ? 2 : digits);
  return String(v);
}

// -- the map

function bounds() {
  const f = layout.field;
  const [hx, hy] = f.home_m;
  const x0 = Math.min(0, hx) - 6, x1 = Math.max(f.width_m, hx) + 6;
  const y0 = Math.min(0, hy) - 6, y1 = Math.max(f.length_m, hy) + 6;
  const span = Math.max(x1 - x0, y1 - y0);
  return { x0, y0, span };
}

function drawMap(frame) {
  const canvas = $("map");
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height;
  const b = bounds();
  const s = W / b.span;
  const px = (x, y) => [(x - b.x0) * s, H - (y - b.y0) * s];
  ctx.clearRect(0, 0, W, H);
  const f = layout.field;
  // a 5 m grid inside the field
  ctx.strokeStyle = "#e6eadf"; ctx.lineWidth = 1;
  for (let x = 0; x <= f.width_m + 1e-6; x += 5) {
    ctx.beginPath(); ctx.moveTo(...px(x, 0)); ctx.lineTo(...px(x, f.length_m)); ctx.stroke();
  }
  for (let y = 0; y <= f.length_m + 1e-6; y += 5) {
    ctx.beginPath(); ctx.moveTo(...px(0, y)); ctx.lineTo(...px(f.width_m, y)); ctx.stroke();
  }
  // the geofence: the field's edge
  ctx.strokeStyle = "#c0392b"; ctx.lineWidth = 2; ctx.setLineDash([8, 4]);
  const [fx0, fy0] = px(0, f.length_m);
  ctx.strokeRect(fx0, fy0, f.width_m * s, f.length_m * s);
  ctx.setLineDash([]);
  ctx.fillStyle = "#c0392b"; ctx.font = "12px system-ui, sans-serif";
  ctx.fillText(`geofence ${f.width_m.toFixed(1)} x ${f.length_m.toFixed(1)} m, ` +
               `${f.altitude_m[0].toFixed(1)}-${f.altitude_m[1].toFixed(1)} m up`,
               fx0 + 4, fy0 - 6);
  // the pad
  const [hx, hy] = px(...f.home_m);
  ctx.fillStyle = "#2d3e50"; ctx.fillRect(hx - 7, hy - 7, 14, 14);
  ctx.fillStyle = "#fff"; ctx.font = "bold 11px system-ui, sans-serif"; ctx.fillText("H", hx - 4, hy + 4);
  ctx.fillStyle = "#2d3e50"; ctx.font = "12px system-ui, sans-serif"; ctx.fillText("pad", hx + 10, hy + 4);
  if (!frame) return;
  // the cameras' footprints
  let i = 0;
  for (const sensor of layout.sensors) {
    const poly = (frame.footprints || {})[sensor];
    const color = SENSOR_COLORS[i++ % SENSOR_COLORS.length];
    if (!poly) continue;
    ctx.fillStyle = color; ctx.strokeStyle = color.replace(/0\.1\d\)/, "0.6)");
    ctx.beginPath();
    poly.forEach(([x, y], k) => (k ? ctx.lineTo(...px(x, y)) : ctx.moveTo(...px(x, y))));
    ctx.closePath(); ctx.fill(); ctx.stroke();
  }
  // the track, coloured by phase
  const track = frame.track || [];
  ctx.lineWidth = 2.5;
  for (let k = 1; k < track.length; k++) {
    const phase = layout.phases[track[k][2]];
    ctx.strokeStyle = phase ? phase.color : "#888";
    ctx.beginPath(); ctx.moveTo(...px(track[k - 1][0], track[k - 1][1]));
    ctx.lineTo(...px(track[k][0], track[k][1])); ctx.stroke();
  }
  // the targets: truth, and each kind's estimate with its 95 % ellipse and the requirement
  for (const [name, t] of Object.entries(frame.targets || {})) {
    if (t.truth) {
      const [tx, ty] = px(t.truth[0], t.truth[1]);
      ctx.strokeStyle = "#111"; ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.arc(tx, ty, 6, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(tx - 4, ty - 4); ctx.lineTo(tx + 4, ty + 4);
      ctx.moveTo(tx + 4, ty - 4); ctx.lineTo(tx - 4, ty + 4); ctx.stroke();
      ctx.fillStyle = "#111"; ctx.fillText(`${name} (truth)`, tx + 9, ty - 6);
    }
    let row = 0;
    for (const [kind, e] of Object.entries(t.estimates || {})) {
      const [ex, ey] = px(e.x_m, e.y_m);
      const color = KIND_COLORS[kind] || "#333";
      ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineWidth = 1.5;
      const req = (layout.required_two_drms_m || {})[kind];
      if (req) { // the requirement's circle, dashed
        ctx.setLineDash([3, 3]); ctx.beginPath(); ctx.arc(ex, ey, req * s, 0, 2 * Math.PI);
        ctx.stroke(); ctx.setLineDash([]);
      }
      const el = ellipse(e.covariance_m2);
      ctx.save(); ctx.translate(ex, ey); ctx.rotate(-el.angle);
      ctx.beginPath();
      ctx.ellipse(0, 0, Math.max(el.a * s, 1.5), Math.max(el.b * s, 1.5), 0, 0, 2 * Math.PI);
      ctx.globalAlpha = 0.35; ctx.fill(); ctx.globalAlpha = 1; ctx.stroke(); ctx.restore();
      ctx.beginPath(); ctx.arc(ex, ey, 2.5, 0, 2 * Math.PI); ctx.fill();
      // a short label, each kind on its own side (the table says the rest)
      const [lx, ly] = [[-14, 16], [6, 16], [-4, 28]][row++ % 3];
      ctx.font = "bold 11px system-ui, sans-serif";
      ctx.fillText(kind[0].toUpperCase(), ex + lx, ey + ly);
      ctx.font = "12px system-ui, sans-serif";
    }
  }
  // the drone, pointing along its heading
  const d = frame.drone;
  if (d && d.x_m !== null && d.x_m !== undefined) {
    const [dx, dy] = px(d.x_m, d.y_m);
    const yaw = d.yaw_rad || 0;
    ctx.save(); ctx.translate(dx, dy); ctx.rotate(-yaw);
    ctx.fillStyle = "#111"; ctx.beginPath();
    ctx.moveTo(12, 0); ctx.lineTo(-8, 7); ctx.lineTo(-4, 0); ctx.lineTo(-8, -7); ctx.closePath();
    ctx.fill(); ctx.restore();
  }
}

function ellipse(cov) {
  // semi-axes (metres) and angle (radians, from east) of the 95 % ellipse
  const a = cov[0][0], b = cov[0][1], c = cov[1][1];
  const mid = (a + c) / 2, r = Math.sqrt(((a - c) / 2) ** 2 + b * b);
  const l1 = Math.max(mid + r, 0), l2 = Math.max(mid - r, 0);
  return { a: CHI2_95 * Math.sqrt(l1), b: CHI2_95 * Math.sqrt(l2), angle: 0.5 * Math.atan2(2 * b, a - c) };
}

// -- the panels

function drawVehicle(frame) {
  const d = frame.drone || {};
  const rows = [
    ["mode", d.mode || "-"], ["armed", fmt(d.armed)],
    ["altitude", d.z_m === null || d.z_m === undefined ? "-" : `${d.z_m.toFixed(1)} m (${(d.z_m / 0.3048).toFixed(0)} ft)`],
    ["speed", d.speed_mps === undefined ? "-" : `${d.speed_mps.toFixed(1)} m/s`],
    ["battery", d.battery === null || d.battery === undefined ? "-" : `${(100 * d.battery).toFixed(0)} %`],
    ["link age", frame.link_age_s === null || frame.link_age_s === undefined ? "-" : `${frame.link_age_s.toFixed(1)} s`],
    ["focus", frame.focus || "-"],
  ];
  const table = $("vehicle");
  table.replaceChildren(...rows.map(([k, v]) => el("tr", {}, el("td", { class: "k" }, k), el("td", {}, v))));
}

function drawData(frame) {
  const box = $("data");
  const parts = [];
  for (const name of layout.targets) {
    const t = (frame.targets || {})[name] || { data_s: {} };
    parts.push(el("div", { class: "target" }, name));
    for (const kind of ["coarse", "fine", "joint"]) {
      const need = layout.thresholds_s[kind];
      const got = (t.data_s || {})[kind] || 0;
      const bar = el("div", { class: "bar" + (got >= need ? " done" : ""), "data-target": name, "data-kind": kind });
      const fill = el("div", {});
      fill.style.width = `${Math.min(100, (100 * got) / need)}%`;
      bar.append(fill, el("span", {}, `${kind} ${got.toFixed(1)} of ${need.toFixed(0)} s`));
      parts.push(bar);
    }
  }
  box.replaceChildren(...parts);
}

function drawEstimates(frame) {
  const rows = [el("tr", {}, ...["target", "kind", "x, y (m)", "2DRMS", "required", "off truth", "used"]
    .map((h) => el("th", {}, h)))];
  for (const name of layout.targets) {
    const t = (frame.targets || {})[name] || {};
    for (const kind of ["coarse", "fine", "joint"]) {
      const e = (t.estimates || {})[kind];
      if (!e) continue;
      const req = (layout.required_two_drms_m || {})[kind];
      const over = req !== undefined && e.two_drms_m > req;
      const row = el("tr", { class: over ? "over" : "", "data-target": name, "data-kind": kind },
        el("td", {}, name), el("td", {}, el("span", { class: "kind", style: `color:${KIND_COLORS[kind]}` }, kind)),
        el("td", {}, `${e.x_m.toFixed(2)}, ${e.y_m.toFixed(2)}`),
        el("td", {}, `${e.two_drms_m.toFixed(2)} m`), el("td", {}, req === undefined ? "-" : `${req.toFixed(1)} m`),
        el("td", {}, e.error_m === null || e.error_m === undefined ? "-" : `${e.error_m.toFixed(2)} m`),
        el("td", {}, String(e.used)));
      rows.push(row);
    }
  }
  $("estimates").replaceChildren(...rows);
  $("estimates-none").hidden = rows.length > 1;
}

function drawGuards(frame) {
  $("guards-phase").textContent = frame.phase;
  const rows = (frame.guards || []).map((g) => {
    const value = g.value === true ? "true" : g.value === false ? "false" : "unknown";
    const proposed = frame.proposal && frame.proposal.endsWith(`-> ${g.to}: ${g.when}`);
    const sig = g.signals.map(([n, v]) => `${n} = ${fmt(v)}`).join(", ");
    return el("tr", { class: value + (proposed ? " proposed" : "") },
      el("td", { class: "v" }, value),
      el("td", {}, el("div", { class: "when" }, `-> ${g.to}: ${g.safety ? `[${g.name}] ` : ""}${g.when}`),
        el("div", { class: "sig" }, sig)));
  });
  $("guards").replaceChildren(...rows);
  const vote = (frame.vote || []).map((v) => v || "-").join(", ");
  $("vote").textContent = frame.proposal ? `proposed: ${frame.proposal}; vote: ${vote}` : `vote: ${vote || "-"}`;
}

function drawLog(frame) {
  const items = (frame.events || []).slice().reverse().map((e) =>
    el("li", { class: `ev-${e.kind}` }, el("span", { class: "t" }, `${e.time_s.toFixed(1)} s`), `${e.kind}: ${e.text}`));
  $("log").replaceChildren(...items);
}

function drawDiagram(frame) {
  for (const g of document.querySelectorAll("#diagram g.node")) {
    const title = g.querySelector("title");
    g.classList.toggle("current", !!title && title.textContent === frame.phase);
  }
}

function drawStatus(frame) {
  const s = frame.status || { kind: "waiting", text: "" };
  const box = $("status");
  box.className = `status ${s.kind}`;
  box.textContent = s.text + (frame.dropped ? ` (${frame.dropped} updates dropped)` : "");
  const phase = $("phase");
  phase.textContent = frame.phase;
  phase.style.background = phaseColor[frame.phase] || "#5b6773";
  $("time").textContent = `${frame.time_s.toFixed(1)} s`;
  ended = !!frame.ended;
  for (const b of document.querySelectorAll("#controls button")) b.disabled = ended;
}

function render(frame) {
  last = frame;
  drawStatus(frame);
  drawMap(frame);
  drawVehicle(frame);
  drawData(frame);
  drawGuards(frame);
  drawEstimates(frame);
  drawLog(frame);
  drawDiagram(frame);
}

// -- the controls

function token() {
  if (!layout.token_required) return null;
  let t = sessionStorage.getItem("alligatr-token");
  if (!t) {
    t = window.prompt("This dashboard is open to the network. Enter the token printed on the run's terminal:");
    if (t) sessionStorage.setItem("alligatr-token", t.trim());
  }
  return t ? t.trim() : null;
}

async function command(name) {
  const ack = $("ack");
  const body = { command: name };
  if (name === "abort") {
    if (!window.confirm("Abort the mission? The copter flies back to the pad and lands (RTL).")) {
      ack.className = ""; ack.textContent = "abort cancelled"; return;
    }
    body.confirm = true;
  }
  const headers = { "Content-Type": "application/json" };
  const t = token();
  if (layout.token_required && !t) { ack.className = "bad"; ack.textContent = `${name}: no token given`; return; }
  if (t) headers.Authorization = `Bearer ${t}`;
  ack.className = ""; ack.textContent = `${name}: sent...`;
  try {
    const r = await fetch("/api/command", { method: "POST", headers, body: JSON.stringify(body) });
    const reply = await r.json();
    if (r.status === 401) sessionStorage.removeItem("alligatr-token");
    ack.className = reply.accepted ? "ok" : reply.accepted === false ? "bad" : "";
    ack.textContent = `${name}: ${reply.accepted ? "done" : reply.accepted === false ? "refused" : "queued"}: ${reply.outcome}`;
  } catch (err) {
    ack.className = "bad"; ack.textContent = `${name}: not sent: ${err}`;
  }
}

// -- live and recorded

function live() {
  const source = new EventSource("/api/events");
  source.onmessage = (e) => {
    const now = performance.now();
    received.push(now);
    received = received.filter((t) => now - t < 1000);
    $("rate").textContent = `${received.length} updates/s`;
    if (e.data) render(JSON.parse(e.data));
  };
  source.onerror = () => {
    const box = $("status");
    if (ended) {
      box.className = "status ended";
      box.textContent = `${last && last.status ? last.status.text : "the mission ended"}; the run has stopped serving`;
      source.close();
    } else {
      box.className = "status gone";
      box.textContent = "NO CONNECTION to the run: the program stopped or the network dropped; retrying...";
    }
  };
}

async function recorded() {
  $("controls").hidden = true;
  $("slider-box").hidden = false;
  const timeline = await (await fetch("/api/timeline")).json();
  const slider = $("slider");
  slider.max = String(Math.max(0, timeline.length - 1));
  let playing = null;
  let pending = null;
  async function show(i) {
    pending = i;
    const r = await fetch(`/api/frame?i=${i}`);
    if (pending !== i) return;
    render(await r.json());
    $("slider-time").textContent = `${timeline[i].time_s.toFixed(1)} s, ${timeline[i].phase}`;
  }
  slider.addEventListener("input", () => show(Number(slider.value)));
  $("play").addEventListener("click", () => {
    if (playing) { clearInterval(playing); playing = null; $("play").textContent = "play"; return; }
    $("play").textContent = "pause";
    playing = setInterval(() => {
      const i = Number(slider.value) + 1;
      if (i >= timeline.length) { clearInterval(playing); playing = null; $("play").textContent = "play"; return; }
      slider.value = String(i); show(i);
    }, 125);
  });
  if (timeline.length) show(0);
}

async function main() {
  layout = await (await fetch("/api/layout")).json();
  $("mission").textContent = layout.mission;
  $("mode").textContent = layout.mode === "live" ? "live" : "recorded flight";
  document.title = `alligatr: ${layout.mission}`;
  for (const p of layout.phases) phaseColor[p.name] = p.color;
  KIND_COLORS = layout.kind_colors || {};
  $("legend").replaceChildren("track by phase:", ...layout.phases.flatMap((p) => {
    const key = el("span", { class: "key" }); key.style.background = p.color;
    return [key, p.name];
  }));
  if (layout.diagram_svg) $("diagram").innerHTML = layout.diagram_svg;
  else $("diagram").textContent = "(no diagram: Graphviz's dot is not installed)";
  for (const b of document.querySelectorAll("#controls button")) {
    b.addEventListener("click", () => command(b.dataset.command));
  }
  drawMap(null);
  if (layout.mode === "live") live(); else recorded();
}

main();
