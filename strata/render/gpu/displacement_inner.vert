#version 430
// Early-z pre-pass of displacement mapping (§5.4): the base mesh pushed inward to each prism's bottom
// (d_lo along the vertex normals), object space. Clip z is set to 0 (nothing cut by near or far planes); the
// fragment shader writes the camera z itself.
in vec3 in_position;
uniform mat4 mvp;
uniform vec4 z_row;  // object point -> camera z
out float v_z;

void main() {
    vec4 c = mvp * vec4(in_position, 1.0);
    gl_Position = vec4(c.xy, 0.0, c.w);
    v_z = dot(z_row.xyz, in_position) + z_row.w;
}
