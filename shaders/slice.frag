#version 430
// One view-aligned slice, front to back: read the accumulated transmittance (and colour) of the
// previous slice from u_prev, composite this slice's sample, write the result to the other
// texture of the ping-pong pair.
//
// Defines: COLOR (accumulate premultiplied colour; the accumulator is RGBA = (rgb, T)),
//          SAMPLES (also write (bin, visibility) of this slice's sample for scatter/gather).
// Without COLOR the accumulator is RG = (tau, its Kahan compensation) and T = exp(-tau), as
// in raycast.comp: multiplying a float32 T by exp(-e) slice after slice drifts by up to 3e-8 a
// slice in a uniform medium (4e-4 of the VH after 8192 slices).
#include "common.glsl"

uniform int u_slice;
uniform sampler2D u_prev;
#ifdef COLOR
uniform sampler2D u_colors;
layout(location = 0) out vec4 out_acc;
#else
layout(location = 0) out vec2 out_tau;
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
    precise float tau = prev.r, tau_err = prev.g;
    float T = exp(-tau);
#endif
    float c = 0.0;
    int b = 0;
    if (T > u_min_transmittance) {
        Ray r = make_ray(vec2(p) + 0.5);
        vec3 pos;
        if (classify(r, depth_of_slice(u_slice), b, pos)) {
            float e = optical_depth(b, r.ratio);
            c = T * alpha_of(e);
#ifdef COLOR
            T *= exp(-e);
#else
            precise float y = e - tau_err;
            precise float t = tau + y;
            tau_err = (t - tau) - y;
            tau = t;
#endif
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
    out_tau = vec2(tau, tau_err);
#endif
#ifdef SAMPLES
    out_sample = vec2(float(b), c);
#endif
}
