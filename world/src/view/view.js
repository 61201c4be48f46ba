// flocksim's view: draws the frames of a live run (/live, server-sent
// events) or of a finished one (/replay.json) on a canvas. No libraries.
'use strict';

const COLOURS = { active: '#2878b5', lost: '#e31a1c', rejoined: '#33a02c', removed: '#999999' };
const TRAIL = 150;          // positions kept per robot (fewer in big flocks:
const TRAIL_POINTS = 30000; // at most this many trail points in all)
const HISTORY = 4000;       // samples kept for the plots (then every other one)
const $ = (id) => document.getElementById(id);

const S = {
  info: null, frame: null, frames: null, idx: 0, playing: true, speed: 1, simT: 0,
  hist: [], trails: new Map(), gone: new Map(), events: [], drawn: [], hover: null,
  status: 'connecting', view: null, received: 0,
};

// what the page costs, for the benchmark (scripts/view-bench.sh page):
// scene draws and their time, messages of the live stream and their
// parse time, and the browser's frames (requestAnimationFrame callbacks,
// counted only once flockView.resetStats() asked for it: the count keeps
// the browser drawing at its full frame rate)
const STATS = { since: performance.now(), draws: 0, drawMs: [], messages: 0, bytes: 0, parseMs: [], frames: 0, counting: false };
const KEEP = 500;           // times kept per figure
function timed(list, t0) {
  list.push(performance.now() - t0);
  if (list.length > KEEP) list.shift();
}
function countFrames() { STATS.frames += 1; requestAnimationFrame(countFrames); }
function summarise(list) {
  const a = list.slice().sort((x, y) => x - y), n = a.length;
  const q = (p) => (n ? a[Math.min(n - 1, Math.floor(p * n))] : null);
  return { n, mean: n ? a.reduce((x, y) => x + y, 0) / n : null, p50: q(0.5), p95: q(0.95), max: n ? a[n - 1] : null };
}

// what the page shows, for a person's tools and for the browser test
window.flockView = {
  stats: () => {
    const s = (performance.now() - STATS.since) / 1000;
    return {
      seconds: s, draws: STATS.draws, messages: STATS.messages, bytes: STATS.bytes, frames: STATS.frames,
      draws_per_s: STATS.draws / s, messages_per_s: STATS.messages / s, frames_per_s: STATS.frames / s,
      draw_ms: summarise(STATS.drawMs), parse_ms: summarise(STATS.parseMs),
      robots: S.frame ? S.frame.robots.length : 0, links: S.frame ? S.frame.links.length : 0,
    };
  },
  resetStats: () => {
    Object.assign(STATS, { since: performance.now(), draws: 0, drawMs: [], messages: 0, bytes: 0, parseMs: [], frames: 0 });
    if (!STATS.counting) { STATS.counting = true; requestAnimationFrame(countFrames); }
  },
  colours: COLOURS,
  state: () => ({
    status: S.status, mode: S.info && S.info.mode, received: S.received,
    t: S.frame ? S.frame.t : null, frames: S.frames ? S.frames.length : null,
    idx: S.idx, robots: S.drawn.map((r) => Object.assign({}, r)),
  }),
  seek: (i) => { S.playing = false; showIndex(i); },
};

function setStatus(text, bad) {
  S.status = text;
  $('status').textContent = text;
  $('status').className = bad ? 'bad' : '';
}

// ---- the scene -------------------------------------------------------

function bounds(f) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  const add = (x, y) => { x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y); };
  f.robots.forEach((r) => add(r.x, r.y));
  if (f.leader) add(f.leader[0], f.leader[1]);
  if (!isFinite(x0)) return null;
  const m = S.info ? S.info.r_s * 0.6 : 2;
  return [x0 - m, y0 - m, x1 + m, y1 + m];
}

// the view follows the flock, smoothly
function follow(f) {
  const b = bounds(f);
  if (!b) return;
  if (!S.view) { S.view = b; return; }
  const a = 0.25;
  S.view = S.view.map((v, i) => v + a * (b[i] - v));
}

function transform(c) {
  const [x0, y0, x1, y1] = S.view;
  const s = Math.min(c.width / (x1 - x0), c.height / (y1 - y0));
  const ox = (c.width - s * (x1 - x0)) / 2, oy = (c.height - s * (y1 - y0)) / 2;
  return { s, X: (x) => ox + (x - x0) * s, Y: (y) => c.height - (oy + (y - y0) * s) };
}

function fitCanvas(c) {
  const r = window.devicePixelRatio || 1;
  const w = Math.round(c.clientWidth * r), h = Math.round(c.clientHeight * r);
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
}

function drawGrid(g, c, T) {
  const [x0, y0, x1, y1] = S.view;
  const step = Math.pow(10, Math.floor(Math.log10(Math.max(x1 - x0, y1 - y0) / 4)));
  g.strokeStyle = '#e8e8e8'; g.lineWidth = 1; g.beginPath();
  for (let x = Math.ceil(x0 / step) * step; x < x1; x += step) { g.moveTo(T.X(x), 0); g.lineTo(T.X(x), c.height); }
  for (let y = Math.ceil(y0 / step) * step; y < y1; y += step) { g.moveTo(0, T.Y(y)); g.lineTo(c.width, T.Y(y)); }
  g.stroke();
  g.fillStyle = '#888'; g.font = '11px sans-serif';
  g.fillText(step + ' m grid', 8, c.height - 8);
}

// the trail points kept per robot: TRAIL, fewer when the flock is big
function trailLength(n) {
  return Math.max(8, Math.min(TRAIL, Math.floor(TRAIL_POINTS / Math.max(1, n))));
}

// one scene draw per browser frame at most, however many frames came
function requestDraw() {
  if (S.drawPending) return;
  S.drawPending = true;
  requestAnimationFrame(() => { S.drawPending = false; draw(); });
}

// every robot: one path of bodies per status colour (the lost ones last,
// on top of any other), then one path of all the headings
function drawRobots(g, T, robots, rad) {
  const drawn = [];
  ['active', 'rejoined', 'removed', 'lost'].forEach((status) => {
    const colour = COLOURS[status];
    g.fillStyle = colour; g.beginPath();
    robots.forEach((r) => {
      if ((COLOURS[r.status] ? r.status : 'active') !== status) return;
      const x = T.X(r.x), y = T.Y(r.y);
      g.moveTo(x + rad, y); g.arc(x, y, rad, 0, 2 * Math.PI);
      drawn.push({ id: r.id, status: r.status, x: r.x, y: r.y, cx: x, cy: y, colour });
    });
    g.fill();
  });
  g.strokeStyle = '#111'; g.lineWidth = Math.max(1, rad / 4); g.beginPath();
  robots.forEach((r) => {
    const x = T.X(r.x), y = T.Y(r.y), c = Math.cos(r.theta), s = Math.sin(r.theta);
    g.moveTo(x + 0.5 * rad * c, y - 0.5 * rad * s);
    g.lineTo(x + 1.8 * rad * c, y - 1.8 * rad * s);
  });
  g.stroke();
  return drawn;
}

function draw() {
  const t0 = performance.now();
  drawScene();
  STATS.draws += 1;
  timed(STATS.drawMs, t0);
}

function drawScene() {
  const c = $('scene'), g = c.getContext('2d');
  fitCanvas(c);
  g.clearRect(0, 0, c.width, c.height);
  const f = S.frame;
  if (!f || !S.view) return;
  const T = transform(c), info = S.info;
  const rad = Math.max(4, info.body_radius * T.s);
  drawGrid(g, c, T);
  const at = new Map(f.robots.map((r) => [r.id, r]));
  if ($('discs').checked || S.hover !== null) {
    g.strokeStyle = '#2878b533'; g.fillStyle = '#2878b50d'; g.beginPath();
    const R = info.r_s * T.s;
    f.robots.filter((r) => $('discs').checked || r.id === S.hover).forEach((r) => {
      g.moveTo(T.X(r.x) + R, T.Y(r.y)); g.arc(T.X(r.x), T.Y(r.y), R, 0, 2 * Math.PI);
    });
    g.fill(); g.stroke();
  }
  if ($('trails').checked) {
    // every trail in one path
    g.lineWidth = 1; g.strokeStyle = '#8888'; g.beginPath();
    S.trails.forEach((pts) => {
      if (pts.length < 2) return;
      g.moveTo(T.X(pts[0][0]), T.Y(pts[0][1]));
      for (let i = 1; i < pts.length; i++) g.lineTo(T.X(pts[i][0]), T.Y(pts[i][1]));
    });
    g.stroke();
  }
  // where the obstacles are at this step (moving ones on their paths)
  (f.obstacles || info.obstacles).forEach(([x, y, r]) => {
    g.fillStyle = '#555'; g.beginPath(); g.arc(T.X(x), T.Y(y), r * T.s, 0, 2 * Math.PI); g.fill();
  });
  if ($('links').checked) {
    g.strokeStyle = '#777'; g.lineWidth = 1; g.beginPath();
    f.links.forEach(([a, b]) => {
      const p = at.get(a), q = at.get(b);
      if (p && q) { g.moveTo(T.X(p.x), T.Y(p.y)); g.lineTo(T.X(q.x), T.Y(q.y)); }
    });
    g.stroke();
  }
  g.fillStyle = '#9467bd'; g.beginPath();
  f.betas.forEach(([x, y]) => { g.moveTo(T.X(x) + 3, T.Y(y)); g.arc(T.X(x), T.Y(y), 3, 0, 2 * Math.PI); });
  g.fill();
  if (f.leader) {
    const [x, y, th] = f.leader;
    g.fillStyle = '#ff8000'; g.beginPath();
    g.moveTo(T.X(x) + 1.6 * rad * Math.cos(th), T.Y(y) - 1.6 * rad * Math.sin(th));
    g.lineTo(T.X(x) + rad * Math.cos(th + 2.4), T.Y(y) - rad * Math.sin(th + 2.4));
    g.lineTo(T.X(x) + rad * Math.cos(th - 2.4), T.Y(y) - rad * Math.sin(th - 2.4));
    g.fill();
  }
  g.strokeStyle = COLOURS.removed; g.lineWidth = 2; g.beginPath();
  S.gone.forEach((r) => { g.moveTo(T.X(r.x) + rad, T.Y(r.y)); g.arc(T.X(r.x), T.Y(r.y), rad, 0, 2 * Math.PI); });
  g.stroke();
  S.drawn = drawRobots(g, T, f.robots, rad);
  drawPlots();
}

// ---- the plots -------------------------------------------------------

function plot(id, series, lo, hi) {
  const c = $(id), g = c.getContext('2d');
  fitCanvas(c);
  g.clearRect(0, 0, c.width, c.height);
  const h = S.hist, n = S.frames ? Math.min(h.length, S.idx + 1) : h.length;
  if (n < 2) return;
  const t0 = h[0].t, t1 = Math.max(h[n - 1].t, t0 + 1e-9);
  const X = (t) => 4 + (c.width - 8) * (t - t0) / (t1 - t0);
  const Y = (v) => c.height - 4 - (c.height - 8) * (Math.min(hi, Math.max(lo, v)) - lo) / (hi - lo);
  series.forEach(([key, colour]) => {
    g.strokeStyle = colour; g.lineWidth = 1.5; g.beginPath();
    let on = false;
    for (let i = 0; i < n; i++) {
      const v = key(h[i]);
      if (!isFinite(v)) { on = false; continue; }
      on ? g.lineTo(X(h[i].t), Y(v)) : g.moveTo(X(h[i].t), Y(v));
      on = true;
    }
    g.stroke();
  });
  g.fillStyle = '#666'; g.font = '10px sans-serif';
  g.fillText(hi.toString(), 4, 10); g.fillText(lo.toString(), 4, c.height - 6);
}

function drawPlots() {
  const lg = (v) => Math.log10(Math.max(v, 1e-12));
  plot('plot-c', [[(m) => m.c, '#2878b5']], 0, 1);
  plot('plot-e', [[(m) => lg(m.ev), '#2878b5'], [(m) => lg(m.ew), '#33a02c'], [(m) => lg(m.eth), '#e31a1c']], -6, 2);
  const c = $('plot-m'), g = c.getContext('2d');
  fitCanvas(c);
  g.clearRect(0, 0, c.width, c.height);
  const ids = S.info.ids, misses = S.frame.misses || {};
  const top = Math.max(1, ...ids.map((id) => misses[id] || 0));
  const w = (c.width - 8) / ids.length;
  ids.forEach((id, i) => {
    const v = misses[id] || 0, h = (c.height - 16) * v / top;
    g.fillStyle = '#e31a1c'; g.fillRect(4 + i * w, c.height - 4 - h, Math.max(1, w - 1), h);
  });
  g.fillStyle = '#666'; g.font = '10px sans-serif'; g.fillText('max ' + top, 4, 10);
}

// ---- frames ----------------------------------------------------------

function sample(f) {
  const m = f.metrics || {};
  return { t: f.t, c: m.connectivity, ev: m.err_v, ew: m.err_omega, eth: m.err_theta };
}

function show(f) {
  S.frame = f;
  follow(f);
  const lost = f.robots.filter((r) => r.status === 'lost').length;
  $('clock').textContent = 't = ' + f.t.toFixed(2) + ' s' + (S.info ? ' of ' + S.info.duration.toFixed(1) + ' s' : '');
  $('counts').textContent = f.robots.length + ' robots, ' + f.links.length + ' links' + (lost ? ', ' + lost + ' lost' : '');
  requestDraw();
}

// the trails and the removed robots one frame on, from `prev` to `f`
function advance(prev, f) {
  if (prev) {
    const here = new Set(f.robots.map((r) => r.id));
    prev.robots.forEach((r) => { if (!here.has(r.id)) S.gone.set(r.id, r); });
  }
  const keep = trailLength(f.robots.length);
  f.robots.forEach((r) => {
    let t = S.trails.get(r.id);
    if (!t) { t = []; S.trails.set(r.id, t); }
    t.push([r.x, r.y]);
    if (t.length > keep) t.splice(0, t.length - keep);
  });
}

function liveFrame(f) {
  S.received += 1;
  S.hist.push(sample(f));
  // a long run: the plots keep every other sample
  if (S.hist.length > HISTORY) S.hist = S.hist.filter((_, i) => i % 2 === 0 || i === S.hist.length - 1);
  advance(S.frame, f);
  if (S.status !== 'live') setStatus('live');
  show(f);
}

// frame i of the replay; `playing`: reached by playing on from the one
// shown (the trails grow by the frames passed), else a jump (the slider, a
// seek: the trails are rebuilt and the view is put on the flock at once)
function showIndex(i, playing) {
  const fs = S.frames;
  const to = Math.max(0, Math.min(fs.length - 1, i));
  const f = fs[to];
  const on = to - S.idx;
  if (playing && S.trails.size && on >= 0 && on <= trailLength(f.robots.length)) {
    for (let j = S.idx + 1; j <= to; j++) advance(fs[j - 1], fs[j]);
  } else {
    if (Math.abs(on) > 1) S.view = null;
    S.trails = new Map();
    S.gone = new Map();
    const keep = trailLength(f.robots.length);
    for (let j = Math.max(0, to - keep + 1); j <= to; j++) {
      fs[j].robots.forEach((r) => {
        const t = S.trails.get(r.id) || [];
        t.push([r.x, r.y]);
        S.trails.set(r.id, t);
      });
    }
    const here = new Set(f.robots.map((r) => r.id));
    for (let j = 0; j < to; j++) fs[j].robots.forEach((r) => { if (!here.has(r.id)) S.gone.set(r.id, r); });
  }
  S.idx = to;
  S.simT = f.t;
  $('seek').value = S.idx;
  showEvents(f.t);
  show(f);
}

function showEvents(t) {
  const ol = $('events');
  const shown = S.events.filter((e) => e.t <= t);
  if (ol.childElementCount === shown.length) return;
  ol.textContent = '';
  shown.slice(-50).forEach((e) => {
    const li = document.createElement('li');
    li.textContent = e.t.toFixed(2) + ' s ' + e.kind + (e.robot !== null ? ' robot ' + e.robot : '');
    ol.appendChild(li);
  });
}

// ---- the two modes ---------------------------------------------------

function live() {
  const es = new EventSource('/live');
  es.onmessage = (m) => {
    const t0 = performance.now();
    const f = JSON.parse(m.data);
    STATS.messages += 1;
    STATS.bytes += m.data.length;
    timed(STATS.parseMs, t0);
    liveFrame(f);
  };
  es.addEventListener('end', () => { setStatus('run over'); es.close(); });
  es.onerror = () => { if (S.status !== 'run over') setStatus('disconnected (the run is over, or the world stopped)', true); };
}

async function replay() {
  const r = await (await fetch('/replay.json')).json();
  S.frames = r.frames;
  S.events = r.events;
  S.hist = r.frames.map(sample);
  if (!S.frames.length) { setStatus('the run logged no step', true); return; }
  $('player').hidden = false;
  $('seek').max = S.frames.length - 1;
  setStatus('replay: ' + S.frames.length + ' frames');
  showIndex(0);
  let last = performance.now();
  const tick = (now) => {
    const dt = (now - last) / 1000;
    last = now;
    if (S.playing && S.idx < S.frames.length - 1) {
      S.simT += dt * S.speed;
      let i = S.idx;
      while (i + 1 < S.frames.length && S.frames[i + 1].t <= S.simT) i++;
      if (i !== S.idx) showIndex(i, true);
    }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}

function controls() {
  $('play').onclick = () => { S.playing = !S.playing; $('play').textContent = S.playing ? 'Pause' : 'Play'; };
  $('speed').onchange = (e) => { S.speed = parseFloat(e.target.value); };
  $('seek').oninput = (e) => showIndex(parseInt(e.target.value, 10));
  ['links', 'trails', 'discs'].forEach((id) => { $(id).onchange = requestDraw; });
  window.onresize = requestDraw;
  $('scene').onmousemove = (e) => {
    const r = window.devicePixelRatio || 1, x = e.offsetX * r, y = e.offsetY * r;
    let best = null, bd = 15 * r;
    S.drawn.forEach((d) => { const dd = Math.hypot(d.cx - x, d.cy - y); if (dd < bd) { bd = dd; best = d; } });
    const tip = $('tip');
    S.hover = best ? best.id : null;
    if (best) {
      const f = S.frame.robots.find((q) => q.id === best.id);
      tip.textContent = 'robot ' + f.id + ' (' + f.status + ')\nv = ' + f.v.toFixed(3) + ' m/s\nω = ' + f.omega.toFixed(3) + ' rad/s';
      tip.style.left = (e.offsetX + 12) + 'px'; tip.style.top = (e.offsetY + 12) + 'px';
    }
    tip.hidden = !best;
    requestDraw();
  };
}

async function main() {
  controls();
  try {
    S.info = await (await fetch('/info')).json();
  } catch (e) {
    setStatus('cannot reach the world', true);
    return;
  }
  $('title').textContent = S.info.name + (S.info.mode === 'live' ? ' (live)' : ' (replay)');
  if (S.info.mode === 'live') live(); else replay();
}

main();
