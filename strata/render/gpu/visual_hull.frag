#version 430
// The image-based visual hull, ray cast per pixel (strata/render/gpu/visual_hull.py). Views (SSBO): per view
// the rows of P = K [R | t] and (width, height, enabled, 0). A point X is inside when no enabled view that
// sees it (in front, inside its image) has it on a background pixel of its mask: a view carves only what it
// sees, as the marching-intersections hull's rule is.
layout(std430, binding = 0) readonly buffer Views { vec4 views[]; };

uniform sampler2DArray masks;
uniform int n_views;
uniform mat3 pixel_to_dir;  // (x, y, 1) → world direction with camera z 1 per unit t
uniform vec3 origin;        // the camera centre
uniform vec3 box_lo;
uniform vec3 box_hi;
uniform int samples;
uniform int refinements;
uniform vec3 light;         // world direction toward the light
uniform float ambient;

layout(location = 0) out vec4 f_colour;
layout(location = 1) out vec4 f_depth;  // camera z (0 where the ray misses the hull)

bool inside(vec3 x) {
    for (int v = 0; v < n_views; v++) {
        vec4 info = views[4 * v + 3];
        if (info.z == 0.0) continue;
        vec4 h = vec4(x, 1.0);
        float w = dot(views[4 * v + 2], h);
        if (w <= 0.0) continue;
        vec2 uv = vec2(dot(views[4 * v], h), dot(views[4 * v + 1], h)) / w;
        if (uv.x < -0.5 || uv.y < -0.5 || uv.x >= info.x - 0.5 || uv.y >= info.y - 0.5) continue;
        if (texelFetch(masks, ivec3(ivec2(floor(uv + 0.5)), v), 0).r < 0.5) return false;
    }
    return true;
}

void main() {
    vec3 d = pixel_to_dir * vec3(gl_FragCoord.xy - 0.5, 1.0);
    vec3 inv = 1.0 / d;
    vec3 t_a = (box_lo - origin) * inv;
    vec3 t_b = (box_hi - origin) * inv;
    vec3 t_near = min(t_a, t_b);
    vec3 t_far = max(t_a, t_b);
    float t0 = max(max(max(t_near.x, t_near.y), t_near.z), 0.0);
    float t1 = min(min(t_far.x, t_far.y), t_far.z);
    f_colour = vec4(0.0, 0.0, 0.0, 1.0);
    f_depth = vec4(0.0);
    if (!(t0 < t1)) return;
    float step_t = (t1 - t0) / float(samples - 1);
    float hit = -1.0;
    for (int s = 0; s < samples; s++) {
        float t = t0 + float(s) * step_t;
        if (inside(origin + t * d)) {
            hit = t;
            break;
        }
    }
    if (hit < 0.0) return;
    if (hit > t0) {  // bisect between the last outside sample and the first inside one
        float a = hit - step_t, b = hit;
        for (int i = 0; i < refinements; i++) {
            float m = 0.5 * (a + b);
            if (inside(origin + m * d)) b = m; else a = m;
        }
        hit = b;
    }
    vec3 p = origin + hit * d;
    vec3 n = cross(dFdx(p), dFdy(p));  // the surface's normal from its neighbours in this 2×2 quad
    float lit = length(n) > 0.0 ? abs(dot(normalize(n), light)) : 1.0;
    f_colour = vec4(vec3(0.8 * (ambient + (1.0 - ambient) * lit)), 1.0);
    f_depth = vec4(hit, 0.0, 0.0, 1.0);
}
