#version 330 core
// A round marker: a filled disc in the point's colour with a black rim, so it reads on light and dark frames.
in vec3 v_colour;
out vec4 colour;
void main() {
    float r = length(gl_PointCoord - vec2(0.5)) * 2.0;
    if (r > 1.0) discard;
    colour = vec4(r > 0.7 ? vec3(0.0) : v_colour, 1.0);
}
