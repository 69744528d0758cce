#version 430
// One view-aligned slice, front to back: read the accumulation of the previous slice from the
// ping-pong textures, composite this slice's sample with composite() (common.glsl), write the
// result to the other pair.
//
// Attachment 0 is always (tau, its Kahan compensation), T = exp(-tau), as in raycast.comp.
// Defines: COLOR (attachment 1 accumulates premultiplied (rgb, alpha), alpha = sum of c),
//          SAMPLES (attachment 1 receives (bin, visibility) of this slice's sample, for the
//          scatter and gather passes). Never both.
#include "common.glsl"

uniform int u_slice;
layout(binding = UNIT_PREV) uniform sampler2D u_prev;             // (tau, tau_err)
layout(location = 0) out vec2 out_tau;
#ifdef COLOR
layout(binding = UNIT_PREV_COLOR) uniform sampler2D u_prev_color; // (rgb, alpha)
layout(location = 1) out vec4 out_color;
#endif
#ifdef SAMPLES
layout(location = 1) out vec2 out_sample;
#endif

void main() {
    load_uniforms();
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec2 prev = texelFetch(u_prev, p, 0).rg;
    precise float tau = prev.r, tau_err = prev.g;
    float T = exp(-tau);
#ifdef COLOR
    vec4 acc = texelFetch(u_prev_color, p, 0);
#endif
    float c = 0.0;
    int b = 0;
    if (T > c_min_transmittance && in_region(p)) {
        Ray r = make_ray(vec2(p) + 0.5);
        vec3 pos;
        if (classify(r, depth_of_slice(u_slice), b, pos)) {
            vec3 bin_rgb;
            c = composite(sample_depth(b, r.ratio, bin_rgb), tau, tau_err, T);
#ifdef COLOR
#if SHADING
            acc.rgb += c * shade(r, pos) * bin_rgb;
#else
            acc.rgb += c * bin_rgb;
#endif
            acc.a += c;
#endif
        }
    }
    out_tau = vec2(tau, tau_err);
#ifdef COLOR
    out_color = acc;
#endif
#ifdef SAMPLES
    out_sample = vec2(float(b), c);
#endif
}
