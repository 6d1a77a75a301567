// shapediffs explorer: shapes made from the differences (POST /api/synthesize, docs/synthesis.md).
// Its own panel, view and PCA plane: magnify and interpolate by slider, a click or a drag anywhere in the
// extrinsic PCA plane, an analogy, the mean; the shape is drawn with the base's faces, its nearest
// members listed beside it. One request in flight at a time; while it runs only the newest input waits.
import * as THREE from 'three';
import { OrbitControls } from '/static/vendor/OrbitControls.js';
import { makeMesh, makeScene } from '/static/meshes.js';
import { h, svg } from '/static/panels.js';

const $ = (id) => document.getElementById(id);
const Y = { meta: null, base: null, view: null, pca: null, plane: null, busy: false, queued: null, shown: 0 };

// the per-launch token, as app.js reads it: from the URL `shapediffs serve` printed, kept for this tab
const TOKEN = new URLSearchParams(location.search).get('token') || sessionStorage.getItem('shapediffs-token') || '';

async function api(path, body) {
  const headers = { 'X-Shapediffs-Token': TOKEN };
  const init = body === undefined ? { headers } : {
    method: 'POST', headers: { ...headers, 'Content-Type': 'application/json' }, body: JSON.stringify(body) };
  const r = await fetch(path, init);
  const j = await r.json().catch(() => ({ error: `${r.status} ${r.statusText}` }));
  if (!r.ok) throw new Error(j.error || r.statusText);
  return j;
}

const option = (value, text) => h('option', { value }, [text]);

// the panel, built as DOM (names go in as text, never as HTML; styles in style.css: the page's CSP)
function panel() {
  const select = (id, options = []) => h('select', { id }, options);
  const d = h('details', { id: 'p-synth', open: '' }, [
    h('summary', {}, ['Shapes made from the differences (docs/synthesis.md)']),
    h('div', { class: 'toolbar' }, [
      h('label', {}, ['Make ', select('y-form', [option('magnify', 'magnify a member'),
        option('interpolate', 'interpolate two members'), option('pca', 'a point of the PCA plane'),
        option('analogy', 'analogy A : B = C : X'), option('mean', 'the mean')])]),
      h('label', {}, ['A ', select('y-a')]), h('label', {}, ['B ', select('y-b')]), h('label', {}, ['C ', select('y-c')]),
      h('label', {}, ['Interp. ', select('y-mode', [option('log', 'log-Euclidean'), option('linear', 'linear')])]),
    ]),
    h('div', { class: 'toolbar' }, [h('label', {}, [h('span', { id: 'y-tlabel' }, ['factor']), ' ',
      h('input', { id: 'y-t', type: 'range', min: -1, max: 3, step: 0.02, value: 2 }), ' ', h('span', { id: 'y-tval' }, ['2'])])]),
    h('div', { class: 'sel' }, [h('div', { id: 'y-view', class: 'view' }), svg('svg', { id: 'y-plane', viewBox: '0 0 300 220' })]),
    h('div', { id: 'y-info', class: 'small' }, ['pick a form; drag the slider, or click and drag in the plane']),
  ]);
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
    draw(await api('/api/synthesize', body));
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
  const p = Y.pca, box = $('y-plane');
  const xs = p.coords.map((c) => c[0]), ys = p.coords.map((c) => c[1] ?? 0);
  const W = 300, H = 220, M = 18;
  const pad = (lo, hi) => { const d = (hi - lo) || 1; return [lo - 0.35 * d, hi + 0.35 * d]; };
  const [x0, x1] = pad(Math.min(...xs), Math.max(...xs)), [y0, y1] = pad(Math.min(...ys), Math.max(...ys));
  Y.plane = { sx: (v) => M + ((v - x0) / (x1 - x0)) * (W - 2 * M), sy: (v) => H - M - ((v - y0) / (y1 - y0)) * (H - 2 * M),
    ix: (px) => x0 + ((px - M) / (W - 2 * M)) * (x1 - x0), iy: (py) => y0 + ((H - M - py) / (H - 2 * M)) * (y1 - y0) };
  const kids = [svg('text', { x: W / 2, y: H - 3, 'font-size': 10, 'text-anchor': 'middle' }, ['extrinsic PC1 (click or drag anywhere)'])];
  p.names.forEach((name, i) => {
    kids.push(svg('circle', { cx: Y.plane.sx(xs[i]).toFixed(1), cy: Y.plane.sy(ys[i]).toFixed(1), r: 3.5, fill: '#1f77b4' },
      [svg('title', {}, [name])]));
  });
  kids.push(svg('circle', { id: 'y-cursor', r: 5, fill: 'none', stroke: '#d62728', 'stroke-width': 2, cx: -10, cy: -10 }));
  box.replaceChildren(...kids);
}

function bindPlane() {
  const box = $('y-plane');
  let down = false;
  const at = (ev) => {
    const r = box.getBoundingClientRect();
    const px = ((ev.clientX - r.left) / r.width) * 300, py = ((ev.clientY - r.top) / r.height) * 220;
    $('y-cursor').setAttribute('cx', px.toFixed(1));
    $('y-cursor').setAttribute('cy', py.toFixed(1));
    $('y-form').value = 'pca';
    request({ form: 'pca', kind: 'extrinsic', coords: [Y.plane.ix(px), Y.plane.iy(py)] });
  };
  box.addEventListener('pointerdown', (ev) => { down = true; box.setPointerCapture(ev.pointerId); at(ev); });
  box.addEventListener('pointermove', (ev) => { if (down) at(ev); });
  box.addEventListener('pointerup', () => { down = false; });
}

async function main() {
  Y.meta = await api('/api/meta');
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
  Y.base = await api('/api/base');
  initView();
  try {
    Y.pca = await api('/api/pca?kind=extrinsic');
    drawPlane();
    bindPlane();
    formChanged();
  } catch (e) {
    $('y-info').textContent = e.message; // e.g. a store written before the extrinsic differences
  }
}

window.synthesis = { state: Y }; // for the browser test

main().catch((e) => { const el = $('y-info'); if (el) el.textContent = e.message; });
