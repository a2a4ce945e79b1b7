// The console page: one WebSocket to the server (/ws, the page's own ?token= passed on),
// its messages dispatched to the view and the panel, and the operator's commands sent back
// (goal by a click on the view, link values, stop-all). Reconnects on close.

import {LAYERS, View} from './view.js';
import {Panel} from './panel.js';

const $ = (sel) => document.querySelector(sel);

// What the browser tests read (the page contract); the extra counters help diagnose.
const ispace = {
  connected: false,
  framesPainted: 0,
  firstPaintMs: null,
  lastMessage: '',
  framesReceived: 0,
  framesDropped: 0,
  framesBad: 0,
  states: 0,
  paintMs: 0,
};
window.ispace = ispace;

const view = new View($('#view'), ispace);
const panel = new Panel($('#status'), (id) => selectRobot(id));
const decoder = new TextDecoder();
let socket = null;
let retryMs = 500;
let robots = [];
let stopped = false;
let latest = {};            // the newest state's robots
let linkEdited = false;     // the operator typed in a link field since the last prefill

// --- connection ---------------------------------------------------------------------------

function wsUrl() {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  const token = new URLSearchParams(location.search).get('token');
  const query = token ? `?token=${encodeURIComponent(token)}` : '';
  return `${proto}//${location.host}/ws${query}`;
}

function connect() {
  const ws = new WebSocket(wsUrl());
  ws.binaryType = 'arraybuffer';
  socket = ws;
  ws.onopen = () => {
    retryMs = 500;
    setConnected(true);
  };
  ws.onmessage = (ev) => {
    if (typeof ev.data === 'string') onText(ev.data);
    else onBinary(ev.data);
  };
  ws.onclose = () => {
    if (socket !== ws) return;
    socket = null;
    setConnected(false);
    const wait = retryMs;
    retryMs = Math.min(retryMs * 2, 5000);
    $('#offline-detail').textContent = `reconnecting in ${(wait / 1000).toFixed(1)} s\u2026`;
    setTimeout(connect, wait);
  };
  ws.onerror = () => ws.close();
}

function setConnected(on) {
  ispace.connected = on;
  const conn = $('#conn');
  conn.textContent = on ? 'connected' : 'disconnected';
  conn.classList.toggle('off', !on);
  $('#offline').hidden = on;
  document.body.classList.toggle('disconnected', !on);
}

function send(msg) {
  if (!socket || socket.readyState !== WebSocket.OPEN) {
    showMessage('not connected to the console server', true);
    return false;
  }
  socket.send(JSON.stringify(msg));
  return true;
}

// --- server messages ----------------------------------------------------------------------

function onText(text) {
  let msg;
  try {
    msg = JSON.parse(text);
  } catch {
    return;
  }
  switch (msg.type) {
    case 'hello': onHello(msg); break;
    case 'map': view.setMap(msg); layout(); break;
    case 'state': onState(msg); break;
    case 'field': view.setField(msg); break;
    case 'ack':
      if (msg.request === 'goal') view.clearMark();
      showMessage(msg.message ?? `${msg.request} done`, false);
      break;
    case 'refused':
      if (msg.request === 'goal' && view.mark) view.setMark(view.mark, true, 2000);
      showMessage(msg.message ?? `${msg.request} refused`, true);
      break;
    default: break;
  }
}

function onBinary(buf) {
  if (buf.byteLength < 4) return;
  const n = new DataView(buf).getUint32(0, false);
  if (4 + n > buf.byteLength) return;
  let header;
  try {
    header = JSON.parse(decoder.decode(new Uint8Array(buf, 4, n)));
  } catch {
    return;
  }
  const blob = new Blob([new Uint8Array(buf, 4 + n)], {type: header.mime});
  if (header.kind === 'frame') {
    ispace.framesReceived += 1;
    view.frameBlob(header.robot, blob);
  } else if (header.kind === 'edges') {
    view.edgesBlob(header.robot, blob);
  }
}

function onHello(msg) {
  const mode = msg.mode === 'attach' ? 'attached' : 'world';
  $('#world').textContent = msg.world ? `${msg.world} \u00b7 ${mode}` : mode;
  setRobotList(Array.isArray(msg.robots) ? msg.robots : []);
  setStopped(Boolean(msg.stopped));
}

/** The UGVs the page knows: the select, the cards, the colours; the selection kept. */
function setRobotList(ids) {
  robots = ids;
  view.setRobots(robots);
  panel.setRobots(robots, (id) => view.colour(id));
  const keep = robots.includes(view.selected) ? view.selected : robots[0] ?? null;
  $('#robot').replaceChildren(...robots.map((id) => new Option(id, id)));
  linkEdited = false;
  if (keep !== null) selectRobot(keep);
}

function onState(msg) {
  ispace.states += 1;
  latest = msg.robots ?? {};
  const ids = Object.keys(latest);
  if (ids.some((id) => !robots.includes(id))) {
    setRobotList([...robots, ...ids.filter((id) => !robots.includes(id))]);
  }
  setStopped(Boolean(msg.stopped));
  view.setState(latest);
  panel.update(latest);
  prefillLink();
}

/** A request on its way: said in #message until its ack or refusal replaces it. */
function showPending(text) {
  const el = $('#message');
  el.textContent = text;
  el.classList.remove('refused', 'ok', 'flash');
}

function showMessage(text, refused) {
  const el = $('#message');
  el.textContent = text;
  el.classList.toggle('refused', refused);
  el.classList.toggle('ok', !refused);
  el.classList.remove('flash');
  void el.offsetWidth;     // restart the flash animation
  el.classList.add('flash');
  ispace.lastMessage = text;
}

// --- operator -----------------------------------------------------------------------------

function selectRobot(id) {
  view.select(id);
  panel.select(id);
  $('#robot').value = id;
  linkEdited = false;
  prefillLink();
  layout();
}

function setStopped(on) {
  stopped = on;
  const b = $('#stop');
  b.textContent = on ? 'Release' : 'Stop all';
  b.classList.toggle('held', on);
  b.title = on ? 'release the robots (commands resume)' : 'zero commands to every UGV';
}

/** The link fields show the selected robot's set values until the operator edits them. */
function prefillLink() {
  if (linkEdited) return;
  const r = latest[view.selected];
  if (!r?.links) return;
  const which = $('#link').value === 'downlink' ? 'downlink' : 'uplink';
  const l = r.links[which];
  if (!l) return;
  for (const key of ['delay', 'jitter', 'loss']) {
    const input = $(`#${key}`);
    if (document.activeElement !== input && typeof l[key] === 'number') {
      input.value = String(Number(l[key].toFixed(4)));
    }
  }
}

function applyLink() {
  const msg = {type: 'link', robot: $('#link-all').checked ? 'all' : view.selected,
    link: $('#link').value};
  let any = false;
  for (const key of ['delay', 'jitter', 'loss']) {
    const raw = $(`#${key}`).value.trim();
    if (raw === '') continue;
    const value = Number(raw);
    if (!Number.isFinite(value)) {
      showMessage(`${key}: not a number`, true);
      return;
    }
    msg[key] = value;
    any = true;
  }
  if (!any) {
    showMessage('set a delay, jitter or loss first', true);
    return;
  }
  if (msg.robot === null) {
    showMessage('no UGV selected', true);
    return;
  }
  if (send(msg)) linkEdited = false;
}

function onViewClick(ev) {
  if (view.selected === null) {
    showMessage('no UGV to send: waiting for the server', true);
    return;
  }
  const {u, v} = view.fractions(ev.clientX, ev.clientY);
  if (u < 0 || u > 1 || v < 0 || v > 1) return;
  if (send({type: 'goal', robot: view.selected, u, v})) {
    const p = view.toMap(u, v);
    view.setMark(p, false, 3000);
    if (p) showPending(`${view.selected}: goal (${p.x.toFixed(2)}, ${p.y.toFixed(2)}) m\u2026`);
  }
}

function onViewMove(ev) {
  const {u, v} = view.fractions(ev.clientX, ev.clientY);
  const p = view.toMap(u, v);
  $('#coords').textContent = p ? `x ${p.x.toFixed(2)} m  y ${p.y.toFixed(2)} m` : '';
}

function layout() {
  const stage = $('#stage');
  view.fit({width: stage.clientWidth, height: stage.clientHeight});
}

function setupLayers() {
  const saved = JSON.parse(localStorage.getItem('ispace.layers') ?? '{}');
  for (const box of document.querySelectorAll('input[data-layer]')) {
    const name = box.dataset.layer;
    if (LAYERS.includes(name) && typeof saved[name] === 'boolean') box.checked = saved[name];
    view.setLayer(name, box.checked);
    box.addEventListener('change', () => {
      view.setLayer(name, box.checked);
      saved[name] = box.checked;
      localStorage.setItem('ispace.layers', JSON.stringify(saved));
    });
  }
}

function setup() {
  setupLayers();
  const canvas = $('#view');
  canvas.addEventListener('click', onViewClick);
  canvas.addEventListener('mousemove', onViewMove);
  canvas.addEventListener('mouseleave', () => { $('#coords').textContent = '\u00a0'; });
  $('#robot').addEventListener('change', (ev) => selectRobot(ev.target.value));
  $('#link').addEventListener('change', () => { linkEdited = false; prefillLink(); });
  for (const key of ['delay', 'jitter', 'loss']) {
    $(`#${key}`).addEventListener('input', () => { linkEdited = true; });
    $(`#${key}`).addEventListener('keydown', (ev) => { if (ev.key === 'Enter') applyLink(); });
  }
  $('#apply-link').addEventListener('click', applyLink);
  $('#stop').addEventListener('click', () => send({type: 'stop', hold: !stopped}));
  new ResizeObserver(layout).observe($('#stage'));
  setInterval(() => { $('#rate').textContent = `${view.rate().toFixed(1)} fps`; }, 500);
  setConnected(false);
  $('#offline-detail').textContent = 'connecting\u2026';
  layout();
  connect();
}

setup();
