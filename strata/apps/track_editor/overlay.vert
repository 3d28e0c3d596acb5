#version 330 core
// Markers and lines given in image pixels (centres at integers, x right, y down) mapped onto the viewport,
// which shows the whole image.
uniform vec2 image_size;
in vec2 position;
in vec3 colour;
in float size;
out vec3 v_colour;
void main() {
    vec2 ndc = (position + 0.5) / image_size * 2.0 - 1.0;
    gl_Position = vec4(ndc.x, -ndc.y, 0.0, 1.0);
    gl_PointSize = size;
    v_colour = colour;
}
