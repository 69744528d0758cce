#version 430
// Single-pass view-aligned slicing: one invocation per pixel walks the same slice planes as the
// slice renderer, front to back (identical samples, identical arithmetic).
//
// Defines: BINS (histogram size, compile-time for shared memory), and any of
//   HISTOGRAM  visibility histogram, exact 96-bit fixed point (2^-(48+k) pixel units, k >= 0
//              from an upper bound on any pixel's total), deterministic
//   COLOR      premultiplied colour + alpha per pixel
//   WEIGHTS    per pixel (sum_k I[b_k] c_k, sum_k c_k) for the adjoint pass
//   ADJOINT    scatter dL/dtau_k * dtau_k/dA[b_k] into per-workgroup float histograms
//   BARE       composite only, write the transmittance (the benchmark's lower bound)
//   SHARED_HIST accumulate the histogram per workgroup in shared memory, then flush
//   SHARED_GRAD accumulate the gradient per workgroup in shared memory, one copy per workgroup
#extension GL_NV_shader_atomic_float : enable
layout(local_size_x = 8, local_size_y = 8) in;
#define RUN 32

#include "common.glsl"

#ifdef HISTOGRAM
layout(std430, binding = 0) buffer Hist { uint g_hist[]; };  // 3 words per bin: lo, mid, hi
#ifdef SHARED_HIST
shared uint s_lo[BINS];
shared uint s_hi[BINS];
#endif
#endif
#ifdef COLOR
layout(std430, binding = 1) buffer Image { vec4 g_image[]; };
uniform sampler2D u_colors;   // (bins x 1) RGBA32F colour table
#endif
#ifdef BARE
layout(std430, binding = 1) buffer Trans { float g_trans[]; };
#endif
#if defined(WEIGHTS) || defined(ADJOINT)
layout(std430, binding = 2) buffer PixelSums { vec2 g_sums[]; };  // (sum I c, sum c)
uniform sampler2D u_weights;  // (bins x 1): I[b] (WEIGHTS) or w[b] (ADJOINT)
#endif
#ifdef ADJOINT
layout(std430, binding = 3) buffer Grad { float g_grad[]; };  // per-workgroup copies
uniform sampler2D u_dtau;     // (bins x 1): 1 / (1 - min(A, clamp))
uniform float u_ibar;         // normalized: mean importance; raw: 0
uniform float u_inv_total;    // normalized: 1 / S; raw: 1
#ifdef SHARED_GRAD
shared float s_grad[BINS];
#endif
#endif

#ifdef HISTOGRAM
void global_add(int b, uint lo, uint hi) {
    uint old = atomicAdd(g_hist[3 * b], lo);
    uint mid = hi + ((old + lo < old) ? 1u : 0u);
    if (mid != 0u) {
        uint oldm = atomicAdd(g_hist[3 * b + 1], mid);
        if (oldm + mid < oldm) atomicAdd(g_hist[3 * b + 2], 1u);
    }
}

uniform float u_fixed_scale;  // 2^(48 + k): k > 0 for faint volumes (see _fixed_shift)

void hist_add(int b, float c) {
    float x = c * u_fixed_scale;
    float xh = floor(x * (1.0 / 4294967296.0));
    uint hi = uint(xh);
    uint lo = uint(x - xh * 4294967296.0 + 0.5);
#ifdef SHARED_HIST
    uint old = atomicAdd(s_lo[b], lo);
    if (old + lo < old) hi += 1u;
    if (hi != 0u) atomicAdd(s_hi[b], hi);
#else
    global_add(b, lo, hi);
#endif
}
#endif

void main() {
    uint lid = gl_LocalInvocationIndex;
#if defined(HISTOGRAM) && defined(SHARED_HIST)
    for (uint b = lid; b < uint(BINS); b += 64u) { s_lo[b] = 0u; s_hi[b] = 0u; }
#endif
#ifdef SHARED_GRAD
    for (uint b = lid; b < uint(BINS); b += 64u) s_grad[b] = 0.0;
#endif
#if (defined(HISTOGRAM) && defined(SHARED_HIST)) || defined(SHARED_GRAD)
    barrier();
#endif
    ivec2 px = ivec2(gl_GlobalInvocationID.xy);
    bool in_image = px.x < u_size.x && px.y < u_size.y;
    int pix = px.y * u_size.x + px.x;
    float T = 1.0;
    float alpha = 0.0;
#ifdef COLOR
    vec3 rgb = vec3(0.0);
#endif
#ifdef WEIGHTS
    float lw = 0.0;
#endif
#ifdef ADJOINT
    float big_l = 0.0, partial = 0.0;
    if (in_image) {
        vec2 s = g_sums[pix];
        big_l = (s.x - u_ibar * s.y) * u_inv_total;
    }
#endif
#ifdef HISTOGRAM
    int run_bin = -1, run_len = 0;
    float run_c = 0.0;
#endif
    if (in_image) {
        Ray r = make_ray(vec2(px) + 0.5);
        ivec2 kr = slice_range(r);
        for (int k = kr.x; k <= kr.y; ++k) {
            int b;
            vec3 pos;
            if (!classify(r, depth_of_slice(k), b, pos)) continue;
            float e = optical_depth(b, r.ratio);
            float c = T * alpha_of(e);
#ifdef ADJOINT
            float wk = texelFetch(u_weights, ivec2(b, 0), 0).r;
            partial += wk * c;
#endif
            T *= exp(-e);
            alpha += c;
#ifdef HISTOGRAM
            // consecutive samples of one bin are summed in a register first (at most RUN
            // of them, so the float32 run sum stays exact to ~1e-6), then added once
            if (c > 0.0) {
                if (b != run_bin || run_len == RUN) {
                    if (run_bin >= 0) hist_add(run_bin, run_c);
                    run_bin = b;
                    run_c = c;
                    run_len = 1;
                } else {
                    run_c += c;
                    run_len += 1;
                }
            }
#endif
#ifdef COLOR
#if SHADING
            rgb += c * shade(r, pos) * texelFetch(u_colors, ivec2(b, 0), 0).rgb;
#else
            rgb += c * texelFetch(u_colors, ivec2(b, 0), 0).rgb;
#endif
#endif
#ifdef WEIGHTS
            lw += texelFetch(u_weights, ivec2(b, 0), 0).r * c;
#endif
#ifdef ADJOINT
            float g_tau = wk * T - (big_l - partial);
            float g = g_tau * r.ratio * texelFetch(u_dtau, ivec2(b, 0), 0).r;
#ifdef SHARED_GRAD
            if (g != 0.0) atomicAdd(s_grad[b], g);
#else
            if (g != 0.0) atomicAdd(g_grad[b], g);
#endif
#endif
            if (T == 0.0) break;   // exact: nothing behind an opaque sample contributes
        }
#ifdef HISTOGRAM
        if (run_bin >= 0) hist_add(run_bin, run_c);
#endif
#ifdef COLOR
        g_image[pix] = vec4(rgb, alpha);
#endif
#ifdef BARE
        g_trans[pix] = T;
#endif
#ifdef WEIGHTS
        g_sums[pix] = vec2(lw, alpha);
#endif
    }
#if (defined(HISTOGRAM) && defined(SHARED_HIST)) || defined(SHARED_GRAD)
    barrier();
#endif
#if defined(HISTOGRAM) && defined(SHARED_HIST)
    for (uint b = lid; b < uint(BINS); b += 64u) {
        if (s_lo[b] != 0u || s_hi[b] != 0u) global_add(int(b), s_lo[b], s_hi[b]);
    }
#endif
#ifdef SHARED_GRAD
    uint wg = gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x;
    for (uint b = lid; b < uint(BINS); b += 64u) g_grad[wg * uint(BINS) + b] = s_grad[b];
#endif
}
