#version 430
// Ambient / Lambert / Phong of a distant light set (thesis §2.1.3), in linear RGB.
in vec2 v_uv;
in float v_camz;
in vec3 v_world;
in vec3 v_normal;

uniform vec3 colour;
uniform int textured;
uniform sampler2D albedo_map;
uniform float k_ambient;
uniform float k_diffuse;
uniform float k_specular;
uniform float shininess;
uniform vec3 ambient;
uniform vec3 eye;  // camera centre, world
uniform int n_lights;
uniform vec3 light_dir[MAX_LIGHTS];
uniform vec3 light_colour[MAX_LIGHTS];

layout(location = 0) out vec4 f_colour;
layout(location = 1) out float f_depth;

void main() {
    vec3 rho = colour;
    if (textured != 0) rho *= texture(albedo_map, v_uv).rgb;
    vec3 c = k_ambient * ambient * rho;
    if (k_diffuse != 0.0 || k_specular != 0.0) {
        vec3 n = normalize(v_normal);
        vec3 v = normalize(eye - v_world);
        for (int j = 0; j < n_lights; j++) {
            vec3 l = light_dir[j];
            float nl = dot(n, l);
            vec3 r = 2.0 * nl * n - l;
            float spec = (nl > 0.0 && k_specular != 0.0) ? pow(max(dot(r, v), 0.0), shininess) : 0.0;
            c += light_colour[j] * (k_diffuse * rho * max(nl, 0.0) + k_specular * spec);
        }
    }
    f_colour = vec4(c, 1.0);
    f_depth = v_camz;
}
