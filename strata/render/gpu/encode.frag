#version 430
// Linear RGB (image row 0 = texture row 0) → sRGB-encoded window pixels, image row 0 at the window's top.
uniform sampler2D image;
uniform vec2 size;  // the target's viewport size

out vec4 f_colour;

vec3 srgb(vec3 l) {
    l = clamp(l, 0.0, 1.0);
    return mix(12.92 * l, 1.055 * pow(l, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), l));
}

void main() {
    vec2 t = vec2(gl_FragCoord.x / size.x, 1.0 - gl_FragCoord.y / size.y);
    f_colour = vec4(srgb(texture(image, t).rgb), 1.0);
}
