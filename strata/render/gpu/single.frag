#version 430
// Single-pass technique (§4.5.3): t_c = plane_c,0(uv_c) + Σ_p y_c,p plane_c,p(uv_c) per channel from one
// texture array per channel, then YUV → RGB. Coefficients: the table at the object's direction (object),
// interpolated from the vertices (vertex) or the table at this fragment's direction (pixel). With GEOMETRY_PASS
// (deferred shading of instanced objects, single.py), it stores instead what single_resolve.frag needs: the
// texture coordinate and the table coordinate (object or pixel granularity).
in vec2 v_uv;
in float v_camz;
in vec3 v_model;
#if GRANULARITY == 1
in vec4 v_coeff[NV];
#endif

#ifdef INSTANCED
flat in vec3 v_eye_model;
flat in vec3 v_light_model;
flat in vec3 v_object_dir;
#define EYE_MODEL v_eye_model
#define LIGHT_MODEL v_light_model
#define OBJECT_DIR v_object_dir
#else
uniform vec3 object_dir;
#define OBJECT_DIR object_dir
#endif

#include "lut.glsl"
#include "dynamic_texture.glsl"

layout(location = 0) out vec4 f_colour;  // or, in the geometry pass, (uv, table coordinate)
layout(location = 1) out float f_depth;

void main() {
#ifdef GEOMETRY_PASS
#if GRANULARITY == 0
    f_colour = vec4(v_uv, lut_coordinate(OBJECT_DIR));
#else
    f_colour = vec4(v_uv, lut_coordinate(lookup_direction(v_model)));
#endif
#else
    vec4 c[NV];
#if K == 0
    c[0] = vec4(0.0);
#elif GRANULARITY == 0
    lut_lookup(OBJECT_DIR, c);
#elif GRANULARITY == 1
    for (int i = 0; i < NV; i++) c[i] = v_coeff[i];
#else
    lut_lookup(lookup_direction(v_model), c);
#endif
    f_colour = vec4(dynamic_colour(v_uv, c), 1.0);
#endif
    f_depth = v_camz;
}
