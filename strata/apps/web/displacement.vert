// Displacement mapping (thesis §5.2.2) in WebGL2: the four faces of every tetrahedron of every displacement prism,
// 12 vertices (4 faces × 3) per tetrahedron in the model's frame, drawn without an index (gl_VertexID / 12 is the
// tetrahedron, (gl_VertexID % 12) / 3 the vertex its face is opposite). Clip z is 0, so no face is cut by the near
// or far plane; the fragment shader writes the hit's depth itself. A port of strata/render/gpu/displacement.vert.
precision highp float;
precision highp int;

in vec3 position;

uniform mat4 model_view;
uniform mat4 proj;

flat out int v_tet;
flat out int v_face;

void main() {
    vec4 c = proj * (model_view * vec4(position, 1.0));
    gl_Position = vec4(c.xy, 0.0, c.w);
    v_tet = gl_VertexID / 12;
    v_face = (gl_VertexID % 12) / 3;
}
