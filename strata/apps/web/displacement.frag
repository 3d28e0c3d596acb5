// Ray casting one tetrahedron of a displacement prism (thesis §5.2.2) in WebGL2, a port of
// strata/render/gpu/displacement.frag matching the CPU reference (`strata render --technique software-tetra`:
// tight volumes, variable sampling, §5.4.2–5.4.3). WebGL2 has no storage buffers, so the per-tetrahedron data is
// an RGBA32F texture, 7 texels a tetrahedron (TETS_PER_ROW to a row): the rows of M⁻¹ with A_0 in w, the rows of
// G = [T_k − T_0] M⁻¹ with T_0 in w, and (base triangle, 0, 0, 0). The ray (model frame) enters and leaves the
// tetrahedron through its planes λ_k = 0; the segment is searched on the face it enters through (on the exit face
// when the camera is inside) with N = ⌈rate · texel length⌉ + 1 samples (raycast.glsl). The nearest hit over all
// tetrahedra wins by the depth test on gl_FragDepth = t / depth_far.
#include "raycast.glsl"

uniform sampler2D tets;
uniform float rate;
uniform int min_samples;
uniform int max_samples;
const float TIE = 1e-5;  // as strata/render/gpu/displacement.frag

flat in int v_tet;
flat in int v_face;

vec4 tet(int i) {
    int texel = v_tet * 7 + i;
    return texelFetch(tets, ivec2(texel % (7 * TETS_PER_ROW), texel / (7 * TETS_PER_ROW)), 0);
}

void main() {
    vec3 d = pixel_ray();
    vec4 m0 = tet(0), m1 = tet(1), m2 = tet(2), g0 = tet(3), g1 = tet(4), g2 = tet(5);
    vec3 rel = origin - vec3(m0.w, m1.w, m2.w);
    float a[4];
    float b[4];
    a[1] = dot(m0.xyz, rel);
    a[2] = dot(m1.xyz, rel);
    a[3] = dot(m2.xyz, rel);
    b[1] = dot(m0.xyz, d);
    b[2] = dot(m1.xyz, d);
    b[3] = dot(m2.xyz, d);
    a[0] = 1.0 - a[1] - a[2] - a[3];
    b[0] = -b[1] - b[2] - b[3];
    // and in the tetrahedron grown by TIE Σ|λ_o|, tried where the ray misses it (strata/render/gpu/displacement.frag):
    // a ray lying in a face two tetrahedra share is outside both by rounding, not missed by both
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
    bool inside = plane_in <= near_t;
    float bf = v_face == 0 ? b[0] : v_face == 1 ? b[1] : v_face == 2 ? b[2] : b[3];
    if (inside ? !(bf < 0.0) : !(bf > 0.0)) discard;
    if (!(t_in < t_out)) discard;
    vec3 tex_o = vec3(g0.w + dot(g0.xyz, rel), g1.w + dot(g1.xyz, rel), g2.w + dot(g2.xyz, rel));
    vec3 tex_d = vec3(dot(g0.xyz, d), dot(g1.xyz, d), dot(g2.xyz, d));
    float len = (t_out - t_in) * length(tex_d.xy * vec2(textureSize(height, 0)));
    int n = clamp(int(ceil(rate * len)) + 1, min_samples, max_samples);
    float hit = march(tex_o, tex_d, t_in, t_out, n);
    if (hit < 0.0) discard;
    write_hit(hit, tex_o.xy + hit * tex_d.xy, d);
}
