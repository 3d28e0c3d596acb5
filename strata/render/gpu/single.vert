#version 430
// Single-pass technique (§4.5.3). At vertex granularity the table is sampled here and the coefficients
// are interpolated over each triangle as varyings.
#include "transform.glsl"
#include "lut.glsl"

out vec3 v_model;
#if GRANULARITY == 1
out vec4 v_coeff[NV];
#endif

void main() {
    transform();
    v_model = in_position;
#if GRANULARITY == 1
    vec4 c[NV];
#if K > 0
    lut_lookup(lookup_direction(in_position), c);
#else
    c[0] = vec4(0.0);
#endif
    for (int i = 0; i < NV; i++) v_coeff[i] = c[i];
#endif
}
