#version 330
uniform mat4 u_light_model;  // model → sun shadow-map clip
in vec3 in_position;
void main() {
    gl_Position = u_light_model * vec4(in_position, 1.0);
}
