#version 330
uniform mat3 u_K_inv;          // pixel → camera ray
uniform mat3 u_R_t;            // camera → deck rotation (Rᵀ)
uniform vec3 u_sun_dir;
uniform vec3 u_sun_color;
uniform vec3 u_zenith_color;
uniform vec3 u_horizon_color;

layout(location = 0) out vec4 out_color;
layout(location = 1) out float out_depth;
layout(location = 2) out int out_id;

void main() {
    vec2 pixel = gl_FragCoord.xy - 0.5;  // SPEC 1: pixel centres at integers, row = v
    vec3 ray = normalize(u_R_t * (u_K_inv * vec3(pixel, 1.0)));
    float up = clamp(ray.z, 0.0, 1.0);
    vec3 color = mix(u_horizon_color, u_zenith_color, pow(up, 0.6));
    float toward_sun = max(dot(ray, u_sun_dir), 0.0);
    color += u_sun_color * (0.25 * pow(toward_sun, 8.0) + 4.0 * pow(toward_sun, 2000.0));
    color = color * (1.0 + color / 6.0) / (1.0 + color);
    out_color = vec4(sqrt(clamp(color, 0.0, 1.0)), 1.0);  // gamma 2, as scene.frag
    out_depth = 0.0;  // nothing here: read back as +inf
    out_id = 0;
}
