#version 430
// Planar displacement (§5.2.1): the faces of the box [0, 1]² × [0, s] in the rectangle's local (u, v, w)
// frame, each vertex with its face's outward normal. Clip z is 0 as in displace.vert.
in vec3 in_position;
in vec3 in_outward;
uniform mat4 mvp;
flat out vec3 v_outward;

void main() {
    vec4 c = mvp * vec4(in_position, 1.0);
    gl_Position = vec4(c.xy, 0.0, c.w);
    v_outward = in_outward;
}
