// The light follow view (server/live/lite.py): a followed tab's world, runs and playback
// drawn as SVG from one stream of server-sent events, updated only when new data comes
// (or the camera switch changes). No WebGL and no canvas: the browser repaints only what
// moved (a canvas in software is copied whole to the compositor at every change, ~6 ms a
// frame for a map this size), so a browser without a GPU keeps up in a millisecond or two.
"use strict";
const q = new URLSearchParams(location.search);
const enc = encodeURIComponent;
const target = q.get("class") ? "class/" + enc(q.get("class")) : enc(q.get("follow") || "");
const eventsUrl = "/live/follow/" + target + "/events";
const el = (id) => document.getElementById(id);
const svg = el("map");
const NS = "http://www.w3.org/2000/svg";
const followCam = el("follow-cam");
let world = null;  // the map, obstacles, start, goal, palette (with each world change)
let d = null;  // the runs, the movers' time, the cameras, the texts (every tick)
const tiles = new Map();  // ground tiles: id -> their <image> on the map
const texts = {};

{  // the full (WebGL) view of the same target, one click away
  const full = new URLSearchParams();
  if (q.get("class")) full.set("class", q.get("class"));
  full.set("follow", q.get("follow") || "");
  full.set("view", "full");
  el("full").href = "/?" + full.toString();
}

function setText(id, text) {
  if (texts[id] !== text) { texts[id] = text; el(id).textContent = text; }
}

function setHtml(id, html) {
  if (texts[id] !== html) { texts[id] = html; el(id).innerHTML = html; }
}

function cameraLine() {
  setText("camera", followCam.checked ? "Camera: the presenter's."
                                      : "Camera: the whole map (your own).");
}
followCam.addEventListener("change", () => { cameraLine(); schedule(); });

// Redraws follow the data, as often as this device manages. Four times a second the page
// asks for an animation frame and notes how late it comes: when frames come late (a busy
// device: a thin client, many tabs on one machine) the map is redrawn less often, down to
// once a second, and the stream asked for no more messages than that, so that the page
// itself stays responsive; when they come on time again, more often.
// `window.__lite.draws` counts the redraws, `.gap` is the current least gap (ms).
const pace = {gap: 0, late: 0};  // ms between redraws at least; smoothed frame lateness
window.__lite = {draws: 0, gap: 0, connects: 0};
setInterval(() => {
  const asked = performance.now();
  requestAnimationFrame(() => {
    pace.late = 0.7 * pace.late + 0.3 * (performance.now() - asked);
    if (pace.late > 50) pace.gap = Math.min(1000, Math.max(80, pace.gap * 1.5));
    else if (pace.late < 33) pace.gap = Math.max(0, pace.gap * 0.8 - 10);
    window.__lite.gap = pace.gap;
    askRate();
  });
}, 250);
let pending = false;
let lastDraw = -1e9;
function schedule() {
  if (pending) return;
  pending = true;
  setTimeout(() => requestAnimationFrame(() => {
    pending = false;
    lastDraw = performance.now();
    takeNew();
    draw();
    window.__lite.draws++;
  }), Math.max(0, lastDraw + pace.gap - performance.now()));
}
window.addEventListener("resize", schedule);

function escapeHtml(s) {
  return String(s).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);
}

let rows = [];  // the read-outs' value cells, made once
function panel(pn) {
  setText("title", `Following ${pn.title} · read only`);
  el("note").hidden = !pn.note;
  if (pn.note) setText("note", pn.note);
  if (pn.status !== undefined) setText("status", pn.status);
  if (pn.readouts) {
    if (rows.length !== pn.readouts.length) {
      el("readouts").innerHTML = pn.readouts.map(([k]) =>
        `<tr><td>${escapeHtml(k)}</td><td></td></tr>`).join("");
      rows = Array.from(el("readouts").querySelectorAll("td:last-child"));
    }
    pn.readouts.forEach(([, v], i) => { if (rows[i].textContent !== v) rows[i].textContent = v; });
  }
  const lg = pn.legend;
  el("legend").hidden = !lg || !lg.range;
  if (lg && lg.range) {
    setHtml("legend-text", lg.html);
    setText("bar-lo", lg.range[0].toFixed(2));
    setText("bar-hi", lg.range[1].toFixed(2));
  }
}

let worldText = "";
let worldVersion = 0;  // bumped when the world changes: its shapes are made again
let newPanel = null;  // the newest texts and ground tiles, taken up at the next redraw
const newTiles = new Map();
function onMessage(e) {
  const m = JSON.parse(e.data);
  if (m.world) {  // (a reconnected stream sends it again: the same, nothing to redo)
    const text = JSON.stringify(m.world);
    if (text !== worldText) { world = m.world; worldText = text; worldVersion++; }
  }
  for (const t of m.tiles || []) {
    if (tiles.get(t.id)?.src !== t.src) newTiles.set(t.id, t);
  }
  if (m.panel) newPanel = m.panel;
  if (m.d) d = m.d;
  schedule();
}

function takeNew() {  // at a redraw: the panel's texts, the ground tiles' images
  if (newPanel) { panel(newPanel); newPanel = null; }
  for (const t of newTiles.values()) {
    let tile = tiles.get(t.id);
    if (!tile) {
      const img = document.createElement("img");
      img.alt = "";
      el("ground").appendChild(img);
      tile = {img, box: t.box, key: ""};
      tiles.set(t.id, tile);
      img.onload = schedule;  // placed once its size is known
    }
    tile.box = t.box;
    tile.src = t.src;
    tile.img.src = t.src;
  }
  newTiles.clear();
}

// the stream sends at most one message every `every` ms: none this page could not draw
let source = null;
let every = 0;
let connected = 0;
const EVERY = [0, 100, 200, 400, 1000];
function askRate() {  // fewer messages while the device is busy, more after
  const want = EVERY.find((v) => v >= pace.gap * 0.9) ?? 1000;
  if (want === every || !source || performance.now() - connected < 8000) return;
  every = want;
  source.close();
  connect();
}
function connect() {
  connected = performance.now();
  window.__lite.connects++;
  source = new EventSource(eventsUrl + "?every_ms=" + every);
  source.onmessage = onMessage;
  source.onerror = async () => {
    if (source.readyState !== EventSource.CLOSED) return;  // it reconnects by itself
    // refused (no such tab or class, a full server): say why, try again later
    let why = "the server does not answer";
    try {
      const r = await fetch(eventsUrl, {headers: {Accept: "application/json"}});
      why = r.ok ? "" : ((await r.json()).detail || r.statusText);
      if (r.body) r.body.cancel();
    } catch (err) { /* the server is down: said as such */ }
    setText("status", why ? `Not shown: ${why}. Trying again in 5 s.` : "Reconnecting.");
    setTimeout(connect, 5000);
  };
}
connect();

// ---- drawing ----------------------------------------------------------------------
// One <g> in world metres (y up: the camera's transform flips it), line widths in screen
// pixels (non-scaling strokes); the obstacles' numbers upright, in screen pixels.

function node(parent, tag, a = {}) {
  const n = document.createElementNS(NS, tag);
  attrs(n, a);
  parent.appendChild(n);
  return n;
}

function attrs(n, a) {
  for (const [k, v] of Object.entries(a)) {
    const s = String(v);
    if (n.getAttribute(k) !== s) n.setAttribute(k, s);
  }
}

const r2 = (v) => Math.round(v * 100) / 100;

function ringsPath(rs) {
  return rs.map((r) => "M" + r.map(([x, y]) => `${r2(x)} ${r2(y)}`).join("L") + "Z").join("");
}

function linePath(pts) {
  return pts.length ? "M" + pts.map(([x, y]) => `${r2(x)} ${r2(y)}`).join("L") : "";
}

const worldG = node(svg, "g");
const layer = {};
for (const name of ["still", "markers", "movers", "runs", "sonar"]) {
  layer[name] = node(worldG, "g");
}
const labelsG = node(svg, "g", {"font-weight": "bold", "font-size": 12,
                                 "text-anchor": "middle", "dominant-baseline": "middle",
                                 fill: "#1d2530", stroke: "rgba(255,255,255,0.85)",
                                 "stroke-width": 3, "paint-order": "stroke"});
const stroke = (colour, px) => ({fill: "none", stroke: colour, "stroke-width": px,
                                 "vector-effect": "non-scaling-stroke",
                                 "stroke-linejoin": "round"});
let built = -1;  // the world version the shapes were made for
let movers = [];  // [obstacle, its <g>, its label]
let runNodes = [];
let sonar = null;

function build() {  // the world's shapes, made again when the world changes
  built = worldVersion;
  for (const g of Object.values(layer)) g.replaceChildren();
  labelsG.replaceChildren();
  const P = world.palette, lw = P.line;
  node(layer.still, "rect", {x: 0, y: 0, width: world.w, height: world.h,
                             ...stroke(P.border, 2 * lw)});
  movers = [];
  for (const o of world.obstacles) {
    const label = node(labelsG, "text");
    label.textContent = `#${o.i}`;
    const shape = {d: ringsPath(o.rings), "fill-rule": "evenodd"};
    if (!o.v) {
      node(layer.still, "path", {...shape, fill: P.static, "fill-opacity": P.opacity,
                                 ...strokeOnly(P.outline, 1.5 * lw)});
      movers.push([o, null, label]);
      continue;
    }
    const g = node(layer.movers, "g");
    node(g, "path", {...shape, fill: P.moving, "fill-opacity": P.opacity,
                     ...strokeOnly(P.outline, 1.5 * lw)});
    for (let j = 1; j <= 4; j++) {  // where it will be over the horizon
      const tt = world.horizon_s * j / 4;
      node(g, "path", {d: shape.d, transform: `translate(${o.v[0] * tt} ${o.v[1] * tt})`,
                       ...stroke(P.ghosts, lw)});
    }
    node(g, "path", {d: linePath([o.c, [o.c[0] + 5 * o.v[0], o.c[1] + 5 * o.v[1]]]),
                     ...stroke(P.arrow, 3 * lw)});  // 5 s of its motion
    movers.push([o, g, label]);
  }
  const size = world.size;
  const [sx, sy, sh] = world.start;
  const L = Math.max(world.w, world.h) / 18;
  const [kx, ky] = [sx + L * Math.cos(sh), sy + L * Math.sin(sh)];  // the heading knob
  node(layer.markers, "path", {d: linePath([[sx, sy], [kx, ky]]), ...stroke(P.start, 3 * lw)});
  node(layer.markers, "circle", {cx: sx, cy: sy, r: 1.2 * size, fill: P.start});
  node(layer.markers, "circle", {cx: kx, cy: ky, r: 0.7 * size, fill: P.start});
  const [gx, gy, gtol] = world.goal;
  const gr = Math.max(gtol, 1.2 * size);
  node(layer.markers, "circle", {cx: gx, cy: gy, r: gr, fill: P.goal, "fill-opacity": 0.8});
  node(layer.markers, "circle", {cx: gx, cy: gy, r: 1.6 * gr, ...stroke(P.goal, 2 * lw)});
  runNodes = [];
  sonar = node(layer.sonar, "circle", {...stroke(P.sonar, 1.5 * lw)});
}

function strokeOnly(colour, px) {
  return {stroke: colour, "stroke-width": px, "vector-effect": "non-scaling-stroke"};
}

function runNode(j) {  // run j's trail, plan, vehicle and collision cross
  while (runNodes.length <= j) {
    const P = world.palette, lw = P.line, k = runNodes.length;
    const col = P.runs[k % P.runs.length] || P.runs[0];
    const g = node(layer.runs, "g");
    const len = 3 * world.size * (1 + 0.4 * k);  // longer for each compare run, as the 3D view
    runNodes.push({
      trail: node(g, "path", stroke(col, (k ? 2 : 3) * lw)),
      pred: node(g, "path", stroke(P.plan, 2 * lw)),
      vehicle: node(g, "polygon", {fill: col, points: [[0.6 * len, 0], [-0.4 * len, 0.35 * len],
        [-0.2 * len, 0], [-0.4 * len, -0.35 * len]].map((p) => p.join(",")).join(" ")}),
      cross: node(g, "path", {...stroke(P.hit, 3 * lw), d: linePath([[-1.5, -1.5], [1.5, 1.5]]) +
        linePath([[-1.5, 1.5], [1.5, -1.5]])}),
    });
  }
  return runNodes[j];
}

function draw() {
  if (!world || !d) return;
  svg.classList.toggle("flat", !!d.is_3d);
  el("three-d").hidden = !d.is_3d;
  if (d.is_3d) return;
  if (built !== worldVersion) build();
  const W = svg.clientWidth || 1, H = svg.clientHeight || 1;
  const [cx, cy, span] = followCam.checked && d.camera ? d.camera : d.own_camera;
  const k = H / span;  // pixels a metre: the camera shows `span` m of map top to bottom
  attrs(worldG, {transform: `matrix(${k} 0 0 ${-k} ${W / 2 - cx * k} ${H / 2 + cy * k})`});
  const screen = (x, y) => [W / 2 + (x - cx) * k, H / 2 - (y - cy) * k];
  // the ground tiles: images of their own, each scaled and placed by the compositor (a
  // new image costs its decoding, not a repaint of the map), row 0 at the box's bottom
  const shown = new Set(d.tiles);  // the field layer's tiles (one kind shows at a time)
  for (const [id, tile] of tiles) {
    const {img, box} = tile;
    const iw = img.naturalWidth, ih = img.naturalHeight;
    const on = shown.has(id) && iw > 0;
    const key = on ? [k, cx, cy, W, H, iw, ih, ...box].join(" ") : "off";
    if (key === tile.key) continue;
    tile.key = key;
    img.style.display = on ? "block" : "none";
    if (on) {
      img.style.transform = `matrix(${box[2] * k / iw}, 0, 0, ${-box[3] * k / ih}, ` +
        `${W / 2 + (box[0] - cx) * k}, ${H / 2 - (box[1] - cy) * k})`;
    }
  }
  const t = d.t;
  for (const [o, g, label] of movers) {
    const dx = o.v ? o.v[0] * t : 0, dy = o.v ? o.v[1] * t : 0;
    if (g) attrs(g, {transform: `translate(${r2(dx)} ${r2(dy)})`});
    const [x, y] = screen(o.c[0] + dx, o.c[1] + dy);
    attrs(label, {x: r2(x), y: r2(y), display: d.show.numbers ? "inline" : "none"});
  }
  d.runs.forEach((r, j) => {
    const n = runNode(j);
    attrs(n.trail, {d: d.show.trail ? linePath(r.trail) : ""});
    attrs(n.pred, {d: d.show.predicted && r.pred && j === 0 ? linePath(r.pred) : ""});
    const at = `translate(${r2(r.x)} ${r2(r.y)})`;
    attrs(n.vehicle, {transform: `${at} rotate(${r2(r.psi * 180 / Math.PI)})`});
    attrs(n.cross, {transform: `${at} scale(${world.size})`,
                    display: r.status === "collided" ? "inline" : "none"});
  });
  for (let j = d.runs.length; j < runNodes.length; j++) {
    attrs(runNodes[j].vehicle, {transform: "translate(-1e6 -1e6)"});
    attrs(runNodes[j].trail, {d: ""});
    attrs(runNodes[j].pred, {d: ""});
  }
  const main = d.runs[0];
  attrs(sonar, main && d.show.sonar ? {cx: r2(main.x), cy: r2(main.y), r: d.sonar,
                                        display: "inline"} : {display: "none"});
}
cameraLine();
