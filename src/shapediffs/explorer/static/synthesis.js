// shapediffs explorer: shapes made from the differences (POST /api/synthesize, docs/synthesis.md).
// Its own panel, view and PCA plane: magnify and interpolate by slider, a click or a drag anywhere in the
// extrinsic PCA plane, an analogy, the mean; the shape is drawn with the base's faces, its nearest
// members listed beside it. One request in flight at a time; while it runs only the newest input waits.
import * as THREE from 'three';
import { OrbitControls } from '/static/vendor/OrbitControls.js';
import { makeMesh, makeScene } from '/static/meshes.js';

const $ = (id) => document.getElementById(id);
const Y = { meta: null, faces: null, view: null, pca: null, busy: false, queued: null, shown: 0 };

async function post(path, body) {
  const r = await fetch(path, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
  const j = await r.json();
  if (!r.ok) throw new Error(j.error || r.statusText);
  return j;
}

function panel() {
  const d = document.createElement('details');
  d.id = 'p-synth';
  d.open = true;
  d.innerHTML = `<summary>Shapes made from the differences (docs/synthesis.md)</summary>
    <div class="toolbar">
      <label>Make <select id="y-form">
        <option value="magnify">magnify a member</option><option value="interpolate">interpolate two members</option>
        <option value="pca">a point of the PCA plane</option><option value="analogy">analogy A : B = C : X</option>
        <option value="mean">the mean</option></select></label>
      <label>A <select id="y-a"></select></label> <label>B <select id="y-b"></select></label>
      <label>C <select id="y-c"></select></label>
      <label>Interp. <select id="y-mode"><option value="log">log-Euclidean</option><option value="linear">linear</option></select></label>
    </div>
    <div class="toolbar">
      <label><span id="y-tlabel">factor</span> <input id="y-t" type="range" min="-1" max="3" step="0.02" value="2">
        <span id="y-tval">2</span></label>
    </div>
    <div class="sel">
      <div id="y-view" class="view" style="width: 260px; height: 220px"></div>
      <svg id="y-plane" viewBox="0 0 300 220" style="width: 300px; height: 220px; background: #fff; border: 1px solid #eee; cursor: crosshair; user-select: none"></svg>
    </div>
    <div id="y-info" class="small">pick a form; drag the slider, or click and drag in the plane</div>`;
  $('right').appendChild(d);
}

function initView() {
  const el = $('y-view');
  const v = {};
  Y.view = v;
  v.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  el.appendChild(v.renderer.domElement);
  v.mesh = makeMesh({ vertices: Y.base.vertices, faces: Y.base.faces });
  v.scene = makeScene(v.mesh);
  v.scene.background = new THREE.Color(0xffffff);
  v.camera = new THREE.PerspectiveCamera(35, 260 / 220, 0.01, 1000);
  v.camera.add(new THREE.DirectionalLight(0xffffff, 1.4));
  v.scene.add(v.camera);
  v.controls = new OrbitControls(v.camera, v.renderer.domElement);
  v.controls.addEventListener('change', () => render());
  v.renderer.setSize(260, 220);
  const up = $('up');
  setUp(up ? up.value : 'z');
  if (up) up.addEventListener('change', () => setUp(up.value));
}

// the page's up axis (its "Up" select): look at the shape from the side
function setUp(axis) {
  const v = Y.view, bs = v.mesh.geometry.boundingSphere;
  const u = { x: [1, 0, 0], y: [0, 1, 0], z: [0, 0, 1] }[axis] || [0, 0, 1];
  const side = axis === 'z' ? [0, -1, 0] : [0, 0, 1];
  v.camera.up.set(...u);
  v.camera.position.copy(bs.center)
    .add(new THREE.Vector3(...side).multiplyScalar(3.2 * bs.radius))
    .add(new THREE.Vector3(...u).multiplyScalar(0.8 * bs.radius));
  v.controls.target.copy(bs.center);
  v.controls.update();
  render();
}

function render() { Y.view.renderer.render(Y.view.scene, Y.view.camera); }

function draw(res) {
  const pos = Y.view.mesh.geometry.getAttribute('position');
  pos.array.set(res.vertices);
  pos.needsUpdate = true;
  Y.view.mesh.geometry.computeVertexNormals();
  render();
  Y.shown += 1;
  $('y-view').dataset.shown = String(Y.shown);
  const near = res.nearest.map((r) => `${r.name} (${r.distance.toPrecision(3)})`).join(', ');
  $('y-info').textContent = `${res.how}: area ${res.area.toPrecision(4)}, rank defect ${res.rank_defect.toPrecision(2)}; nearest members ${near}`;
}

// at most one request in flight; the newest input waiting is sent when it returns
async function request(body) {
  if (Y.busy) { Y.queued = body; return; }
  Y.busy = true;
  try {
    draw(await post('/api/synthesize', body));
  } catch (e) {
    $('y-info').textContent = e.message;
  } finally {
    Y.busy = false;
    if (Y.queued) { const q = Y.queued; Y.queued = null; request(q); }
  }
}

function current() {
  const form = $('y-form').value, t = Number($('y-t').value);
  const a = $('y-a').value, b = $('y-b').value, c = $('y-c').value;
  if (form === 'magnify') return { form, member: a, factor: t };
  if (form === 'interpolate') return { form, from: a, to: b, t, mode: $('y-mode').value };
  if (form === 'analogy') return { form, a, b, c };
  if (form === 'mean') return { form };
  return null; // pca: from the plane
}

function formChanged() {
  const form = $('y-form').value;
  const slider = $('y-t');
  if (form === 'magnify') { slider.min = -1; slider.max = 3; $('y-tlabel').textContent = 'factor'; }
  if (form === 'interpolate') { slider.min = 0; slider.max = 1; $('y-tlabel').textContent = 't'; }
  $('y-tval').textContent = slider.value;
  const body = current();
  if (body) request(body);
}

function drawPlane() {
  const p = Y.pca, svg = $('y-plane');
  const xs = p.coords.map((c) => c[0]), ys = p.coords.map((c) => c[1] ?? 0);
  const W = 300, H = 220, M = 18;
  const pad = (lo, hi) => { const d = (hi - lo) || 1; return [lo - 0.35 * d, hi + 0.35 * d]; };
  const [x0, x1] = pad(Math.min(...xs), Math.max(...xs)), [y0, y1] = pad(Math.min(...ys), Math.max(...ys));
  Y.plane = { sx: (v) => M + ((v - x0) / (x1 - x0)) * (W - 2 * M), sy: (v) => H - M - ((v - y0) / (y1 - y0)) * (H - 2 * M),
    ix: (px) => x0 + ((px - M) / (W - 2 * M)) * (x1 - x0), iy: (py) => y0 + ((H - M - py) / (H - 2 * M)) * (y1 - y0) };
  let html = `<text x="${W / 2}" y="${H - 3}" font-size="10" text-anchor="middle">extrinsic PC1 (click or drag anywhere)</text>`;
  p.names.forEach((name, i) => {
    html += `<circle cx="${Y.plane.sx(xs[i]).toFixed(1)}" cy="${Y.plane.sy(ys[i]).toFixed(1)}" r="3.5" fill="#1f77b4"><title>${name}</title></circle>`;
  });
  html += '<circle id="y-cursor" r="5" fill="none" stroke="#d62728" stroke-width="2" cx="-10" cy="-10"></circle>';
  svg.innerHTML = html;
}

function bindPlane() {
  const svg = $('y-plane');
  let down = false;
  const at = (ev) => {
    const r = svg.getBoundingClientRect();
    const px = ((ev.clientX - r.left) / r.width) * 300, py = ((ev.clientY - r.top) / r.height) * 220;
    $('y-cursor').setAttribute('cx', px.toFixed(1));
    $('y-cursor').setAttribute('cy', py.toFixed(1));
    $('y-form').value = 'pca';
    request({ form: 'pca', kind: 'extrinsic', coords: [Y.plane.ix(px), Y.plane.iy(py)] });
  };
  svg.addEventListener('pointerdown', (ev) => { down = true; svg.setPointerCapture(ev.pointerId); at(ev); });
  svg.addEventListener('pointermove', (ev) => { if (down) at(ev); });
  svg.addEventListener('pointerup', () => { down = false; });
}

async function main() {
  Y.meta = await (await fetch('/api/meta')).json();
  panel();
  for (const [id, i] of [['y-a', 1], ['y-b', 2], ['y-c', 3]]) {
    const sel = $(id);
    for (const n of Y.meta.names) sel.add(new Option(n, n));
    sel.value = Y.meta.names[Math.min(i, Y.meta.names.length - 1)];
    sel.addEventListener('change', formChanged);
  }
  $('y-form').addEventListener('change', formChanged);
  $('y-mode').addEventListener('change', formChanged);
  $('y-t').addEventListener('input', () => { $('y-tval').textContent = $('y-t').value; const b = current(); if (b) request(b); });
  Y.base = await (await fetch('/api/base')).json();
  initView();
  const r = await fetch('/api/pca?kind=extrinsic');
  if (r.ok) {
    Y.pca = await r.json();
    drawPlane();
    bindPlane();
  } else {
    $('y-info').textContent = (await r.json()).error;
  }
  formChanged();
}

window.synthesis = { state: Y }; // for the browser test

main().catch((e) => { const el = $('y-info'); if (el) el.textContent = e.message; });
