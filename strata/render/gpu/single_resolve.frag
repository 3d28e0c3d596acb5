#version 430
// Deferred shading's second pass (single.py): one full-screen triangle at the far plane, depth-tested GREATER so
// only drawn pixels run, shades the pixels whose surface record the instanced geometry pass wrote (uv and table
// coordinate, float32 as single.frag computed them, so the colour is the forward pass's).
uniform sampler2D surface;

#include "lut.glsl"
#include "dynamic_texture.glsl"

layout(location = 0) out vec4 f_colour;

void main() {
    vec4 s = texelFetch(surface, ivec2(gl_FragCoord.xy), 0);
    if (s.x < EMPTY) discard;  // no instance of this draw won the pixel
    vec4 c[NV];
#if K == 0
    c[0] = vec4(0.0);
#else
    lut_at(s.zw, c);
#endif
    f_colour = vec4(dynamic_colour(s.xy, c), 1.0);
}
