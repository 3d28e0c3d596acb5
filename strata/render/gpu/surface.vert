#version 430
// Ordinary materials, blend, packed (object) and single (object, pixel): positions plus the frames' varyings.
#include "transform.glsl"

uniform mat4 model;  // model → world
out vec3 v_world;
out vec3 v_normal;
out vec3 v_model;

void main() {
    transform();
    v_model = in_position;
    v_world = (model * vec4(in_position, 1.0)).xyz;
    v_normal = mat3(model) * in_normal;  // a similarity: the normal matrix is the rotation up to scale
}
