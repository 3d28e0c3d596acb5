// The Strata web viewer (issue 14; docs/web.md): loads model.glb, draws its dynamic texture with our WebGL2
// shader (dynamic.vert / dynamic.frag) through three.js, orbit and zoom (OrbitControls), Shift-drag moves the
// light, a basis-count slider, an fps counter; the mean texture where WebGL2 is missing.
//
// Page contract: ?camera=<URL-encoded JSON {K, R, t, width, height}> (a cameras.json entry in the model's world
// frame, as `strata render --cameras` takes it) draws that view once on a width × height canvas at the top left,
// no UI; ?light=x,y,z is the world direction toward the light (as `strata render --light`). When the frame is
// complete document.title is "strata:ready" ("strata:error: <message>" on failure). ?material=mean draws three.js's
// own MeshBasicMaterial with the mean texture instead (the benchmark's reference); ?technique=planar casts a
// displaced base that is one rectangle with planar.frag (`strata render --technique planar`) instead of the
// tetrahedra (tetra, the default, as `strata render`'s). window.strataBench(frames) draws that many frames, each
// waited for, and returns the frames per second; window.strata.camera / .light / .frames are the last frame's
// camera (a cameras.json entry), world light direction and the count of frames drawn.
import * as THREE from "three";
import { OrbitControls } from "./vendor/three/OrbitControls.js";
import { ModelError, decodePng, halfToFloat, multiply, parseGlb } from "./glb.js";
import * as cam from "./camera.js";

const S = [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1];  // Strata camera axes ↔ GL camera axes
const FOV = 40;
const DYNAMIC = "STRATA_dynamic_texture";
const DISPLACEMENT = "STRATA_displacement";
const TECHNIQUES = ["tetra", "planar"];  // ?technique=: the displacement casters, named as `strata render --technique`

function matrix4(rowMajor) {
  return new THREE.Matrix4().set(...rowMajor);
}

function rowMajor(m) {  // three's column-major elements → our row-major array
  const e = m.elements;
  return [e[0], e[4], e[8], e[12], e[1], e[5], e[9], e[13], e[2], e[6], e[10], e[14], e[3], e[7], e[11], e[15]];
}

function invertSimilarity(m) {  // X = s Q x + T → x = Qᵀ (X − T) / s
  const s2 = m[0] * m[0] + m[4] * m[4] + m[8] * m[8];
  const inv = [m[0] / s2, m[4] / s2, m[8] / s2, 0, m[1] / s2, m[5] / s2, m[9] / s2, 0, m[2] / s2, m[6] / s2, m[10] / s2, 0, 0, 0, 0, 1];
  for (let i = 0; i < 3; i++) inv[4 * i + 3] = -(inv[4 * i] * m[3] + inv[4 * i + 1] * m[7] + inv[4 * i + 2] * m[11]);
  return inv;
}

function apply(m, p, w = 1) {
  return [0, 1, 2].map((i) => m[4 * i] * p[0] + m[4 * i + 1] * p[1] + m[4 * i + 2] * p[2] + m[4 * i + 3] * w);
}

function normalize(v) {
  const n = Math.hypot(...v);
  return v.map((x) => x / n);
}

async function shaderSource(name) {
  const response = await fetch(name);
  if (!response.ok) throw new Error(`${name}: HTTP ${response.status}`);
  let text = await response.text();
  const include = /^#include "([\w.]+)"$/m;
  for (let m = text.match(include); m; m = text.match(include)) text = text.replace(m[0], await shaderSource(m[1]));
  return text;
}

// The planes of each channel as an RGBA8UI texture array and the coefficient table as an RGBA32F one.
async function dynamicTexture(glb, ext) {
  const channels = [];
  for (const ch of ext.channels) {
    const layers = ch.images.length;
    const texels = ch.width * ch.height * 4;
    const data = new Uint8Array(texels * layers);
    for (let l = 0; l < layers; l++) {
      const png = await decodePng(glb.imageBytes(ch.images[l]));
      if (png.width !== ch.width || png.height !== ch.height || png.channels !== 4 || png.depth !== 8) {
        throw new ModelError(`channel ${ch.name}: image ${ch.images[l]} is not a ${ch.width}×${ch.height} 8-bit RGBA PNG`);
      }
      data.set(png.data, l * texels);
    }
    const tex = new THREE.DataArrayTexture(data, ch.width, ch.height, layers);
    Object.assign(tex, { format: THREE.RGBAIntegerFormat, type: THREE.UnsignedByteType, internalFormat: "RGBA8UI",
      minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter, generateMipmaps: false, unpackAlignment: 1,
      flipY: false, needsUpdate: true });
    const scale = new Array(4 * layers).fill(0);
    const bias = new Array(4 * layers).fill(0);
    ch.scale.forEach((v, i) => { scale[i] = v; });
    ch.bias.forEach((v, i) => { bias[i] = v; });
    channels.push({ tex, layers, scale, bias, k: ch.planes - 1, size: [ch.width, ch.height],
      uvscale: [ext.width / (ch.factor * ch.width), ext.height / (ch.factor * ch.height)] });
  }
  const k = channels.reduce((a, c) => a + c.k, 0);
  const nv = Math.max(1, Math.ceil(k / 4));
  let lut = new THREE.DataArrayTexture(new Float32Array(4), 1, 1, 1);
  let res = 0;
  let sphere = false;
  if (k > 0) {
    res = ext.lut.resolution;
    sphere = ext.lut.domain === "sphere";
    const table = halfToFloat(glb.view(ext.lut.bufferView));  // (R, R, k): i along u, then j along v
    const n = sphere ? res + 2 : res;
    const data = new Float32Array(n * n * 4 * nv);
    for (let pj = 0; pj < n; pj++) {
      for (let pi = 0; pi < n; pi++) {
        const [i, j] = sphere ? wrapSphere(pi - 1, pj - 1, res) : [pi, pj];
        for (let c = 0; c < k; c++) data[((((c >> 2) * n + pj) * n + pi) << 2) + (c & 3)] = table[(i * res + j) * k + c];
      }
    }
    lut = new THREE.DataArrayTexture(data, n, n, nv);
  }
  Object.assign(lut, { format: THREE.RGBAFormat, type: THREE.FloatType, minFilter: THREE.NearestFilter,
    magFilter: THREE.NearestFilter, generateMipmaps: false, unpackAlignment: 1, flipY: false, needsUpdate: true });
  const [y, u, v] = channels;
  const lutTable = k > 0 ? halfToFloat(glb.view(ext.lut.bufferView)) : null;
  // the plane weights of every layer at direction d (a light): the coefficients by direction_lut.lookup
  const weights = (d, limit) => {
    const c = lutTable ? lookup(lutTable, res, k, sphere, d) : [];
    const out = [];
    let first = 0;
    for (const ch of channels) {
      for (let p = 0; p < 4 * ch.layers; p++) out.push(p === 0 ? 1 : p <= Math.min(ch.k, limit) ? c[first + p - 1] : 0);
      first += ch.k;
    }
    return out;
  };
  const defines = { KY: y.k, KU: u.k, KV: v.k, K: k, NV: nv, LY: y.layers, LU: u.layers, LV: v.layers,
    VIEW: ext.parameter === "view" ? 1 : 0, SPHERE: sphere ? 1 : 0 };
  const uniforms = {
    planes_y: { value: y.tex }, planes_u: { value: u.tex }, planes_v: { value: v.tex },
    size_y: { value: y.size }, size_u: { value: u.size }, size_v: { value: v.size },
    uvscale_y: { value: new THREE.Vector2(...y.uvscale) }, uvscale_u: { value: new THREE.Vector2(...u.uvscale) },
    uvscale_v: { value: new THREE.Vector2(...v.uvscale) },
    plane_scale: { value: [...y.scale, ...u.scale, ...v.scale] },
    plane_bias: { value: [...y.bias, ...u.bias, ...v.bias] },
    lut: { value: lut }, lut_res: { value: res }, basis_limit: { value: Math.max(y.k, u.k, v.k) },
  };
  if (ext.parameter !== "view") uniforms.plane_weight = { value: weights([0, 0, 1], 0) };
  return { defines, uniforms, weights, maxBasis: Math.max(y.k, u.k, v.k), parameter: ext.parameter };
}

// strata/model/octahedral.py's encodings and direction_lut.lookup: bilinear in the R×R×k table at direction d.
function encode(d, sphere) {
  const sgn = (a) => (a >= 0 ? 1 : -1);
  if (sphere) {
    const s = Math.abs(d[0]) + Math.abs(d[1]) + Math.abs(d[2]);
    const p = d.map((x) => x / s);
    return p[2] < 0 ? [(1 - Math.abs(p[1])) * sgn(p[0]), (1 - Math.abs(p[0])) * sgn(p[1])] : [p[0], p[1]];
  }
  const s = Math.abs(d[0]) + Math.abs(d[1]) + Math.max(d[2], 0);
  return [(d[0] + d[1]) / s, (d[0] - d[1]) / s];
}

function lookup(table, r, k, sphere, d) {
  let x = encode(d, sphere).map((e) => (e + 1) * 0.5 * r - 0.5);
  let i0;
  if (sphere) {
    i0 = x.map(Math.floor);
  } else {
    x = x.map((e) => Math.min(Math.max(e, 0), r - 1));
    i0 = x.map((e) => Math.min(Math.floor(e), r - 2));
  }
  const f = x.map((e, a) => e - i0[a]);
  const at = (i, j) => {
    const [a, b] = sphere ? wrapSphere(i, j, r) : [i, j];
    return (a * r + b) * k;
  };
  const t00 = at(i0[0], i0[1]);
  const t10 = at(i0[0] + 1, i0[1]);
  const t01 = at(i0[0], i0[1] + 1);
  const t11 = at(i0[0] + 1, i0[1] + 1);
  const out = new Array(k);
  for (let c = 0; c < k; c++) {
    out[c] = (1 - f[0]) * (1 - f[1]) * table[t00 + c] + f[0] * (1 - f[1]) * table[t10 + c]
      + (1 - f[0]) * f[1] * table[t01 + c] + f[0] * f[1] * table[t11 + c];
  }
  return out;
}

// Texel indices in [−1, R] folded back into the table across the sphere map's edges
// (strata/model/direction_lut.py::_wrap_sphere).
function wrapSphere(i, j, r) {
  let out = i < 0 || i >= r;
  i = i < 0 ? -1 - i : i >= r ? 2 * r - 1 - i : i;
  if (out) j = r - 1 - j;
  out = j < 0 || j >= r;
  j = j < 0 ? -1 - j : j >= r ? 2 * r - 1 - j : j;
  if (out) i = r - 1 - i;
  return [i, j];
}

const TETS_PER_ROW = 256;
// the tetrahedra of a prism as (position in the face's index-sorted vertices, level 0 = d_lo / 1 = d_hi), and the
// faces of a tetrahedron (face k opposite vertex k): strata/render/displacement_volume.py
const TETRAHEDRA = [[[0, 0], [1, 0], [2, 0], [2, 1]], [[0, 0], [1, 0], [1, 1], [2, 1]], [[0, 0], [0, 1], [1, 1], [2, 1]]];
const TET_FACES = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]];

function inverse3(m) {  // m row-major 3×3 (nested); null when singular
  const [[a, b, c], [d, e, f], [g, h, i]] = m;
  const A = e * i - f * h;
  const B = -(d * i - f * g);
  const C = d * h - e * g;
  const det = a * A + b * B + c * C;
  if (det === 0) return null;
  return [[A / det, -(b * i - c * h) / det, (b * f - c * e) / det],
    [B / det, (a * i - c * g) / det, -(a * f - c * d) / det],
    [C / det, -(a * h - b * g) / det, (a * e - b * d) / det]];
}

// The tight displacement volume split into tetrahedra, as strata/render/displacement_volume.py's
// volume_bounds(tight=True) and tetrahedron_maps do (float64 here, float32 in the texture): per tetrahedron the
// rows of M⁻¹ with A_0, the rows of G = [T_k − T_0] M⁻¹ with T_0, and its base triangle; and the 12 vertices of
// its four faces.
function tetrahedra(prim, faceRange, scale) {
  const p = prim.position;
  const n = prim.normal;
  const uv = prim.uv;
  const faces = prim.index.length / 3;
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < p.length; i += 3) for (let a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], p[i + a]); hi[a] = Math.max(hi[a], p[i + a]); }
  const pad = Math.max(1e-3 * scale, 1e-6 * Math.hypot(...hi.map((v, a) => v - lo[a])));
  const count = 3 * faces;
  const rows = Math.max(1, Math.ceil(count / TETS_PER_ROW));
  const data = new Float32Array(rows * TETS_PER_ROW * 7 * 4);
  const vertices = new Float32Array(count * 12 * 3);
  const boxLo = [Infinity, Infinity, Infinity];
  const boxHi = [-Infinity, -Infinity, -Infinity];
  for (let f = 0; f < faces; f++) {
    const sorted = [prim.index[3 * f], prim.index[3 * f + 1], prim.index[3 * f + 2]].sort((x, y) => x - y);
    const bounds = [faceRange[2 * f] - pad, faceRange[2 * f + 1] + pad];
    for (let k = 0; k < 3; k++) {
      const X = [];
      const T = [];
      for (const [pos, level] of TETRAHEDRA[k]) {
        const g = sorted[pos];
        const h = bounds[level];
        X.push([0, 1, 2].map((a) => p[3 * g + a] + h * n[3 * g + a]));
        T.push([uv[2 * g], uv[2 * g + 1], h]);
      }
      const M = [0, 1, 2].map((r) => [0, 1, 2].map((c) => X[c + 1][r] - X[0][r]));
      const D = [0, 1, 2].map((r) => [0, 1, 2].map((c) => T[c + 1][r] - T[0][r]));
      const big = Math.max(...M.flat().map(Math.abs)) ** 3;
      const det = M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0])
        + M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
      const inv = Math.abs(det) > 1e-12 * Math.max(big, 1e-300) ? inverse3(M) : null;
      const Minv = inv || [[0, 0, 0], [0, 0, 0], [0, 0, 0]];
      const G = [0, 1, 2].map((r) => [0, 1, 2].map((c) => D[r][0] * Minv[0][c] + D[r][1] * Minv[1][c] + D[r][2] * Minv[2][c]));
      const t = 3 * f + k;
      const at = t * 28;
      for (let r = 0; r < 3; r++) {
        data.set([...Minv[r], X[0][r]], at + 4 * r);
        data.set([...G[r], T[0][r]], at + 12 + 4 * r);
      }
      data[at + 24] = f;
      TET_FACES.forEach((face, j) => face.forEach((v, i) => vertices.set(X[v], ((t * 4 + j) * 3 + i) * 3)));
      for (const x of X) for (let a = 0; a < 3; a++) { boxLo[a] = Math.min(boxLo[a], x[a]); boxHi[a] = Math.max(boxHi[a], x[a]); }
    }
  }
  const tex = new THREE.DataTexture(data, TETS_PER_ROW * 7, rows, THREE.RGBAFormat, THREE.FloatType);
  return { tex, vertices, boxLo, boxHi };
}

const PLANAR_SAMPLES = 32;  // strata/render/displacement_volume.py INTERACTIVE.samples, what `planar` casts with
const PLANAR_NORMALS = 1e-4;  // displacement_volume.py's PLANAR_NORMALS: a vertex normal's largest |n̂_k − n̂|
// the 12 triangles of the box [0, 1]² × [−1, 1] (w scaled by s later) and each face's outward normal
const BOX_FACES = [0, 1, 2].flatMap((axis) => [-1, 1].map((side) => {
  const [a, b] = [0, 1, 2].filter((c) => c !== axis);
  const quad = [[0, 0], [1, 0], [1, 1], [0, 1]].map(([i, j]) => {
    const q = [0, 0, 0];
    q[axis] = side > 0 ? 1 : axis === 2 ? -1 : 0;
    q[a] = a === 2 ? 2 * i - 1 : i;
    q[b] = b === 2 ? 2 * j - 1 : j;
    return q;
  });
  const outward = [0, 0, 0];
  outward[axis] = side;
  return { triangles: [quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]], outward };
}));

// The affine (u, v, w) → model map of a base that is one rectangle displaced along one normal, as
// strata/render/displacement_volume.py's rectangle_of: u, v along its texture coordinates (the plane through three
// corners, checked on all), w along the mean vertex normal (the side the displacement goes; ∂u × ∂v may point the
// other way since v runs down the image; every vertex normal must be it). Here w starts at the base (rectangle_of starts it at −s): the box is [0, 1]² × [−s, s] and the
// surface is w = d, the same geometry. Row-major 4×4, or a message saying why the base is not one.
function rectangle(prim) {
  const faces = prim.index.length / 3;
  if (faces !== 2) return { error: `needs a model whose base is one rectangle (2 triangles), this one has ${faces}` };
  const p = prim.position;
  const uv = prim.uv;
  const i = [0, 1, 2];  // the first three vertices, as rectangle_of's fit
  const A = inverse3(i.map((v) => [uv[2 * v], uv[2 * v + 1], 1]));
  if (!A) return { error: "the base is not a flat parallelogram in its texture coordinates" };
  const coeff = [0, 1, 2].map((r) => [0, 1, 2].map((a) => A[r][0] * p[3 * i[0] + a] + A[r][1] * p[3 * i[1] + a] + A[r][2] * p[3 * i[2] + a]));
  const count = p.length / 3;
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  const normal = [0, 0, 0];
  let misfit = 0;
  for (let v = 0; v < count; v++) {
    for (let a = 0; a < 3; a++) {
      const x = p[3 * v + a];
      lo[a] = Math.min(lo[a], x);
      hi[a] = Math.max(hi[a], x);
      misfit = Math.max(misfit, Math.abs(uv[2 * v] * coeff[0][a] + uv[2 * v + 1] * coeff[1][a] + coeff[2][a] - x));
      normal[a] += prim.normal[3 * v + a];
    }
  }
  if (misfit > 1e-5 * Math.max(...hi.map((v, a) => v - lo[a]))) {
    return { error: "the base is not a flat parallelogram in its texture coordinates" };
  }
  const n = normalize(normal);
  let off = 0;  // a projective relief (`strata relief build`): normals converging on the capture's camera
  for (let v = 0; v < count; v++) {
    const m = normalize([0, 1, 2].map((a) => prim.normal[3 * v + a]));
    off = Math.max(off, Math.hypot(m[0] - n[0], m[1] - n[1], m[2] - n[2]));
  }
  if (off > PLANAR_NORMALS) {
    const angle = (2 * Math.asin(Math.min(off / 2, 1)) * 180) / Math.PI;
    return { error: `needs a base displaced along one normal, this one's vertex normals turn up to ${angle.toPrecision(2)}° off their mean (a projective relief); use technique=tetra` };
  }
  return { matrix: [0, 1, 2].flatMap((r) => [coeff[0][r], coeff[1][r], n[r], coeff[2][r]]).concat([0, 0, 0, 1]) };
}

// The shading normals of the planar caster, strata/render/displacement_volume.py's planar_normals: on the heights
// normalized to [0, 1] (as the caster's height texture holds them) the covector (−2s ∂h/∂u, −2s ∂h/∂v, 1), central
// differences (one-sided at the edges, as numpy.gradient) with texel spacing (1/W, 1/H), in the (u, v, w) frame.
function planarNormals(heights, width, height, s) {
  const h = heights.map((x) => Math.fround((x + s) / (2 * s)));
  const at = (x, y) => h[y * width + x];
  const diff = (i, n, get) => (n < 2 ? 0 : i === 0 ? (get(1) - get(0)) * n : i === n - 1
    ? (get(n - 1) - get(n - 2)) * n : (get(i + 1) - get(i - 1)) * n / 2);
  const out = new Float32Array(width * height * 4);
  for (let y = 0; y < height; y++) {
    for (let x = 0; x < width; x++) {
      const du = diff(x, width, (k) => at(k, y));
      const dv = diff(y, height, (k) => at(x, k));
      out.set(normalize([-2 * s * du, -2 * s * dv, 1]), 4 * (y * width + x));
    }
  }
  return out;
}

// The displacement's textures and geometry for the chosen caster: "tetra" (the tetrahedra of every prism, shaded
// by the file's normal map) or "planar" (one rectangle's box, shaded by the height's own normals, as
// `strata render --technique planar`).
async function displacement(glb, ext, prim, technique) {
  if (!prim.normal || !prim.uv) throw new ModelError("the displaced base mesh needs NORMAL and TEXCOORD_0");
  const heightPng = await decodePng(glb.imageBytes(ext.image));
  const normalPng = await decodePng(glb.imageBytes(ext.normalImage));
  if (heightPng.depth !== 16 || heightPng.channels !== 1 || normalPng.depth !== 8 || normalPng.channels !== 3) {
    throw new ModelError("the displacement's images are not a 16-bit grey height map and an 8-bit RGB normal map");
  }
  const heights = new Float32Array(heightPng.data.length);
  let maxAbs = 0;
  for (let i = 0; i < heights.length; i++) {
    heights[i] = (2 * heightPng.data[i] / 65535 - 1) * ext.scale;
    maxAbs = Math.max(maxAbs, Math.abs(heights[i]));
  }
  const nearest = (t) => Object.assign(t, { minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter,
    generateMipmaps: false, unpackAlignment: 1, flipY: false, needsUpdate: true });
  const uniforms = {
    height: { value: nearest(new THREE.DataTexture(heights, heightPng.width, heightPng.height, THREE.RedFormat, THREE.FloatType)) },
    pixel_to_dir: { value: new THREE.Matrix3() }, origin: { value: new THREE.Vector3() },
    normal_matrix: { value: new THREE.Matrix3() }, canvas_height: { value: 1 }, near_t: { value: 1e-6 },
    depth_far: { value: 1 }, entry_tol: { value: 1e-5 * (maxAbs + 1e-30) },
  };
  const normalTexture = (data, w, h) => nearest(new THREE.DataTexture(data, w, h, THREE.RGBAFormat, THREE.FloatType));
  if (technique === "planar") {
    const rect = rectangle(prim);
    if (rect.error) throw new ModelError(`technique=planar: ${rect.error}`);
    const s = Math.max(ext.scale, 1e-12);  // a flat map still draws its rectangle
    const m = rect.matrix;
    const L = [0, 1, 2].map((r) => [m[4 * r], m[4 * r + 1], m[4 * r + 2]]);
    const Linv = inverse3(L);
    const position = new Float32Array(36 * 3);
    const outward = new Float32Array(36 * 3);
    const corners = [];
    BOX_FACES.forEach((face, f) => face.triangles.forEach((q, k) => {
      const x = apply(m, [q[0], q[1], q[2] * s]);
      position.set(x, 3 * (6 * f + k));
      outward.set(face.outward, 3 * (6 * f + k));
      corners.push(...x);
    }));
    Object.assign(uniforms, {
      normals: { value: normalTexture(planarNormals(heights, heightPng.width, heightPng.height, s), heightPng.width, heightPng.height) },
      box_lo: { value: new THREE.Vector3(0, 0, -s) }, box_hi: { value: new THREE.Vector3(1, 1, s) },
      rect_linear: { value: new THREE.Matrix3().set(...L.flat()) }, samples: { value: PLANAR_SAMPLES },
      entry_tol: { value: 1e-5 * 2 * s },
    });
    uniforms.normal_matrix.value.set(...[0, 1, 2].flatMap((r) => [0, 1, 2].map((c) => Linv[c][r])));  // L⁻ᵀ
    return { technique, uniforms, attributes: { position, outward }, corners, toLocal: { Linv, offset: [m[3], m[7], m[11]] } };
  }
  const normals = new Float32Array(normalPng.width * normalPng.height * 4);
  for (let i = 0; i < normalPng.width * normalPng.height; i++) {
    const v = [0, 1, 2].map((c) => normalPng.data[3 * i + c] * (2 / 255) - 1);
    const len = Math.max(Math.hypot(...v), 1e-12);
    normals.set(v.map((x) => x / len), 4 * i);
  }
  const view = glb.view(ext.faceRange.bufferView);
  const faceRange = new Float32Array(view.buffer.slice(view.byteOffset, view.byteOffset + view.byteLength));
  const tets = tetrahedra(prim, faceRange, ext.scale);
  Object.assign(uniforms, {
    tets: { value: nearest(tets.tex) }, normals: { value: normalTexture(normals, normalPng.width, normalPng.height) },
    rate: { value: 1.0 }, min_samples: { value: 4 }, max_samples: { value: 512 },
  });
  const corners = [0, 1, 2, 3, 4, 5, 6, 7].flatMap((c) => [0, 1, 2].map((a) => ((c >> a) & 1 ? tets.boxHi : tets.boxLo)[a]));
  return { technique, uniforms, attributes: { position: tets.vertices }, corners, toLocal: null };
}

async function meanTexture(glb) {
  // the mean texture; a displaced model without one shows its normal map (the benchmark's reference material)
  const base = glb.material().pbrMetallicRoughness?.baseColorTexture || glb.material().normalTexture;
  if (!base) return null;
  const blob = new Blob([glb.imageBytes(glb.json.textures[base.index].source)], { type: "image/png" });
  return URL.createObjectURL(blob);
}

function showMean(url, message) {
  const note = document.createElement("p");
  note.className = "note";
  note.textContent = message;
  document.body.append(note);
  if (url) {
    const img = document.createElement("img");
    img.src = url;
    img.className = "mean";
    document.body.append(img);
  }
}

function ui(state) {
  const panel = document.createElement("div");
  panel.className = "panel";
  const fps = document.createElement("div");
  panel.append(fps);
  if (state.maxBasis > 0) {
    const label = document.createElement("label");
    const slider = Object.assign(document.createElement("input"), { type: "range", min: 0, max: state.maxBasis,
      value: state.maxBasis, step: 1 });
    const count = document.createElement("span");
    count.textContent = ` ${state.maxBasis}`;
    slider.addEventListener("input", () => {
      state.setBasis(Number(slider.value));
      count.textContent = ` ${slider.value}`;
    });
    label.append("basis ", slider, count);
    panel.append(label);
  }
  const help = document.createElement("div");
  help.textContent = `drag: orbit · wheel: zoom${state.relightable ? " · Shift-drag: move the light" : ""}`;
  panel.append(help);
  document.body.append(panel);
  return fps;
}

async function main() {
  const params = new URLSearchParams(location.search);
  const fixed = params.has("camera") ? cam.parseCamera(params.get("camera")) : null;
  let light = params.has("light") ? cam.parseDirection(params.get("light")) : null;
  const materialName = params.get("material") || "strata";
  const technique = params.get("technique") || "tetra";
  if (!TECHNIQUES.includes(technique)) throw new Error(`technique: expected one of ${TECHNIQUES.join(", ")}, got ${JSON.stringify(technique)}`);
  const response = await fetch("model.glb");
  if (!response.ok) throw new Error(`model.glb: HTTP ${response.status}`);
  const glb = parseGlb(await response.arrayBuffer());
  const dynamicExt = glb.extension(DYNAMIC);
  const displacementExt = glb.extension(DISPLACEMENT);
  if (!dynamicExt && !displacementExt) throw new ModelError(`the file holds no Strata model (no ${DYNAMIC} or ${DISPLACEMENT})`);
  if (technique === "planar" && !displacementExt) throw new ModelError("technique=planar: the model has no displacement");

  const canvas = document.createElement("canvas");
  const gl = canvas.getContext("webgl2", { antialias: false, alpha: false, depth: true, preserveDrawingBuffer: true,
    premultipliedAlpha: false });
  if (!gl) {
    showMean(await meanTexture(glb), "WebGL2 is not available: the model's mean texture is shown.");
    throw new Error("WebGL2 is not available (the mean texture is shown)");
  }
  document.body.append(canvas);
  const renderer = new THREE.WebGLRenderer({ canvas, context: gl, antialias: false });
  renderer.setClearColor(0x000000, 1);
  let shaderError = null;
  renderer.debug.onShaderError = (ctx, program, vs, fs) => {
    shaderError = ctx.getShaderInfoLog(fs) || ctx.getShaderInfoLog(vs) || ctx.getProgramInfoLog(program) || "link failed";
  };

  const prim = glb.primitive();
  let transform = prim.transform;
  if (!displacementExt && dynamicExt.parameter === "light" && !glb.json.cameras) {
    // an older relightable file: its unit quad stands where Strata infers its camera put it (docs/model_file.md)
    transform = [1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 1, 0, 0, 0, 1];
  }
  const base = new THREE.BufferGeometry();
  base.setAttribute("position", new THREE.BufferAttribute(prim.position, 3));
  if (prim.uv) base.setAttribute("uv", new THREE.BufferAttribute(prim.uv, 2));
  base.setIndex(new THREE.BufferAttribute(prim.index, 1));

  const dynamic = dynamicExt ? await dynamicTexture(glb, dynamicExt) : null;
  const common = { model_view: { value: new THREE.Matrix4() }, proj: { value: new THREE.Matrix4() },
    eye_model: { value: new THREE.Vector3() }, light_model: { value: new THREE.Vector3(0, 0, 1) } };
  let strataMaterial;
  let geometry = base;
  let corners = prim.position;  // model-frame points whose box bounds what is drawn
  let disp = null;
  if (displacementExt) {
    disp = await displacement(glb, displacementExt, prim, technique);
    const program = disp.technique === "planar" ? "planar" : "displacement";
    const [vert, frag] = await Promise.all([shaderSource(`${program}.vert`), shaderSource(`${program}.frag`)]);
    geometry = new THREE.BufferGeometry();
    for (const [name, data] of Object.entries(disp.attributes)) geometry.setAttribute(name, new THREE.BufferAttribute(data, 3));
    corners = disp.corners;
    strataMaterial = new THREE.RawShaderMaterial({
      glslVersion: THREE.GLSL3, vertexShader: vert, fragmentShader: frag, side: THREE.DoubleSide,
      defines: { TETS_PER_ROW, ...(dynamic ? { APPEARANCE: 1, ...dynamic.defines } : {}) },
      uniforms: { ...disp.uniforms, ...(dynamic ? dynamic.uniforms : {}), ...common },
    });
  } else {
    const [vert, frag] = await Promise.all([shaderSource("dynamic.vert"), shaderSource("dynamic.frag")]);
    strataMaterial = new THREE.RawShaderMaterial({
      glslVersion: THREE.GLSL3, vertexShader: vert, fragmentShader: frag, defines: dynamic.defines,
      side: THREE.DoubleSide, uniforms: { ...dynamic.uniforms, ...common },
    });
  }
  const scene = new THREE.Scene();
  const strataMesh = new THREE.Mesh(geometry, strataMaterial);
  scene.add(strataMesh);
  let meanMesh = null;
  const meanUrl = await meanTexture(glb);
  if (meanUrl) {
    const map = await new THREE.TextureLoader().loadAsync(meanUrl);
    map.colorSpace = THREE.SRGBColorSpace;
    map.flipY = false;  // glTF's texture coordinates: origin at the image's top-left corner
    meanMesh = new THREE.Mesh(base, new THREE.MeshBasicMaterial({ map, side: THREE.DoubleSide }));
    scene.add(meanMesh);
  }
  const useMean = (on) => {
    strataMesh.visible = !(on && meanMesh);
    if (meanMesh) meanMesh.visible = on;
  };
  useMean(materialName === "mean");
  for (const mesh of [strataMesh, meanMesh]) {
    if (!mesh) continue;
    mesh.matrixAutoUpdate = false;
    mesh.matrix.copy(matrix4(transform));
    mesh.frustumCulled = false;
  }
  scene.updateMatrixWorld(true);
  const drawCamera = new THREE.Camera();
  drawCamera.matrixAutoUpdate = false;
  drawCamera.matrixWorldAutoUpdate = false;

  // the world box of what is drawn and the world's up (the root's rotation maps it to glTF's +Y)
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < corners.length; i += 3) {
    const q = apply(transform, [corners[i], corners[i + 1], corners[i + 2]]);
    for (let a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], q[a]); hi[a] = Math.max(hi[a], q[a]); }
  }
  const r = prim.rootRotation;
  const up = [r[3], r[4], r[5]];
  const toModel = invertSimilarity(transform);
  const relightable = !disp && dynamic.parameter === "light";
  const lit = disp ? !(dynamic && dynamic.parameter === "view") : relightable;
  // a relightable model is lit from its camera by default: the quad's normal, its mesh frame's +z
  if (!light) light = relightable ? normalize(apply(transform, [0, 0, 1], 0)) : normalize([0.3, 0.5, 0.81]);

  // window.strata: what the last frame was drawn with, for scripts and tests (docs/web.md): its camera as a
  // cameras.json entry and the world direction toward the light (which Shift-drag moves), both as `strata render`
  // takes them, so any interactive frame can be reproduced with --cameras and --light.
  let drawn = null;
  window.strata = {
    get camera() {
      if (!drawn) return null;
      const v = drawn.view;
      return { K: drawn.K, R: [[v[0], v[1], v[2]], [v[4], v[5], v[6]], [v[8], v[9], v[10]]], t: [v[3], v[7], v[11]],
        width: drawn.width, height: drawn.height };
    },
    get light() { return drawn ? [...drawn.light] : null; },
    get frames() { return drawn ? drawn.frames : 0; },
  };

  function draw(view, K, width, height) {
    const [near, far] = cam.depthRange(view, lo, hi);
    const proj = cam.projection(K, width, height, near, far);
    strataMaterial.uniforms.model_view.value.copy(matrix4(multiply(view, transform)));
    strataMaterial.uniforms.proj.value.copy(matrix4(proj));
    const R = [[view[0], view[1], view[2]], [view[4], view[5], view[6]], [view[8], view[9], view[10]]];
    strataMaterial.uniforms.eye_model.value.set(...apply(toModel, cam.centre(R, [view[3], view[7], view[11]])));
    const lightModel = normalize(apply(toModel, light, 0));
    strataMaterial.uniforms.light_model.value.set(...lightModel);
    if (dynamic && dynamic.parameter !== "view") {
      strataMaterial.uniforms.plane_weight.value = dynamic.weights(lightModel, strataMaterial.uniforms.basis_limit.value);
    }
    if (disp) {
      // the ray through pixel (x, y): direction L⁻¹ Rᵀ K⁻¹ (x, y, 1) in the model frame (camera z 1 per unit)
      const Kinv = inverse3(K);
      const L = [0, 1, 2].map((i) => [0, 1, 2].map((j) => toModel[4 * i + j]));
      const LRt = L.map((row) => [0, 1, 2].map((j) => row[0] * R[j][0] + row[1] * R[j][1] + row[2] * R[j][2]));
      const P = LRt.map((row) => [0, 1, 2].map((j) => row[0] * Kinv[0][j] + row[1] * Kinv[1][j] + row[2] * Kinv[2][j]));
      const u = strataMaterial.uniforms;
      if (disp.toLocal) {  // planar: the ray in the rectangle's (u, v, w) frame, t still camera depth
        const { Linv, offset } = disp.toLocal;
        const eye = [u.eye_model.value.x, u.eye_model.value.y, u.eye_model.value.z].map((v, a) => v - offset[a]);
        u.pixel_to_dir.value.set(...Linv.flatMap((row) => [0, 1, 2].map((j) => row[0] * P[0][j] + row[1] * P[1][j] + row[2] * P[2][j])));
        u.origin.value.set(...Linv.map((row) => row[0] * eye[0] + row[1] * eye[1] + row[2] * eye[2]));
      } else {
        u.pixel_to_dir.value.set(...P.flat());
        u.origin.value.copy(u.eye_model.value);
      }
      u.canvas_height.value = height;
      u.depth_far.value = far * 1.01 + 1e-6;  // beyond every prism vertex
    }
    // three's own camera, for three's materials: GL axes (S · view) and the projection (proj · S)
    const glView = multiply(S, view);
    drawCamera.matrixWorldInverse.copy(matrix4(glView));
    drawCamera.matrixWorld.copy(matrix4(glView)).invert();
    drawCamera.projectionMatrix.copy(matrix4(multiply(proj, S)));
    drawCamera.projectionMatrixInverse.copy(drawCamera.projectionMatrix).invert();
    renderer.render(scene, drawCamera);
    if (shaderError) throw new Error(`shader: ${shaderError}`);
    drawn = { view: [...view], K: K.map((row) => [...row]), width, height, light: [...light], frames: (drawn ? drawn.frames : 0) + 1 };
  }

  const pixel = new Uint8Array(4);
  const bench = (frames, once) => {
    once();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
    const start = performance.now();
    for (let i = 0; i < frames; i++) {
      once();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);  // wait for the frame
    }
    return frames / ((performance.now() - start) / 1000);
  };
  window.strataSetMaterial = (name) => useMean(name === "mean");

  if (fixed) {
    document.body.classList.add("fixed");
    renderer.setPixelRatio(1);
    renderer.setSize(fixed.width, fixed.height);  // also the canvas's CSS size
    const view = cam.viewMatrix(fixed.R, fixed.t);
    const once = () => draw(view, fixed.K, fixed.width, fixed.height);
    once();
    gl.finish();
    window.strataBench = (frames) => bench(frames, once);
    await new Promise(requestAnimationFrame);
    document.title = "strata:ready";
    return;
  }

  // interactive: orbit the box centre, upright along the world's up
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const orbit = new THREE.PerspectiveCamera(FOV, 1, 1e-3, 1e3);
  orbit.up.set(...up);
  const centre = lo.map((v, i) => (v + hi[i]) / 2);
  const radius = Math.max(Math.hypot(...hi.map((v, i) => v - lo[i])) / 2, 1e-6);
  const front = Math.abs(up[2]) < 0.9 ? [0, 0, 1] : [0, -1, 0];
  const dir = normalize(front.map((v, i) => v + 0.35 * up[i]));
  const distance = radius / Math.sin(FOV * Math.PI / 360);
  orbit.position.set(...centre.map((v, i) => v + distance * dir[i]));
  const controls = new OrbitControls(orbit, canvas);
  controls.target.set(...centre);
  controls.update();
  const state = { maxBasis: dynamic ? dynamic.maxBasis : 0, relightable,
    setBasis: (n) => { strataMaterial.uniforms.basis_limit.value = n; } };
  state.relightable = lit;
  const fpsLabel = ui(state);
  let current = null;
  const size = () => [canvas.clientWidth || window.innerWidth, canvas.clientHeight || window.innerHeight];
  const once = () => {
    const [w, h] = size();
    const pw = Math.round(w * renderer.getPixelRatio());
    const ph = Math.round(h * renderer.getPixelRatio());
    if (canvas.width !== pw || canvas.height !== ph) renderer.setSize(w, h, false);
    orbit.updateMatrixWorld();
    current = multiply(S, rowMajor(orbit.matrixWorldInverse));
    draw(current, cam.intrinsics(pw, ph, FOV), pw, ph);
  };
  window.strataBench = (frames) => bench(frames, once);
  canvas.addEventListener("pointerdown", (e) => {
    if (!lit || !e.shiftKey) return;
    controls.enabled = false;
    const move = (ev) => {
      const rect = canvas.getBoundingClientRect();
      const x = 2 * (ev.clientX - rect.left) / rect.width - 1;
      const y = 2 * (ev.clientY - rect.top) / rect.height - 1;
      const l = normalize([x, y, -Math.sqrt(Math.max(0.02, 1 - x * x - y * y))]);  // camera frame, toward the light
      light = [0, 1, 2].map((j) => current[j] * l[0] + current[4 + j] * l[1] + current[8 + j] * l[2]);
    };
    move(e);
    const up_ = () => {
      controls.enabled = true;
      canvas.removeEventListener("pointermove", move);
      window.removeEventListener("pointerup", up_);
    };
    canvas.addEventListener("pointermove", move);
    window.addEventListener("pointerup", up_);
  });
  let frames = 0;
  let since = performance.now();
  const loop = () => {
    controls.update();
    once();
    frames++;
    const now = performance.now();
    if (now - since >= 500) {
      fpsLabel.textContent = `${(1000 * frames / (now - since)).toFixed(1)} fps`;
      frames = 0;
      since = now;
    }
    requestAnimationFrame(loop);
  };
  loop();
  document.title = "strata:ready";
}

main().catch((e) => {
  console.error(e);
  const message = String(e && e.message ? e.message : e).replace(/\s+/g, " ");
  document.title = `strata:error: ${message}`;
  const note = document.createElement("p");
  note.className = "error";
  note.textContent = message;
  if (!new URLSearchParams(location.search).has("camera")) document.body.append(note);
});
