// shapediffs explorer: colour maps and meshes for three.js (no state, no requests).
import * as THREE from 'three';

export const GREY = [0.79, 0.79, 0.81];
// one colour per region (region i gets REGION_COLOURS[i % length]); CSS forms for the legend
export const REGION_COLOURS = [[0.84, 0.15, 0.16], [0.12, 0.47, 0.71], [0.17, 0.63, 0.17], [1.0, 0.50, 0.05],
  [0.58, 0.40, 0.74], [0.55, 0.34, 0.29], [0.89, 0.47, 0.76], [0.09, 0.75, 0.81]];
export const regionColour = (i) => REGION_COLOURS[i % REGION_COLOURS.length];
export const cssColour = (c) => `rgb(${c.map((x) => Math.round(255 * x)).join(',')})`;
function lerp3(a, b, t) { return [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]; }
const MAPS = {
  region: (x) => lerp3(GREY, [0.84, 0.15, 0.16], x),
  diverging: (x) => (x < 0.5 ? lerp3([0.13, 0.40, 0.67], [0.97, 0.97, 0.97], x * 2)
    : lerp3([0.97, 0.97, 0.97], [0.70, 0.09, 0.17], x * 2 - 1)),
  sequential: (x) => (x < 0.5 ? lerp3([0.23, 0.30, 0.75], [0.87, 0.87, 0.87], x * 2)
    : lerp3([0.87, 0.87, 0.87], [0.71, 0.02, 0.15], x * 2 - 1)),
};

// the regions on the base: painted vertices in their region's colour, the others tinted towards the colour of
// the region whose smoothed function is largest there, in proportion to the summed function (0 to its max).
// values, dominant: per drawn vertex; painted: per drawn vertex, the region it was painted in or -1;
// colourOf: region index (of values/dominant) -> colour. Returns the maximum used.
export function paintRegions(geom, values, dominant, painted, colourOf) {
  const col = geom.getAttribute('color');
  let hi = 0;
  for (const v of values) if (v > hi) hi = v;
  for (let i = 0; i < values.length; i++) {
    const c = painted[i] >= 0 ? colourOf(painted[i])
      : lerp3(GREY, colourOf(dominant[i]), hi > 0 ? 0.7 * Math.max(0, values[i]) / hi : 0);
    col.setXYZ(i, c[0], c[1], c[2]);
  }
  col.needsUpdate = true;
  return hi;
}

// diverging maps are symmetric about 0 and saturate beyond the 98th percentile of |value| (a spike at a few
// vertices does not fade the rest to white)
function saturation(values) {
  const a = Float64Array.from(values, Math.abs).sort();
  return a.length ? a[Math.floor(0.98 * (a.length - 1))] || a[a.length - 1] : 0;
}

// values -> colour attribute; returns the range used ([-m, m] for 'diverging')
export function paintValues(geom, values, kind) {
  const col = geom.getAttribute('color');
  let lo = Infinity, hi = -Infinity;
  for (const v of values) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (kind === 'sequential') { // 2nd to 98th percentile: one spike does not wash out the map
    const s = Float64Array.from(values).sort();
    lo = s[Math.floor(0.02 * (s.length - 1))];
    hi = s[Math.ceil(0.98 * (s.length - 1))];
  }
  const m = (kind === 'diverging' ? saturation(values) : Math.max(Math.abs(lo), Math.abs(hi))) || 1;
  if (kind === 'diverging') { lo = -m; hi = m; }
  for (let i = 0; i < values.length; i++) {
    let x;
    if (kind === 'region') x = hi > 0 ? Math.max(0, values[i]) / hi : 0;
    else if (kind === 'diverging') x = 0.5 + 0.5 * Math.max(-1, Math.min(1, values[i] / m));
    else if (kind === 'fixed') x = 0.5 + 0.5 * Math.max(-1, Math.min(1, values[i]));
    else x = hi > lo ? Math.max(0, Math.min(1, (values[i] - lo) / (hi - lo))) : 0.5;
    const c = (kind === 'region' ? MAPS.region : kind === 'sequential' ? MAPS.sequential : MAPS.diverging)(x);
    col.setXYZ(i, c[0], c[1], c[2]);
  }
  col.needsUpdate = true;
  return [lo, hi];
}

export function plainColours(geom) {
  const col = geom.getAttribute('color');
  for (let i = 0; i < col.count; i++) col.setXYZ(i, GREY[0], GREY[1], GREY[2]);
  col.needsUpdate = true;
}

export function makeMesh(payload) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(payload.vertices, 3));
  g.setAttribute('color', new THREE.Float32BufferAttribute(new Float32Array(payload.vertices.length), 3));
  g.setIndex(payload.faces);
  g.computeVertexNormals();
  g.computeBoundingSphere();
  plainColours(g);
  const mat = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  return new THREE.Mesh(g, mat);
}

export function makeScene(mesh) {
  const scene = new THREE.Scene();
  scene.add(new THREE.HemisphereLight(0xffffff, 0x777788, 1.6));
  scene.add(mesh);
  return scene;
}

