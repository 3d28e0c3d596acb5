#version 430
// One pass of the blend technique (§4.5.1): a non-negative RGB half-plane scaled by |y|; the blend equation
// (add or reverse-subtract) supplies the sign.
in vec2 v_uv;
in float v_camz;

uniform sampler2D plane;
uniform vec2 uv_scale;
uniform float weight;

layout(location = 0) out vec4 f_colour;
layout(location = 1) out float f_depth;

void main() {
    f_colour = vec4(weight * texture(plane, v_uv * uv_scale).rgb, 1.0);
    f_depth = v_camz;
}
