#version 430
in float v_c;
layout(location = 0) out float out_v;
void main() {
    out_v = v_c;
}
