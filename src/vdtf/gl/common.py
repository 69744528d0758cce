"""The Python side of ``shaders/common.glsl``: the uniforms and textures every sampling pass
reads, set from one :class:`~vdtf.sampling.Preparation`."""

from __future__ import annotations

import numpy as np

from .bindings import TEXTURE_UNITS
from .geometry import view_half_extents

__all__ = ["set_common_uniforms", "image_from_rows", "gl_region_box", "table_extinction",
           "use_color_table"]


def gl_region_box(region, size):
    """The GL pixel box ``(x0, y0, x1, y1)`` (rows from the bottom, half-open) of a
    :class:`~vdtf.sampling.PixelRegion` (rows from the top), the whole image for ``None``."""
    w, h = size
    if region is None:
        return (0, 0, w, h)
    x0, y0, x1, y1 = region.box
    return (x0, h - y1, x1, h - y0)


def set_common_uniforms(prog, resources, textures, prep, *, min_transmittance=0.0,
                        bricked=False, write=True):
    """Set the uniforms of ``common.glsl`` on ``prog`` and bind the volume, extinction, region
    mask, gradient and filtered textures to their units (:data:`~vdtf.gl.bindings.TEXTURE_UNITS`).
    ``bricked``: ``textures`` are one brick's (:mod:`vdtf.gl.bricked`), made with every
    texture the pass reads; ``write=False`` (its later bricks) binds the tables the first
    brick wrote without writing them again.
    """
    plan, volume = prep.plan, prep.volume
    cam = plan.camera
    w, h = cam.size
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    origin = np.asarray(volume.origin, dtype=np.float64)
    hw, hh = view_half_extents(cam)
    lo, hi = textures.value_range
    values = {
        "u_size": (w, h),
        "u_dims": tuple(int(v) for v in volume.dims),
        "u_p0": tuple((cam.eye + plan.d0 * cam.forward - origin) / spacing),
        "u_fwd": tuple(cam.forward),
        "u_right_h": tuple(cam.right * hw),
        "u_up_h": tuple(cam.up * hh),
        "u_inv_spacing": tuple(1.0 / spacing),
        "u_perspective": int(cam.projection == "perspective"),
        "u_d0": plan.d0,
        "u_ds": plan.ds,
        "u_ds_over_u": plan.ds / plan.unit,
        "u_slices": plan.slices,
        "u_range": (lo, hi),
        "u_span": hi - lo,
        "u_bins": prep.bins,
        "u_min_transmittance": float(min_transmittance),
        "u_region_box": gl_region_box(prep.region, (w, h)),
        "u_filter_scale": textures.filter_scale,
    }
    for name, value in values.items():
        if name in prog:
            prog[name].value = value
    textures.data.use(TEXTURE_UNITS["volume"])
    if "u_ext" in prog:  # image passes read the extinction from the colour table instead
        resources.table("ext", table_extinction(prep), write=write).use(TEXTURE_UNITS["ext"])
    if prep.region is not None and prep.region.mask is not None:
        resources.mask(prep.region.mask[::-1], write=write).use(TEXTURE_UNITS["region"])
    if textures.gradient is not None:
        textures.gradient.use(TEXTURE_UNITS["gradient"])
    if textures.filtered is not None:
        textures.filtered.use(TEXTURE_UNITS["filtered"])
    bins_2d = getattr(prep, "bins_2d", None)
    if bins_2d is not None:  # a 2D transfer function: TF2D in common.glsl
        prog["u_bins"].value = int(bins_2d[0])
        prog["u_gbins"].value = int(bins_2d[1])
        gradmag = textures.gradmag if bricked else textures.gradient_magnitude_texture(volume)
        gradmag.use(TEXTURE_UNITS["gradmag"])
        if "u_vg_offset" in prog:
            prog["u_vg_offset"].value = textures.gradmag_offset


def table_extinction(prep):
    """The extinction per bin as the passes read it: ``-ln(1 - A[b])``, opaque bins at 3e38."""
    return np.minimum(prep.extinction, 3.0e38)


def use_color_table(resources, prep, color, write=True):
    """Bind the colour table of an image pass: ``(r, g, b, ext[b])`` per bin.

    The fourth channel holds the same float32 extinction as the ``ext`` table, so that an image
    pass takes a sample's colour and optical depth from one fetch (``sample_depth()`` in common.glsl)
    with the same arithmetic as ``optical_depth()``.
    """
    table = np.column_stack([np.asarray(color, dtype=np.float64), table_extinction(prep)])
    resources.table("colors", table, 4, write=write).use(TEXTURE_UNITS["colors"])


def image_from_rows(arr, w, h, c):
    """GL rows (bottom first) to a numpy image (top first), ``(h, w, c)``."""
    return np.ascontiguousarray(arr.reshape(h, w, c)[::-1])
