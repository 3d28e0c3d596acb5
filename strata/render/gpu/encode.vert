#version 430
// A full-screen triangle: for the sRGB output pass of draw(), and at the far plane (FAR defined) for the
// deferred resolve of single.py.
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
#ifdef FAR
    gl_Position = vec4(p * 2.0 - 1.0, 1.0, 1.0);
#else
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
#endif
}
