#version 430
// Early-z pre-pass: the nearest camera z of the camera-facing prism bottoms per pixel (LESS on t / depth_far).
uniform float depth_far;
in float v_z;
layout(location = 0) out float out_z;

void main() {
    gl_FragDepth = clamp(v_z / depth_far, 0.0, 0.999999);
    out_z = v_z;
}
