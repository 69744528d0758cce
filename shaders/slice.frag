#version 430
// One view-aligned slice, front to back: read the accumulated transmittance (and colour) of the
// previous slice from u_prev, composite this slice's sample, write the result to the other
// texture of the ping-pong pair.
//
// Defines: COLOR (accumulate premultiplied colour; the accumulator is RGBA = (rgb, T)),
//          SAMPLES (also write (bin, visibility) of this slice's sample for scatter/gather).
#include "common.glsl"

uniform int u_slice;
uniform sampler2D u_prev;
#ifdef COLOR
uniform sampler2D u_colors;
layout(location = 0) out vec4 out_acc;
#else
layout(location = 0) out float out_T;
#endif
#ifdef SAMPLES
layout(location = 1) out vec2 out_sample;
#endif

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 prev = texelFetch(u_prev, p, 0);
#ifdef COLOR
    float T = prev.a;
    vec3 rgb = prev.rgb;
#else
    float T = prev.r;
#endif
    float c = 0.0;
    int b = 0;
    if (T > u_min_transmittance) {
        Ray r = make_ray(vec2(p) + 0.5);
        vec3 pos;
        if (classify(r, depth_of_slice(u_slice), b, pos)) {
            float e = optical_depth(b, r.ratio);
            c = T * alpha_of(e);
            T *= exp(-e);
#ifdef COLOR
#if SHADING
            rgb += c * shade(r, pos) * texelFetch(u_colors, ivec2(b, 0), 0).rgb;
#else
            rgb += c * texelFetch(u_colors, ivec2(b, 0), 0).rgb;
#endif
#endif
        }
    }
#ifdef COLOR
    out_acc = vec4(rgb, T);
#else
    out_T = T;
#endif
#ifdef SAMPLES
    out_sample = vec2(float(b), c);
#endif
}
