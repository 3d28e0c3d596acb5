#version 430
// Packed technique, per-vertex coefficients (§4.5.2): each vertex reads its coefficients from a storage
// buffer (computed on the CPU) and hands the per-slot weights to the fragment shader as varyings.
#include "transform.glsl"

layout(std430, binding = 0) buffer Coefficients { float coeff[]; };
uniform int k_total;
uniform ivec4 plane_index[SLOTS];  // coefficient index of each plane; -1: the mean (weight 1), -2: padding
uniform vec4 plane_scale[SLOTS];
uniform vec4 plane_bias[SLOTS];

out vec4 v_a[SLOTS];
out vec4 v_b[(SLOTS + 3) / 4];

float weight(int index) {
    return index == -1 ? 1.0 : (index < 0 ? 0.0 : coeff[gl_VertexID * k_total + index]);
}

void main() {
    transform();
    for (int i = 0; i < SLOTS; i++) {
        ivec4 p = plane_index[i];
        vec4 y = vec4(weight(p.x), weight(p.y), weight(p.z), weight(p.w));
        v_a[i] = y * plane_scale[i];
        v_b[i >> 2][i & 3] = dot(y, plane_bias[i]);
    }
}
