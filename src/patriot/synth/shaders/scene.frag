#version 330
// One pass, three targets: colour (8-bit, gamma 2), camera-frame depth z (metres), instance id.
// Colours arrive in linear light (the renderer squares the sRGB-ish vertex and paint colours).
// Compiled three times: with DECK defined (deck and markings), with SEA, and plain (everything
// else), so that no fragment pays for another material's texture lookups (llvmpipe runs both
// sides of a branch under a mask).
uniform vec3 u_sun_dir;        // unit, toward the sun, deck frame
uniform vec3 u_sun_color;      // linear radiance of the sun
uniform vec3 u_sky_color;      // linear ambient from the sky (zenith)
uniform vec3 u_horizon_color;  // linear horizon / fog colour
uniform float u_fog_density;   // 1/m
uniform float u_wet;           // 0..1 wet-deck sheen
uniform float u_shadow_soft;   // 0 hard sun shadows .. 1 none (overcast)
uniform vec3 u_cam_center;     // deck frame
uniform vec3 u_paint;          // instance paint colour, linear
uniform int u_id;
uniform sampler2DShadow u_shadow;
uniform sampler2D u_noise;     // tiling noise, mipmapped: r grain, g blotches, b patches, a streaks

in vec3 v_world;
in vec3 v_normal;
in vec3 v_color;
in float v_material;
in float v_depth;
in vec4 v_light;

layout(location = 0) out vec4 out_color;
layout(location = 1) out float out_depth;
layout(location = 2) out int out_id;

void main() {
    vec3 to_eye = u_cam_center - v_world;
    float distance_m = length(to_eye);
    vec3 view = to_eye / distance_m;
    vec3 n = normalize(v_normal);
    if (dot(n, view) < 0.0) n = -n;  // two-sided: winding is not relied on
    int material = int(v_material + 0.5);
    vec3 base = v_color;
    if (material == 1) base *= u_paint;
    // f0: Fresnel reflectance at normal incidence; gloss: strength of the sun's highlight;
    // reflect_weight: how much of the Fresnel-weighted sky (horizon colour) the surface mirrors
    float f0 = 0.04, shininess = 16.0, gloss = 0.25, reflect_weight = 0.0;
#if defined(DECK)
    {
        vec4 fine = texture(u_noise, v_world.xy * 0.25);
        vec4 coarse = texture(u_noise, v_world.xy * 0.005);
        base *= 0.80 + 0.22 * fine.r + 0.14 * fine.g + 0.30 * (coarse.b - 0.5) - 0.14 * coarse.a;
        base *= 1.0 - 0.35 * u_wet;  // wet non-skid is darker
        f0 = 0.03;
        shininess = mix(8.0, 150.0, u_wet);
        gloss = mix(0.15, 2.5, u_wet) * (0.7 + 0.6 * fine.g);
        reflect_weight = 0.85 * u_wet * (0.6 + 0.4 * coarse.b);  // puddles where the deck sags
    }
#elif defined(SEA)
    {  // sea: ripples from the noise's two smooth channels
        vec4 ripple = texture(u_noise, v_world.xy * 0.02);
        n = normalize(vec3(ripple.g - 0.5, ripple.b - 0.5, 2.5));
        f0 = 0.02; shininess = 300.0; gloss = 3.0; reflect_weight = 0.6;
    }
#else
    if (material == 4) {  // glass
        f0 = 0.06; shininess = 80.0; gloss = 2.0; reflect_weight = 0.5;
    }
#endif
    vec3 p = v_light.xyz / v_light.w * 0.5 + 0.5;
    float lit = 1.0;
#if !defined(SEA)  // the sea is (almost all) outside the shadow map; the hull's shadow is not missed
    if (p.x > 0.0 && p.x < 1.0 && p.y > 0.0 && p.y < 1.0)
        lit = mix(texture(u_shadow, vec3(p.xy, p.z - 0.0006)), 1.0, u_shadow_soft);  // hardware 2x2 PCF
#endif
    float sun = lit * max(dot(n, u_sun_dir), 0.0);
    vec3 color = base * (u_sun_color * sun + u_sky_color * (0.55 + 0.45 * n.z) + u_horizon_color * (0.15 - 0.15 * n.z));
    vec3 h = normalize(u_sun_dir + view);
    float grazing = 1.0 - max(dot(n, view), 0.0);
    float grazing2 = grazing * grazing;
    float fresnel = f0 + (1.0 - f0) * grazing2 * grazing2 * grazing;
    color += u_sun_color * (lit * gloss * fresnel * (shininess + 8.0) / 25.0) * pow(max(dot(n, h), 0.0), shininess);
    color = mix(color, u_horizon_color, clamp(fresnel * reflect_weight, 0.0, 1.0));
    color = mix(u_horizon_color, color, exp(-u_fog_density * distance_m));
    color = color * (1.0 + color / 6.0) / (1.0 + color);  // gentle tone curve
    out_color = vec4(sqrt(clamp(color, 0.0, 1.0)), 1.0);
    out_depth = v_depth;
    out_id = u_id;
}
