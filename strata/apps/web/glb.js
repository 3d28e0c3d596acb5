// Reading a Strata .glb in the browser (docs/model_file.md): the GLB chunks, accessors, the node tree, and PNG
// images decoded by hand (DecompressionStream inflates the zlib stream; the five PNG filters are undone here), so
// the 8-bit planes and the 16-bit height map reach the shaders byte for byte, untouched by colour management.

const GLB_MAGIC = 0x46546c67;
const JSON_CHUNK = 0x4e4f534a;
const BIN_CHUNK = 0x004e4942;

export class ModelError extends Error {}

export function parseGlb(buffer) {
  const view = new DataView(buffer);
  if (buffer.byteLength < 20 || view.getUint32(0, true) !== GLB_MAGIC || view.getUint32(4, true) !== 2) {
    throw new ModelError("not a glTF 2.0 binary (.glb)");
  }
  let offset = 12;
  let json = null;
  let bin = null;
  while (offset + 8 <= buffer.byteLength) {
    const length = view.getUint32(offset, true);
    const type = view.getUint32(offset + 4, true);
    const body = new Uint8Array(buffer, offset + 8, length);
    if (type === JSON_CHUNK) json = JSON.parse(new TextDecoder().decode(body));
    else if (type === BIN_CHUNK) bin = body;
    offset += 8 + length;
  }
  if (!json) throw new ModelError("the .glb has no JSON chunk");
  return new Glb(json, bin);
}

const COMPONENTS = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 };
const ARRAYS = { 5121: Uint8Array, 5123: Uint16Array, 5125: Uint32Array, 5126: Float32Array };

export class Glb {
  constructor(json, bin) {
    this.json = json;
    this.bin = bin;
  }

  view(index) {
    const v = this.json.bufferViews[index];
    return this.bin.subarray(v.byteOffset || 0, (v.byteOffset || 0) + v.byteLength);
  }

  accessor(index) {
    const a = this.json.accessors[index];
    const bytes = this.view(a.bufferView);
    const Type = ARRAYS[a.componentType];
    const n = a.count * COMPONENTS[a.type];
    const start = bytes.byteOffset + (a.byteOffset || 0);
    // copy: the BIN chunk's views need not be aligned for a typed array
    return new Type(bytes.buffer.slice(start, start + n * Type.BYTES_PER_ELEMENT));
  }

  imageBytes(index) {
    return this.view(this.json.images[index].bufferView);
  }

  material() {
    const m = (this.json.materials || [])[0];
    return m || {};
  }

  extension(name) {
    return (this.material().extensions || {})[name];
  }

  // The mesh node and its placement in Strata's world: the product of the local transforms below the root node
  // (the root's own rotation, capture frame → glTF +Y up, is left out, as Strata's readers leave it out).
  meshNode() {
    const nodes = this.json.nodes || [];
    const root = (this.json.scenes && this.json.scenes[this.json.scene || 0].nodes[0]) || 0;
    const walk = (index, matrix) => {
      const node = nodes[index];
      const m = index === root ? identity() : multiply(matrix, localMatrix(node));
      if (node.mesh !== undefined) return { node, matrix: m };
      for (const child of node.children || []) {
        const found = walk(child, m);
        if (found) return found;
      }
      return null;
    };
    const found = walk(root, identity());
    if (!found) throw new ModelError("the .glb has no mesh node");
    return { ...found, rootRotation: rotationMatrix(nodes[root].rotation || [0, 0, 0, 1]) };
  }

  primitive() {
    const { node, matrix, rootRotation } = this.meshNode();
    const p = this.json.meshes[node.mesh].primitives[0];
    const attr = p.attributes;
    return {
      position: this.accessor(attr.POSITION),
      uv: attr.TEXCOORD_0 !== undefined ? this.accessor(attr.TEXCOORD_0) : null,
      normal: attr.NORMAL !== undefined ? this.accessor(attr.NORMAL) : null,
      index: this.accessor(p.indices),
      transform: matrix,
      rootRotation,
    };
  }
}

// Row-major 4×4 matrices as flat arrays of 16 float64 numbers.
export function identity() {
  return [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1];
}

export function multiply(a, b) {
  const out = new Array(16).fill(0);
  for (let i = 0; i < 4; i++) for (let j = 0; j < 4; j++) for (let k = 0; k < 4; k++) out[4 * i + j] += a[4 * i + k] * b[4 * k + j];
  return out;
}

export function rotationMatrix(q) {
  const [x, y, z, w] = q;
  return [
    1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
    2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
    2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
  ];
}

function localMatrix(node) {
  if (node.matrix) {  // glTF stores it column-major
    const m = node.matrix;
    return [m[0], m[4], m[8], m[12], m[1], m[5], m[9], m[13], m[2], m[6], m[10], m[14], m[3], m[7], m[11], m[15]];
  }
  const r = rotationMatrix(node.rotation || [0, 0, 0, 1]);
  const s = node.scale || [1, 1, 1];
  const t = node.translation || [0, 0, 0];
  return [r[0] * s[0], r[1] * s[1], r[2] * s[2], t[0], r[3] * s[0], r[4] * s[1], r[5] * s[2], t[1],
    r[6] * s[0], r[7] * s[1], r[8] * s[2], t[2], 0, 0, 0, 1];
}

// float16 (little-endian bytes) → float32 values.
export function halfToFloat(bytes) {
  const n = bytes.byteLength >> 1;
  const out = new Float32Array(n);
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  for (let i = 0; i < n; i++) {
    const h = view.getUint16(2 * i, true);
    const sign = h & 0x8000 ? -1 : 1;
    const e = (h >> 10) & 0x1f;
    const m = h & 0x3ff;
    out[i] = e === 0 ? sign * m * 2 ** -24 : e === 31 ? (m ? NaN : sign * Infinity) : sign * (1 + m / 1024) * 2 ** (e - 15);
  }
  return out;
}

// ------------------------------------------------------------------------------------------------------ PNG

const CHANNELS = { 0: 1, 2: 3, 4: 2, 6: 4 };

// {width, height, channels, depth, data}: data a Uint8Array (8-bit) or Uint16Array (16-bit), rows top to bottom.
export async function decodePng(bytes) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (view.getUint32(0) !== 0x89504e47) throw new ModelError("an image is not a PNG");
  let offset = 8;
  let header = null;
  const idat = [];
  while (offset + 8 <= bytes.byteLength) {
    const length = view.getUint32(offset);
    const type = String.fromCharCode(...bytes.subarray(offset + 4, offset + 8));
    const body = bytes.subarray(offset + 8, offset + 8 + length);
    if (type === "IHDR") {
      header = { width: view.getUint32(offset + 8), height: view.getUint32(offset + 12), depth: body[8],
        colour: body[9], interlace: body[12] };
    } else if (type === "IDAT") idat.push(body);
    else if (type === "IEND") break;
    offset += 12 + length;
  }
  if (!header || !(header.colour in CHANNELS) || (header.depth !== 8 && header.depth !== 16) || header.interlace) {
    throw new ModelError("unsupported PNG (expected 8- or 16-bit grey, RGB or RGBA, not interlaced)");
  }
  const stream = new Blob(idat).stream().pipeThrough(new DecompressionStream("deflate"));
  const raw = new Uint8Array(await new Response(stream).arrayBuffer());
  const channels = CHANNELS[header.colour];
  const bpp = channels * (header.depth / 8);
  const stride = header.width * bpp;
  const out = new Uint8Array(stride * header.height);
  for (let y = 0; y < header.height; y++) {
    const filter = raw[y * (stride + 1)];
    const src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const row = y * stride;
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? out[row + x - bpp] : 0;
      const b = y > 0 ? out[row - stride + x] : 0;
      const c = x >= bpp && y > 0 ? out[row - stride + x - bpp] : 0;
      let v = src[x];
      if (filter === 1) v += a;
      else if (filter === 2) v += b;
      else if (filter === 3) v += (a + b) >> 1;
      else if (filter === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a);
        const pb = Math.abs(p - b);
        const pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      out[row + x] = v & 0xff;
    }
  }
  let data = out;
  if (header.depth === 16) {
    data = new Uint16Array(out.length >> 1);
    for (let i = 0; i < data.length; i++) data[i] = (out[2 * i] << 8) | out[2 * i + 1];
  }
  return { width: header.width, height: header.height, channels, depth: header.depth, data };
}
