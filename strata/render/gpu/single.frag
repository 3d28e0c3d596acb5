#version 430
// Single-pass technique (§4.5.3): t_c = plane_c,0(uv_c) + Σ_p y_c,p plane_c,p(uv_c) per channel from one
// texture array per channel, then YUV → RGB. Coefficients: the table at the object's direction (object),
// interpolated from the vertices (vertex) or the table at this fragment's direction (pixel).
in vec2 v_uv;
in float v_camz;
in vec3 v_model;
#if GRANULARITY == 1
in vec4 v_coeff[NV];
#endif

#include "lut.glsl"

uniform sampler2DArray planes_y;
uniform sampler2DArray planes_u;
uniform sampler2DArray planes_v;
uniform vec2 scale_y;
uniform vec2 scale_u;
uniform vec2 scale_v;
uniform vec3 object_dir;
uniform mat3 yuv_to_rgb;

layout(location = 0) out vec4 f_colour;
layout(location = 1) out float f_depth;

float channel(sampler2DArray planes, vec2 uv, int first, int k, vec4 c[NV]) {
    float t = texture(planes, vec3(uv, 0.0)).r;
    for (int p = 0; p < k; p++) {
        int i = first + p;
        t += c[i >> 2][i & 3] * texture(planes, vec3(uv, float(p + 1))).r;
    }
    return t;
}

void main() {
    vec4 c[NV];
#if K == 0
    c[0] = vec4(0.0);
#elif GRANULARITY == 0
    lut_lookup(object_dir, c);
#elif GRANULARITY == 1
    for (int i = 0; i < NV; i++) c[i] = v_coeff[i];
#else
    lut_lookup(lookup_direction(v_model), c);
#endif
    vec3 yuv = vec3(channel(planes_y, v_uv * scale_y, 0, KY, c), channel(planes_u, v_uv * scale_u, KY, KU, c),
                    channel(planes_v, v_uv * scale_v, KY + KU, KV, c));
    f_colour = vec4(yuv_to_rgb * yuv, 1.0);
    f_depth = v_camz;
}
