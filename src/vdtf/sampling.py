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

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np

from . import validation
from .camera import Camera
from .validation import INTERPOLATIONS

__all__ = ["Sampling", "check_sampling", "VH_TOLERANCE", "IMAGE_TOLERANCE", "SlicePlan", "plan_slices", "check_bins", "check_slices", "check_interpolation",
           "opacity_table", "bin_table", "extinction", "resolve_colormap", "check_min_transmittance",
           "check_flag", "check_background", "INTERPOLATIONS", "Preparation", "prepare",
           "INFO_KEYS", "info_record", "PixelRegion", "check_region", "INTEGRATIONS",
           "check_integration", "check_substeps", "MAX_SUBSTEPS", "check_skip_threshold",
           "PREINTEGRATIONS", "is_preintegrated"]

# The checks live in vdtf.validation; these names stay importable from here.
INTEGRATIONS = validation.INTEGRATIONS
PREINTEGRATIONS = validation.PREINTEGRATIONS
MAX_SUBSTEPS = validation.MAX_SUBSTEPS
check_integration = validation.check_integration
check_substeps = validation.check_substeps
check_skip_threshold = validation.check_skip_threshold
check_min_transmittance = validation.check_min_transmittance
check_bins = validation.check_bins
check_slices = validation.check_slices
check_interpolation = validation.check_interpolation
check_flag = validation.check_flag
check_background = validation.check_background


def is_preintegrated(integration):
    """Whether ``integration`` walks the pieces between voxel planes (:data:`PREINTEGRATIONS`)."""
    return integration in PREINTEGRATIONS


#: Default tolerance of a visibility histogram (and of the energy, its gradient and the
#: optimizer) under ``slices="auto"``: the relative L1 distance ``Σ|VH − VH*|/Σ VH*`` to the
#: converged histogram. At 2e-3 a bell's share is right to a fifth of a percentage point.
VH_TOLERANCE = 2e-3
#: Default tolerance of an image under ``slices="auto"``: the mean absolute RGBA error against
#: the converged image (1e-3: a quarter of an 8-bit level).
IMAGE_TOLERANCE = 1e-3


@dataclass(frozen=True, eq=False)
class Sampling:
    """How a call integrates along its rays: one frozen value every layer passes on whole.

    Every backend method (:meth:`vdtf.Renderer.visibility_histogram`, ``render``,
    ``visibility_gradient``, ``transmittance``; the same on :class:`vdtf.ReferenceRenderer`),
    :func:`vdtf.energy.evaluate`, :func:`vdtf.optimize`, :func:`vdtf.explore`, the batch runs and
    the command line take ``sampling=``; their individual keywords (``bins=``, ``slices=``, ...)
    are merged into it (:meth:`merge`), so a field added here reaches every layer.

    Parameters
    ----------
    bins : int, (int, int) or None
        ``N`` bins of a 1D histogram, or ``(Nv, Ng)`` of a 2D one (value × gradient magnitude);
        ``None``: 256 for a 1D transfer function, ``(256, 64)`` for a 2D one.
    slices : int or "auto"
        View-aligned slice planes across the volume's depth, or ``"auto"`` (default): the
        backend picks the integration, the slices and the substeps that meet ``tolerance`` at
        the least cost (:mod:`vdtf.accuracy`). A fixed ``slices=N`` means exactly ``N``.
    tolerance : float, optional
        The error ``"auto"`` must meet: the relative L1 distance of the VH to the converged one
        (default :data:`VH_TOLERANCE`) or, for an image, its mean absolute RGBA error
        (default :data:`IMAGE_TOLERANCE`). At least :data:`vdtf.validation.MIN_TOLERANCE`.
    integration : {"auto", "sampled", "preintegrated", "quadratic"}
        Point samples on the slice planes (the paper's method), or the exact integral of a value
        linear or quadratic along each piece between voxel planes. ``"auto"`` (default): chosen
        with the slices under ``slices="auto"``, else ``"sampled"``.
    substeps : int, optional
        Equal pieces per pre-integration segment (``None``: chosen under ``"auto"``, else 1).
    interpolation : {"linear", "nearest"}
    opacity_unit : float, optional
        The distance ``u`` of the opacity correction (default: the smallest voxel spacing).
    skip_threshold : float
        Empty-space skipping: bricks whose largest opacity is below this are left out (0, the
        default, skips nothing).
    histogram_method : str
        The histogram pass: ``"auto"``, ``"compute"``, ``"scatter"``, ``"gather"`` on the GPU,
        ``"auto"``/``"reference"`` on the reference.
    min_transmittance : float
        Early ray termination of image passes (histograms never stop early).
    region : (x0, y0, x1, y1), ndarray of bool or None
        The pixels a histogram or gradient measures (:func:`check_region`).

    Examples
    --------
    >>> s = Sampling(bins=64, slices=128)
    >>> s.slices, s.integration, s.resolved().integration
    (128, 'auto', 'sampled')
    >>> Sampling.merge(s, slices=32, bins=None).slices
    32
    >>> Sampling(slices=0)
    Traceback (most recent call last):
        ...
    ValueError: slices must be an integer in [1, 65536], got 0 (int)
    """

    bins: object = None
    slices: object = "auto"
    tolerance: object = None
    integration: str = "auto"
    substeps: object = None
    interpolation: str = "linear"
    opacity_unit: object = None
    skip_threshold: float = 0.0
    histogram_method: str = "auto"
    min_transmittance: float = 1e-6
    region: object = None

    def __post_init__(self):
        set_ = object.__setattr__
        if self.bins is not None:
            set_(self, "bins", validation.check_bins_any(self.bins))
        set_(self, "slices", validation.check_slices_or_auto(self.slices))
        set_(self, "tolerance", validation.check_tolerance(self.tolerance))
        set_(self, "integration", check_integration(self.integration, allow_auto=True))
        set_(self, "substeps", check_substeps(self.substeps, allow_none=True))
        check_interpolation(self.interpolation)
        set_(self, "opacity_unit", validation.check_opacity_unit(self.opacity_unit))
        set_(self, "skip_threshold", check_skip_threshold(self.skip_threshold))
        if not isinstance(self.histogram_method, str):
            raise TypeError(f"histogram_method must be a string naming the histogram pass, got "
                            f"{validation.describe(self.histogram_method)}")
        set_(self, "min_transmittance", check_min_transmittance(self.min_transmittance))
        region = self.region
        if isinstance(region, np.ndarray):
            region = np.array(region)
            region.setflags(write=False)
            set_(self, "region", region)
        elif region is not None:
            try:
                set_(self, "region", tuple(region))
            except TypeError:
                raise TypeError(f"region must be None, a pixel rectangle (x0, y0, x1, y1) or a "
                                f"boolean mask, got {validation.describe(region)}") from None

    # ---- building ---------------------------------------------------------------------------

    @classmethod
    def fields(cls) -> tuple:
        """The field names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def merge(cls, sampling=None, /, **overrides) -> "Sampling":
        """``sampling`` (default ``Sampling()``) with the given keywords replacing its fields.

        A keyword given as ``None`` is left out (every call's keywords default to ``None``,
        "not given"). ``method`` is the old spelling of ``histogram_method``.

        Raises
        ------
        TypeError
            For ``sampling`` that is not a :class:`Sampling`, or a keyword that is not a field.
        """
        if sampling is None:
            sampling = cls()
        elif not isinstance(sampling, cls):
            raise TypeError(f"sampling must be a vdtf.Sampling or None, got "
                            f"{validation.describe(sampling)}")
        names = cls.fields()
        given = {}
        for key, value in overrides.items():
            if key not in names:
                raise TypeError(f"unexpected sampling keyword {key!r}; a vdtf.Sampling has "
                                f"{', '.join(names)}")
            if value is not None:
                given[key] = value
        return dataclasses.replace(sampling, **given) if given else sampling

    def replace(self, **changes) -> "Sampling":
        """A copy with ``changes`` (validated as the constructor does)."""
        return dataclasses.replace(self, **changes)

    # ---- reading ----------------------------------------------------------------------------

    @property
    def auto(self) -> bool:
        """Whether the backend picks the plan (``slices="auto"``)."""
        return self.slices == "auto"

    def bins_for(self, tf):
        """The bins of a call with transfer function ``tf``: :attr:`bins`, or the default
        for the kind of ``tf`` (``(256, 64)`` for a 2D one, else 256)."""
        if self.bins is not None:
            return self.bins
        return (256, 64) if getattr(tf, "ndim", 1) == 2 else 256

    def is_2d(self, tf) -> bool:
        """Whether a call with ``tf`` is two-dimensional (a 2D transfer function or pair
        bins)."""
        return not isinstance(self.bins_for(tf), int)

    def resolved(self, *, slices=256, integration="sampled", substeps=1) -> "Sampling":
        """A fixed plan: ``"auto"`` fields replaced by the given values (the plan a call runs
        when it cannot or need not estimate)."""
        return dataclasses.replace(
            self, slices=slices if self.auto else self.slices,
            integration=integration if self.integration == "auto" else self.integration,
            substeps=substeps if self.substeps is None else self.substeps)

    def tolerance_for(self, goal) -> float:
        """The tolerance of ``goal`` (``"histogram"`` or ``"image"``)."""
        if self.tolerance is not None:
            return self.tolerance
        return IMAGE_TOLERANCE if goal == "image" else VH_TOLERANCE

    def as_dict(self) -> dict:
        """The fields as a dict (the region as a box or ``"mask"``), for reports and JSON."""
        out = {name: getattr(self, name) for name in self.fields()}
        if isinstance(self.region, np.ndarray):
            out["region"] = "mask"
        return out

    def __eq__(self, other):
        if not isinstance(other, Sampling):
            return NotImplemented
        a, b = self.as_dict(), other.as_dict()
        if isinstance(self.region, np.ndarray) or isinstance(other.region, np.ndarray):
            if not (isinstance(self.region, np.ndarray) and isinstance(other.region, np.ndarray)
                    and np.array_equal(self.region, other.region)):
                return False
        return a == b

    __hash__ = None

    def __repr__(self):
        parts = []
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                parts.append(f"{f.name}=<mask {v.shape}>")
            elif v != f.default:
                parts.append(f"{f.name}={v!r}")
        return f"Sampling({', '.join(parts)})"


def check_sampling(sampling, name="sampling"):
    """``None`` (the defaults) or a :class:`Sampling`."""
    if sampling is None or isinstance(sampling, Sampling):
        return sampling
    raise TypeError(f"{name} must be a vdtf.Sampling or None, got "
                    f"{validation.describe(sampling)}")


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


def prepare(volume, tf, camera, *, sampling=None, size=None, **fields) -> Preparation:
    """Validate one call's arguments and derive its slice plan and tables.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction or array_like of shape (bins,)
        Opacity transfer function or the opacity table itself.
    camera : Camera
    sampling : Sampling, optional
        A fixed plan (``slices`` an integer; ``integration`` ``"auto"`` means ``"sampled"``,
        ``substeps`` ``None`` means 1); ``**fields`` replace its fields (:meth:`Sampling.merge`).
        ``bins`` must be a single count here: 2D calls flatten their table first.
    size : (int, int), optional
        Image size ``(width, height)`` that overrides the camera's (a renderer's ``size``).

    Returns
    -------
    Preparation

    Raises
    ------
    TypeError, ValueError
        For a bad argument, naming it.
    """
    s = Sampling.merge(sampling, **fields)
    if s.auto:
        raise ValueError("prepare() needs a fixed plan (slices an integer); slices='auto' is "
                         "resolved by the backend first")
    s = s.resolved()
    bins = 256 if s.bins is None else s.bins
    slices, interpolation, opacity_unit = s.slices, s.interpolation, s.opacity_unit
    region, integration, substeps = s.region, s.integration, s.substeps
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
             "integration", "skipped", "downsampled", "substeps", "tolerance", "error_estimate",
             "auto", "bricks")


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
    the region's pixels (:attr:`PixelRegion.box`). Under ``slices="auto"`` the backend fills
    ``tolerance``, ``error_estimate`` (the estimated relative L1 error of this VH against the
    converged one) and ``auto`` (the :class:`vdtf.accuracy.AutoReport`); ``bricks`` is the
    number of bricks the passes ran over (1: the volume in one piece).
    """
    plan = prep.plan
    return {"method": method, "bins": prep.bins, "slices": plan.slices,
            "slice_spacing": plan.ds, "first_depth": plan.d0, "opacity_unit": plan.unit,
            "interpolation": prep.interpolation, "size": plan.camera.size,
            "region": None if prep.region is None else prep.region.box,
            "samples": None if samples is None else int(samples),
            "seconds": None if seconds is None else float(seconds), "renderer": renderer,
            "integration": prep.integration, "skipped": float(skipped),
            "downsampled": None if downsampled is None else tuple(int(v) for v in downsampled),
            "substeps": prep.substeps, "tolerance": None, "error_estimate": None, "auto": None,
            "bricks": 1}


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
