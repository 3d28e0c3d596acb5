#version 430
// Ray casting one tetrahedron of a displacement prism (§5.2.2). Per tetrahedron (SSBO): rows of M⁻¹ with
// λ_o = M⁻¹(o − A_0) in w (the barycentrics λ_1..λ_3 of the ray origin), rows of G = [T_k − T_0] M⁻¹ with
// the texture point of the ray origin in w, and the base triangle. The ray X(t) = o + t r (r with camera
// z 1 per unit, so t is camera depth) enters and leaves the tetrahedron through its four planes λ_k = 0;
// the segment is searched on the face the ray enters through (or, with the camera inside, the one it leaves
// through), N samples in texture space against the height, secant-refined at the first above → below
// crossing. The nearest hit over all tetrahedra wins by the depth test on gl_FragDepth = t / depth_far.
struct Tet {
    vec4 m[3];
    vec4 g[3];
    vec4 extra;
};
layout(std430, binding = 0) readonly buffer Tets { Tet tets[]; };

uniform sampler2D height;
uniform mat3 pixel_to_dir;
uniform float near_t;
uniform float depth_far;
uniform float entry_tol;
const float TIE = 1e-5;  // a missed tetrahedron's growth (main), relative to Σ|λ_o|
uniform int samples;
uniform int variable_rate;
uniform float rate;
uniform int min_samples;
uniform int max_samples;
uniform int early_z;
uniform sampler2D occluder;  // early_z: camera z of the nearest camera-facing prism bottom (1e30 where none)
uniform float occluder_tol;

flat in int v_tet;
flat in int v_face;
layout(location = 0) out vec4 out_hit;  // camera z, u, v, base triangle
#ifdef APPEARANCE
// Three tiers (§6.2): the dynamic texture blended at the hit, its coefficients at the model-frame light or at
// the direction from the hit to the camera (eye_model = the ray origin), in this same fragment.
#include "lut.glsl"
#include "dynamic_texture.glsl"
layout(location = 1) out vec4 out_colour;
#endif

void main() {
    vec3 d = pixel_to_dir * vec3(gl_FragCoord.xy - 0.5, 1.0);
    Tet T = tets[v_tet];
    float a[4];
    float b[4];
    a[0] = 1.0;
    b[0] = 0.0;
    for (int j = 0; j < 3; j++) {
        a[j + 1] = T.m[j].w;
        b[j + 1] = dot(T.m[j].xyz, d);
        a[0] -= a[j + 1];
        b[0] -= b[j + 1];
    }
    // and in the tetrahedron grown by TIE Σ|λ_o| (about 100 float32 roundings of its barycentrics; 1e-5 rad seen
    // from the camera): a ray lying in a face two tetrahedra share is outside both by rounding, and is searched in
    // the grown ones instead (a pixel cast twice keeps the nearer hit; the CPU reference has its own TIE)
    float grow = TIE * (abs(a[0]) + abs(a[1]) + abs(a[2]) + abs(a[3]));
    float plane_in = -1e30;
    float t_out = 1e30;
    float grown_in = -1e30;
    float grown_out = 1e30;
    for (int k = 0; k < 4; k++) {
        if (b[k] > 0.0) {
            plane_in = max(plane_in, -a[k] / b[k]);
            grown_in = max(grown_in, -(a[k] + grow) / b[k]);
        } else if (b[k] < 0.0) {
            t_out = min(t_out, -a[k] / b[k]);
            grown_out = min(grown_out, -(a[k] + grow) / b[k]);
        } else {
            if (a[k] < 0.0) t_out = -1.0;
            if (a[k] + grow < 0.0) grown_out = -1.0;
        }
    }
    if (!(max(plane_in, near_t) < t_out)) {
        plane_in = grown_in;
        t_out = grown_out;
    }
    float t_in = max(plane_in, near_t);
    // each tetrahedron once per pixel: on its entry face, or on its exit face when the camera is inside
    bool inside = plane_in <= near_t;
    if (inside ? !(b[v_face] < 0.0) : !(b[v_face] > 0.0)) discard;
    if (!(t_in < t_out)) discard;
    // early z (§5.4): the segment starts behind a prism bottom, which lies behind the displaced surface
    if (early_z != 0 && t_in > texelFetch(occluder, ivec2(gl_FragCoord.xy), 0).r * (1.0 + occluder_tol)) discard;
    vec3 tex_o = vec3(T.g[0].w, T.g[1].w, T.g[2].w);
    vec3 tex_d = vec3(dot(T.g[0].xyz, d), dot(T.g[1].xyz, d), dot(T.g[2].xyz, d));
    int n = samples;
    if (variable_rate != 0) {
        float len = (t_out - t_in) * length(tex_d.xy * vec2(textureSize(height, 0)));
        n = clamp(int(ceil(rate * len)) + 1, min_samples, max_samples);
    }
    float step_t = (t_out - t_in) / float(n - 1);
    float prev_g = 0.0;
    bool above = false;
    float hit = -1.0;
    for (int s = 0; s < n; s++) {
        float t = t_in + float(s) * step_t;
        vec3 p = tex_o + t * tex_d;
        float g = p.z - texture(height, p.xy).r;
        if (g > 0.0) {
            above = true;
            prev_g = g;
            continue;
        }
        if (!above && (s > 0 || g < -entry_tol)) continue;  // entered below the surface: nothing faces the ray
        hit = s == 0 ? t : t - step_t + step_t * prev_g / (prev_g - g);
        break;
    }
    if (hit < 0.0) discard;
    vec2 uv = tex_o.xy + hit * tex_d.xy;
    gl_FragDepth = clamp(hit / depth_far, 0.0, 0.999999);
    out_hit = vec4(hit, uv, T.extra.x);
#ifdef APPEARANCE
    vec4 c[NV];
#if K == 0
    c[0] = vec4(0.0);
#else
    lut_lookup(lookup_direction(eye_model + hit * d), c);
#endif
    out_colour = vec4(dynamic_colour(uv, c), 1.0);
#endif
}
