"""The paper's slice path: one polygon per view-aligned slice, the accumulation ping-ponged
between two textures (``slice.vert``/``slice.frag``), and the two ways of turning each slice's
samples into a histogram: the scatter pass (one point per sample into a ``bins × rows`` target,
``scatter.vert``) and the gather pass (per-tile local histograms, ``gather.frag``, reduced by
``reduce.frag``).

With a region, each slice polygon is clipped to the region's box (so pixels outside are never
drawn) and the fragment shader leaves out the pixels outside the region's mask.
"""

from __future__ import annotations

import contextlib

import numpy as np

from .bindings import TEXTURE_UNITS
from .common import gl_region_box, image_from_rows, set_common_uniforms, use_color_table
from .geometry import (FAR_LIMIT, SQUARE, clip_to_rect, convex_hull, polygon_rows, region_ndc,
                       slice_polygons)

__all__ = ["composite_slices", "scatter_histogram", "gather_histogram", "read_image",
           "TILE", "BLOCK", "MAX_ROWS"]

TILE = 16           # gather tile edge in pixels
BLOCK = 16384       # scatter: pixels whose points share one target row
MAX_ROWS = 4096     # scatter: rows of the target
_REDUCE_FACTOR = 16


def _sampled_only(prep, method):
    """The slice passes sample the planes: ``integration="preintegrated"`` and
    ``"quadratic"`` are the compute pass's (their pieces have no plane to be drawn on)."""
    if getattr(prep, "integration", "sampled") != "sampled":
        raise ValueError(f"integration={prep.integration!r} runs on the compute pass only: use "
                         f"method='compute' (or 'auto'), got method={method!r}")


def composite_slices(resources, textures, prep, defines, *, color=None, consumer=None,
                     min_transmittance=0.0):
    """Composite slice by slice with ping-pong textures.

    Parameters
    ----------
    color : ndarray of shape (bins, 3), optional
        Accumulate premultiplied colour (then :func:`read_image` reads the result).
    consumer : callable, optional
        ``consumer(k, rows, samples_texture)`` after slice ``k`` with the per-slice sample
        texture ``(bin, visibility)`` filled; ``rows`` is the GL pixel row range
        ``(first, last)`` (from the bottom) that the slice can touch.

    Returns
    -------
    (tau texture, colour texture or None)
        The accumulators after the last slice.
    """
    ctx = resources.ctx
    _sampled_only(prep, "slices")
    plan = prep.plan
    cam = plan.camera
    w, h = cam.size
    samples = consumer is not None
    t0, t1, e0, e1, fb0, fb1, sfb = resources.pingpong((w, h), color is not None, samples)
    for fb in (fb0, fb1):
        fb.use()
        fb.clear(0.0, 0.0, 0.0, 0.0)
    last = (plan.slices - 1) % 2
    outs = ((t0, e0), (t1, e1))
    if plan.empty:
        return outs[last][0], (outs[last][1] if color is not None else None)
    d = dict(defines)
    if color is not None:
        d["COLOR"] = 1
    if samples:
        d["SAMPLES"] = 1
    prog = resources.program("slice.vert", "slice.frag", **d)
    set_common_uniforms(prog, resources, textures, prep, min_transmittance=min_transmittance)
    if color is not None:
        use_color_table(resources, prep, color)
    vbo, vao = resources.polygon_vao(prog)
    polys = slice_polygons(plan)
    clip = None  # a region's box, in NDC: every polygon is clipped to it
    if prep.region is not None and prep.region.box != (0, 0, w, h):
        clip = region_ndc(prep.region.box, (w, h))
    ctx.disable(ctx.BLEND)
    prev_poly = None
    fbs = (fb0, fb1)
    for k in range(plan.slices):
        poly = polys[k]
        pts = [p for p in (poly, prev_poly) if p is not None]
        prev_poly = poly
        if samples:
            sfb.use()
            sfb.clear(0.0, 0.0, 0.0, 0.0)
        out_fb = fbs[k % 2]
        in_tau, in_color = outs[(k + 1) % 2]
        if not pts:
            # nothing changes: still carry the accumulation into the output texture
            pts = [SQUARE]
        hull = convex_hull(np.vstack(pts))
        if len(hull) < 3:
            continue
        if np.abs(hull).max() > FAR_LIMIT:
            # clamping the corners of a polygon far larger than the view (an eye inside or
            # close to the box) onto the square can cut pieces off it: draw the whole view
            # instead, classify() still tests every sample exactly
            hull = FAR_LIMIT * SQUARE
        if clip is not None:
            hull = clip_to_rect(hull, clip)
            if len(hull) < 3:
                continue
        vbo.write(hull.astype(np.float32).tobytes())
        out_fb.use()
        in_tau.use(TEXTURE_UNITS["prev"])
        if color is not None:
            in_color.use(TEXTURE_UNITS["prev_color"])
        prog["u_slice"].value = k
        vao.render(ctx.TRIANGLE_FAN, vertices=len(hull))
        if samples and poly is not None:
            rows = polygon_rows(poly if clip is None else hull, h)
            if rows[1] >= rows[0]:
                consumer(k, rows, e0)
    return outs[last][0], (outs[last][1] if color is not None else None)


def read_image(color_texture, w, h):
    """The colour accumulator as a float32 ``(H, W, 4)`` premultiplied RGBA image, row 0 at
    the top."""
    acc = np.frombuffer(color_texture.read(), dtype=np.float32)
    return image_from_rows(acc, w, h, 4)


@contextlib.contextmanager
def _adding_into(ctx, fbo, samples_tex):
    """Draw into ``fbo`` with additive blending, the slice's samples on their unit."""
    fbo.use()
    ctx.enable(ctx.BLEND)
    ctx.blend_func = ctx.ONE, ctx.ONE
    ctx.blend_equation = ctx.FUNC_ADD
    samples_tex.use(TEXTURE_UNITS["samples"])
    try:
        yield
    finally:
        ctx.disable(ctx.BLEND)


def scatter_histogram(resources, textures, prep, defines, max_texture_size):
    """The paper's scatter method: the VH, float64 ``(bins,)``.

    One GL point per pixel of each slice's sample texture lands on the texel of its bin in a
    ``bins × rows`` float target with additive blending; rows are split by slice and pixel
    block so that no texel sums too many float32 values, and summed in float64.
    """
    _sampled_only(prep, "scatter")
    ctx = resources.ctx
    plan, bins = prep.plan, prep.bins
    w, h = plan.camera.size
    blocks = (w * h + BLOCK - 1) // BLOCK
    rows = min(MAX_ROWS, plan.slices * blocks, max_texture_size)
    tex, fbo = resources.target(("scatter", bins), (bins, rows), 1)
    fbo.use()
    fbo.clear(0.0)
    prog = resources.program("scatter.vert", "scatter.frag")
    points = resources.fullscreen_vao(prog)
    prog["u_size"].value = (w, h)
    prog["u_bins"].value = bins
    prog["u_rows"].value = rows
    prog["u_block"].value = BLOCK

    def consumer(k, pixel_rows, samples_tex):
        with _adding_into(ctx, fbo, samples_tex):
            prog["u_row"].value = (k * blocks) % rows
            first = pixel_rows[0] * w
            count = (pixel_rows[1] - pixel_rows[0] + 1) * w
            points.render(ctx.POINTS, vertices=count, first=first)

    composite_slices(resources, textures, prep, defines, consumer=consumer)
    data = np.frombuffer(tex.read(), dtype=np.float32).reshape(rows, bins)
    return data.astype(np.float64).sum(axis=0)


def gather_histogram(resources, textures, prep, defines, max_texture_size):
    """The gather method: the VH, float64 ``(bins,)``.

    Every texel ``(bin b, tile t)`` of a ``bins × tiles`` target sums the visibility of the
    slice's samples of bin ``b`` inside screen tile ``t`` (additive blending over slices); a
    hierarchical reduction (16 tiles to 1 per level) follows, the last level summed in float64.
    The tiles cover the image, or only the region's box.
    """
    _sampled_only(prep, "gather")
    ctx = resources.ctx
    plan, bins = prep.plan, prep.bins
    w, h = plan.camera.size
    box = gl_region_box(prep.region, (w, h))  # the tiles cover the region's box only
    tx = (box[2] - box[0] + TILE - 1) // TILE
    ty = (box[3] - box[1] + TILE - 1) // TILE
    ntiles = tx * ty
    if ntiles > max_texture_size:
        raise ValueError(f"image {w}x{h} needs {ntiles} gather tiles, more than this driver's "
                         f"texture limit {max_texture_size}")
    tex, fbo = resources.target(("gather", bins), (bins, ntiles), 1)
    fbo.use()
    fbo.clear(0.0)
    prog = resources.program("quad.vert", "gather.frag", TILE=TILE)
    vao = resources.fullscreen_vao(prog)
    prog["u_box"].value = box
    prog["u_tiles_x"].value = tx

    def consumer(k, pixel_rows, samples_tex):
        first = max(pixel_rows[0], box[1]) - box[1]
        last = min(pixel_rows[1], box[3] - 1) - box[1]
        if last < first:
            return
        with _adding_into(ctx, fbo, samples_tex):
            r0 = (first // TILE) * tx
            r1 = (last // TILE + 1) * tx
            fbo.viewport = (0, r0, bins, r1 - r0)
            vao.render(ctx.TRIANGLE_STRIP, vertices=4)
            fbo.viewport = (0, 0, bins, ntiles)

    composite_slices(resources, textures, prep, defines, consumer=consumer)
    red = resources.program("quad.vert", "reduce.frag", FACTOR=_REDUCE_FACTOR)
    rvao = resources.fullscreen_vao(red)
    src, rows, level = tex, ntiles, 0
    while rows > _REDUCE_FACTOR:
        out_rows = (rows + _REDUCE_FACTOR - 1) // _REDUCE_FACTOR
        dst, dfb = resources.target(("reduce", bins, level), (bins, out_rows), 1)
        dfb.use()
        src.use(TEXTURE_UNITS["input"])
        red["u_rows_in"].value = rows
        rvao.render(ctx.TRIANGLE_STRIP, vertices=4)
        src, rows, level = dst, out_rows, level + 1
    data = np.frombuffer(src.read(), dtype=np.float32).reshape(rows, bins)
    return data.astype(np.float64).sum(axis=0)
