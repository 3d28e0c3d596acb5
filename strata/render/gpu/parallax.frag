#version 430
// Parallax occlusion mapping: the view ray through the base point, in tangent space (u, v, h) by the inverse
// of the interpolated frame J = [T B N], is sampled from h = +s (toward the eye) to h = −s at steps + 1
// points against the height texture; the first crossing below it is secant-refined (the last point when the
// ray never crosses) and the fragment's uv moves to the hit's. Geometry is not moved: depth stays the base
// surface's camera z. steps = 0 is normal mapping only (uv unchanged).
uniform sampler2D height;
uniform vec3 origin;
uniform float scale;
uniform int steps;

in vec3 v_pos;
in vec2 v_uv;
in vec3 v_t;
in vec3 v_b;
in vec3 v_n;
in float v_z;
layout(location = 0) out vec4 out_hit;  // camera z, u, v, base triangle

void main() {
    vec2 uv = v_uv;
    if (steps > 0) {
        vec3 d = inverse(mat3(v_t, v_b, v_n)) * (v_pos - origin);  // (du, dv, dh) per unit of ray parameter
        if (d.z < 0.0) {  // the ray goes down into the height field (front side)
            float t0 = scale / d.z;  // h = +s, before the base point (toward the eye)
            float dt = -2.0 * scale / d.z / float(steps);
            float hit = -t0;  // h = −s
            float prev_g = 0.0;
            for (int i = 0; i <= steps; i++) {
                float t = t0 + float(i) * dt;
                vec2 p = v_uv + t * d.xy;
                float g = t * d.z - texture(height, p).r;
                if (g <= 0.0) {
                    hit = i == 0 ? t : t - dt + dt * prev_g / (prev_g - g);
                    break;
                }
                prev_g = g;
            }
            uv = v_uv + hit * d.xy;
        }
    }
    out_hit = vec4(v_z, uv, float(gl_PrimitiveID));
}
