// Shared sampling, classification and compositing code (docs/design.md §2).
// Every pass that samples the volume includes this file, so the image, the visibility
// histogram and the adjoint pass all measure exactly the same samples.
//
// Defines (injected by the loader):
//   DATA_KIND      0 float data (sampler3D R32F), 1 unsigned ints (usampler3D), 2 signed ints
//   INTERP_LINEAR  1 trilinear interpolation in the shader from texelFetch, 0 nearest
//   HAS_NONFINITE  replace +-inf voxels by the ends of the value range before interpolating
//   SHADING        headlight shading of the colour from a gradient texture (image passes only)
//   HW_FILTER      trilinear filtering by the texture unit (image passes only)
//   FILTER_PAIRS   with HW_FILTER: the filtered copy holds z pairs in a 2-D array texture
//   REGION_MASK    a pixel mask (R8UI) restricts the pixels inside u_region_box further
//   TF2D           2D transfer function: bins are b * Ng + c over value x gradient magnitude
//   CELL_LAYOUT    0 one value a texel; 1 a cell face's four corners (fetch4); 2 all eight
//                  corners of a uint8 cell (unpack_face); 3 one value a texel of a 2D array
//                  texture, a layer a z slice (gather4: a face's four corners a fetch); 4 the
//                  same with a voxel and its z neighbour a texel (gather_pair: all eight
//                  corners of a cell a fetch)
//   PAIR_BITS      CELL_LAYOUT 4: the bits of a voxel in a pair texel (8 or 16)
// and, for every program, the table of vdtf/gl/bindings.py: UNIT_* (texture units),
// BINDING_* (storage buffers), LOCAL_SIZE (compute workgroup edge), AMBIENT and DIFFUSE.

#if CELL_LAYOUT == 4
// pairs are unsigned texels whatever the data's sign (pair_lo/pair_hi sign-extend)
layout(binding = UNIT_VOLUME) uniform usampler2DArray u_volume;
#elif CELL_LAYOUT == 3
#if DATA_KIND == 1
layout(binding = UNIT_VOLUME) uniform usampler2DArray u_volume;
#elif DATA_KIND == 2
layout(binding = UNIT_VOLUME) uniform isampler2DArray u_volume;
#else
layout(binding = UNIT_VOLUME) uniform sampler2DArray u_volume;
#endif
#elif DATA_KIND == 1
layout(binding = UNIT_VOLUME) uniform usampler3D u_volume;
#elif DATA_KIND == 2
layout(binding = UNIT_VOLUME) uniform isampler3D u_volume;
#else
layout(binding = UNIT_VOLUME) uniform sampler3D u_volume;
#endif

uniform ivec2 u_size;        // image width, height in pixels
uniform ivec3 u_dims;        // nx, ny, nz
uniform vec3 u_p0;           // voxel coordinates where the view axis meets the first plane
                             // (depth d0): depths below are measured from there, so a far
                             // eye costs no float32 digits
uniform vec3 u_fwd;          // view direction (world, unit)
uniform vec3 u_right_h;      // right (world) times the half width: tan(fov/2)*aspect or height*aspect/2
uniform vec3 u_up_h;         // up (world) times the half height: tan(fov/2) or height/2
uniform vec3 u_inv_spacing;  // 1 / voxel spacing (x, y, z)
uniform int u_perspective;   // 1 perspective, 0 orthographic
uniform float u_d0;          // depth of the front of the sampled range
uniform float u_ds;          // slice spacing
uniform float u_ds_over_u;   // slice spacing / opacity unit
uniform int u_slices;
uniform vec2 u_range;        // (lo, hi) of the value normalization
uniform float u_span;        // hi - lo
uniform int u_bins;
uniform float u_min_transmittance;  // 0: exact; image passes may stop a ray below this
layout(binding = UNIT_EXT) uniform sampler2D u_ext;  // (bins x 1) R32F: -ln(1 - A[b])
uniform ivec4 u_region_box;  // pixels that count: GL columns x..z-1, GL rows (bottom first) y..w-1

// What the per-sample code reads of the uniforms: copies made once, by load_uniforms() (the
// first statement of every main() that includes this file). llvmpipe reads a uniform inside a
// branch or loop of a compute shader as a gather, one bounds-checked load per invocation, at
// every read (invocation 0 may be inactive there), and at the top of main() as one load: the
// copies took 8-16 % off a render (docs/benchmarks.md). Each copy adds u_zero, a uniform never
// set and so 0 (GL initializes uniforms to zero), which keeps the compiler from folding the copy
// back into reads of the uniform.
uniform int u_zero;
ivec3 c_dims;
float c_ds, c_ds_over_u, c_span, c_min_transmittance;
int c_slices, c_bins;
vec2 c_range;
vec2 c_inv_dims;  // 1 / (nx, ny): gather4 and gather_pair's texture coordinates
#ifdef HISTOGRAM
uniform float u_fixed_scale;  // 2^(48 + k): k > 0 for faint volumes (compute_pass.fixed_shift)
float c_fixed_scale;
#endif
#if REGION_MASK
layout(binding = UNIT_REGION) uniform usampler2D u_region;  // (W x H) R8UI, GL rows: 0 = left out
#endif

#ifdef SKIP
// Empty-space skipping (vdtf/gl/bricks.py): one flag per brick of BRICK^3 voxel coordinates, 0
// where every value the brick can hold has an opacity below skip_threshold.
layout(binding = UNIT_BRICKS) uniform usampler3D u_bricks;
uniform ivec3 u_brick_dims;
ivec3 c_brick_dims;

ivec3 brick_of(vec3 c) {
    return clamp(ivec3(floor(c * (1.0 / float(BRICK)))), ivec3(0), c_brick_dims - 1);
}

bool brick_visible(ivec3 b) {
    return texelFetch(u_bricks, b, 0).r != 0u;
}
#endif

#ifdef BRICKED
// Bricked passes (vdtf/gl/bricked.py): the volume goes up brick by brick, and each dispatch
// takes only the samples (or pre-integration segments) of the brick it holds. Positions stay in
// the whole volume's voxel coordinates (the ray, the box test, the slice planes and the walk's
// boundaries are computed exactly as without bricks); only the fetches subtract the texture's
// offset, an integer, which float32 subtracts exactly below 2^24, so the interpolation weights,
// and hence the values, are those of the whole volume's texture.
uniform ivec3 u_tex_offset;  // voxel index (x, y, z) of the brick texture's texel 0
uniform ivec3 u_tex_dims;    // its size (x, y, z)
uniform ivec3 u_own_lo;      // the owner keys (owner_key()) this brick owns: [lo, hi) per axis
uniform ivec3 u_own_hi;
ivec3 c_tex_dims, c_own_lo, c_own_hi;
vec3 c_tex_offset;
#define TEX_DIMS c_tex_dims
#define LOCAL(c) ((c) - c_tex_offset)
#else
#define TEX_DIMS c_dims
#define LOCAL(c) (c)
#endif

// Whether pixel p (GL coordinates, row 0 at the bottom) belongs to the region being measured
// (the whole image unless visibility_histogram(..., region=...) was given).
bool in_region(ivec2 p) {
    if (any(lessThan(p, u_region_box.xy)) || any(greaterThanEqual(p, u_region_box.zw)))
        return false;
#if REGION_MASK
    return texelFetch(u_region, p, 0).r != 0u;
#else
    return true;
#endif
}

struct Ray {
    vec3 dir;     // unit direction (world)
    vec3 a;       // voxel coordinates at depth d0 (z = 0 below)
    vec3 g;       // voxel coordinates per unit depth
    float ratio;  // step along the ray / opacity unit = ds / (u cos theta)
    float zlo;    // conservative depth interval inside the box
    float zhi;
};

Ray make_ray(vec2 pixel_centre) {
    // pixel_centre: (col + 0.5, row_from_bottom + 0.5)
    vec2 ndc = 2.0 * pixel_centre / vec2(u_size) - 1.0;
    Ray r;
    if (u_perspective == 1) {
        // d = f + x*right_h + y*up_h has d.f = 1, so it is already the step per unit depth;
        // the ray's length per unit depth is |d| = 1/cos(theta).
        vec3 d = u_fwd + ndc.x * u_right_h + ndc.y * u_up_h;
        r.dir = normalize(d);
        r.a = u_p0 + u_d0 * (ndc.x * u_right_h + ndc.y * u_up_h) * u_inv_spacing;
        r.g = d * u_inv_spacing;
        r.ratio = c_ds_over_u * length(d);
    } else {
        r.dir = u_fwd;
        r.a = u_p0 + (ndc.x * u_right_h + ndc.y * u_up_h) * u_inv_spacing;
        r.g = u_fwd * u_inv_spacing;
        r.ratio = c_ds_over_u;
    }
    vec3 nmax = vec3(c_dims - 1);
    float lo = -3.0e38, hi = 3.0e38;
    for (int i = 0; i < 3; ++i) {
        if (abs(r.g[i]) > 1e-30) {
            float t0 = (0.0 - r.a[i]) / r.g[i];
            float t1 = (nmax[i] - r.a[i]) / r.g[i];
            lo = max(lo, min(t0, t1));
            hi = min(hi, max(t0, t1));
        } else if (r.a[i] < 0.0 || r.a[i] > nmax[i]) {
            lo = 3.0e38;
            hi = -3.0e38;
        }
    }
    r.zlo = lo;
    r.zhi = hi;
    return r;
}

// The slice indices [k0, k1] whose planes can hold samples of this ray (conservative: the
// exact inside test in classify() decides).
ivec2 slice_range(Ray r) {
    if (r.zhi < r.zlo) return ivec2(0, -1);
    float f0 = r.zlo / c_ds - 0.5;
    float f1 = r.zhi / c_ds - 0.5;
    int k0 = int(max(floor(f0) - 1.0, 0.0));
    int k1 = int(min(ceil(f1) + 1.0, float(c_slices - 1)));
    return ivec2(k0, k1);
}

// Depth of plane k, measured from the first plane (d0).
float depth_of_slice(int k) {
    return (float(k) + 0.5) * c_ds;
}

#ifdef SKIP
// The first slice index from k towards kend (step +1 or -1) whose sample lies in a visible
// brick, kend + step when there is none. A sample in a skipped brick is passed over, and so are
// the next ones certainly in the same brick (1e-3 voxel inside the face where the ray leaves
// it); a flag is fetched once per brick crossed.
int first_visible_slice(Ray r, int k, int kend, int step) {
    float margin = 1e-3 / max(max(abs(r.g.x), abs(r.g.y)), max(abs(r.g.z), 1e-30));
    for (; step * (kend - k) >= 0; k += step) {
        ivec3 bk = brick_of(r.a + r.g * depth_of_slice(k));
        if (brick_visible(bk)) return k;
        float zx = step > 0 ? 3.0e38 : -3.0e38;  // depth where the ray leaves the brick
        for (int i = 0; i < 3; ++i) {
            float g = r.g[i] * float(step);
            if (abs(g) <= 1e-30) continue;
            float face = float(BRICK * (g > 0.0 ? bk[i] + 1 : bk[i]));
            float z = (face - r.a[i]) / r.g[i];
            zx = step > 0 ? min(zx, z) : max(zx, z);
        }
        if (step > 0)
            k = max(k, int(min(ceil((zx - margin) / c_ds - 0.5) - 1.0, float(kend))));
        else
            k = min(k, int(max(floor((zx + margin) / c_ds - 0.5) + 1.0, float(kend))));
    }
    return k;
}

// Empty-space skipping of the sampled passes: the slices [k0, k1] of a ray shrink to those from
// its first to its last sample in a visible brick. Every sample left out lies in a skipped brick
// (the bound of vdtf/gl/bricks.py holds); the empty space between visible bricks is sampled.
ivec2 visible_slice_range(Ray r, ivec2 kr) {
    if (kr.y < kr.x) return kr;
    int k0 = first_visible_slice(r, kr.x, kr.y, 1);
    if (k0 > kr.y) return ivec2(0, -1);
    return ivec2(k0, first_visible_slice(r, kr.y, k0, -1));
}
#endif

// A voxel's value relative to the low end of the range, v - lo: interpolating these instead
// of the raw values keeps float32 precise for data far from zero (e.g. 1e5 + small changes).
#if CELL_LAYOUT == 1 || CELL_LAYOUT == 2
// CELL_LAYOUT (vdtf/gl/textures.py): texel (i, j, k) holds the four corners of the face z = k of
// the cell at (i, j, k), v(i, j, k), v(i+1, j, k), v(i, j+1, k), v(i+1, j+1, k) (neighbours past
// the edge repeat the edge), so a trilinear interpolation takes two fetches instead of eight.
vec4 fetch4(ivec3 i) {
    vec4 v = vec4(texelFetch(u_volume, i, 0));
#if HAS_NONFINITE
    v = mix(v, mix(vec4(c_range.x), vec4(c_range.y), greaterThan(v, vec4(0.0))), isinf(v));
#endif
    return v - c_range.x;
}

float fetch(ivec3 i) {
#if CELL_LAYOUT == 2
    return float(texelFetch(u_volume, i, 0).r & 255u) - c_range.x;
#else
    return fetch4(i).x;
#endif
}

#if CELL_LAYOUT == 2
// CELL_LAYOUT 2: uint8 data, all eight corners of the cell in one RG32UI texel (byte c of word
// w: corner c of fetch4's order on the face z = k + w)
vec4 unpack_face(uint t) {
    return vec4(uvec4(t, t >> 8u, t >> 16u, t >> 24u) & 255u) - c_range.x;
}
#endif
#elif CELL_LAYOUT == 4
// CELL_LAYOUT 4 (vdtf.gl.textures.z_pairs): texel (i, j, k) holds the bits of v(i, j, k) in its
// low PAIR_BITS and those of v(i, j, k + 1) in the next PAIR_BITS; signed data (DATA_KIND 2)
// as two's complement, sign-extended here. Integers below 2^24: float() is exact.
#if DATA_KIND == 2
vec4 pair_lo(uvec4 t) {
    return vec4(ivec4(t << uint(32 - PAIR_BITS)) >> (32 - PAIR_BITS));
}

vec4 pair_hi(uvec4 t) {
    return vec4(ivec4(t << uint(32 - 2 * PAIR_BITS)) >> (32 - PAIR_BITS));
}
#else
const uint PAIR_MASK = (1u << uint(PAIR_BITS)) - 1u;

vec4 pair_lo(uvec4 t) {
    return vec4(t & PAIR_MASK);
}

vec4 pair_hi(uvec4 t) {
    return vec4((t >> uint(PAIR_BITS)) & PAIR_MASK);
}
#endif

float fetch(ivec3 i) {
    return pair_lo(uvec4(texelFetch(u_volume, i, 0).r)).x - c_range.x;
}

// The eight corners of the cell at (i, j, k), the faces z = k (q0) and z = k + 1 (q1) in
// fetch4's order, by one textureGather of layer k (the footprint as in gather4 below).
void gather_pair(ivec3 i, out vec4 q0, out vec4 q1) {
    vec2 uv = (vec2(i.xy) + 1.0) * c_inv_dims;
    uvec4 t = textureGather(u_volume, vec3(uv, float(i.z)), 0).wzxy;
    q0 = pair_lo(t) - c_range.x;
    q1 = pair_hi(t) - c_range.x;
}
#else
float fetch(ivec3 i) {
    float v = float(texelFetch(u_volume, i, 0).r);
#if HAS_NONFINITE
    if (isinf(v)) v = v > 0.0 ? c_range.y : c_range.x;
#endif
    return v - c_range.x;
}
#if CELL_LAYOUT == 3
// The corners of the face z = k of the cell at (i, j, k) in fetch4's order, v(i, j, k),
// v(i+1, j, k), v(i, j+1, k), v(i+1, j+1, k), by one textureGather of layer k. The gather
// returns its 2x2 footprint as (i, j+1), (i+1, j+1), (i+1, j), (i, j); the point (i + 1, j + 1)
// / (nx, ny) lies half a texel inside that footprint, so float rounding cannot move it (it is
// taken as the product with 1 / (nx, ny), within an ulp of the quotient: two divisions a sample
// cost 7-16 % of the foot's render on llvmpipe), and the layer index is exact.
vec4 gather4(ivec3 i) {
    vec2 uv = (vec2(i.xy) + 1.0) * c_inv_dims;
    vec4 v = vec4(textureGather(u_volume, vec3(uv, float(i.z)), 0).wzxy);
#if HAS_NONFINITE
    v = mix(v, mix(vec4(c_range.x), vec4(c_range.y), greaterThan(v, vec4(0.0))), isinf(v));
#endif
    return v - c_range.x;
}
#endif
#endif

float lerp(float a, float b, float t) {
    return a * (1.0 - t) + b * t;
}

#if HW_FILTER
// Image passes only (render(..., filtering="texture")): the texture unit's filter on a
// normalized copy of the data. Faster on most hardware,
// but its weights may have only 8 fractional bits, so histograms never use it.
// FILTER_PAIRS: the copy holds a voxel and its z neighbour as two channels of a 2-D array
// texture, a layer a z slice (vdtf.gl.textures.z_pair_channels): one bilinear fetch gives
// the sample's value on the two z faces of its cell, and the shader interpolates between
// them with the exact path's z weight. Otherwise a 3-D texture and its trilinear filter.
#if FILTER_PAIRS
layout(binding = UNIT_FILTERED) uniform sampler2DArray u_filtered;
#else
layout(binding = UNIT_FILTERED) uniform sampler3D u_filtered;
#endif
uniform vec2 u_filter_scale;  // value = texel * scale.x + scale.y
vec2 c_filter_scale;
#endif

float interpolate(vec3 c) {
    c = LOCAL(c);
#if HW_FILTER && FILTER_PAIRS
    // the layer is a whole number, which the array texture takes as it is
    float kz = min(floor(c.z), float(c_dims.z - 2));
    vec2 faces = texture(u_filtered, vec3((c.xy + 0.5) * c_inv_dims, kz)).rg;
    return lerp(faces.x, faces.y, c.z - kz) * c_filter_scale.x + (c_filter_scale.y - c_range.x);
#elif HW_FILTER
    return texture(u_filtered, (c + 0.5) / vec3(c_dims)).r * c_filter_scale.x
           + (c_filter_scale.y - c_range.x);
#elif INTERP_LINEAR && CELL_LAYOUT
    // the same arithmetic as below, on the same corners
    ivec3 i0 = min(ivec3(floor(c)), TEX_DIMS - 2);
    vec3 f = c - vec3(i0);
#if CELL_LAYOUT == 2
    uvec2 t = texelFetch(u_volume, i0, 0).rg;
    vec4 q0 = unpack_face(t.x), q1 = unpack_face(t.y);
#elif CELL_LAYOUT == 3
    vec4 q0 = gather4(i0), q1 = gather4(i0 + ivec3(0, 0, 1));
#elif CELL_LAYOUT == 4
    vec4 q0, q1;
    gather_pair(i0, q0, q1);
#else
    vec4 q0 = fetch4(i0), q1 = fetch4(i0 + ivec3(0, 0, 1));
#endif
    float c00 = lerp(q0.x, q0.y, f.x);
    float c10 = lerp(q0.z, q0.w, f.x);
    float c01 = lerp(q1.x, q1.y, f.x);
    float c11 = lerp(q1.z, q1.w, f.x);
    return lerp(lerp(c00, c10, f.y), lerp(c01, c11, f.y), f.z);
#elif INTERP_LINEAR
    ivec3 i0 = min(ivec3(floor(c)), TEX_DIMS - 2);
    vec3 f = c - vec3(i0);
    float c00 = lerp(fetch(i0), fetch(i0 + ivec3(1, 0, 0)), f.x);
    float c10 = lerp(fetch(i0 + ivec3(0, 1, 0)), fetch(i0 + ivec3(1, 1, 0)), f.x);
    float c01 = lerp(fetch(i0 + ivec3(0, 0, 1)), fetch(i0 + ivec3(1, 0, 1)), f.x);
    float c11 = lerp(fetch(i0 + ivec3(0, 1, 1)), fetch(i0 + ivec3(1, 1, 1)), f.x);
    return lerp(lerp(c00, c10, f.y), lerp(c01, c11, f.y), f.z);
#else
    ivec3 i = min(ivec3(floor(c + 0.5)), TEX_DIMS - 1);
    return fetch(i);
#endif
}

#ifdef TF2D
// 2D transfer functions (value x gradient magnitude): the flat bin is b * Ng + c, with c the
// bin of the normalized gradient magnitude g' (Volume.normalize_gradient). One RG32F texture
// holds per voxel the value exactly as fetch() returns it (v - lo, +-inf at the range ends) and
// g', so one set of fetches interpolates both, with the weights of interpolate(); g' is binned
// as a value is (docs/design.md §2).
// TF2D_PACKED: 8- and 16-bit integer data in an RG16UI texture (the raw value, offset binary
// for signed data, and q = 65535 g'), else RG32F (v - lo, g').
uniform int u_gbins;  // Ng
int c_gbins;
#if TF2D_PACKED
layout(binding = UNIT_GRADMAG) uniform usampler3D u_valgrad;
uniform float u_vg_offset;  // -32768 for signed data, else 0
float c_vg_offset;

vec2 fetch_vg(ivec3 i) {
    uvec2 t = texelFetch(u_valgrad, i, 0).rg;
    return vec2((float(t.r) + c_vg_offset) - c_range.x, float(t.g) / 65535.0);
}
#else
layout(binding = UNIT_GRADMAG) uniform sampler3D u_valgrad;

vec2 fetch_vg(ivec3 i) {
    return texelFetch(u_valgrad, i, 0).rg;
}
#endif

vec2 lerp2(vec2 a, vec2 b, float t) {
    return a * (1.0 - t) + b * t;
}

vec2 interpolate_vg(vec3 c) {
    c = LOCAL(c);
#if INTERP_LINEAR
    ivec3 i0 = min(ivec3(floor(c)), TEX_DIMS - 2);
    vec3 f = c - vec3(i0);
    vec2 c00 = lerp2(fetch_vg(i0), fetch_vg(i0 + ivec3(1, 0, 0)), f.x);
    vec2 c10 = lerp2(fetch_vg(i0 + ivec3(0, 1, 0)), fetch_vg(i0 + ivec3(1, 1, 0)), f.x);
    vec2 c01 = lerp2(fetch_vg(i0 + ivec3(0, 0, 1)), fetch_vg(i0 + ivec3(1, 0, 1)), f.x);
    vec2 c11 = lerp2(fetch_vg(i0 + ivec3(0, 1, 1)), fetch_vg(i0 + ivec3(1, 1, 1)), f.x);
    return lerp2(lerp2(c00, c10, f.y), lerp2(c01, c11, f.y), f.z);
#else
    return fetch_vg(min(ivec3(floor(c + 0.5)), TEX_DIMS - 1));
#endif
}

int gradient_bin(float g) {
#if INTERP_LINEAR
    float x = clamp(g * float(c_gbins), 0.0, float(c_gbins));
    return min(int(floor(x)), c_gbins - 1);
#else
    // a voxel's g' is q / 65535 exactly: its bin in integers, exact on the edges
    int q = int(round(g * 65535.0));
    return min((q * c_gbins) / 65535, c_gbins - 1);
#endif
}
#endif

#ifdef BRICKED
// Which brick a position belongs to: the cell (trilinear: floor, the top cell closed) or the
// voxel (nearest) the interpolation reads, the same integer in every brick's dispatch, so
// every sample and every pre-integration segment (which lies in one cell) has one owner.
ivec3 owner_key(vec3 c) {
#if INTERP_LINEAR
    return clamp(ivec3(floor(c)), ivec3(0), c_dims - 2);
#else
    return clamp(ivec3(floor(c + 0.5)), ivec3(0), c_dims - 1);
#endif
}

bool owned(vec3 c) {
    ivec3 k = owner_key(c);
    return all(greaterThanEqual(k, c_own_lo)) && all(lessThan(k, c_own_hi));
}

// The depths where ray r is inside this brick's owned box by a margin (brick_interior()): a
// sample there is owned without the test (classify() checks only the others).
vec2 g_interior = vec2(1.0, -1.0);

// Depth interval [z0, z1] of ray r within the box [lo, hi] (per axis), empty (y < x) if none.
vec2 box_depths(Ray r, vec3 lo, vec3 hi) {
    float z0 = r.zlo, z1 = r.zhi;
    for (int i = 0; i < 3; ++i) {
        if (abs(r.g[i]) > 1e-30) {
            float t0 = (lo[i] - r.a[i]) / r.g[i];
            float t1 = (hi[i] - r.a[i]) / r.g[i];
            z0 = max(z0, min(t0, t1));
            z1 = min(z1, max(t0, t1));
        } else if (r.a[i] < lo[i] || r.a[i] > hi[i]) {
            return vec2(1.0, -1.0);
        }
    }
    return vec2(z0, z1);
}

// Sets g_interior for ray r: the positions a tenth of a voxel inside the keys' box (trilinear:
// c in [lo, hi]; nearest: [lo − 1/2, hi − 1/2]), where every owner_key() is this brick's.
void brick_interior(Ray r) {
#if INTERP_LINEAR
    vec3 lo = vec3(c_own_lo) + 0.1, hi = vec3(c_own_hi) - 0.1;
#else
    vec3 lo = vec3(c_own_lo) - 0.4, hi = vec3(c_own_hi) - 0.6;
#endif
    g_interior = box_depths(r, lo, hi);
}

// The depth interval of ray r through this brick's box widened by a voxel (a conservative
// clip: owned() decides), empty (y < x) where the ray misses it.
vec2 brick_depths(Ray r) {
    return box_depths(r, vec3(c_own_lo) - 1.5, vec3(c_own_hi) + 1.0);
}

// The slices [k0, k1] that can hold this brick's samples of ray r (kr: the ray's own).
ivec2 brick_slices(vec2 zb, ivec2 kr) {
    if (zb.y < zb.x) return ivec2(0, -1);
    int k0 = int(max(floor(zb.x / c_ds - 0.5) - 1.0, 0.0));
    int k1 = int(min(ceil(zb.y / c_ds - 0.5) + 1.0, float(c_slices - 1)));
    return ivec2(max(k0, kr.x), min(k1, kr.y));
}
#endif

// Sample of ray r on the plane at depth z: false when outside the box or NaN; c receives the
// sample's voxel coordinates.
bool classify(Ray r, float z, out int bin, out vec3 c) {
    c = r.a + r.g * z;
    bin = 0;
    if (any(lessThan(c, vec3(0.0))) || any(greaterThan(c, vec3(c_dims - 1)))) return false;
#ifdef BRICKED
    if ((z < g_interior.x || z > g_interior.y) && !owned(c)) return false;
#endif
#ifdef TF2D
    vec2 vg = interpolate_vg(c);
    float v = vg.x;
#else
    float v = interpolate(c);
#endif
    if (isnan(v)) return false;
    // (v - lo) * N / (hi - lo) (fetch() subtracted lo), multiplied first as in the reference:
    // exact on bin edges
    float x = clamp(v * float(c_bins) / c_span, 0.0, float(c_bins));
    bin = min(int(floor(x)), c_bins - 1);
#ifdef TF2D
    bin = bin * c_gbins + gradient_bin(vg.y);
#endif
    return true;
}

// Optical depth of a sample of bin b: e = ext[b] * ratio; alpha = 1 - exp(-e).
float optical_depth(int b, float ratio) {
    return texelFetch(u_ext, ivec2(b, 0), 0).r * ratio;
}

#ifdef COLOR
// Image passes: (r, g, b, ext[b]) per bin, the extinction the same float32 as u_ext's
// (vdtf.gl.common.use_color_table).
layout(binding = UNIT_COLORS) uniform sampler2D u_colors;
#endif

// The optical depth of a sample of bin b, bit for bit optical_depth()'s, and in image passes
// its colour (rgb) from the same fetch (a second table fetch cost 7-25 % of a render on
// llvmpipe, docs/benchmarks.md); other passes get rgb = 0.
float sample_depth(int b, float ratio, out vec3 rgb) {
#ifdef COLOR
    vec4 t = texelFetch(u_colors, ivec2(b, 0), 0);
    rgb = t.rgb;
    return t.a * ratio;
#else
    rgb = vec3(0.0);
    return optical_depth(b, ratio);
#endif
}

// 1 - exp(-e) without cancellation for small e (GLSL has no expm1): below 0.5 its Taylor
// series to e^8 (relative error < 1e-7), above it 1 - exp(-e) loses at most a bit. (Three
// terms below 1e-3, as before, left 1 - exp(-e) to lose up to 5e-5 just above 1e-3.)
float alpha_of(float e) {
    if (e >= 0.5) return 1.0 - exp(-e);
    return e * (1.0 - e * (1.0 / 2.0 - e * (1.0 / 6.0 - e * (1.0 / 24.0 - e * (1.0 / 120.0
           - e * (1.0 / 720.0 - e * (1.0 / 5040.0 - e * (1.0 / 40320.0))))))));
}

// One front-to-back compositing step (paper eq. 4, docs/design.md §2), the one every pass uses: the
// sample of optical depth e contributes c = T alpha(e), returned, and the optical depth in front,
// tau, grows by e. tau is summed compensated (Kahan, the error in tau_err) and T = exp(-tau):
// multiplying a float32 T by exp(-e) sample after sample rounds the same way at every sample of a
// uniform medium, an error that grows with the number of slices (1.5e-4 to 4e-4 of the VH at
// 8192 slices); this one does not.
float composite(float e, inout precise float tau, inout precise float tau_err, inout float T) {
    float c = T * alpha_of(e);
    precise float y = e - tau_err;
    precise float t = tau + y;
    tau_err = (t - tau) - y;
    tau = t;
    T = exp(-tau);
    return c;
}

#if SHADING
// RGB32F: gradient of the normalized values (x, y, z), world units
layout(binding = UNIT_GRADIENT) uniform sampler3D u_gradient;
// AMBIENT and DIFFUSE come from vdtf.reference through the loader's defines

vec3 fetch_gradient(ivec3 i) {
    return texelFetch(u_gradient, i, 0).rgb;
}

// The same weights as interpolate(): trilinear from texelFetch, or the nearest voxel.
vec3 interpolate_gradient(vec3 c) {
    c = LOCAL(c);
#if INTERP_LINEAR
    ivec3 i0 = min(ivec3(floor(c)), TEX_DIMS - 2);
    vec3 f = c - vec3(i0);
    vec3 c00 = mix(fetch_gradient(i0), fetch_gradient(i0 + ivec3(1, 0, 0)), f.x);
    vec3 c10 = mix(fetch_gradient(i0 + ivec3(0, 1, 0)), fetch_gradient(i0 + ivec3(1, 1, 0)), f.x);
    vec3 c01 = mix(fetch_gradient(i0 + ivec3(0, 0, 1)), fetch_gradient(i0 + ivec3(1, 0, 1)), f.x);
    vec3 c11 = mix(fetch_gradient(i0 + ivec3(0, 1, 1)), fetch_gradient(i0 + ivec3(1, 1, 1)), f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
#else
    return fetch_gradient(min(ivec3(floor(c + 0.5)), TEX_DIMS - 1));
#endif
}

// Two-sided Lambert with a headlight: AMBIENT + DIFFUSE |n . l|, 1 where the gradient vanishes.
float shade(Ray r, vec3 c) {
    vec3 g = interpolate_gradient(c);
    float n = length(g);
    if (!(n > 1e-12)) return 1.0;
    float f = AMBIENT + DIFFUSE * abs(dot(g, r.dir)) / n;
    return isnan(f) ? 1.0 : f;
}
#endif

#ifdef PREINT
// Pre-integration (integration="preintegrated"; vdtf.reference.segments is the oracle). A ray's
// part of the box between the first and last slab boundaries is cut into segments at the slab
// boundaries (depth k * u_ds) and at the voxel planes it crosses (the planes of the voxel
// centres for trilinear data, where the interpolant's cells meet; the planes half-way between
// them for nearest, where the value jumps), each segment into u_substeps equal sub-pieces. The
// value is linear between a sub-piece's ends (constant, its middle's, for nearest), so its
// integral through the bin table is exact: the sub-piece becomes one piece per bin it crosses,
// in the order it crosses them, whose step ratio is the sub-piece's length (opacity units)
// times the fraction of the value's run that lies in that bin. A piece composites like a
// sample. The walk runs in either direction over the same boundaries (the adjoint walks back).
//
// QUADRATIC (integration="quadratic", trilinear data): the value along a sub-piece is the
// quadratic through its ends and its middle instead, q(t) = x0 + beta t + a t^2 for t in [0, 1]
// from the sub-piece's near end (in depth) to its far end, whichever way the walk runs. It is
// split where it turns into parts on which it is monotonic; a part's piece in bin b spans the t
// between the roots of q(t) = b and q(t) = b + 1 (or the part's ends). Everything but the order
// the parts and pieces come in is computed from the depth order, so both directions of the walk
// give the same pieces to the bit.
#if defined(QUADRATIC) && INTERP_LINEAR
#define QUAD_WALK 1
#else
#define QUAD_WALK 0
#endif
uniform int u_substeps;
int c_substeps;
#if INTERP_LINEAR
const float PLANE_OFFSET = 0.0;
#else
const float PLANE_OFFSET = 0.5;
#endif

struct Walk {
    float dir;         // +1 front to back, -1 back to front
    float z;           // depth reached: the far end (walk order) of the current segment
    float zend;        // depth where the walk ends
    ivec3 j;           // next voxel plane per axis in walk order
    ivec3 jstep;       // +-1 per axis, 0 where the ray runs parallel to that axis' planes
    int kslab;         // next slab boundary, at depth kslab * u_ds
    float seg0, seg1;  // the current segment, walk order
    int sub;           // its next sub-piece
    float za, zb;      // the current sub-piece, walk order
    float v_end;       // value at zb (carried on as the next sub-piece's start, trilinear)
    bool carry;        // whether v_end is the value where the next sub-piece starts
    float xa, xb;      // x = v' N at za and zb
    float xmin, xmax;
    bool level;        // xa == xb: one piece
    float len;         // length of the sub-piece in opacity units
    int bin, bin_end, bstep;  // its pieces still to come: bin, bin + bstep, ..., bin_end
#if QUAD_WALK
    vec4 q;            // (x0, beta, a, x1) of the sub-piece's quadratic, t = 0 at its near end
    float turn;        // where q turns, in (0, 1); -1 where it does not
    int part;          // the current part: 0 on [0, turn] (or [0, 1]), 1 on [turn, 1]
    float t0, t1;      // its t range
    bool rising;       // whether q rises on it
#endif
};

float value_at(Ray r, float z) {
    return interpolate(clamp(r.a + r.g * z, vec3(0.0), vec3(c_dims - 1)));
}

// A walk from depth z0 to z1 (either order), depths measured from the first plane as in Ray.
Walk walk_begin(Ray r, float z0, float z1) {
    Walk w;
    w.dir = z1 >= z0 ? 1.0 : -1.0;
    w.z = z0;
    w.zend = z1;
    vec3 c = r.a + r.g * z0;
    for (int i = 0; i < 3; ++i) {
        if (abs(r.g[i]) <= 1e-30) {
            w.jstep[i] = 0;
            w.j[i] = 0;
        } else if (r.g[i] * w.dir > 0.0) {
            w.jstep[i] = 1;
            w.j[i] = int(floor(c[i] - PLANE_OFFSET)) + 1;
        } else {
            w.jstep[i] = -1;
            w.j[i] = int(ceil(c[i] - PLANE_OFFSET)) - 1;
        }
    }
    w.kslab = w.dir > 0.0 ? int(floor(z0 / c_ds)) + 1 : int(ceil(z0 / c_ds)) - 1;
    w.seg0 = z0;
    w.seg1 = z0;
    w.sub = c_substeps;
    w.za = z0;
    w.zb = z0;
#if INTERP_LINEAR
    w.v_end = value_at(r, z0);
#else
    w.v_end = 0.0;
#endif
    w.carry = true;
    w.xa = 0.0;
    w.xb = 0.0;
    w.xmin = 0.0;
    w.xmax = 0.0;
    w.level = true;
    w.len = 0.0;
    w.bin = 1;
    w.bin_end = 0;
    w.bstep = 1;
#if QUAD_WALK
    w.q = vec4(0.0);
    w.turn = -1.0;
    w.part = 0;
    w.t0 = 0.0;
    w.t1 = 1.0;
    w.rising = true;
#endif
    return w;
}

// The bins of a run of the value from x0 to x1 (walk order, already clipped to [0, N]).
void set_bins(inout Walk w, float x0, float x1) {
    w.xa = x0;
    w.xb = x1;
    w.xmin = min(x0, x1);
    w.xmax = max(x0, x1);
    w.level = !(w.xmax > w.xmin);
    int blo = min(int(floor(w.xmin)), c_bins - 1);
    int bhi = w.level ? blo : max(min(int(ceil(w.xmax)) - 1, c_bins - 1), blo);
    if (x1 >= x0) {
        w.bin = blo;
        w.bin_end = bhi;
        w.bstep = 1;
    } else {
        w.bin = bhi;
        w.bin_end = blo;
        w.bstep = -1;
    }
}

#if QUAD_WALK
float quad_at(vec4 q, float t) {
    return q.x + t * (q.y + t * q.z);
}

// Part k of the current sub-piece (vdtf.reference._monotone_parts): its t range, and its bins in
// walk order.
void set_part(inout Walk w, int k) {
    w.part = k;
    bool split = w.turn > 0.0;
    w.t0 = k == 1 ? w.turn : 0.0;
    w.t1 = (k == 0 && split) ? w.turn : 1.0;
    float q0 = k == 1 ? quad_at(w.q, w.turn) : w.q.x;
    float q1 = (k == 0 && split) ? quad_at(w.q, w.turn) : w.q.w;
    w.rising = q1 >= q0;
    float n = float(c_bins);
    if (w.dir > 0.0) set_bins(w, clamp(q0, 0.0, n), clamp(q1, 0.0, n));
    else set_bins(w, clamp(q1, 0.0, n), clamp(q0, 0.0, n));
}

// The t in [t0, t1] where q (monotonic there) reaches x: the root of a t^2 + beta t + c = 0 in
// the form that does not cancel, the one nearer the range, clipped into it.
float quad_root(vec4 q, float x, float t0, float t1) {
    float c = q.x - x;
    float root = sqrt(max(q.y * q.y - 4.0 * q.z * c, 0.0));
    float s = -0.5 * (q.y + (q.y >= 0.0 ? root : -root));
    float mid = 0.5 * (t0 + t1);
    float r1 = q.z != 0.0 ? s / q.z : 3e38;  // a = 0: the one root c / s = -c / beta
    float r2 = s != 0.0 ? c / s : 3e38;
    float t = abs(r1 - mid) <= abs(r2 - mid) ? r1 : r2;
    return clamp(abs(t) < 1e38 ? t : mid, t0, t1);
}
#endif

// The next segment: from w.z to the nearest slab boundary or voxel plane ahead (or the end).
bool next_segment(Ray r, inout Walk w) {
    for (;;) {
        if (w.dir * (w.zend - w.z) <= 0.0) return false;
        float zn = w.zend;
        vec3 zp;
        for (int i = 0; i < 3; ++i) {
            zp[i] = 0.0;
            if (w.jstep[i] != 0) {
                zp[i] = (float(w.j[i]) + PLANE_OFFSET - r.a[i]) / r.g[i];
                if (w.dir * (zp[i] - zn) < 0.0) zn = zp[i];
            }
        }
        float zs = float(w.kslab) * c_ds;
        if (w.dir * (zs - zn) < 0.0) zn = zs;
        for (int i = 0; i < 3; ++i) {
            if (w.jstep[i] != 0 && w.dir * (zp[i] - zn) <= 0.0) w.j[i] += w.jstep[i];
        }
        if (w.dir * (zs - zn) <= 0.0) w.kslab += int(w.dir);
        if (w.dir * (zn - w.z) > 0.0) {
            w.seg0 = w.z;
            w.seg1 = zn;
            w.z = zn;
            w.sub = 0;
#ifdef SKIP
            // a segment lies in one voxel cell, so all of it is within a voxel of the brick of
            // its middle, inside that brick's range (bricks.py): skip it whole
            if (!brick_visible(brick_of(r.a + r.g * (0.5 * (w.seg0 + w.seg1))))) {
                w.carry = false;
                continue;
            }
#endif
#ifdef BRICKED
            // a segment lies in one cell: the brick of its middle's cell owns all of it
            float zm = 0.5 * (w.seg0 + w.seg1);
            if ((zm < g_interior.x || zm > g_interior.y) && !owned(r.a + r.g * zm)) {
                w.carry = false;
                continue;
            }
#endif
            return true;
        }
    }
}

// The next sub-piece with a finite value (of the current segment only, with same_segment).
bool next_subpiece(Ray r, inout Walk w, bool same_segment) {
    for (;;) {
        if (w.sub >= c_substeps) {
            if (same_segment || !next_segment(r, w)) return false;
        }
        int m = c_substeps;
        float lo = min(w.seg0, w.seg1), hi = max(w.seg0, w.seg1);
        int ka = w.dir > 0.0 ? w.sub : m - w.sub;
        int kb = w.dir > 0.0 ? w.sub + 1 : m - w.sub - 1;
        // the same points in both directions (the front-to-back split of [lo, hi])
        float za = ka == m ? hi : lo + (hi - lo) * float(ka) / float(m);
        float zb = kb == m ? hi : lo + (hi - lo) * float(kb) / float(m);
        w.sub += 1;
        float va, vb;
#if INTERP_LINEAR
        va = w.carry ? w.v_end : value_at(r, za);
        vb = value_at(r, zb);
        w.v_end = vb;
        w.carry = true;
#else
        va = value_at(r, 0.5 * (za + zb));
        vb = va;
#endif
#if QUAD_WALK
        float vm = value_at(r, 0.5 * (za + zb));
        if (!(za != zb) || isnan(va) || isnan(vb) || isnan(vm)) continue;
#else
        if (!(za != zb) || isnan(va) || isnan(vb)) continue;
#endif
        w.za = za;
        w.zb = zb;
        w.len = abs(zb - za) * (r.ratio / c_ds);
#if QUAD_WALK
        // in depth order, whichever way the walk runs
        float scale = float(c_bins) / c_span;
        float qa = (w.dir > 0.0 ? va : vb) * scale;
        float qb = (w.dir > 0.0 ? vb : va) * scale;
        float qm = vm * scale;
        w.q = vec4(qa, 4.0 * qm - 3.0 * qa - qb, 2.0 * (qa - 2.0 * qm + qb), qb);
        float turn = w.q.z != 0.0 ? -w.q.y / (2.0 * w.q.z) : -1.0;
        w.turn = (turn > 0.0 && turn < 1.0) ? turn : -1.0;
        set_part(w, (w.dir > 0.0 || w.turn < 0.0) ? 0 : 1);
#else
        set_bins(w, clamp(va * float(c_bins) / c_span, 0.0, float(c_bins)),
                 clamp(vb * float(c_bins) / c_span, 0.0, float(c_bins)));
#endif
        return true;
    }
}

// The next piece of the current sub-piece (there is one after next_subpiece() returned true,
// until this returns true for its last): its bin, its step ratio (length / opacity unit) and
// its middle (voxel coordinates).
bool walk_piece(Ray r, inout Walk w, out int bin, out float ratio, out vec3 pos) {
    int b = w.bin;
    w.bin += w.bstep;
#if QUAD_WALK
    // t (from the near end) of the piece's ends: the part's own where the piece reaches them
    float t, frac;
    if (w.level) {
        frac = w.t1 - w.t0;
        t = 0.5 * (w.t0 + w.t1);
    } else {
        float lo = max(float(b), w.xmin), hi = min(float(b + 1), w.xmax);
        float tlo = lo <= w.xmin ? (w.rising ? w.t0 : w.t1) : quad_root(w.q, lo, w.t0, w.t1);
        float thi = hi >= w.xmax ? (w.rising ? w.t1 : w.t0) : quad_root(w.q, hi, w.t0, w.t1);
        frac = abs(thi - tlo);
        t = 0.5 * (tlo + thi);
    }
    bin = b;
    ratio = frac * w.len;
    float zlo = min(w.za, w.zb), zhi = max(w.za, w.zb);  // t = 0 and t = 1
    pos = clamp(r.a + r.g * (zlo + t * (zhi - zlo)), vec3(0.0), vec3(c_dims - 1));
    if (b != w.bin_end) return false;
    // the sub-piece's other part, if it has one still to come
    int next = w.dir > 0.0 ? 1 : 0;
    if (w.turn > 0.0 && w.part != next) {
        set_part(w, next);
        return false;
    }
    return true;
#else
    float frac = 1.0, t = 0.5;
    if (!w.level) {
        float lo = max(float(b), w.xmin), hi = min(float(b + 1), w.xmax);
        frac = max(hi - lo, 0.0) / (w.xmax - w.xmin);
        t = (0.5 * (lo + hi) - w.xa) / (w.xb - w.xa);
    }
    bin = b;
    ratio = frac * w.len;
    pos = clamp(r.a + r.g * (w.za + t * (w.zb - w.za)), vec3(0.0), vec3(c_dims - 1));
    return b == w.bin_end;
#endif
}

// The next piece of the walk, as walk_piece(). False at the end (of the current segment with
// same_segment).
bool walk_next(Ray r, inout Walk w, bool same_segment, out int bin, out float ratio,
               out vec3 pos) {
    for (;;) {
        if (w.bin != w.bin_end + w.bstep) {
            walk_piece(r, w, bin, ratio, pos);
            return true;
        }
        if (!next_subpiece(r, w, same_segment)) {
            bin = 0;
            ratio = 0.0;
            pos = vec3(0.0);
            return false;
        }
    }
}

// The depth interval [z0, z1] a pre-integrated ray covers (empty when z1 <= z0).
vec2 walk_range(Ray r) {
    return vec2(max(r.zlo, 0.0), min(r.zhi, float(c_slices) * c_ds));
}
#endif

// The copies of the uniforms the per-sample code reads (see c_dims above).
void load_uniforms() {
    float zero = float(u_zero);
    c_dims = u_dims + u_zero;
    c_ds = u_ds + zero;
    c_ds_over_u = u_ds_over_u + zero;
    c_span = u_span + zero;
    c_min_transmittance = u_min_transmittance + zero;
    c_slices = u_slices + u_zero;
    c_bins = u_bins + u_zero;
    c_range = u_range + zero;
#ifdef BRICKED
    c_tex_dims = u_tex_dims + u_zero;
    c_tex_offset = vec3(u_tex_offset + u_zero);
    c_own_lo = u_own_lo + u_zero;
    c_own_hi = u_own_hi + u_zero;
#endif
    c_inv_dims = 1.0 / vec2(TEX_DIMS.xy);
#ifdef HISTOGRAM
    c_fixed_scale = u_fixed_scale + zero;
#endif
#ifdef SKIP
    c_brick_dims = u_brick_dims + u_zero;
#endif
#if HW_FILTER
    c_filter_scale = u_filter_scale + zero;
#endif
#ifdef TF2D
    c_gbins = u_gbins + u_zero;
#if TF2D_PACKED
    c_vg_offset = u_vg_offset + zero;
#endif
#endif
#ifdef PREINT
    c_substeps = u_substeps + u_zero;
#endif
}
