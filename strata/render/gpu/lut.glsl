// Octahedral encoding (strata/model/octahedral.py) and the bilinear look-up of the coefficient table
// (strata/model/direction_lut.py::lookup), NV layers of 4 coefficients each.
uniform sampler2DArray lut;
uniform float lut_res;     // R, the unpadded table's resolution
#ifndef EYE_MODEL  // an instanced draw defines them as its per-instance values (transform.glsl, single.frag)
uniform vec3 eye_model;    // camera centre in the model's frame
uniform vec3 light_model;  // the first light's direction in the model's frame
#define EYE_MODEL eye_model
#define LIGHT_MODEL light_model
#endif

vec3 lookup_direction(vec3 p) {
#if VIEW
    return EYE_MODEL - p;
#else
    return LIGHT_MODEL;
#endif
}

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

// Where the table is sampled for direction d: the map's t in [0, 1]², shifted into the padded upload on a sphere.
vec2 lut_coordinate(vec3 d) {
    vec2 t = (encode(d) + 1.0) * 0.5;
#if SPHERE
    // The table is padded by one texel across the fold: texel i of the map is texel i + 1 of the upload.
    t = (t * lut_res + 1.0) / (lut_res + 2.0);
#endif
    return t;
}

void lut_at(vec2 t, out vec4 c[NV]) {
    for (int i = 0; i < NV; i++) c[i] = textureLod(lut, vec3(t, float(i)), 0.0);
}

void lut_lookup(vec3 d, out vec4 c[NV]) { lut_at(lut_coordinate(d), c); }
