#version 430
// Parallax occlusion mapping: the base mesh with its per-vertex tangent frame (T = ∂P/∂u, B = ∂P/∂v, N the
// unnormalized normal along which d displaces), all in the object frame = world.
in vec3 in_position;
in vec2 in_uv;
in vec3 in_normal;
in vec3 in_tangent;
in vec3 in_bitangent;
uniform mat4 mvp;
uniform mat4 view;
out vec3 v_pos;
out vec2 v_uv;
out vec3 v_t;
out vec3 v_b;
out vec3 v_n;
out float v_z;

void main() {
    gl_Position = mvp * vec4(in_position, 1.0);
    v_pos = in_position;
    v_uv = in_uv;
    v_t = in_tangent;
    v_b = in_bitangent;
    v_n = in_normal;
    v_z = (view * vec4(in_position, 1.0)).z;
}
