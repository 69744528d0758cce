#version 430
// A full-viewport quad from gl_VertexID (draw 4 vertices as a triangle strip).
void main() {
    vec2 p = vec2(float(gl_VertexID & 1), float((gl_VertexID >> 1) & 1)) * 2.0 - 1.0;
    gl_Position = vec4(p, 0.0, 1.0);
}
