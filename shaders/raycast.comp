#version 430
// Single-pass view-aligned slicing: one invocation per pixel walks the same slice planes as the
// slice renderer, front to back (identical samples, identical arithmetic).
//
// Defines: BINS (histogram size, compile-time for shared memory), and any of
//   HISTOGRAM  visibility histogram, exact 96-bit fixed point (2^-(48+k) pixel units, k >= 0
//              from an upper bound on any pixel's total), deterministic
//   COLOR      premultiplied colour + alpha per pixel
//   WEIGHTS    per pixel (sum of the finite optical depths e_k, index of the last sample) for
//              the adjoint pass
//   ADJOINT    walk back to front, scatter dL/dtau_k * dtau_k/dA[b_k] into per-workgroup float
//              histograms
//   IMAGE_ADJOINT  with ADJOINT and COLOR: the image's adjoint (render_gradient): each sample's
//              weight is g_a + G_rgb . s_k C[b_k] from the pixel's cotangent (g_cotangent)
//              instead of the bin's w[b], and c_k s_k G_rgb goes into the colour gradient
//   BARE       sample, classify and composite only: write the transmittance and the summed
//              visibility (the benchmark's lower bound for a histogram pass)
//   SHARED_HIST accumulate the histogram per workgroup in shared memory, then flush
//   SHARED_GRAD accumulate the gradient per workgroup in shared memory, one copy per workgroup
//   SKIP       empty-space skipping: leave out the samples (pieces) in bricks flagged 0
//   PREINT     integration="preintegrated": walk the pieces of common.glsl's Walk instead of
//              the slice planes (WEIGHTS then stores the depth where the walk ended)
//   QUADRATIC  with PREINT (integration="quadratic"): the value quadratic along each sub-piece
//              (common.glsl); never with PREINT_TABLE
//   BRICKED    one brick of a bricked pass (vdtf/gl/bricked.py): only the samples (segments) the
//              brick owns, the per-pixel state carried from the brick before through g_carry
//              (u_first: the first brick of the pass starts it), the histogram and gradient
//              added to what the bricks before left
//   PREINT_TABLE  with PREINT and BARE (the transmittance alone): a sub-piece composites as
//              one sample whose optical depth comes from the integral table of the extinction,
//              exactly what the per-bin split sums. (Images and histograms split: a table could
//              give a sub-piece only the mean colour of its bins, docs/benchmarks.md.)
#extension GL_NV_shader_atomic_float : enable
layout(local_size_x = LOCAL_SIZE, local_size_y = LOCAL_SIZE) in;
const uint WG_INVOCATIONS = uint(LOCAL_SIZE * LOCAL_SIZE);
#define RUN 32
// pieces a pre-integrated walk takes per step (llvmpipe, the foot's narrow bells at 64²: 141 ms
// with a sub-piece's pieces all in one step, 111 ms with 4; 2 and 8 are slower than 4)
#define PIECES_PER_STEP 4

#include "common.glsl"

#ifdef HISTOGRAM
layout(std430, binding = BINDING_HIST) buffer Hist { uint g_hist[]; };  // 3 words per bin: lo, mid, hi
#ifdef SHARED_HIST
shared uint s_lo[BINS];
shared uint s_hi[BINS];
#endif
#endif
#ifdef COLOR
layout(std430, binding = BINDING_IMAGE) buffer Image { vec4 g_image[]; };
#endif
#ifdef BARE
layout(std430, binding = BINDING_TRANS) buffer Trans { vec2 g_trans[]; };  // (T, sum of c)
#endif
#if defined(WEIGHTS) || defined(ADJOINT)
layout(std430, binding = BINDING_SUMS) buffer PixelSums { vec2 g_sums[]; };  // (sum e, last k)
layout(binding = UNIT_WEIGHTS) uniform sampler2D u_weights;  // (bins x 1): w[b] (ADJOINT only)
#endif
#ifdef ADJOINT
layout(std430, binding = BINDING_GRAD) buffer Grad { float g_grad[]; };  // per-workgroup copies
layout(binding = UNIT_DTAU) uniform sampler2D u_dtau;  // (bins x 1): 1 / (1 - min(A, clamp))
#ifdef SHARED_GRAD
shared float s_grad[BINS];
#endif
#ifdef IMAGE_ADJOINT
layout(std430, binding = BINDING_COTANGENT) buffer Cotangent { vec4 g_cotangent[]; };  // (G_rgb, g_a)
layout(std430, binding = BINDING_GCOL) buffer GradColor { float g_gcol[]; };  // 3 a bin, copies
#ifdef SHARED_GRAD
shared float s_gcol[3 * BINS];
#endif
#endif
#endif
#ifdef BRICKED
// per pixel: (tau, tau_err, T, alpha) and (rgb, -) of a forward pass; (tau_front, R, -, -) of
// the adjoint
layout(std430, binding = BINDING_CARRY) buffer Carry { vec4 g_carry[]; };
uniform int u_first;
#endif
#if defined(WEIGHTS) || defined(ADJOINT)
// optical depths at least this large are opaque samples (A = 1: the table holds 3e38), kept out
// of the per-pixel sum so that it stays exact enough to subtract from
const float OPAQUE_DEPTH = 1e30;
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

void hist_add(int b, float c) {
    float x = c * c_fixed_scale;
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

#ifdef PREINT_TABLE
// x = v' N runs through bins floor(x): the integral of the extinction from 0 to x as a (high,
// low) float pair: I(b) = sum of the bins below b, tabulated in float64 and split in two
// float32 (compute_pass.integral_tables), plus the part of bin b below x. Differences of
// nearby x then keep their digits.
layout(binding = UNIT_INTEGRAL_HI) uniform sampler2D u_integral_hi;
layout(binding = UNIT_INTEGRAL_LO) uniform sampler2D u_integral_lo;

void integral_at(float x, out float hi, out float lo) {
    int b = min(int(floor(x)), c_bins - 1);
    float f = x - float(b);
    hi = texelFetch(u_integral_hi, ivec2(b, 0), 0).r;
    lo = texelFetch(u_integral_lo, ivec2(b, 0), 0).r + f * texelFetch(u_ext, ivec2(b, 0), 0).r;
}
#endif

void main() {
    load_uniforms();
    uint lid = gl_LocalInvocationIndex;
#if defined(HISTOGRAM) && defined(SHARED_HIST)
    for (uint b = lid; b < uint(BINS); b += WG_INVOCATIONS) { s_lo[b] = 0u; s_hi[b] = 0u; }
#endif
#ifdef SHARED_GRAD
    for (uint b = lid; b < uint(BINS); b += WG_INVOCATIONS) s_grad[b] = 0.0;
#ifdef IMAGE_ADJOINT
    for (uint b = lid; b < uint(3 * BINS); b += WG_INVOCATIONS) s_gcol[b] = 0.0;
#endif
#endif
#if (defined(HISTOGRAM) && defined(SHARED_HIST)) || defined(SHARED_GRAD)
    barrier();
#endif
    // the dispatch covers the region's box only (the whole image without a region)
    ivec2 px = ivec2(gl_GlobalInvocationID.xy) + u_region_box.xy;
    bool in_image = px.x < u_size.x && px.y < u_size.y && in_region(px);
    int pix = px.y * u_size.x + px.x;
    float T = 1.0;  // exp(-tau), tau summed compensated by composite() (common.glsl)
    precise float tau = 0.0, tau_err = 0.0;
    float alpha = 0.0;
#ifdef COLOR
    vec3 rgb = vec3(0.0);
#endif
#ifdef WEIGHTS
    float tau_sum = 0.0;
    int k_last = -1;
    float z_last = 0.0;  // PREINT: where the forward walk ended (the end of a segment)
#endif
#ifdef HISTOGRAM
    int run_bin = -1, run_len = 0;
    float run_c = 0.0;
#endif
#ifdef BRICKED
    bool go = false;  // whether this invocation reads and writes the pixel's state
#endif
    if (in_image) {
        Ray r = make_ray(vec2(px) + 0.5);
        ivec2 kr = slice_range(r);
#ifdef BRICKED
        vec2 zb = brick_depths(r);
        bool touches = zb.y >= zb.x;
        if (touches) brick_interior(r);
        go = touches || u_first != 0;
        if (go && u_first == 0) {
#ifndef ADJOINT
            vec4 s0 = g_carry[2 * pix];
            tau = s0.x;
            tau_err = s0.y;
            T = s0.z;
            alpha = s0.w;
#ifdef COLOR
            rgb = g_carry[2 * pix + 1].rgb;
#endif
#ifdef WEIGHTS
            tau_sum = g_sums[pix].x;
#ifdef PREINT
            z_last = g_sums[pix].y;
#else
            k_last = int(g_sums[pix].y);
#endif
#endif
            // a ray that ended in a brick before takes no more samples
            if (T <= c_min_transmittance) touches = false;
#endif
        }
#if defined(WEIGHTS) && defined(PREINT)
        if (u_first != 0) {
            vec2 zr0 = walk_range(r);
            z_last = zr0.y > zr0.x ? zr0.y : zr0.x;
        }
#endif
        kr = touches ? brick_slices(zb, kr) : ivec2(0, -1);
        if (!touches) zb = vec2(1.0, -1.0);
#endif
#ifdef ADJOINT
        // Back to front, so that nothing cancels (docs/design.md §4 rewritten): with R the weighted
        // visibility of the samples behind k as if they started at T = 1,
        //   R_k = w_k a_k + (1 - a_k) R_{k+1},   dL/dtau_k = T_{k+1} (w_k - R_{k+1}),
        // which equals w_k T_{k+1} - (L - P_k) without subtracting two nearly equal sums (that
        // left float32 noise as large as the result where T_{k+1} is tiny, i.e. opacities near
        // 1). T_{k+1} = exp(-sum of e in front of k) exp(-e_k), from the forward pass's total.
        vec2 fwd = g_sums[pix];
        float tau_front = fwd.x;
        float R = 0.0;
#ifdef IMAGE_ADJOINT
        vec4 cot = g_cotangent[pix];
#endif
#ifdef BRICKED
        if (go && u_first == 0) {
            vec2 s0 = g_carry[2 * pix].xy;
            tau_front = s0.x;
            R = s0.y;
        }
#endif
#ifdef PREINT
        // back from the end of the forward pass's last segment (its sum counts all of it)
        vec2 zr = walk_range(r);
        float zstart = fwd.y;
#ifdef BRICKED
        zstart = min(zstart, zb.y);
        zr.x = max(zr.x, zb.x);
#endif
        Walk w = walk_begin(r, zstart, zr.x);
        bool have = false;  // as in the forward walk: up to PIECES_PER_STEP pieces a step
        while (zstart > zr.x && (have || next_subpiece(r, w, false))) {
          have = true;
          for (int p = 0; p < PIECES_PER_STEP && have; ++p) {
            int b;
            float ratio;
            vec3 pos;
            have = !walk_piece(r, w, b, ratio, pos);
#else
#ifdef SKIP
        kr = visible_slice_range(r, kr);  // as the forward pass clipped it
#endif
        for (int k = min(int(fwd.y), kr.y); k >= kr.x; --k) {
            int b;
            vec3 pos;
            // a sample outside the box is left out by an if, not a continue (see the forward loop)
            if (classify(r, depth_of_slice(k), b, pos)) {
            float ratio = r.ratio;
#endif
#ifdef IMAGE_ADJOINT
            vec3 bin_rgb;
            float e = sample_depth(b, ratio, bin_rgb);
#else
            float e = optical_depth(b, ratio);
#endif
            if (e < OPAQUE_DEPTH) tau_front -= e;
            float t_front = exp(-max(tau_front, 0.0));
            float t_next = t_front * exp(-e);
#ifdef IMAGE_ADJOINT
#if SHADING
            float sk = shade(r, pos);
#else
            float sk = 1.0;
#endif
            float wk = cot.a + sk * dot(cot.rgb, bin_rgb);
            vec3 gc = (t_front * alpha_of(e) * sk) * cot.rgb;
#ifdef SHARED_GRAD
            if (gc != vec3(0.0)) {
                atomicAdd(s_gcol[3 * b], gc.r);
                atomicAdd(s_gcol[3 * b + 1], gc.g);
                atomicAdd(s_gcol[3 * b + 2], gc.b);
            }
#else
            if (gc != vec3(0.0)) {
                atomicAdd(g_gcol[3 * b], gc.r);
                atomicAdd(g_gcol[3 * b + 1], gc.g);
                atomicAdd(g_gcol[3 * b + 2], gc.b);
            }
#endif
#else
            float wk = texelFetch(u_weights, ivec2(b, 0), 0).r;
#endif
            float g_tau = t_next * (wk - R);
            float a = alpha_of(e);
            R = wk * a + (1.0 - a) * R;
            float g = g_tau * ratio * texelFetch(u_dtau, ivec2(b, 0), 0).r;
#ifdef SHARED_GRAD
            if (g != 0.0) atomicAdd(s_grad[b], g);
#else
            if (g != 0.0) atomicAdd(g_grad[b], g);
#endif
#ifndef PREINT
            }
#endif
        }
#ifdef PREINT
        }
#endif
#elif defined(PREINT_TABLE)
        // the transmittance alone: one composite per sub-piece (see the defines above)
        vec2 zr = walk_range(r);
#ifdef BRICKED
        zr = vec2(max(zr.x, zb.x), min(zr.y, zb.y));
#endif
        Walk w = walk_begin(r, zr.x, zr.y);
        while (zr.y > zr.x && next_subpiece(r, w, false)) {
            float e;
            if (w.level) {
                e = optical_depth(w.bin, w.len);
            } else {
                float h0, l0, h1, l1;
                integral_at(w.xa, h0, l0);
                integral_at(w.xb, h1, l1);
                float d = (h1 - h0) + (l1 - l0);  // same sign as xb - xa
                e = w.len * (d / (w.xb - w.xa));
            }
            alpha += composite(e, tau, tau_err, T);
            if (T <= c_min_transmittance) break;
        }
#else
#ifdef PREINT
        vec2 zr = walk_range(r);
#ifdef BRICKED
        zr = vec2(max(zr.x, zb.x), min(zr.y, zb.y));
        bool stopped = false;
#endif
        Walk w = walk_begin(r, zr.x, zr.y);
        bool walking = zr.y > zr.x;
        bool have = false;  // whether the current sub-piece has pieces left
        // each step takes up to PIECES_PER_STEP pieces (one per bin a sub-piece crosses), and a
        // new sub-piece (one interpolation) only where the last one is done: the interpolation
        // is not repeated, masked, for every piece, and an invocation whose sub-piece crosses
        // many bins does not hold the others of its SIMD vector for all of them at once
        while (walking && (have || next_subpiece(r, w, false))) {
          have = true;
          for (int p = 0; p < PIECES_PER_STEP; ++p) {
            int b;
            float ratio;
            vec3 pos;
            bool last = walk_piece(r, w, b, ratio, pos);
#else
#ifdef SKIP
        kr = visible_slice_range(r, kr);
#endif
        for (int k = kr.x; k <= kr.y; ++k) {
            int b;
            vec3 pos;
            // a sample outside the box (or NaN) is left out by an if around the rest of the
            // step, not by a continue: llvmpipe keeps a continue mask for a loop that has one,
            // and the step took 0.86-0.97x the time without it (docs/benchmarks.md)
            if (classify(r, depth_of_slice(k), b, pos)) {
            float ratio = r.ratio;
#endif
            vec3 bin_rgb;
            float e = sample_depth(b, ratio, bin_rgb);
            float c = composite(e, tau, tau_err, T);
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
            rgb += c * shade(r, pos) * bin_rgb;
#else
            rgb += c * bin_rgb;
#endif
#endif
#ifdef WEIGHTS
            if (e < OPAQUE_DEPTH) tau_sum += e;
#ifndef PREINT
            k_last = k;
#endif
#endif
            // exact: nothing behind an opaque sample contributes; image-only passes may stop
            // once the transmittance is below u_min_transmittance (their alpha then misses
            // at most that much per pixel)
            if (T <= c_min_transmittance) {
#if defined(PREINT) && defined(WEIGHTS)
                // the adjoint walks back from the end of this segment: count all of it
                int b2;
                float ratio2;
                vec3 pos2;
                while (walk_next(r, w, true, b2, ratio2, pos2)) {
                    float e2 = optical_depth(b2, ratio2);
                    if (e2 < OPAQUE_DEPTH) tau_sum += e2;
                }
#endif
#ifdef PREINT
                walking = false;
#ifdef BRICKED
                stopped = true;
#endif
#endif
                break;
            }
#ifdef PREINT
            if (last) {
                have = false;
                break;
            }
          }
#else
            }
#endif
        }
#if defined(PREINT) && defined(WEIGHTS)
#ifdef BRICKED
        if (stopped) z_last = w.z;  // else the end of the ray's range, set above
#else
        z_last = zr.y > zr.x ? w.z : zr.x;
#endif
#endif
#endif
#ifdef HISTOGRAM
        if (run_bin >= 0) hist_add(run_bin, run_c);
#endif
#ifdef BRICKED
      if (go) {
#ifdef ADJOINT
        g_carry[2 * pix] = vec4(tau_front, R, 0.0, 0.0);
#else
        g_carry[2 * pix] = vec4(tau, tau_err, T, alpha);
#ifdef COLOR
        g_carry[2 * pix + 1] = vec4(rgb, 0.0);
#endif
#endif
#endif
#if defined(COLOR) && !defined(ADJOINT)
        g_image[pix] = vec4(rgb, alpha);
#endif
#ifdef BARE
        g_trans[pix] = vec2(T, alpha);
#endif
#ifdef WEIGHTS
#ifdef PREINT
        g_sums[pix] = vec2(tau_sum, z_last);
#else
        g_sums[pix] = vec2(tau_sum, float(k_last));
#endif
#endif
#ifdef BRICKED
      }
#endif
    }
#if (defined(HISTOGRAM) && defined(SHARED_HIST)) || defined(SHARED_GRAD)
    barrier();
#endif
#if defined(HISTOGRAM) && defined(SHARED_HIST)
    for (uint b = lid; b < uint(BINS); b += WG_INVOCATIONS) {
        if (s_lo[b] != 0u || s_hi[b] != 0u) global_add(int(b), s_lo[b], s_hi[b]);
    }
#endif
#ifdef SHARED_GRAD
    uint wg = gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x;
#ifdef BRICKED
    // the bricks of one pass add into the same copies (u_first: the pass's first cleared them)
    for (uint b = lid; b < uint(BINS); b += WG_INVOCATIONS) g_grad[wg * uint(BINS) + b] += s_grad[b];
#ifdef IMAGE_ADJOINT
    for (uint b = lid; b < uint(3 * BINS); b += WG_INVOCATIONS)
        g_gcol[wg * uint(3 * BINS) + b] += s_gcol[b];
#endif
#else
    for (uint b = lid; b < uint(BINS); b += WG_INVOCATIONS) g_grad[wg * uint(BINS) + b] = s_grad[b];
#ifdef IMAGE_ADJOINT
    for (uint b = lid; b < uint(3 * BINS); b += WG_INVOCATIONS)
        g_gcol[wg * uint(3 * BINS) + b] = s_gcol[b];
#endif
#endif
#endif
}
