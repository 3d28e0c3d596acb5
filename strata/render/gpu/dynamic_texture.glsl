// The dynamic texture at texture coordinate uv with coefficients c (§4.5.3): per channel
// t_c = plane_c,0(uv_c) + Σ_p c_c,p plane_c,p(uv_c) from one texture array per channel, then YUV → RGB
// (strata/render/sampling.py::dynamic_colour is the CPU's). Needs KY, KU, KV, NV and lut.glsl's layout.
uniform sampler2DArray planes_y;
uniform sampler2DArray planes_u;
uniform sampler2DArray planes_v;
uniform vec2 scale_y;
uniform vec2 scale_u;
uniform vec2 scale_v;
uniform mat3 yuv_to_rgb;

float channel(sampler2DArray planes, vec2 uv, int first, int k, vec4 c[NV]) {
    float t = texture(planes, vec3(uv, 0.0)).r;
    for (int p = 0; p < k; p++) {
        int i = first + p;
        t += c[i >> 2][i & 3] * texture(planes, vec3(uv, float(p + 1))).r;
    }
    return t;
}

vec3 dynamic_colour(vec2 uv, vec4 c[NV]) {
    vec3 yuv = vec3(channel(planes_y, uv * scale_y, 0, KY, c), channel(planes_u, uv * scale_u, KY, KU, c),
                    channel(planes_v, uv * scale_v, KY + KU, KV, c));
    return yuv_to_rgb * yuv;
}
