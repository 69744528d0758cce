"""Where the samples are: the slice plan shared by the CPU reference and the GPU renderer.

Both renderers take their samples from one :class:`SlicePlan`, so they sample exactly the same
points (docs/design.md §2, "Sampling"):

* the slice planes are perpendicular to the camera's view direction ``f``; the *depth* of a point
  ``p`` is ``(p − eye)·f``;
* the planes cover the depth range of the volume's bounding box that lies in front of the eye
  (``depth > 0``): ``[d0, d1]`` with ``d0 = max(min corner depth, 0)``, ``slices`` planes at
  depths ``d0 + (k + ½)·Δs``, ``Δs = (d1 − d0)/slices``;
* a pixel's sample on plane ``k`` is where the pixel's ray crosses that plane; it counts only if
  it lies inside the box (voxel coordinates in ``[0, n − 1]`` on every axis);
* the step along a ray is ``Δs / cos θ`` (``θ`` the angle between the ray and ``f``: 1 for
  orthographic) and the opacity correction uses it, in units of the opacity unit ``u``.

This module is numpy only.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from . import validation
from .camera import Camera
from .validation import INTERPOLATIONS

__all__ = ["SlicePlan", "plan_slices", "check_bins", "check_slices", "check_interpolation",
           "opacity_table", "bin_table", "extinction", "resolve_colormap", "check_min_transmittance",
           "check_flag", "check_background", "INTERPOLATIONS", "Preparation", "prepare",
           "INFO_KEYS", "info_record", "PixelRegion", "check_region", "INTEGRATIONS",
           "check_integration", "check_substeps", "MAX_SUBSTEPS", "check_skip_threshold",
           "PREINTEGRATIONS", "is_preintegrated"]

#: The integrations along a ray: ``"sampled"`` (the paper's point samples on the slice planes),
#: ``"preintegrated"`` (exact for a value linear along each piece between voxel planes) and
#: ``"quadratic"`` (exact for a value quadratic along each piece, through its ends and its
#: middle); see :func:`vdtf.reference.segments`.
INTEGRATIONS = ("sampled", "preintegrated", "quadratic")
#: The integrations that walk the pieces between voxel planes instead of the slice planes.
PREINTEGRATIONS = ("preintegrated", "quadratic")
#: Largest ``substeps`` (equal pieces per segment of pre-integration).
MAX_SUBSTEPS = 64


def check_integration(value, name="integration"):
    """The integration along a ray: one of :data:`INTEGRATIONS`."""
    return validation.check_choice(value, name, INTEGRATIONS)


def is_preintegrated(integration):
    """Whether ``integration`` walks the pieces between voxel planes (:data:`PREINTEGRATIONS`)."""
    return integration in PREINTEGRATIONS


def check_substeps(value, name="substeps"):
    """Pieces per pre-integration segment: an integer in [1, :data:`MAX_SUBSTEPS`]."""
    return validation.check_int(value, name, minimum=1, maximum=MAX_SUBSTEPS)


def check_skip_threshold(value, name="skip_threshold"):
    """The empty-space skipping threshold: a finite opacity in [0, 1) (0 skips nothing)."""
    return validation.check_real(value, name, ge=0.0, lt=1.0)

# The checks live in vdtf.validation; these names stay importable from here.
check_bins = validation.check_bins
check_slices = validation.check_slices
check_interpolation = validation.check_interpolation
check_flag = validation.check_flag
check_background = validation.check_background


def check_min_transmittance(value):
    """Validate the early-ray-termination threshold of an image pass: a number in [0, 1)."""
    return validation.check_real(value, "min_transmittance", ge=0.0, lt=1.0)


def bin_table(value, bins, name, *, unit_interval=False):
    """A float64 ``(N,)`` table over the bins: a transfer function evaluated at the bin centres,
    or an array of ``N`` finite numbers (in ``[0, 1]`` with ``unit_interval``).

    Used for the opacity ``A``, the target ``O`` and the importance ``I`` alike; messages name
    the argument ``name``.
    """
    from .transfer import TransferFunction

    from .transfer2d import TransferFunction2D

    bins = check_bins(bins)
    if isinstance(value, TransferFunction):
        return np.asarray(value.opacity(bins), dtype=np.float64)
    if isinstance(value, TransferFunction2D):
        raise TypeError(f"{name} is a 2D transfer function ({type(value).__name__}), but this "
                        f"call takes a 1D one (a TransferFunction or an array of {bins} numbers); "
                        f"use the _2d call with bins=(Nv, Ng), e.g. visibility_histogram_2d")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a TransferFunction or an array of {bins} numbers, got "
                        f"{type(value).__name__}") from None
    if arr.shape != (bins,):
        raise ValueError(f"{name} must have shape ({bins},) to match "
                         f"bins={bins}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must hold finite numbers")
    if unit_interval and (arr.min() < 0.0 or arr.max() > 1.0):
        raise ValueError(f"{name} given as an array of opacities must lie in [0, 1]")
    return arr


def opacity_table(tf, bins):
    """The opacity ``A[b]`` at the bin centres, float64 ``(N,)``.

    ``tf`` is a :class:`~vdtf.transfer.TransferFunction` or an array of ``N`` opacities in
    ``[0, 1]`` (then ``bins`` must equal ``N``).
    """
    return bin_table(tf, bins, "tf", unit_interval=True)


def extinction(opacity):
    """Extinction per opacity unit, ``ε[b] = −ln(1 − A[b])`` (``inf`` where ``A = 1``).

    A sample with step ratio ``r = step/u`` then has ``α = 1 − exp(−ε·r) =
    1 − (1 − A)^r``, the opacity correction of design §2, computed without cancellation for tiny
    ``A`` (``-expm1``) and without ``log(0)`` for ``A = 1``.
    """
    a = np.asarray(opacity, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return -np.log1p(-a)


#: Samples of the categorical colour table handed to the renderers when ``bins`` is not known.
CATEGORICAL_SAMPLES = 4096


def resolve_colormap(colormap, tf, bins=None):
    """The colour map a render uses.

    ``colormap`` if given, else the TF's own, else, for a transfer function with a
    ``color_table`` (a :class:`~vdtf.GaussianMixture`: each bell in its own categorical colour,
    :meth:`~vdtf.GaussianMixture.color_table`), that table, else ``"viridis"``.

    Parameters
    ----------
    colormap : None, str, Colormap or array_like
    tf : TransferFunction or array_like
    bins : int, optional
        The bins the table will be sampled at: the categorical table is then evaluated at
        exactly those bin centres. Without it the table holds :data:`CATEGORICAL_SAMPLES`
        entries, which :func:`vdtf.transfer.colormap_table` interpolates linearly.

    Returns
    -------
    str, Colormap or numpy.ndarray
        What :func:`vdtf.transfer.colormap_table` accepts.
    """
    if colormap is not None:
        return colormap
    own = getattr(tf, "colormap", None)
    if own is not None:
        return own
    table = getattr(tf, "color_table", None)
    if callable(table):
        return table(CATEGORICAL_SAMPLES if bins is None else check_bins(bins))
    return "viridis"


@dataclass(frozen=True)
class SlicePlan:
    """The sampling of one (volume, camera, slices) triple; see the module docstring."""

    camera: Camera
    slices: int
    d0: float
    ds: float
    unit: float
    box_lo: np.ndarray
    box_hi: np.ndarray

    @property
    def empty(self) -> bool:
        """True when no part of the box lies in front of the camera."""
        return not self.ds > 0.0

    @property
    def depths(self) -> np.ndarray:
        """Depths of the slice planes, front to back, ``(slices,)``."""
        return self.d0 + (np.arange(self.slices) + 0.5) * self.ds


def plan_slices(volume, camera, slices=256, opacity_unit=None) -> SlicePlan:
    """Place ``slices`` view-aligned planes across ``volume`` as seen by ``camera``.

    Parameters
    ----------
    volume : Volume
    camera : Camera
        Orbit cameras are resolved against ``volume``.
    slices : int
        Number of planes (>= 1).
    opacity_unit : float, optional
        The distance ``u`` over which a voxel of opacity ``A`` blocks a fraction ``A``;
        default: the smallest voxel spacing.

    Returns
    -------
    SlicePlan
    """
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a vdtf.Camera, got {type(camera).__name__}")
    slices = check_slices(slices)
    cam = camera.resolve(volume)
    if opacity_unit is None:
        unit = float(np.min(volume.spacing))
    else:
        if isinstance(opacity_unit, bool) or not isinstance(opacity_unit, numbers.Real) \
                or not math.isfinite(opacity_unit) or opacity_unit <= 0:
            raise ValueError(f"opacity_unit must be a finite distance > 0, got {opacity_unit!r}")
        unit = float(opacity_unit)
    lo, hi = (np.asarray(b, dtype=np.float64) for b in volume.bounds)
    corners = np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    depth = (corners - cam.eye) @ cam.forward
    d0 = max(float(depth.min()), 0.0)
    d1 = float(depth.max())
    ds = (d1 - d0) / slices if d1 > d0 else 0.0
    return SlicePlan(camera=cam, slices=slices, d0=d0, ds=ds, unit=unit, box_lo=lo, box_hi=hi)


@dataclass(frozen=True)
class Preparation:
    """What every backend derives from one call's arguments before it samples anything.

    Made by :func:`prepare`, the one preparation step of :mod:`vdtf.reference` and of the GPU
    renderer, so that both validate alike and sample exactly the same plan.

    Attributes
    ----------
    volume : Volume
    bins : int
        ``N``.
    plan : SlicePlan
        Slice planes, resolved camera (with its final image size) and opacity unit.
    opacity : ndarray, shape (N,)
        ``A[b]``, the TF at the bin centres.
    extinction : ndarray, shape (N,)
        ``ε[b] = −ln(1 − A[b])`` (:func:`extinction`).
    interpolation : str
    region : PixelRegion or None
        The pixels a histogram covers (``None``: all).
    integration : str
        One of :data:`INTEGRATIONS`.
    substeps : int
        Equal pieces per pre-integration segment (1 with ``"sampled"``).
    bins_2d : (int, int) or None
        ``(Nv, Ng)`` of a 2D transfer function: then ``bins = Nv·Ng`` and the tables are
        flattened, bin ``b·Ng + c`` (:mod:`vdtf.transfer2d`).
    """

    volume: object
    bins: int
    plan: SlicePlan
    opacity: np.ndarray
    extinction: np.ndarray
    interpolation: str
    region: "PixelRegion | None" = None
    integration: str = "sampled"
    substeps: int = 1
    bins_2d: "tuple | None" = None

    @property
    def size(self):
        """Image size ``(width, height)`` in pixels."""
        return self.plan.camera.size


def prepare(volume, tf, camera, *, bins=256, slices=256, interpolation="linear",
            opacity_unit=None, size=None, region=None, integration="sampled",
            substeps=1) -> Preparation:
    """Validate one call's arguments and derive its slice plan and tables.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction or array_like of shape (bins,)
        Opacity transfer function or the opacity table itself.
    camera : Camera
    bins, slices : int
    interpolation : {"linear", "nearest"}
    opacity_unit : float, optional
    size : (int, int), optional
        Image size ``(width, height)`` that overrides the camera's (a renderer's ``size``).
    region : tuple of 4 ints or ndarray of bool, optional
        The pixels to measure, see :func:`check_region`.
    integration : {"sampled", "preintegrated", "quadratic"}
        Point samples on the slice planes, or the exact integral of a value linear
        (``"preintegrated"``) or quadratic (``"quadratic"``) along each piece between voxel
        planes (:func:`vdtf.reference.segments`).
    substeps : int
        With ``"preintegrated"`` or ``"quadratic"``: each segment between voxel planes and slab boundaries is cut
        into this many equal pieces (>= 1).

    Returns
    -------
    Preparation

    Raises
    ------
    TypeError, ValueError
        For a bad argument, naming it.
    """
    from .volume import Volume

    if not isinstance(volume, Volume):
        raise TypeError(f"volume must be a vdtf.Volume, got {type(volume).__name__}")
    bins = check_bins(bins)
    check_interpolation(interpolation)
    check_integration(integration)
    substeps = check_substeps(substeps)
    if size is not None:
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a vdtf.Camera, got {type(camera).__name__}")
        camera = camera.with_size(size)
    plan = plan_slices(volume, camera, slices, opacity_unit)
    a = opacity_table(tf, bins)
    return Preparation(volume=volume, bins=bins, plan=plan, opacity=a, extinction=extinction(a),
                       interpolation=interpolation,
                       region=check_region(region, plan.camera.size), integration=integration,
                       substeps=substeps)


#: The keys of every histogram's and gradient's ``info`` record, from every backend.
INFO_KEYS = ("method", "bins", "slices", "slice_spacing", "first_depth", "opacity_unit",
             "interpolation", "size", "region", "samples", "seconds", "renderer",
             "integration", "skipped", "downsampled")


def info_record(prep, *, method, renderer, seconds=None, samples=None, skipped=0.0,
                downsampled=None):
    """The ``info`` dict of a visibility histogram, the same keys (:data:`INFO_KEYS`) from every
    backend and every call.

    Parameters
    ----------
    prep : Preparation
    method : str
        The method that ran (``"reference"``, ``"compute"``, ``"scatter"``, ``"gather"``).
    renderer : str
        The backend's ``description``.
    seconds : float, optional
        Wall time of the sampling passes.
    samples : int, optional
        Samples composited (``None`` where a backend does not count them); with
        ``"preintegrated"`` the pieces composited (one per segment and bin it crosses).
    skipped : float
        The fraction of the volume's bricks that empty-space skipping left out (0: none).
    downsampled : tuple of int, optional
        The dims ``(nx, ny, nz)`` a GPU renderer drew instead of the volume's, when the volume
        went up downsampled to fit its memory budget (``Renderer(on_large="downsample")``);
        ``None``: the volume itself.

    Notes
    -----
    ``info["region"]`` is ``None`` for the whole image, else the box ``(x0, y0, x1, y1)`` of
    the region's pixels (:attr:`PixelRegion.box`).
    """
    plan = prep.plan
    return {"method": method, "bins": prep.bins, "slices": plan.slices,
            "slice_spacing": plan.ds, "first_depth": plan.d0, "opacity_unit": plan.unit,
            "interpolation": prep.interpolation, "size": plan.camera.size,
            "region": None if prep.region is None else prep.region.box,
            "samples": None if samples is None else int(samples),
            "seconds": None if seconds is None else float(seconds), "renderer": renderer,
            "integration": prep.integration, "skipped": float(skipped),
            "downsampled": None if downsampled is None else tuple(int(v) for v in downsampled)}


@dataclass(frozen=True)
class PixelRegion:
    """The pixels a region visibility histogram covers (:func:`check_region`).

    Attributes
    ----------
    box : tuple of 4 ints
        ``(x0, y0, x1, y1)``, half-open: columns ``x0 .. x1 − 1`` and rows ``y0 .. y1 − 1``,
        row 0 at the top of the image (as in the array ``render`` returns). For a mask, the
        smallest box around its pixels.
    mask : ndarray of bool, shape (H, W), or None
        The pixels inside ``box`` that count (``None``: all of them). Rows as ``box``.
    """

    box: tuple
    mask: "np.ndarray | None" = None

    def pixels(self, size):
        """Flat indices (row-major over ``(H, W)``, row 0 at the top) of the region's pixels."""
        w, h = size
        if self.mask is not None:
            return np.flatnonzero(self.mask.reshape(-1))
        x0, y0, x1, y1 = self.box
        rows = np.arange(y0, y1)
        cols = np.arange(x0, x1)
        return (rows[:, None] * w + cols[None, :]).reshape(-1)


def check_region(region, size):
    """Validate the ``region`` of a visibility histogram for an image of ``size = (W, H)``.

    Parameters
    ----------
    region : None, (x0, y0, x1, y1) or ndarray of bool, shape (H, W)
        A pixel rectangle, half-open: columns ``x0 .. x1 − 1``, rows ``y0 .. y1 − 1``, with
        ``0 <= x0 < x1 <= W`` and ``0 <= y0 < y1 <= H``; row 0 is the top row of the image
        that :meth:`vdtf.Renderer.render` and :func:`vdtf.reference.render` return (so
        ``img[y0:y1, x0:x1]`` are its pixels). Or a boolean mask shaped like the image
        (``True``: the pixel counts), with at least one ``True``. ``None``: the whole image.

    Returns
    -------
    PixelRegion or None
        ``None`` for ``None``; a rectangle that covers the whole image also gives
        ``PixelRegion((0, 0, W, H))``.

    Raises
    ------
    TypeError
        For a region that is neither 4 integers nor a boolean array.
    ValueError
        For a rectangle outside the image or empty, or a mask of the wrong shape or with no
        pixel set.

    Examples
    --------
    >>> check_region((0, 2, 4, 3), (4, 3)).box
    (0, 2, 4, 3)
    >>> m = np.zeros((3, 4), bool); m[1, 2] = True
    >>> check_region(m, (4, 3)).box
    (2, 1, 3, 2)
    """
    if region is None:
        return None
    w, h = size
    if isinstance(region, np.ndarray) and (region.ndim != 1 or region.dtype == np.bool_):
        if region.dtype != np.bool_:
            raise TypeError(f"region given as a mask must be a boolean array of shape ({h}, {w}) "
                            f"(rows, columns), got dtype {region.dtype}")
        if region.shape != (h, w):
            raise ValueError(f"region mask must have the image's shape ({h}, {w}) (rows, "
                             f"columns), got {region.shape}")
        rows = np.flatnonzero(region.any(axis=1))
        cols = np.flatnonzero(region.any(axis=0))
        if rows.size == 0:
            raise ValueError("region mask is empty: it selects no pixel")
        box = (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
        mask = np.array(region, dtype=bool)
        return PixelRegion(box, None if mask[box[1]:box[3], box[0]:box[2]].all() else mask)
    try:
        values = tuple(region)
    except TypeError:
        values = None
    if values is None or len(values) != 4 or not all(
            isinstance(v, (numbers.Integral, np.integer)) and not isinstance(v, (bool, np.bool_))
            for v in values):
        raise TypeError(f"region must be None, a pixel rectangle (x0, y0, x1, y1) of 4 integers "
                        f"or a boolean ({h}, {w}) mask, got {region!r}")
    x0, y0, x1, y1 = (int(v) for v in values)
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise ValueError(f"region (x0, y0, x1, y1) = {(x0, y0, x1, y1)} must satisfy "
                         f"0 <= x0 < x1 <= {w} and 0 <= y0 < y1 <= {h} (half-open, inside the "
                         f"{w}x{h} image, not empty)")
    return PixelRegion((x0, y0, x1, y1))
