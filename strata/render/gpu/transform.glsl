// Model → camera → clip, shared by every vertex shader so all passes of a multi-pass technique compute
// bit-identical positions and depths (the later passes depth-test against the first pass's depths).
layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_uv;
layout(location = 2) in vec3 in_normal;

uniform mat4 model_view;  // model → camera (OpenCV axes), composed on the CPU in float64
uniform mat4 proj;        // camera → clip (see renderer.clip_matrix)

invariant gl_Position;
out vec2 v_uv;
out float v_camz;

void transform() {
    vec4 cam = model_view * vec4(in_position, 1.0);
    gl_Position = proj * cam;
    v_uv = in_uv;
    v_camz = cam.z;
}
