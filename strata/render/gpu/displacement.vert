#version 430
// Displacement mapping (§5.2.2): the faces of every tetrahedron of every displacement prism, 12 vertices
// (4 faces × 3) per tetrahedron in object space. Clip z is set to 0 so no face is cut by near or far planes
// (only w > 0 counts); the fragment shader writes the hit's depth itself.
in vec3 in_position;
uniform mat4 mvp;
flat out int v_tet;
flat out int v_face;

void main() {
    vec4 c = mvp * vec4(in_position, 1.0);
    gl_Position = vec4(c.xy, 0.0, c.w);
    v_tet = gl_VertexID / 12;
    v_face = (gl_VertexID % 12) / 3;  // the face opposite tetrahedron vertex v_face: the plane λ_v_face = 0
}
