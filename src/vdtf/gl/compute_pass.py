"""The single-pass compute path: ``shaders/raycast.comp``, one invocation per pixel walking the
slice planes of the plan (the same samples as the slice passes), or, with
``integration="preintegrated"`` or ``"quadratic"``, the pieces of
:func:`vdtf.reference.segments` (the walk of ``common.glsl``: segments between slab boundaries
and voxel planes, split per bin).

One dispatch gives any of: the visibility histogram (96-bit fixed point, exact and
deterministic), the image, the per-pixel sums for the adjoint, the adjoint's gradient
(docs/design.md §4), or the bare transmittance. With a region, the dispatch covers the region's box
only and the shader leaves out the pixels outside its mask.
"""

from __future__ import annotations

import math

import numpy as np

from ..sampling import is_preintegrated
from .bindings import LOCAL_SIZE, STORAGE_BINDINGS, TEXTURE_UNITS
from .bricks import BRICK, flags_texture
from .common import gl_region_box, image_from_rows, set_common_uniforms, use_color_table
from .geometry import view_half_extents

__all__ = ["run_compute", "integral_tables", "fixed_to_float", "fixed_shift", "SHARED_HIST_MAX_BINS",
           "SHARED_GRAD_MAX_BINS"]

#: Largest ``bins`` whose histogram fits in shared memory (two words a bin).
SHARED_HIST_MAX_BINS = 2048
#: Largest ``bins`` whose gradient fits in shared memory (one float a bin).
SHARED_GRAD_MAX_BINS = 4096
_FIXED_SCALE = 2.0 ** -48


def fixed_to_float(words):
    """96-bit fixed-point (lo, mid, hi) words, unit 2^-48, to float64."""
    w = words.reshape(-1, 3).astype(np.float64)
    return w[:, 2] * 2.0 ** 16 + w[:, 1] * 2.0 ** -16 + w[:, 0] * _FIXED_SCALE


def fixed_shift(plan, ext, *, preintegrated=False):
    """The ``k`` of the compute histogram's fixed-point unit ``2^-(48+k)`` pixel.

    The largest ``k <= 60`` with ``2^k·B <= 1``, where ``B`` bounds any pixel's summed
    visibility (``slices`` times the largest sample alpha, at most 1): faint volumes keep their
    digits (a unit of ``2^-48`` loses samples below ``2^-49``), and no sum can overflow, since the
    words then hold ``2^k·B <= 1`` pixel per pixel as they do for ``k = 0``.

    With ``preintegrated`` the pieces of a ray are not one per slice: their alphas sum to at
    most their optical depths, at most ``max ε`` times the chord, ``slices·Δs/(u·cos θ)``, so
    ``B = min(1, slices·e)`` with ``e = max ε·Δs/(u·cos θ)``.
    """
    cam = plan.camera
    stretch = 1.0  # the longest step, ds/cos: 1 for orthographic, the image corner's ray
    if cam.projection == "perspective":
        hw, hh = view_half_extents(cam)
        stretch = math.sqrt(1.0 + hh * hh + hw * hw)
    with np.errstate(invalid="ignore", over="ignore"):
        e = float(np.max(ext)) * (plan.ds / plan.unit) * stretch
    per_step = e if preintegrated else -math.expm1(-e)
    bound = min(1.0, plan.slices * per_step) if e == e else 1.0
    if not bound > 0.0:
        return 60
    return int(min(60, max(0, math.floor(-math.log2(bound)))))


def integral_tables(extinction):
    """The tables of the pre-integrated transmittance pass (``PREINT_TABLE`` of
    ``raycast.comp``), or ``None`` where they cannot hold the transfer function.

    Row ``b`` holds the integral over the bins below ``b`` of the extinction ``ε``, summed in
    float64 and split into a high and a low float32 part, ``(hi, lo)``, each ``(N,)``. With them
    a sub-piece whose value runs from ``x0`` to ``x1`` (``x = v'·N``) over a length ``ℓ``
    (opacity units) has the optical depth ``ℓ·(I(x1) − I(x0))/(x1 − x0)``, exactly what the
    per-bin split sums piece by piece. ``None`` for opaque bins (``ε`` is then 3e38, and the
    sums overflow): those passes split.
    """
    eps = np.asarray(extinction, dtype=np.float64)
    if not np.all(np.isfinite(eps)) or eps.max(initial=0.0) >= 1e30:
        return None
    total = np.concatenate([[0.0], np.cumsum(eps)[:-1]])
    if not np.all(np.isfinite(total)) or np.abs(total).max(initial=0.0) >= 1e30:
        return None
    hi = total.astype(np.float32)
    lo = (total - hi.astype(np.float64)).astype(np.float32)
    return hi, lo


def run_compute(resources, textures, prep, defines, *, histogram=False, color=None,
                weights=None, adjoint=None, bare=False, min_transmittance=0.0, skip=None,
                brick=None):
    """One dispatch of ``raycast.comp``; a dict of the requested outputs.

    Parameters
    ----------
    resources : vdtf.gl.resources.Resources
    textures : vdtf.gl.textures.VolumeTextures
    prep : vdtf.sampling.Preparation
    defines : dict
        The sampling defines of ``common.glsl`` for this volume and call.
    histogram : bool
        ``out["vh"]``: the VH, float64 ``(bins,)``.
    color : ndarray of shape (bins, 3), optional
        ``out["image"]``: premultiplied RGBA ``(H, W, 4)`` float32, row 0 at the top.
    weights : ndarray of shape (bins,), optional
        ``out["sums"]``: per pixel (summed finite optical depth, last sample), for the adjoint.
    adjoint : dict, optional
        ``{"w": w[b], "dtau": ∂τ/∂A}``: ``out["grad"]``, the adjoint's gradient (needs the sums
        of a ``weights`` pass just before). With ``"cotangent"`` (per pixel ``(G_rgb, g_a)``,
        float32 ``(H·W, 4)``, GL rows) and ``color``: the image's adjoint, ``out["grad"]`` and
        ``out["gcol"]`` (the colour table's gradient, ``(bins, 3)``); ``w`` is then unused.
    bare : bool
        ``out["transmittance"]``: ``T`` per pixel ``(H, W)``.
    min_transmittance : float
        Early ray termination of image passes.
    skip : ndarray of uint8, shape (nbz, nby, nbx), optional
        Empty-space skipping: the brick flags of :func:`vdtf.gl.bricks.visible_bricks` (0: the
        brick's samples are left out). ``None`` compiles the pass without skipping.
    brick : dict, optional
        One brick of a bricked pass (:mod:`vdtf.gl.bricked`): ``offset`` and ``dims`` of its
        texture (voxels, x y z), the owner keys ``lo`` and ``hi`` it owns, ``first`` (the
        pass's first brick: clear the sums and start every pixel) and ``last`` (read the
        outputs back; the other bricks return ``{}``). ``textures`` are then that brick's.
    """
    plan, bins = prep.plan, prep.bins
    w, h = plan.camera.size
    bx0, by0, bx1, by1 = gl_region_box(prep.region, (w, h))
    gx = (bx1 - bx0 + LOCAL_SIZE - 1) // LOCAL_SIZE
    gy = (by1 - by0 + LOCAL_SIZE - 1) // LOCAL_SIZE
    copies_full = gx * gy
    box = None
    if brick is not None and not brick["first"] and brick.get("box") is not None:
        # a later brick: only the pixels whose rays can meet it (the first starts them all)
        x0, y0, x1, y1 = brick["box"]
        box = (max(bx0, x0), max(by0, y0), min(bx1, x1), min(by1, y1))
        gx = max(0, (box[2] - box[0] + LOCAL_SIZE - 1) // LOCAL_SIZE)
        gy = max(0, (box[3] - box[1] + LOCAL_SIZE - 1) // LOCAL_SIZE)
    d = dict(defines, BINS=bins)
    integration = getattr(prep, "integration", "sampled")
    preint = is_preintegrated(integration)
    if histogram:
        d["HISTOGRAM"] = 1
        if bins <= SHARED_HIST_MAX_BINS:
            d["SHARED_HIST"] = 1
    image_adjoint = adjoint is not None and adjoint.get("cotangent") is not None
    if color is not None:
        d["COLOR"] = 1
    if weights is not None:
        d["WEIGHTS"] = 1
    if adjoint is not None:
        d["ADJOINT"] = 1
        # the image's adjoint keeps four floats a bin in shared memory
        if bins * (4 if image_adjoint else 1) <= SHARED_GRAD_MAX_BINS:
            d["SHARED_GRAD"] = 1
        if image_adjoint:
            d["IMAGE_ADJOINT"] = 1
    if bare:
        d["BARE"] = 1
    if brick is not None:
        d["BRICKED"] = 1
    table = None
    if integration == "preintegrated" and bare and not histogram and color is None \
            and weights is None and adjoint is None:
        # the transmittance alone: one composite per sub-piece from the integral table, exact
        # (images keep the per-bin split: the table's mean colour of a sub-piece leaves out how
        # its front bins hide its back ones, 1.8 % of a pixel's colour at coarse steps). The
        # table holds the integral over a linear run of the value only: "quadratic" splits.
        table = integral_tables(prep.extinction)
    if preint:
        d["PREINT"] = 1
        if integration == "quadratic":
            d["QUADRATIC"] = 1
        if table is not None:
            d["PREINT_TABLE"] = 1
    if skip is not None:
        d["SKIP"] = 1
        d["BRICK"] = BRICK
    prog = resources.program("raycast.comp", **d)
    shift = fixed_shift(plan, prep.extinction, preintegrated=preint) \
        if (histogram or bare) else 0
    scale = 2.0 ** (48 + shift)
    if histogram or bare:
        # Histogram passes stop a ray once T < half a fixed-point unit: every later
        # contribution is at most T, so it would round to nothing (the current run's sum
        # may move by one unit, 2^-48 pixel). The bare pass stops at the same samples.
        min_transmittance = max(min_transmittance, 0.5 / scale)
    first = brick is None or brick["first"]
    set_common_uniforms(prog, resources, textures, prep, min_transmittance=min_transmittance,
                        bricked=brick is not None, write=first)
    if brick is not None:
        for name, key in (("u_tex_offset", "offset"), ("u_tex_dims", "dims"), ("u_own_lo", "lo"),
                          ("u_own_hi", "hi")):
            prog[name].value = tuple(int(v) for v in brick[key])
        prog["u_first"].value = int(brick["first"])
        if box is not None:
            prog["u_region_box"].value = box
        carry = resources.buffer("carry", 32 * w * h)
        carry.bind_to_storage_buffer(STORAGE_BINDINGS["carry"])
    if preint:
        prog["u_substeps"].value = int(prep.substeps)
    if skip is not None:
        flags_texture(resources, skip).use(TEXTURE_UNITS["bricks"])
        prog["u_brick_dims"].value = (skip.shape[2], skip.shape[1], skip.shape[0])
    out = {}
    if histogram:
        hist = resources.buffer("hist", 12 * bins)
        if first:
            hist.clear()
        hist.bind_to_storage_buffer(STORAGE_BINDINGS["hist"])
        prog["u_fixed_scale"].value = scale
    if color is not None:
        if not image_adjoint:
            img = resources.buffer("image", 16 * w * h)
            img.bind_to_storage_buffer(STORAGE_BINDINGS["image"])
        use_color_table(resources, prep, color, write=first)
    if table is not None:
        resources.table("integral_hi", table[0], write=first).use(
            TEXTURE_UNITS["integral_hi"])
        resources.table("integral_lo", table[1], write=first).use(
            TEXTURE_UNITS["integral_lo"])
    if bare:
        tb = resources.buffer("trans", 8 * w * h)
        tb.bind_to_storage_buffer(STORAGE_BINDINGS["trans"])
    if weights is not None or adjoint is not None:
        sums = resources.buffer("sums", 8 * w * h)
        sums.bind_to_storage_buffer(STORAGE_BINDINGS["sums"])
        resources.table("weights", weights if weights is not None else adjoint["w"],
                        write=first).use(
            TEXTURE_UNITS["weights"])
    copies = copies_full if "SHARED_GRAD" in d else 1
    if adjoint is not None:
        grad = resources.buffer("grad", 4 * bins * copies)
        if first:
            grad.clear()
        grad.bind_to_storage_buffer(STORAGE_BINDINGS["grad"])
        resources.table("dtau", adjoint["dtau"], write=first).use(TEXTURE_UNITS["dtau"])
        if image_adjoint:
            cot = resources.buffer("cotangent", 16 * w * h)
            if first:
                cot.write(np.ascontiguousarray(adjoint["cotangent"], dtype=np.float32))
            cot.bind_to_storage_buffer(STORAGE_BINDINGS["cotangent"])
            gcol = resources.buffer("gcol", 12 * bins * copies)
            if first:
                gcol.clear()
            gcol.bind_to_storage_buffer(STORAGE_BINDINGS["gcol"])
    if not plan.empty and gx > 0 and gy > 0:
        prog.run(gx, gy, 1)
    if brick is not None:
        resources.ctx.memory_barrier()  # the next brick reads what this one wrote
        if not brick["last"]:
            return out
    if histogram:
        words = np.frombuffer(hist.read(size=12 * bins), dtype=np.uint32)
        out["vh"] = fixed_to_float(words) * 2.0 ** -shift if not plan.empty \
            else np.zeros(bins)
    if color is not None and not image_adjoint:
        rgba = np.frombuffer(img.read(size=16 * w * h), dtype=np.float32)
        out["image"] = image_from_rows(rgba, w, h, 4) if not plan.empty \
            else np.zeros((h, w, 4), np.float32)
    if bare:
        out["transmittance"] = image_from_rows(
            np.frombuffer(tb.read(size=8 * w * h), dtype=np.float32), w, h, 2)[..., 0]
    if weights is not None:
        s = np.frombuffer(sums.read(size=8 * w * h), dtype=np.float32).reshape(-1, 2)
        out["sums"] = s if not plan.empty else np.zeros((w * h, 2), np.float32)
    if adjoint is not None:
        g = np.frombuffer(grad.read(size=4 * bins * copies), dtype=np.float32)
        out["grad"] = g.reshape(copies, bins).astype(np.float64).sum(axis=0)
        if image_adjoint:
            g = np.frombuffer(gcol.read(size=12 * bins * copies), dtype=np.float32)
            out["gcol"] = g.reshape(copies, bins, 3).astype(np.float64).sum(axis=0)
    return out
