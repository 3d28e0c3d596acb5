#version 330 core
// The current frame, an 8-bit sRGB image uploaded as RGB; dimmed so the overlay stands out.
uniform sampler2D frame;
uniform float brightness;
in vec2 uv;
out vec4 colour;
void main() {
    colour = vec4(texture(frame, uv).rgb * brightness, 1.0);
}
