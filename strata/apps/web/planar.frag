// Planar displacement (thesis §5.2.1) in WebGL2, a port of strata/render/gpu/displacement_planar.frag (`strata
// render --technique planar`): a base that is one rectangle, in its local frame (u, v along its edges, w along
// its normal from −s to s, so that the surface is w = d(u, v) with d the file's heights). The ray through the
// pixel is clipped to the box [0, 1]² × [−s, s] on the face it enters through (on the face it leaves through when
// the camera is inside) and searched with a fixed N samples (raycast.glsl); samples outside the rectangle never
// arise, which is what keeps the silhouettes right at grazing angles. The box is convex, so each pixel has one
// such face and no depth order to settle.
#include "raycast.glsl"

uniform vec3 box_lo;         // (0, 0, −s)
uniform vec3 box_hi;         // (1, 1, s)
uniform mat3 rect_linear;    // (u, v, w) → model frame, the linear part
uniform int samples;

flat in vec3 v_outward;

void main() {
    vec3 d = pixel_ray();
    float plane_in = -1e30;
    float t_out = 1e30;
    for (int c = 0; c < 3; c++) {
        if (d[c] != 0.0) {
            float ta = (box_lo[c] - origin[c]) / d[c];
            float tb = (box_hi[c] - origin[c]) / d[c];
            plane_in = max(plane_in, min(ta, tb));
            t_out = min(t_out, max(ta, tb));
        } else if (origin[c] < box_lo[c] || origin[c] > box_hi[c]) {
            t_out = -1.0;
        }
    }
    float t_in = max(plane_in, near_t);
    float facing = dot(v_outward, d);
    if (plane_in <= near_t ? !(facing > 0.0) : !(facing < 0.0)) discard;
    if (!(t_in < t_out)) discard;
    float hit = march(origin, d, t_in, t_out, samples);
    if (hit < 0.0) discard;
    write_hit(hit, origin.xy + hit * d.xy, rect_linear * d);
}
