#version 430
// One pass of the packed technique (§4.5.2): SLOTS RGBA8 textures of 4 signed planes each (code q + 128),
// plane value scale·q + bias; Σ_p y_p·plane_p = a·q + b per texture with a = y·scale, b = y·bias, and the
// channel's sum times its column of the YUV → RGB matrix is the pass's RGB contribution.
in vec2 v_uv;
in float v_camz;

uniform sampler2D planes[SLOTS];
uniform vec2 uv_scale[SLOTS];
uniform vec3 rgb_of[SLOTS];  // the column of YUV_TO_RGB of the texture's channel; 0 for an unused slot

#if PER_VERTEX
in vec4 v_a[SLOTS];
in vec4 v_b[(SLOTS + 3) / 4];
#define A(i) v_a[i]
#define B(i) v_b[(i) >> 2][(i) & 3]
#else
uniform vec4 a[SLOTS];
uniform float b[SLOTS];
#define A(i) a[i]
#define B(i) b[i]
#endif

layout(location = 0) out vec4 f_colour;
layout(location = 1) out float f_depth;

void main() {
    vec3 rgb = vec3(0.0);
    for (int i = 0; i < SLOTS; i++) {
        vec4 q = texture(planes[i], v_uv * uv_scale[i]) * 255.0 - 128.0;
        rgb += rgb_of[i] * (dot(A(i), q) + B(i));
    }
    f_colour = vec4(rgb, 1.0);
    f_depth = v_camz;
}
