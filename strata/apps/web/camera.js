// Strata's cameras in the page (docs/conventions.md): OpenCV pinhole, x_c = R X + t, u ~ K x_c, x right, y down,
// z forward, pixel centres at integer coordinates (pixel (0, 0) covers [−0.5, 0.5]²). Matrices are row-major
// flat arrays of 16 float64 numbers (glb.js).

// Camera → clip for a width × height canvas: u = −0.5 maps to NDC x = −1 and u = width − 0.5 to +1; image rows
// grow downward while NDC y grows upward, so row v = −0.5 is NDC y = +1 (the canvas's top). Depth: near → −1,
// far → +1. The same matrix as strata/render/gpu/base.py's clip_matrix, with y flipped for the canvas.
export function projection(K, width, height, near, far) {
  return [
    2 * K[0][0] / width, 2 * K[0][1] / width, (2 * K[0][2] + 1) / width - 1, 0,
    0, -2 * K[1][1] / height, 1 - (2 * K[1][2] + 1) / height, 0,
    0, 0, (far + near) / (far - near), -2 * far * near / (far - near),
    0, 0, 1, 0,
  ];
}

// World → camera [R | t] as a 4×4.
export function viewMatrix(R, t) {
  return [R[0][0], R[0][1], R[0][2], t[0], R[1][0], R[1][1], R[1][2], t[1], R[2][0], R[2][1], R[2][2], t[2], 0, 0, 0, 1];
}

// A cameras.json entry {K, R, t, width, height} checked for shape and finiteness; throws with the field's name.
export function parseCamera(text) {
  let c;
  try {
    c = JSON.parse(text);
  } catch (e) {
    throw new Error(`camera: not JSON (${e.message})`);
  }
  const matrix = (name, rows, cols) => {
    const m = c[name];
    const ok = Array.isArray(m) && m.length === rows && m.every((r) => (cols ? Array.isArray(r) && r.length === cols
      && r.every(Number.isFinite) : Number.isFinite(r)));
    if (!ok) throw new Error(`camera.${name}: expected ${cols ? `a ${rows}×${cols} matrix` : `${rows} numbers`}`);
    return m;
  };
  const K = matrix("K", 3, 3);
  const R = matrix("R", 3, 3);
  const t = matrix("t", 3, 0);
  for (const key of ["width", "height"]) {
    if (!Number.isInteger(c[key]) || c[key] < 1 || c[key] > 16384) throw new Error(`camera.${key}: expected an integer in 1..16384`);
  }
  return { K, R, t, width: c.width, height: c.height };
}

export function parseDirection(text) {
  const v = text.split(",").map(Number);
  const n = Math.hypot(...v);
  if (v.length !== 3 || !v.every(Number.isFinite) || !(n > 0)) throw new Error(`light: expected a finite non-zero x,y,z, got ${JSON.stringify(text)}`);
  return v.map((x) => x / n);
}

// The camera centre −Rᵀt.
export function centre(R, t) {
  return [0, 1, 2].map((j) => -(R[0][j] * t[0] + R[1][j] * t[1] + R[2][j] * t[2]));
}

// (near, far) around the world-space box corners in camera space with a 5 % margin (as strata/render/gpu/base.py).
export function depthRange(view, lo, hi) {
  let zmin = Infinity;
  let zmax = -Infinity;
  for (const x of [lo[0], hi[0]]) for (const y of [lo[1], hi[1]]) for (const z of [lo[2], hi[2]]) {
    const zc = view[8] * x + view[9] * y + view[10] * z + view[11];
    zmin = Math.min(zmin, zc);
    zmax = Math.max(zmax, zc);
  }
  const span = Math.max(zmax - zmin, 1e-6);
  const far = Math.max(zmax + 0.05 * span, 1e-3);
  return [Math.max(zmin - 0.05 * span, 1e-4 * far), far];
}

// K for a canvas of the given size and vertical field of view, principal point at the centre.
export function intrinsics(width, height, fovDegrees) {
  const f = 0.5 * height / Math.tan(fovDegrees * Math.PI / 360);
  return [[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]];
}
