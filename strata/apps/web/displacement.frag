// Ray casting one tetrahedron of a displacement prism (thesis §5.2.2) in WebGL2, a port of
// strata/render/gpu/displacement.frag matching the CPU reference (`strata render --technique software-tetra`:
// tight volumes, variable sampling, §5.4.2–5.4.3). WebGL2 has no storage buffers, so the per-tetrahedron data is
// an RGBA32F texture, 7 texels a tetrahedron (TETS_PER_ROW to a row): the rows of M⁻¹ with A_0 in w, the rows of
// G = [T_k − T_0] M⁻¹ with T_0 in w, and (base triangle, 0, 0, 0). The ray X(t) = o + t r through the pixel
// centre (r with camera z 1 per unit, so t is camera depth) enters and leaves the tetrahedron through its planes
// λ_k = 0; the segment is searched on the face it enters through (on the exit face when the camera is inside),
// N samples against the height, secant-refined at the first above → below crossing. The nearest hit over all
// tetrahedra wins by the depth test on gl_FragDepth = t / depth_far. The hit is shaded as strata's frame renderer
// shades it: Lambert on the normal map (albedo 0.8, ambient 0.15), or (APPEARANCE, three tiers, §6.2) coloured by
// the dynamic texture at the hit's uv.
precision highp float;
precision highp int;

#ifdef APPEARANCE
#include "dynamic.glsl"
#endif

uniform sampler2D tets;
uniform sampler2D height;    // R32F heights d, filtered here as strata/render/sampling.py does
uniform sampler2D normals;   // RGBA32F unit normals of the displaced surface (model frame)
uniform mat3 pixel_to_dir;   // (x, y, 1) in Strata's pixel coordinates → model-frame ray direction
uniform vec3 origin;         // the camera centre in the model's frame
uniform float canvas_height;
uniform float near_t;
uniform float depth_far;
uniform float entry_tol;
uniform float rate;
uniform int min_samples;
uniform int max_samples;
uniform vec3 light_model;    // toward the light, model frame

flat in int v_tet;
flat in int v_face;
out vec4 f_colour;

vec4 tet(int i) {
    int texel = v_tet * 7 + i;
    return texelFetch(tets, ivec2(texel % (7 * TETS_PER_ROW), texel / (7 * TETS_PER_ROW)), 0);
}

float texel_weight(float t, int size, out int i0, out int i1) {
    float x = clamp(t * float(size) - 0.5, 0.0, float(size - 1));
    i0 = min(int(floor(x)), max(size - 2, 0));
    i1 = min(i0 + 1, size - 1);
    return x - float(i0);
}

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

void main() {
    vec2 pixel = vec2(gl_FragCoord.x - 0.5, canvas_height - gl_FragCoord.y - 0.5);  // Strata's: rows grow downward
    vec3 d = pixel_to_dir * vec3(pixel, 1.0);
    vec4 m0 = tet(0), m1 = tet(1), m2 = tet(2), g0 = tet(3), g1 = tet(4), g2 = tet(5);
    vec3 rel = origin - vec3(m0.w, m1.w, m2.w);
    float a[4];
    float b[4];
    a[1] = dot(m0.xyz, rel);
    a[2] = dot(m1.xyz, rel);
    a[3] = dot(m2.xyz, rel);
    b[1] = dot(m0.xyz, d);
    b[2] = dot(m1.xyz, d);
    b[3] = dot(m2.xyz, d);
    a[0] = 1.0 - a[1] - a[2] - a[3];
    b[0] = -b[1] - b[2] - b[3];
    float plane_in = -1e30;
    float t_out = 1e30;
    for (int k = 0; k < 4; k++) {
        if (b[k] > 0.0) plane_in = max(plane_in, -a[k] / b[k]);
        else if (b[k] < 0.0) t_out = min(t_out, -a[k] / b[k]);
        else if (a[k] < 0.0) t_out = -1.0;
    }
    float t_in = max(plane_in, near_t);
    bool inside = plane_in <= near_t;
    float bf = v_face == 0 ? b[0] : v_face == 1 ? b[1] : v_face == 2 ? b[2] : b[3];
    if (inside ? !(bf < 0.0) : !(bf > 0.0)) discard;
    if (!(t_in < t_out)) discard;
    vec3 tex_o = vec3(g0.w + dot(g0.xyz, rel), g1.w + dot(g1.xyz, rel), g2.w + dot(g2.xyz, rel));
    vec3 tex_d = vec3(dot(g0.xyz, d), dot(g1.xyz, d), dot(g2.xyz, d));
    float len = (t_out - t_in) * length(tex_d.xy * vec2(textureSize(height, 0)));
    int n = clamp(int(ceil(rate * len)) + 1, min_samples, max_samples);
    float step_t = (t_out - t_in) / float(n - 1);
    float prev_g = 0.0;
    bool above = false;
    float hit = -1.0;
    for (int s = 0; s < n; s++) {
        float t = t_in + float(s) * step_t;
        vec3 p = tex_o + t * tex_d;
        float g = p.z - bilinear(height, p.xy).r;
        if (g > 0.0) {
            above = true;
            prev_g = g;
            continue;
        }
        if (!above && (s > 0 || g < -entry_tol)) continue;  // entered below the surface: nothing faces the ray
        hit = s == 0 ? t : t - step_t + step_t * prev_g / (prev_g - g);
        break;
    }
    if (hit < 0.0) discard;
    vec2 uv = tex_o.xy + hit * tex_d.xy;
    gl_FragDepth = clamp(hit / depth_far, 0.0, 0.999999);
#ifdef APPEARANCE
#if VIEW
    vec3 dir = -d;  // from the hit o + t d toward the camera at o
#else
    vec3 dir = light_model;
#endif
    f_colour = vec4(srgb(dynamic_rgb(uv, dir)), 1.0);
#else
    vec3 nrm = normalize(bilinear(normals, uv).xyz);
    float cosine = max(dot(nrm, light_model), 0.0);
    f_colour = vec4(srgb(vec3(0.8 * 0.15 + 0.85 * 0.8 * cosine)), 1.0);
#endif
}
