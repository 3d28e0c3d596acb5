// The dynamic texture's vertex shader (WebGL2, GLSL ES 3.00; three.js prepends #version and the defines).
// model_view maps the model's frame to Strata's camera frame (x right, y down, z forward), composed in float64 in
// the page; proj maps that to clip space (camera.js: built from K, pixel centres at integer coordinates).
precision highp float;
precision highp int;

in vec3 position;
in vec2 uv;

uniform mat4 model_view;
uniform mat4 proj;

out vec2 v_uv;
out vec3 v_model;

void main() {
    gl_Position = proj * (model_view * vec4(position, 1.0));
    v_uv = uv;
    v_model = position;
}
