#version 330
// A full-screen triangle on the far plane, drawn last with depth test <=: it fills only the pixels
// nothing else covered. The fragment shader turns each pixel into its view ray.
const vec2 corners[3] = vec2[3](vec2(-1.0, -1.0), vec2(3.0, -1.0), vec2(-1.0, 3.0));
void main() {
    gl_Position = vec4(corners[gl_VertexID], 1.0, 1.0);  // on the far plane
}
