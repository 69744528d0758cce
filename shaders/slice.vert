#version 430
// A slice polygon (the box cut by one view-aligned plane), given in normalized device coords.
in vec2 in_pos;
void main() {
    gl_Position = vec4(in_pos, 0.0, 1.0);
}
