// Model → camera → clip, shared by every vertex shader so all passes of a multi-pass technique compute
// bit-identical positions and depths (the later passes depth-test against the first pass's depths).
layout(location = 0) in vec3 in_position;
layout(location = 1) in vec2 in_uv;
layout(location = 2) in vec3 in_normal;

#ifdef INSTANCED
// Instanced draw (many objects of one model): the per-object values are per-instance attributes (divisor 1),
// not uniforms; the fragment stage gets the model-frame ones as flat varyings.
layout(location = 3) in mat4 in_model_view;  // model → camera, composed on the CPU in float64
layout(location = 7) in vec3 in_eye_model;   // camera centre in the model's frame
layout(location = 8) in vec3 in_light_model; // the first light's direction in the model's frame
layout(location = 9) in vec3 in_object_dir;  // object granularity's direction
flat out vec3 v_eye_model;
flat out vec3 v_light_model;
flat out vec3 v_object_dir;
#define MODEL_VIEW in_model_view
#define EYE_MODEL in_eye_model
#define LIGHT_MODEL in_light_model
#else
uniform mat4 model_view;  // model → camera (OpenCV axes), composed on the CPU in float64
#define MODEL_VIEW model_view
#endif
uniform mat4 proj;        // camera → clip (see renderer.clip_matrix)

invariant gl_Position;
out vec2 v_uv;
out float v_camz;

void transform() {
    vec4 cam = MODEL_VIEW * vec4(in_position, 1.0);
    gl_Position = proj * cam;
    v_uv = in_uv;
    v_camz = cam.z;
#ifdef INSTANCED
    v_eye_model = in_eye_model;
    v_light_model = in_light_model;
    v_object_dir = in_object_dir;
#endif
}
