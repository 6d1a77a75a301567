// shapediffs explorer: the page. Every number comes from the server (/api/*); this file draws and paints.
// Names and server strings reach the page as text only (textContent, attributes, DOM nodes), never as HTML.
import * as THREE from 'three';
import { OrbitControls } from '/static/vendor/OrbitControls.js';
import { GREY, SmallViews, cssColour, makeMesh, makeScene, paintRegions, paintValues, plainColours, regionColour }
  from '/static/meshes.js';
import { analogiesPanel, h, scatterPlot } from '/static/panels.js';

const $ = (id) => document.getElementById(id);
const S = {
  meta: null, regions: [[]], cur: 0, lastRank: null, show: 'region', values: null, valueKind: 'region',
  members: new Map(), cells: [], selected: null, pending: 0, seq: {}, mag: null, interp: null, pca: null,
};

// ---------------------------------------------------------------- requests
// the per-launch token: from the URL `shapediffs serve` printed (?token=...), kept for this tab
const TOKEN = (() => {
  const t = new URLSearchParams(location.search).get('token');
  if (t) { sessionStorage.setItem('shapediffs-token', t); return t; }
  return sessionStorage.getItem('shapediffs-token') || '';
})();

function status(msg, isError = false) {
  const el = $('status');
  el.textContent = msg;
  el.className = isError ? 'error' : '';
}

async function api(path, body) {
  S.pending += 1;
  try {
    const headers = { 'X-Shapediffs-Token': TOKEN };
    const init = body === undefined ? { headers } : {
      method: 'POST', headers: { ...headers, 'Content-Type': 'application/json' }, body: JSON.stringify(body) };
    const r = await fetch(path, init);
    if (r.headers.get('Content-Type') === 'application/octet-stream') {
      if (!r.ok) throw new Error(r.statusText);
      return await r.blob();
    }
    const j = await r.json().catch(() => ({ error: `${r.status} ${r.statusText}` }));
    if (!r.ok) throw new Error(j.error || r.statusText);
    return j;
  } finally {
    S.pending -= 1;
  }
}

// latest-wins: a reply to an older request of the same kind is dropped
function latest(kind) {
  S.seq[kind] = (S.seq[kind] || 0) + 1;
  const n = S.seq[kind];
  return () => S.seq[kind] === n;
}

// ---------------------------------------------------------------- the base view
const base = {};
function initBase(payload) {
  const el = $('baseview');
  base.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  base.renderer.setPixelRatio(window.devicePixelRatio);
  el.appendChild(base.renderer.domElement);
  base.mesh = makeMesh(payload);
  base.toFull = payload.to_full || null; // drawn vertex -> full-mesh vertex (decimated base only)
  base.scene = makeScene(base.mesh);
  base.scene.background = new THREE.Color(0xffffff);
  base.light = new THREE.DirectionalLight(0xffffff, 1.4);
  base.camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
  base.camera.add(base.light);
  base.scene.add(base.camera);
  base.controls = new OrbitControls(base.camera, base.renderer.domElement);
  base.controls.addEventListener('change', requestRender);
  base.raycaster = new THREE.Raycaster();
  const bs = base.mesh.geometry.boundingSphere;
  base.center = bs.center.clone();
  base.radius = bs.radius;
  base.controls.target.copy(base.center);
  setUp('z');
  new ResizeObserver(resize).observe(el);
  resize();
  bindPainting();
}

function resize() {
  const el = $('baseview');
  base.renderer.setSize(el.clientWidth, el.clientHeight, false);
  base.camera.aspect = el.clientWidth / Math.max(1, el.clientHeight);
  base.camera.updateProjectionMatrix();
  requestRender();
}

const DEFAULT_DIR = { z: [0, -1, 0.25], y: [0, 0.25, 1], x: [0.25, 0, 1] };
function setUp(axis) {
  const up = { x: [1, 0, 0], y: [0, 1, 0], z: [0, 0, 1] }[axis];
  base.camera.up.set(...up);
  viewFrom(DEFAULT_DIR[axis]);
}

function viewFrom(dir) {
  const d = new THREE.Vector3(...dir).normalize();
  const dist = base.radius / Math.sin((base.camera.fov * Math.PI) / 360) * 1.1;
  base.camera.position.copy(base.center).addScaledVector(d, dist);
  base.controls.target.copy(base.center);
  base.camera.lookAt(base.center);
  base.controls.update();
  requestRender();
}

function setTool(tool) {
  const c = base.controls;
  if (tool === 'rotate') c.mouseButtons = { LEFT: THREE.MOUSE.ROTATE, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.PAN };
  else c.mouseButtons = { LEFT: null, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.ROTATE };
}

function hit(ev) {
  const r = base.renderer.domElement.getBoundingClientRect();
  const p = new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
  base.raycaster.setFromCamera(p, base.camera);
  const h = base.raycaster.intersectObject(base.mesh, false);
  return h.length ? h[0].point : null;
}

function preview(point, erase) {
  const pos = base.mesh.geometry.getAttribute('position');
  const col = base.mesh.geometry.getAttribute('color');
  const r2 = brush() ** 2;
  const c = erase ? GREY : regionColour(S.cur);
  for (let i = 0; i < pos.count; i++) {
    const dx = pos.getX(i) - point.x, dy = pos.getY(i) - point.y, dz = pos.getZ(i) - point.z;
    if (dx * dx + dy * dy + dz * dz <= r2) col.setXYZ(i, c[0], c[1], c[2]);
  }
  col.needsUpdate = true;
  requestRender();
}

function bindPainting() {
  const el = base.renderer.domElement;
  let stroke = null;
  el.addEventListener('pointerdown', (ev) => {
    const tool = $('tool').value;
    if (ev.button !== 0 || tool === 'rotate') return;
    const p = hit(ev);
    if (tool === 'seed') {
      if (p) seed(p);
      else status('the click missed the shape: click on its surface to seed a region', true);
      return;
    }
    // a stroke may start off the surface: its points are those over the shape
    stroke = { points: p ? [p] : [], erase: tool === 'erase' };
    if (p) preview(p, stroke.erase);
  });
  el.addEventListener('pointermove', (ev) => {
    if (!stroke) return;
    const p = hit(ev);
    if (!p) return;
    const last = stroke.points[stroke.points.length - 1];
    if (last && p.distanceTo(last) < brush() / 4) return;
    stroke.points.push(p);
    preview(p, stroke.erase);
  });
  const end = () => {
    if (!stroke) return;
    const s = stroke;
    stroke = null;
    if (!s.points.length) {
      status('the stroke did not touch the shape: drag over its surface (right drag rotates)', true);
      return;
    }
    commitStroke(s);
  };
  el.addEventListener('pointerup', end);
  el.addEventListener('pointerleave', end);
}

const brush = () => Number($('brush').value) * S.meta.diagonal;
const georad = () => Number($('georad').value) * S.meta.diagonal;

async function commitStroke(s) {
  try {
    const res = await api('/api/paint', {
      region: S.regions[S.cur], points: s.points.map((p) => [p.x, p.y, p.z]), radius: brush(), erase: s.erase });
    S.regions[S.cur] = res.region;
    await rerank();
  } catch (e) { status(e.message, true); }
}

async function seed(p) {
  try {
    const res = await api('/api/paint', { region: S.regions[S.cur], seed: [p.x, p.y, p.z], radius: georad(),
      erase: false });
    S.regions[S.cur] = res.region;
    await rerank();
  } catch (e) { status(e.message, true); }
}

// ---------------------------------------------------------------- small views (one shared canvas)
let strip = null;
function initStrip() {
  strip = new SmallViews($('strip'));
  window.addEventListener('resize', requestRender);
  $('right').addEventListener('scroll', requestRender);
  $('ranking').addEventListener('scroll', requestRender);
  new ResizeObserver(drawScatter).observe($('scatter'));
  for (const d of document.querySelectorAll('details')) d.addEventListener('toggle', requestRender);
}

async function memberView(name, store = '') {
  const key = `${store}:${name}`;
  if (!S.members.has(key)) {
    const p = api('/api/member?name=' + encodeURIComponent(name) + (store ? '&store=' + store : '')).then((payload) => {
      const mesh = makeMesh(payload);
      paintValues(mesh.geometry, payload.values, 'fixed');
      const scene = makeScene(mesh);
      return { mesh, scene, sphere: mesh.geometry.boundingSphere };
    });
    S.members.set(key, p);
    p.catch(() => S.members.delete(key));
  }
  return S.members.get(key);
}

let renderQueued = false;
function requestRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(() => { renderQueued = false; renderAll(); });
}

function renderAll() {
  if (base.renderer) base.renderer.render(base.scene, base.camera);
  if (!strip) return;
  const dir = new THREE.Vector3().subVectors(base.camera.position, base.controls.target).normalize();
  strip.render(S.cells, $('right').getBoundingClientRect(), dir, base.camera.up);
}

// ---------------------------------------------------------------- ranking
function nonEmpty() { return S.regions.filter((r) => r.length > 0); }
// the facet's weights of the kinds, as the API takes them (KindWeights.to_dict)
function weights() {
  const [area, conformal, extrinsic, offset = 0] = $('facet').value.split(',').map(Number);
  return { area, conformal, extrinsic, offset };
}

async function rerank() {
  fillRegions();
  const regions = nonEmpty();
  const ok = latest('rank');
  if (!regions.length) {
    S.lastRank = null;
    $('ranking').replaceChildren();
    $('rankinfo').textContent = 'paint a region on the base';
    setCells();
    if (S.show === 'region') { plainColours(base.mesh.geometry); legend('paint a region'); requestRender(); }
    refreshMagnify();
    refreshInterp();
    return;
  }
  const t0 = performance.now();
  const like = $('like').value;
  const res = await api('/api/rank', { regions, like: like || null, order: $('order').value,
    combine: $('combine').value, weights: weights() });
  if (!ok()) return;
  S.lastRank = { ...res, regions, regionIndex: S.regions.map((r, i) => (r.length ? i : -1)).filter((i) => i >= 0) };
  S.regionValues = res.values;
  S.dominant = res.dominant;
  const ms = performance.now() - t0;
  status(`sorted ${res.ranking.length} shapes in ${ms.toFixed(0)} ms`);
  $('rankinfo').textContent = `${res.ranking.length} shapes, ${res.order === 'similar' ? 'most' : 'least'} ` +
    `similar to ${res.like} first; regions: ${regions.map((r) => r.length).join(', ')} base vertices; ` +
    `diffusion time t = ${res.t.toPrecision(3)}. Colours: local area change of each member ` +
    '(blue smaller, red larger than the base; ±1 = factor 2).';
  renderRanking(res.ranking);
  if (S.show === 'region') showValues();
  refreshMagnify();
  refreshInterp();
}

const GRID_CELLS = 24;
function renderRanking(rows) {
  const grid = $('ranking');
  grid.replaceChildren();
  const cells = [];
  rows.slice(0, GRID_CELLS).forEach((row, i) => {
    const thumb = h('div', { class: 'thumb' });
    const cell = h('div', { class: 'cell', 'data-name': row.name }, [thumb,
      h('div', { class: 'lab', title: row.name }, [`#${i + 1} ${row.name}`, h('br'), `d = ${row.distance.toPrecision(3)}`])]);
    cell.addEventListener('click', () => select(row.name));
    grid.appendChild(cell);
    cells.push({ el: thumb, name: row.name, clip: grid });
  });
  S.rankCells = cells;
  setCells();
}

function setCells() {
  const all = [...(S.rankCells && nonEmpty().length ? S.rankCells : []), ...(S.anaCells || [])];
  if (S.selected) all.push({ el: $('selview'), name: S.selected });
  S.cells = all;
  for (const item of all) {
    memberView(item.name, item.store).then((v) => { item.view = v; requestRender(); })
      .catch((e) => status(e.message, true));
  }
  requestRender();
}

function select(name) {
  S.selected = name;
  $('selname').textContent = name;
  drawScatter();
  setCells();
}

// ---------------------------------------------------------------- what the base shows
function legend(...parts) { $('legend').replaceChildren(...parts); }

function swatch(colour) {
  const e = h('span', { class: 'swatch' });
  e.style.background = cssColour(colour);
  return e;
}

// the painted vertices of each region in its colour, the smoothed region functions as tints
function showRegions(g) {
  const n = g.getAttribute('position').count;
  const owner = new Map(); // full-mesh vertex -> region index in S.regions
  S.lastRank.regions.forEach((r, j) => { for (const v of r) owner.set(v, S.lastRank.regionIndex[j]); });
  const painted = new Int16Array(n);
  for (let i = 0; i < n; i++) { const o = owner.get(base.toFull ? base.toFull[i] : i); painted[i] = o === undefined ? -1 : o; }
  const dominant = S.dominant.map((j) => S.lastRank.regionIndex[j]);
  const hi = paintRegions(g, S.regionValues, dominant, painted, regionColour);
  const parts = [];
  S.lastRank.regionIndex.forEach((i, j) => parts.push(swatch(regionColour(i)), ` region ${i + 1} (${S.lastRank.regions[j].length})  `));
  legend(...parts, `solid: the painted vertices; tint: the smoothed region function the sort uses ` +
    `(heat diffusion, t = ${S.lastRank.t.toPrecision(3)}), grey 0 to ${hi.toPrecision(3)}`);
}

async function showValues() {
  const show = S.show;
  const g = base.mesh.geometry;
  try {
    if (show === 'region') {
      if (!S.lastRank) { plainColours(g); legend('paint a region'); } else showRegions(g);
    } else if (show.startsWith('variability:')) {
      const kind = show.split(':')[1];
      const res = await api('/api/variability?kind=' + encodeURIComponent(kind));
      if (S.show !== show) return;
      const [lo, hi] = paintValues(g, res.values, 'sequential');
      legend(`${kind} variability (Section 7.1), ${res.min.toPrecision(3)} to ${res.max.toPrecision(3)}; ` +
        `colours blue ${lo.toPrecision(3)} to red ${hi.toPrecision(3)} (2nd to 98th percentile)`);
    } else if (show === 'magnify') {
      if (!S.mag) { plainColours(g); legend('choose a member and a factor'); }
      else { const [lo, hi] = paintValues(g, S.mag.values, 'diverging'); legend(`${S.mag.factor} x the deformation of ${S.mag.member} along the first region (first descriptor part minus no change): blue ${lo.toPrecision(3)} (shrinks) to red ${hi.toPrecision(3)} (grows), saturated beyond`); }
    } else if (show === 'interpolate') {
      if (!S.interp) { plainColours(g); legend('choose From and To'); }
      else {
        const s = Number($('istep').value);
        const [lo, hi] = paintValues(g, S.interp.values[Math.min(s, S.interp.values.length - 1)], 'diverging');
        legend(`interpolation ${S.interp.from} to ${S.interp.to}, step ${s}: blue ${lo.toPrecision(3)} (shrinks) to red ${hi.toPrecision(3)} (grows), saturated beyond`);
      }
    }
  } catch (e) { status(e.message, true); }
  requestRender();
}

// ---------------------------------------------------------------- magnify and interpolate
async function refreshMagnify() {
  const regions = nonEmpty();
  const member = $('magmember').value;
  if (!member) { $('magresult').textContent = ''; return; }
  if (!regions.length) { $('magresult').textContent = 'paint a region first: magnify works along the first region'; return; }
  const ok = latest('mag');
  try {
    const res = await api('/api/magnify', { regions, member, factor: Number($('factor').value), top: 5, weights: weights() });
    if (!ok()) return;
    S.mag = res;
    $('magresult').textContent = `closest to ${res.factor} x the deformation of ${member}: ` +
      res.ranking.map((r) => `${r.name} (${r.distance.toPrecision(3)})`).join(', ');
    if (S.show === 'magnify') showValues();
  } catch (e) { status(e.message, true); }
}

async function refreshInterp() {
  const regions = nonEmpty();
  const a = $('ifrom').value, b = $('ito').value;
  const raw = $('isteps').value, steps = Number(raw);
  if (!Number.isInteger(steps) || steps < 2 || steps > 50) {
    $('interpresult').textContent = `Steps must be a whole number from 2 to 50 (got ${raw || 'nothing'})`;
    status(`Steps must be a whole number from 2 to 50 (got ${raw || 'nothing'})`, true);
    return;
  }
  $('istep').max = String(steps - 1);
  if (Number($('istep').value) > steps - 1) { $('istep').value = String(steps - 1); $('istepval').textContent = $('istep').value; }
  if (!a || !b) { $('interpresult').textContent = ''; return; }
  if (!regions.length) { $('interpresult').textContent = 'paint a region first: interpolation works along the first region'; return; }
  const ok = latest('interp');
  try {
    const res = await api('/api/interpolate', { regions, from: a, to: b, steps, weights: weights() });
    if (!ok()) return;
    S.interp = res;
    const s = Math.min(Number($('istep').value), steps - 1);
    $('interpresult').replaceChildren(...res.shapes.flatMap((r, i) => [i ? ' \u00b7 ' : '',
      r.step === s ? h('b', {}, [`${r.step}: ${r.name}`]) : `${r.step}: ${r.name}`]));
    if (S.show === 'interpolate') showValues();
  } catch (e) { status(e.message, true); }
}

// ---------------------------------------------------------------- shape space
async function loadPca() {
  const kind = $('pcakind').value;
  try {
    S.pca = await api('/api/pca?kind=' + encodeURIComponent(kind));
  } catch (e) { // e.g. all shapes alike: the rest of the page works without a shape space
    S.pca = null;
    $('scatter').replaceChildren();
    $('pcalegend').textContent = e.message;
    return;
  }
  const n = S.pca.explained_variance_ratio.length;
  for (const [id, def] of [['pcx', 0], ['pcy', 1]]) {
    const sel = $(id);
    const keep = sel.value;
    sel.replaceChildren();
    for (let i = 0; i < n; i++) {
      const o = document.createElement('option');
      o.value = String(i);
      o.textContent = `PC${i + 1} (${(100 * S.pca.explained_variance_ratio[i]).toFixed(1)}%)`;
      sel.appendChild(o);
    }
    sel.value = keep && Number(keep) < n ? keep : String(Math.min(def, n - 1));
  }
  drawScatter();
}

function drawScatter() {
  if (!S.pca) return;
  const shown = scatterPlot($('scatter'), S.pca, Number($('pcx').value), Number($('pcy').value),
    { base: S.meta.base, selected: S.selected, onSelect: select });
  const left = S.pca.names.length - shown;
  $('pcalegend').replaceChildren(
    h('span', { class: 'dot base' }), ` base (${S.meta.base})  `, h('span', { class: 'dot sel' }), ' selected  ',
    h('span', { class: 'dot other' }), ' other shapes' +
    (left ? `; ${left} names that would cover another left out (hover a point for its name)` : ''));
}

// ---------------------------------------------------------------- analogies
async function loadAnalogies() {
  try {
    const box = $('analogies');
    box.replaceChildren(...analogiesPanel(await api('/api/analogies?' + new URLSearchParams(weights())), select));
    S.anaCells = [...box.querySelectorAll('.athumb')].map((el) => ({ el, name: el.dataset.name, store: el.dataset.store }));
    setCells();
  } catch (e) { $('analogies').textContent = e.message; }
}

// ---------------------------------------------------------------- exports
function download(name, blob) {
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = name;
  document.body.appendChild(a);
  a.click();
  setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
}

function bindExports() {
  $('exp-roi').addEventListener('click', () => {
    const r = S.regions[S.cur];
    if (!r.length) { status('the region is empty', true); return; }
    const text = `# region ${S.cur + 1} on base ${S.meta.base} of ${S.meta.store}\n` +
      `# 0-based vertices: shapediffs explore STORE --roi vertices:THIS_FILE\n${r.join('\n')}\n`;
    download(`region_${S.cur + 1}.txt`, new Blob([text], { type: 'text/plain' }));
  });
  $('exp-rank').addEventListener('click', () => {
    if (!S.lastRank) { status('no ranking yet: paint a region', true); return; }
    const { values, ...rest } = S.lastRank;
    download('ranking.json', new Blob([JSON.stringify({ store: S.meta.store, base: S.meta.base, ...rest }, null, 1)],
      { type: 'application/json' }));
  });
  $('exp-ply').addEventListener('click', async () => {
    const show = S.show;
    if (!show.startsWith('variability:') && !nonEmpty().length) { status('paint a region first', true); return; }
    const body = { regions: nonEmpty(), weights: weights() };
    if (show === 'region') body.what = 'region';
    else if (show.startsWith('variability:')) { body.what = 'variability'; body.kind = show.split(':')[1]; }
    else if (show === 'magnify') Object.assign(body, { what: 'magnify', member: $('magmember').value, factor: Number($('factor').value) });
    else Object.assign(body, { what: 'interpolate', from: $('ifrom').value, to: $('ito').value,
      steps: Number($('isteps').value), step: Number($('istep').value) });
    try { download(`${show.replace(':', '_')}.ply`, await api('/api/ply', body)); } catch (e) { status(e.message, true); }
  });
  $('exp-shot').addEventListener('click', () => {
    base.renderer.render(base.scene, base.camera);
    base.renderer.domElement.toBlob((b) => download('explorer.png', b), 'image/png');
  });
}

// ---------------------------------------------------------------- controls
function fillNames(id, names, first) {
  const sel = $(id);
  sel.replaceChildren();
  if (first !== undefined) { const o = document.createElement('option'); o.value = ''; o.textContent = first; sel.appendChild(o); }
  const q = (S.meta && S.meta.score_text) || {};
  const again = (S.meta && S.meta.reestimated) || {};
  for (const n of names) {
    const o = document.createElement('option'); o.value = n;
    const how = n in again ? `, re-estimated: ${again[n]}` : '';
    o.textContent = n in q ? `${n} (map score ${q[n]}${how})` : n;
    sel.appendChild(o);
  }
}

function fillRegions() {
  const sel = $('region');
  sel.replaceChildren();
  S.regions.forEach((r, i) => {
    const o = document.createElement('option');
    o.value = String(i);
    o.textContent = `\u25a0 region ${i + 1} (${r.length})`;
    o.style.color = cssColour(regionColour(i));
    sel.appendChild(o);
  });
  sel.value = String(S.cur);
}

function bindControls() {
  const m = S.meta;
  $('brush').value = String(m.brush_radius / m.diagonal);
  $('georad').value = String(m.geodesic_radius / m.diagonal);
  const upd = () => {
    $('brushval').textContent = brush().toPrecision(2);
    $('georadval').textContent = georad().toPrecision(2);
  };
  $('brush').addEventListener('input', upd);
  $('georad').addEventListener('input', upd);
  upd();
  $('tool').addEventListener('change', () => setTool($('tool').value));
  setTool($('tool').value);
  $('up').addEventListener('change', () => setUp($('up').value));
  $('region').addEventListener('change', () => { S.cur = Number($('region').value); });
  $('addregion').addEventListener('click', () => { S.regions.push([]); S.cur = S.regions.length - 1; fillRegions(); });
  $('clearregion').addEventListener('click', () => { S.regions[S.cur] = []; fillRegions(); rerank().catch((e) => status(e.message, true)); });
  for (const id of ['facet', 'like', 'order', 'combine']) $(id).addEventListener('change', () => rerank().catch((e) => status(e.message, true)));
  $('facet').addEventListener('change', () => { if (S.hasSecond) loadAnalogies(); }); // the matches weigh V, R, E as the facet
  $('show').addEventListener('change', () => { S.show = $('show').value; showValues(); });
  $('factor').addEventListener('input', () => {
    $('factorval').textContent = $('factor').value;
    S.show = 'magnify'; $('show').value = 'magnify';
    refreshMagnify();
  });
  $('magmember').addEventListener('change', refreshMagnify);
  for (const id of ['ifrom', 'ito', 'isteps']) $(id).addEventListener('change', refreshInterp);
  $('istep').addEventListener('input', () => {
    $('istepval').textContent = $('istep').value;
    S.show = 'interpolate'; $('show').value = 'interpolate';
    refreshInterp();
  });
  $('pcakind').addEventListener('change', () => loadPca().catch((e) => status(e.message, true)));
  $('pcx').addEventListener('change', drawScatter);
  $('pcy').addEventListener('change', drawScatter);
  $('sel-like').addEventListener('click', () => { if (S.selected) { $('like').value = S.selected; $('order').value = 'similar'; rerank(); } });
  $('sel-mag').addEventListener('click', () => { if (S.selected) { $('magmember').value = S.selected; refreshMagnify(); } });
  bindExports();
}

function showMeta(m) {
  const base = m.limit ? `base: the limit shape, drawn on ${m.base} (latent basis` : `base ${m.base} (${m.basis}`;
  const left = Object.keys(m.skipped);  // not completed, or refused by compute: the reasons on hover
  $('storeinfo').textContent = `${m.store}: ${m.names.length} shapes, ${base}, k = ${m.k})` +
    (left.length ? `; ${left.length} left out: ${left.slice(0, 5).join(', ')}${left.length > 5 ? ' ...' : ''}` : '') +
    (m.base_decimated ? '; drawn decimated' : '');
  $('storeinfo').title = left.map((n) => `${n}: ${m.skipped[n]}`).join('\n');
  for (const [id, first] of [['like', `the base (${m.base})`], ['magmember', '(choose)'], ['ifrom', '(choose)'],
    ['ito', '(choose)']]) {
    const keep = $(id).value;
    fillNames(id, m.names, first);
    if (m.names.includes(keep)) $(id).value = keep;
  }
}

async function reloadStore() {
  try {
    const m = await api('/api/reload', {});
    if (m.n_vertices !== S.meta.n_vertices || m.base !== S.meta.base) { location.reload(); return; }
    S.meta = m;
    S.members.clear();
    if (S.selected && !m.names.includes(S.selected)) S.selected = null;
    showMeta(m);
    await loadPca();
    await rerank();
    status(`reloaded: ${m.names.length} shapes`);
  } catch (e) { status(e.message, true); }
}

// the PCA and variability pickers list every kind the store holds beyond area and conformal
// (names from the server: set as text and values, never as markup)
function listKinds(kinds) {
  const extra = kinds.filter((k) => k !== 'area' && k !== 'conformal');
  const after = document.querySelector('#show option[value="variability:conformal"]');
  for (const k of extra.slice().reverse()) {
    const v = document.createElement('option');
    v.value = 'variability:' + k;
    v.textContent = `variability (${k})`;
    after.after(v);
  }
  for (const k of extra) {
    const o = document.createElement('option');
    o.value = k;
    o.textContent = k;
    $('pcakind').append(o);
  }
}

async function main() {
  try {
    S.meta = await api('/api/meta');
    const m = S.meta;
    showMeta(m);
    // the extrinsic facets need the store's extrinsic differences
    if (!m.has_extrinsic) for (const o of document.querySelectorAll('#facet .needs-extrinsic')) o.remove();
    if (!m.kinds.includes('offset-area')) for (const o of document.querySelectorAll('#facet .needs-offset')) o.remove();
    listKinds(m.kinds);
    $('reload').addEventListener('click', reloadStore);
    fillRegions();
    initBase(await api('/api/base'));
    initStrip();
    bindControls();
    await loadPca();
    S.hasSecond = Boolean(m.has_second);
    if (m.has_second) { $('p-analogy').open = true; await loadAnalogies(); }
    status('ready: paint a region on the base');
    legend('paint a region');
    window.explorer.ready = true;
  } catch (e) { status(e.message, true); }
}

// test and scripting hooks (Playwright drives the page through these)
window.explorer = {
  ready: false,
  state: S,
  idle: () => S.pending === 0,
  viewFrom,
  // page coordinates of a 3D point of the base as drawn now
  project: (xyz) => {
    const v = new THREE.Vector3(...xyz).project(base.camera);
    const r = base.renderer.domElement.getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height };
  },
  rerank,
  // the base's colours as drawn (flat r, g, b per drawn vertex) and the colour of region i
  baseColours: () => Array.from(base.mesh.geometry.getAttribute('color').array),
  regionColour,
};
main();
