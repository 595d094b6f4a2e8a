#version 330
// Model → deck → OpenCV camera frame → clip. u_proj is built from K so that gl_FragCoord.xy is
// (u + 0.5, v + 0.5) for the SPEC 1 pixel (u, v); framebuffer row j is image row v = j.
uniform mat4 u_model;      // model → deck
uniform mat4 u_modelview;  // model → camera (x right, y down, z forward), metres
uniform mat4 u_proj;       // camera → clip
uniform mat4 u_light;      // deck → sun shadow-map clip

in vec3 in_position;
in vec3 in_normal;
in vec3 in_color;
in float in_material;

out vec3 v_world;
out vec3 v_normal;
out vec3 v_color;
out float v_material;
out float v_depth;
out vec4 v_light;

void main() {
    vec4 world = u_model * vec4(in_position, 1.0);
    vec4 cam = u_modelview * vec4(in_position, 1.0);
    gl_Position = u_proj * cam;
    v_depth = cam.z;
    v_world = world.xyz;
    v_normal = mat3(u_model) * in_normal;
    v_color = in_color;
    v_material = in_material;
    v_light = u_light * world;
}
