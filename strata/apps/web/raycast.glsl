// What the page's two displacement casters share (displacement.frag: tetrahedra, §5.2.2; planar.frag: one
// rectangle, §5.2.1): the height look-up, the search of one ray segment, and the colour of a hit. Both cast the
// ray X(t) = o + t r through the pixel centre (r with camera z 1 per unit, so t is camera depth) in coordinates
// (u, v, height) where the surface is height = d(u, v); they differ only in how the segment is found.
precision highp float;
precision highp int;

#ifdef APPEARANCE
#include "dynamic.glsl"
#endif

uniform sampler2D height;    // R32F heights d, filtered here as strata/render/sampling.py does
uniform sampler2D normals;   // RGBA32F unit shading normals, mapped to the model frame by normal_matrix
uniform mat3 normal_matrix;  // L⁻ᵀ of the caster's (u, v, height) frame (the identity for tetrahedra)
uniform mat3 pixel_to_dir;   // (x, y, 1) in Strata's pixel coordinates → the caster's ray direction
uniform vec3 origin;         // the camera centre in the caster's frame
uniform float canvas_height;
uniform float near_t;
uniform float depth_far;
uniform float entry_tol;
uniform vec3 light_model;    // toward the light, model frame

out vec4 f_colour;

float texel_weight(float t, int size, out int i0, out int i1) {
    float x = clamp(t * float(size) - 0.5, 0.0, float(size - 1));
    i0 = min(int(floor(x)), max(size - 2, 0));
    i1 = min(i0 + 1, size - 1);
    return x - float(i0);
}

// by hand rather than by the sampler: a GPU's LINEAR filter weights are as coarse as 8 bits
vec4 bilinear(sampler2D image, vec2 uv) {
    ivec2 size = textureSize(image, 0);
    int x0, x1, y0, y1;
    float fx = texel_weight(uv.x, size.x, x0, x1);
    float fy = texel_weight(uv.y, size.y, y0, y1);
    vec4 top = texelFetch(image, ivec2(x0, y0), 0) * (1.0 - fx) + texelFetch(image, ivec2(x1, y0), 0) * fx;
    vec4 bottom = texelFetch(image, ivec2(x0, y1), 0) * (1.0 - fx) + texelFetch(image, ivec2(x1, y1), 0) * fx;
    return top * (1.0 - fy) + bottom * fy;
}

vec3 srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

// The ray direction through this fragment's pixel centre; canvas rows grow upward, Strata's downward.
vec3 pixel_ray() {
    return pixel_to_dir * vec3(gl_FragCoord.x - 0.5, canvas_height - gl_FragCoord.y - 0.5, 1.0);
}

// §5.2.1's search of [t_in, t_out] on the ray tex_o + t tex_d: n samples, ends included, against the height; the
// first above → below crossing, secant-refined, or −1. A ray that enters below the surface is inside the object
// and nothing there faces it, which is what keeps the silhouettes right.
float march(vec3 tex_o, vec3 tex_d, float t_in, float t_out, int n) {
    float step_t = (t_out - t_in) / float(n - 1);
    float prev_g = 0.0;
    bool above = false;
    for (int s = 0; s < n; s++) {
        float t = t_in + float(s) * step_t;
        vec3 p = tex_o + t * tex_d;
        float g = p.z - bilinear(height, p.xy).r;
        if (g > 0.0) {
            above = true;
            prev_g = g;
            continue;
        }
        if (!above && (s > 0 || g < -entry_tol)) continue;
        return s == 0 ? t : t - step_t + step_t * prev_g / (prev_g - g);
    }
    return -1.0;
}

// The hit at depth t and texture coordinates uv, seen along the model-frame ray ray_model, shaded as strata's
// frame renderer shades it: Lambert on the shading normal (albedo 0.8, ambient 0.15), or (APPEARANCE, three
// tiers, §6.2) the dynamic texture at uv, looked up at the light or toward the camera. The depth test keeps the
// nearest hit.
void write_hit(float t, vec2 uv, vec3 ray_model) {
    gl_FragDepth = clamp(t / depth_far, 0.0, 0.999999);
#ifdef APPEARANCE
#if VIEW
    vec3 dir = -ray_model;  // from the hit toward the camera
#else
    vec3 dir = light_model;
#endif
    f_colour = vec4(srgb(dynamic_rgb(uv, dir)), 1.0);
#else
    vec3 nrm = normalize(normal_matrix * bilinear(normals, uv).xyz);
    float cosine = max(dot(nrm, light_model), 0.0);
    f_colour = vec4(srgb(vec3(0.8 * 0.15 + 0.85 * 0.8 * cosine)), 1.0);
#endif
}
