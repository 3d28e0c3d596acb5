// The dynamic-textured surface (dynamic.glsl) at pixel granularity: the table looked up at the direction from this
// fragment to the camera (VIEW) or at the light, then the sRGB encoding the canvas shows.
precision highp float;
precision highp int;

#include "dynamic.glsl"

in vec2 v_uv;
in vec3 v_model;

uniform vec3 eye_model;    // the camera centre in the model's frame
uniform vec3 light_model;  // toward the light, in the model's frame

out vec4 f_colour;

vec3 srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

void main() {
#if VIEW
    vec3 dir = eye_model - v_model;
#else
    vec3 dir = light_model;
#endif
    f_colour = vec4(srgb(dynamic_rgb(v_uv, dir)), 1.0);
}
