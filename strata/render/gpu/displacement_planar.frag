#version 430
// Planar displacement (§5.2.1): the ray through the pixel, in local (u, v, w) coordinates, is clipped to the
// box [0, 1]² × [0, s] (on the face it enters through, or leaves through with the camera inside), sampled at
// N points against s·height and secant-refined at the first above → below crossing.
uniform sampler2D height;
uniform mat3 pixel_to_dir;
uniform vec3 origin;
uniform float scale;
uniform float near_t;
uniform float depth_far;
uniform float entry_tol;
uniform int samples;

flat in vec3 v_outward;
layout(location = 0) out vec4 out_hit;  // camera z, u, v, 0

void main() {
    vec3 d = pixel_to_dir * vec3(gl_FragCoord.xy - 0.5, 1.0);
    vec3 top = vec3(1.0, 1.0, scale);
    float plane_in = -1e30;
    float t_out = 1e30;
    for (int c = 0; c < 3; c++) {
        if (d[c] != 0.0) {
            float ta = (0.0 - origin[c]) / d[c];
            float tb = (top[c] - origin[c]) / d[c];
            plane_in = max(plane_in, min(ta, tb));
            t_out = min(t_out, max(ta, tb));
        } else if (origin[c] < 0.0 || origin[c] > top[c]) {
            t_out = -1.0;
        }
    }
    float t_in = max(plane_in, near_t);
    float facing = dot(v_outward, d);
    if (plane_in <= near_t ? !(facing > 0.0) : !(facing < 0.0)) discard;
    if (!(t_in < t_out)) discard;
    float step_t = (t_out - t_in) / float(samples - 1);
    float prev_g = 0.0;
    bool above = false;
    float hit = -1.0;
    for (int s = 0; s < samples; s++) {
        float t = t_in + float(s) * step_t;
        vec3 p = origin + t * d;
        float g = p.z - scale * texture(height, p.xy).r;
        if (g > 0.0) {
            above = true;
            prev_g = g;
            continue;
        }
        if (!above && (s > 0 || g < -entry_tol)) continue;
        hit = s == 0 ? t : t - step_t + step_t * prev_g / (prev_g - g);
        break;
    }
    if (hit < 0.0) discard;
    gl_FragDepth = clamp(hit / depth_far, 0.0, 0.999999);
    out_hit = vec4(hit, origin.xy + hit * d.xy, 0.0);
}
