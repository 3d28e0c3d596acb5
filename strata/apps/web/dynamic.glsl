// The dynamic texture in WebGL2 (thesis §4.5.3), shared by dynamic.frag and displacement.frag (three tiers): a port
// of strata/render/gpu/single.frag, dynamic_texture.glsl and lut.glsl at pixel granularity. Per channel c:
// t_c = Σ_p w_p · plane_c,p(uv_c), w_0 = 1 (the mean), w_p the p-th coefficient for the basis planes; then YUV → RGB.
// The page includes this file's text where a shader says #include "dynamic.glsl".
//
// Planes stay as the file stores them: four 8-bit planes per RGBA8UI layer of one texture array per channel, a
// plane value p = scale · (q − 128) + bias. Both the planes and the coefficient table (RGBA32F layers of four
// coefficients, texel (i, j) at column i, row j) are filtered here with texelFetch exactly as
// strata/render/sampling.py and strata/model/direction_lut.py::lookup do (CLAMP_TO_EDGE, texel centres at
// (i + ½)/n), so the page matches the CPU reference without relying on the GPU's filtering precision.
// Defines: KY, KU, KV (basis counts), K, NV (⌈K/4⌉, at least 1), LY, LU, LV (⌈planes/4⌉ layers per channel),
// VIEW (the table is indexed by the view direction, else by the light), SPHERE (its domain).
precision highp usampler2DArray;
precision highp sampler2DArray;

uniform highp usampler2DArray planes_y;
uniform highp usampler2DArray planes_u;
uniform highp usampler2DArray planes_v;
uniform ivec2 size_y;
uniform ivec2 size_u;
uniform ivec2 size_v;
uniform vec2 uvscale_y;
uniform vec2 uvscale_u;
uniform vec2 uvscale_v;
uniform vec4 plane_scale[LY + LU + LV];  // per layer: the four planes' scales (0 for padding)
uniform vec4 plane_bias[LY + LU + LV];
uniform sampler2DArray lut;
uniform int lut_res;
uniform int basis_limit;   // planes 1..basis_limit of each channel are used (the page's slider)
#if !VIEW
// Indexed by the light, the coefficients are the same at every pixel: the page looks the table up once per frame
// (in float64, as direction_lut.lookup does) and passes each layer's four plane weights.
uniform vec4 plane_weight[LY + LU + LV];
#endif

float sgn(float a) { return a >= 0.0 ? 1.0 : -1.0; }

vec2 encode(vec3 d) {
#if SPHERE
    vec3 p = d / (abs(d.x) + abs(d.y) + abs(d.z));
    if (p.z < 0.0) return vec2((1.0 - abs(p.y)) * sgn(p.x), (1.0 - abs(p.x)) * sgn(p.y));
    return p.xy;
#else
    float z = max(d.z, 0.0);
    vec2 p = d.xy / (abs(d.x) + abs(d.y) + z);
    return vec2(p.x + p.y, p.x - p.y);
#endif
}

float coeff[4 * NV];

void lut_lookup(vec3 d) {
    float r = float(lut_res);
    vec2 x = (encode(d) + 1.0) * (0.5 * r) - 0.5;
#if SPHERE
    // the uploaded table is padded by one texel across the map's fold: texel i is texel i + 1 there
    ivec2 i0 = ivec2(floor(x)) + 1;
    x += 1.0;
#else
    x = clamp(x, 0.0, r - 1.0);
    ivec2 i0 = min(ivec2(floor(x)), ivec2(lut_res - 2));
#endif
    vec2 f = x - vec2(i0);
    for (int l = 0; l < NV; l++) {
        vec4 t00 = texelFetch(lut, ivec3(i0.x, i0.y, l), 0);
        vec4 t10 = texelFetch(lut, ivec3(i0.x + 1, i0.y, l), 0);
        vec4 t01 = texelFetch(lut, ivec3(i0.x, i0.y + 1, l), 0);
        vec4 t11 = texelFetch(lut, ivec3(i0.x + 1, i0.y + 1, l), 0);
        vec4 c = (1.0 - f.x) * (1.0 - f.y) * t00 + f.x * (1.0 - f.y) * t10 + (1.0 - f.x) * f.y * t01 + f.x * f.y * t11;
        for (int j = 0; j < 4; j++) coeff[4 * l + j] = c[j];
    }
}

float weight(int p, int first, int k) {
    if (p == 0) return 1.0;
    if (p > k || p > basis_limit) return 0.0;
    return coeff[first + p - 1];
}

float channel(highp usampler2DArray planes, ivec2 size, vec2 uv, int layers, int offset, int first, int k) {
    vec2 x = clamp(uv * vec2(size) - 0.5, vec2(0.0), vec2(size - 1));
    ivec2 i0 = min(ivec2(floor(x)), max(size - 2, ivec2(0)));
    ivec2 i1 = min(i0 + 1, size - 1);
    vec2 f = x - vec2(i0);
    float t = 0.0;
    for (int l = 0; l < layers; l++) {
        vec4 q00 = vec4(texelFetch(planes, ivec3(i0.x, i0.y, l), 0));
        vec4 q10 = vec4(texelFetch(planes, ivec3(i1.x, i0.y, l), 0));
        vec4 q01 = vec4(texelFetch(planes, ivec3(i0.x, i1.y, l), 0));
        vec4 q11 = vec4(texelFetch(planes, ivec3(i1.x, i1.y, l), 0));
        vec4 q = mix(mix(q00, q10, f.x), mix(q01, q11, f.x), f.y);
        vec4 p = plane_scale[offset + l] * (q - 128.0) + plane_bias[offset + l];
        int b = 4 * l;
#if VIEW
        t += dot(vec4(weight(b, first, k), weight(b + 1, first, k), weight(b + 2, first, k), weight(b + 3, first, k)), p);
#else
        t += dot(plane_weight[offset + l], p);
#endif
    }
    return t;
}

// Linear RGB of the dynamic texture at texture coordinates uv, its coefficients looked up at direction dir.
vec3 dynamic_rgb(vec2 uv, vec3 dir) {
    for (int i = 0; i < 4 * NV; i++) coeff[i] = 0.0;
#if K > 0 && VIEW
    lut_lookup(dir);
#endif
    float y = channel(planes_y, size_y, uv * uvscale_y, LY, 0, 0, KY);
    float u = channel(planes_u, size_u, uv * uvscale_u, LU, LY, KY, KU);
    float v = channel(planes_v, size_v, uv * uvscale_v, LV, LY + LU, KY + KU, KV);
    float r = y + 1.5748 * v;
    float b = y + 1.8556 * u;
    return vec3(r, (y - 0.2126 * r - 0.0722 * b) / 0.7152, b);
}
