// Planar displacement (thesis §5.2.1) in WebGL2: the 12 triangles of the rectangle's box in the model's frame,
// each vertex with its face's outward normal in the rectangle's (u, v, w) frame, which the fragment shader needs
// to keep only the face the ray enters through. Clip z is 0, as in displacement.vert. A port of
// strata/render/gpu/displacement_planar.vert.
precision highp float;

in vec3 position;
in vec3 outward;

uniform mat4 model_view;
uniform mat4 proj;

flat out vec3 v_outward;

void main() {
    vec4 c = proj * (model_view * vec4(position, 1.0));
    gl_Position = vec4(c.xy, 0.0, c.w);
    v_outward = outward;
}
