"""The editors' state and what they compute, without a widget (the model of :mod:`vdtf.widgets`).

:class:`EditorModel` holds what :class:`~vdtf.widgets.TransferFunctionEditor` edits: the transfer
function, the user's target opacity ``O`` (paper eq. 5), the screen region, the camera, the β
weights and the sampling. It computes what the editor shows (the image, the visibility
histogram of the whole image and of the region, each bell's share of the visibility) and runs
:func:`vdtf.optimize` and :func:`vdtf.explore` from that state. :class:`Editor2DModel` does the
same for :class:`~vdtf.widgets.TransferFunction2DEditor`.

Neither imports ``ipywidgets``: a script or a test can drive them alone, and the editors
(:mod:`vdtf.widgets.view`) only turn widget events into their calls and draw their results.
"""

from __future__ import annotations

import time

import numpy as np

from .. import plot as _plot
from ..backend import open_renderer  # noqa: F401 (vdtf.widgets re-exports it)
from ..backend import render as _render
from ..camera import Camera
from ..transfer import GaussianMixture
from ..validation import check_color
from ..volume import Volume

__all__ = ["EditorModel", "Editor2DModel", "PARAMS", "PARAMS_2D"]

#: The parameters of a 1D bell, in the order of θ = (μ, σ, a) (the editor's slider keys).
PARAMS = ("mean", "width", "amplitude")
#: The prefixes of :attr:`vdtf.GaussianMixture.param_names` for each key of :data:`PARAMS`.
_NAMES = {"mean": "mean", "width": "sigma", "amplitude": "amplitude"}
#: The parameters of a 2D bell, in the order of its θ: its centre on the value and the gradient
#: axes, its widths on both, and its peak.
PARAMS_2D = ("mean_value", "mean_gradient", "width_value", "width_gradient", "amplitude")


class _Model:
    """What both models hold alike: the volume, the image size, the colours, the camera, the β
    weights and the backend, which :meth:`close` releases when the model created it."""

    def _setup(self, volume, camera, size, colormap, background, weights):
        """Check and keep the arguments both models take alike (the camera defaults to
        ``Camera.orbit(30, 20)``; the image size replaces the camera's)."""
        if not isinstance(volume, Volume):
            raise TypeError(f"volume must be a vdtf.Volume, got {type(volume).__name__}")
        if camera is None:
            camera = Camera.orbit(30, 20, size=size)
        elif not isinstance(camera, Camera):
            raise TypeError(f"camera must be a vdtf.Camera or None, got {type(camera).__name__}")
        self.weights = weights
        self.volume = volume
        self.size = tuple(int(s) for s in size)
        self.colormap = colormap
        self.background = check_color(background, "background")
        self._camera = camera.with_size(self.size)

    def _take_sampling(self, sampling, defaults, **given):
        """Keep ``sampling`` (a :class:`vdtf.Sampling`: every field the passes take) as the
        base of :attr:`sampling`, and set the editor's own live fields (``bins``, ``slices``,
        ``integration``, ``tolerance``, which its controls change) from the keywords, else
        from ``sampling``, else from ``defaults``."""
        from ..sampling import Sampling

        base = Sampling.merge(sampling, **{k: v for k, v in given.items() if v is not None})
        for name, default in defaults.items():
            value = getattr(base, name)
            if given.get(name) is None and (sampling is None or value is None):
                value = default
            setattr(self, name, value)
        self._base_sampling = base

    @property
    def sampling(self):
        """The :class:`vdtf.Sampling` of every pass: the one given (``sampling=``) with the
        editor's live ``bins``, ``slices``, ``integration`` and ``tolerance``; the region is
        the editor's own (:attr:`region`)."""
        return self._base_sampling.replace(bins=self.bins, slices=self.slices,
                                           integration=self.integration,
                                           tolerance=self.tolerance, region=None)

    def _design(self, fn, **kwargs):
        """``fn`` (:func:`vdtf.optimize` or :func:`vdtf.explore`) from the current TF with the
        model's backend, target, weights and sampling unless ``kwargs`` give them; its result
        becomes the TF (``O`` stays) and :attr:`last_result`, and the plans are chosen again
        for it."""
        kwargs.setdefault("target", self._target)
        kwargs.setdefault("weights", self.weights)
        kwargs.setdefault("sampling", self.sampling)
        kwargs.setdefault("renderer", self._renderer)
        res = fn(self.volume, self._tf, self._camera, **kwargs)
        self.last_result = res
        self.set_tf(res.tf, target=False)
        self.refine()
        return res

    def _open(self, renderer):
        from ..backend import as_backend

        self._renderer, self._owns_renderer = as_backend(renderer, shared=False)
        self._description = getattr(self._renderer, "description",
                                    type(self._renderer).__name__)
        self.closed = False
        self._plans = {}

    # ------------------------------------------------------------------ plans
    def _plan_key(self, goal):
        s = self.sampling
        return (goal, repr(s.replace(region=None)), repr(self._camera),
                bool(getattr(self, "shading", False)))

    def plan(self, goal="histogram"):
        """The fixed plan the next :meth:`compute` runs for ``goal`` (``"histogram"`` or
        ``"image"``): the sampling itself when its slices are fixed, else the plan ``"auto"``
        chose at the last :meth:`refine` (``None`` before the first)."""
        s = self.sampling
        if not s.auto:
            return s.resolved()
        return self._plans.get(self._plan_key(goal))

    def refine(self):
        """Choose the plans again for the current transfer function at the next
        :meth:`compute` (slider moves reuse the plans chosen when the view, the sampling or
        the bells last changed: they stay within the tolerance while a bell moves a little,
        and a call to ``refine`` brings them back to it)."""
        self._plans.clear()

    def _run(self, goal, call):
        """``call(sampling)`` with the plan of ``goal``; the first under ``"auto"`` chooses it
        (from the result's ``info``) and keeps it."""
        plan = self.plan(goal)
        out = call(self.sampling if plan is None else plan)
        if plan is None:
            info = getattr(out, "info", None) or {}
            if isinstance(info.get("slices"), int):
                self._plans[self._plan_key(goal)] = self.sampling.replace(
                    slices=info["slices"], integration=info.get("integration") or "sampled",
                    substeps=info.get("substeps") or 1, region=None)
        return out

    @property
    def camera(self) -> Camera:
        """The current camera (its size is the image's)."""
        return self._camera

    @property
    def weights(self) -> tuple:
        """The optimizer's ``(β1, β2, β3)`` (paper eq. 8), 3 floats."""
        return self._weights

    @weights.setter
    def weights(self, weights):
        weights = tuple(float(b) for b in weights)
        if len(weights) != 3:
            raise ValueError(f"weights must be 3 numbers (β1, β2, β3), got {weights!r}")
        self._weights = weights

    @property
    def backend(self):
        """The backend in use (:class:`vdtf.Renderer` or :class:`vdtf.ReferenceRenderer`);
        ``None`` once :meth:`close` has run. Its ``description`` says which it is."""
        return self._renderer

    @property
    def renderer(self):
        """The backend in use: the same object as :attr:`backend`."""
        return self._renderer

    @property
    def backend_description(self) -> str:
        """What the backend is: ``"gpu: <GL renderer string>"`` or ``"reference (numpy)"``
        (its ``description``, as :func:`vdtf.backend.open_renderer` reports it; kept after
        :meth:`close`)."""
        return self._description

    def close(self):
        """Release the backend if this model created it. Idempotent."""
        if self.closed:
            return
        self.closed = True
        if self._owns_renderer and self._renderer is not None:
            self._renderer.release()
        self._renderer = None


class EditorModel(_Model):
    """The state of the 1D transfer-function editor and what it computes, without widgets.

    Parameters
    ----------
    volume : Volume
    camera : Camera, optional
        The starting view; default ``Camera.orbit(30, 20)``. Its size is replaced by ``size``.
    tf : GaussianMixture, optional
        The starting transfer function; default :func:`vdtf.presets.default_tf` for the volume.
        It is also the target opacity ``O`` (paper eq. 5).
    renderer : None, "auto", "gpu", "reference" or Renderer, optional
        As :func:`vdtf.backend.open_renderer` resolves it; a renderer created here is released
        by :meth:`close`.
    sampling : Sampling, optional
        Every field the passes take; ``bins``, ``slices``, ``integration`` and ``tolerance``
        replace its fields, and the region is the model's own (``region=``).
    bins : int, optional
        Histogram bins (and TF table size; default 128).
    slices : int or "auto", optional
        View-aligned slices (default ``"auto"``).
    size : (int, int), optional
        Image size ``(width, height)`` in pixels.
    colormap : str or array_like, optional
        Colour map of the image.
    background : colour, optional
        Behind the image.
    weights : sequence of 3 float, optional
        ``(β1, β2, β3)`` of the optimizer.
    region : (x0, y0, x1, y1), bool array (H, W) or None, optional
        See :attr:`region`.
    shading : bool, optional
        Headlight shading of the image (:attr:`shading`).
    integration : {"sampled", "preintegrated", "quadratic"}, optional
        How every pass and the optimizer integrate along the rays.

    Attributes
    ----------
    volume : Volume
    size : (int, int)
    colormap, background
        Of the image.
    bins, slices : int
        The sampling of every pass.
    integration : str
        ``"sampled"``, ``"preintegrated"`` or ``"quadratic"``.
    shading : bool
        Whether :meth:`compute` shades the image (the VH does not depend on it).
    backend : Renderer or ReferenceRenderer
        The backend object (also :attr:`renderer`); :attr:`backend_description` says which.
    vh : VisibilityHistogram or None
        The whole image's VH after :meth:`compute`.
    region_vh : VisibilityHistogram or None
        The VH of :attr:`region`, or ``None`` without a region.
    image : vdtf.plot.Image or None
        The image after :meth:`compute`.
    shares : numpy.ndarray
        Each bell's share of the visibility (zeros until :meth:`compute` runs, and again when
        the number of bells changes).
    last_result : OptimizeResult or ExploreResult or None
        What :meth:`optimize` or :meth:`explore` returned last.

    Examples
    --------
    >>> import vdtf
    >>> from vdtf.widgets.model import EditorModel
    >>> vol = vdtf.datasets.box((12, 12, 12), value=1.0, margin=2)
    >>> m = EditorModel(vol, tf=vdtf.GaussianMixture([0.9], [0.1], [0.3]),
    ...                 renderer="reference", size=(24, 24), bins=32, slices=24)
    >>> sorted(m.compute())
    ['histogram', 'region', 'render']
    >>> before = m.vh.total
    >>> m.set_parameter(0, "amplitude", 0.9)
    >>> m.target == m.tf
    True
    >>> _ = m.compute()
    >>> bool(m.vh.total > before)
    True
    >>> m.close()
    """

    def __init__(self, volume, camera=None, tf=None, renderer=None, *, bins=None, slices=None,
                 size=(256, 256), colormap=None, background=_plot.DEFAULT_BACKGROUND,
                 weights=(0.5, 0.5, 1.0), region=None, shading=False,
                 integration=None, tolerance=None, sampling=None):
        from ..sampling import check_flag
        from ..validation import check_bins

        self._setup(volume, camera, size, colormap, background, weights)
        if tf is None:
            from ..presets import default_tf

            tf = default_tf(volume)
        if not isinstance(tf, GaussianMixture):
            raise TypeError(f"tf must be a vdtf.GaussianMixture (the editor has one slider row "
                            f"per Gaussian), got {type(tf).__name__}")
        self._take_sampling(sampling, dict(bins=128, slices="auto", integration="auto",
                                           tolerance=None),
                            bins=bins, slices=slices, integration=integration,
                            tolerance=tolerance)
        self.bins = check_bins(self.bins)
        self._tf = tf
        self._target = tf
        self.shading = check_flag(shading, "shading")
        self._region = None
        self._region = self._check_region(region)      # before a renderer is opened
        self._open(renderer)
        self.vh = None
        self.region_vh = None
        self.image = None
        self.shares = np.zeros(tf.n_components)
        self.last_result = None

    # ------------------------------------------------------------------ state
    @property
    def tf(self) -> GaussianMixture:
        """The current transfer function (set it with :meth:`set_tf`)."""
        return self._tf

    def set_tf(self, tf, *, target):
        """Make ``tf`` the current transfer function; ``target=True`` makes it ``O`` too (a
        change by hand). A new number of bells resets :attr:`shares` to zeros."""
        if not isinstance(tf, GaussianMixture):
            raise TypeError(f"tf must be a vdtf.GaussianMixture, got {type(tf).__name__}")
        if tf.n_components != len(self.shares):
            self.shares = np.zeros(tf.n_components)
        self._tf = tf
        if target:
            self._target = tf

    @property
    def target(self) -> GaussianMixture:
        """The user's opacity ``O`` (paper eq. 5): the TF as last set by hand."""
        return self._target

    @target.setter
    def target(self, tf):
        if not isinstance(tf, GaussianMixture):
            raise TypeError(f"target must be a vdtf.GaussianMixture, got {type(tf).__name__}")
        self._target = tf

    @property
    def region(self):
        """The screen region whose VH :meth:`compute` measures too, or ``None``.

        A pixel rectangle ``(x0, y0, x1, y1)`` (columns ``x0 <= x < x1``, rows
        ``y0 <= y < y1``, row 0 at the top, inside the image, not empty) or a boolean
        ``(H, W)`` mask (kept as a read-only copy), checked by
        :func:`vdtf.sampling.check_region`.
        """
        return self._region

    @region.setter
    def region(self, region):
        self._region = self._check_region(region)

    def _check_region(self, region):
        from ..sampling import check_region

        checked = check_region(region, self.size)
        if checked is None:
            return None
        if isinstance(region, np.ndarray) and region.dtype == np.bool_:
            mask = region.copy()
            mask.setflags(write=False)
            return mask
        return tuple(int(v) for v in checked.box)


    def set_view(self, azimuth, elevation):
        """Orbit the camera to ``azimuth``/``elevation`` (degrees), keeping its projection,
        field of view, distance and size."""
        c = self._camera
        self._camera = Camera.orbit(float(azimuth), float(elevation), distance=c.distance,
                                    projection=c.projection, fov=c.fov, size=self.size,
                                    height=c.height)

    def set_parameter(self, i, key, value):
        """Set parameter ``key`` (one of :data:`PARAMS`) of bell ``i`` to ``value``: a change
        by hand, so the new TF is ``O`` too. Raises ``ValueError`` for a value the mixture
        refuses (the TF stays)."""
        theta = self._tf.params
        theta[3 * i + PARAMS.index(key)] = float(value)
        self.set_tf(self._tf.with_params(theta), target=True)

    def add_component(self, mean=0.5, sigma=0.05, amplitude=0.2):
        """Append a bell (a change by hand)."""
        self.set_tf(self._tf.add_component(mean, sigma, amplitude), target=True)
        self.refine()

    def remove_component(self, i):
        """Remove bell ``i`` (a change by hand); ``ValueError`` for the last one left."""
        if self._tf.n_components == 1:
            raise ValueError("a mixture needs at least one Gaussian; add another one first")
        self.set_tf(self._tf.remove_component(i), target=True)
        self.refine()

    def reset(self):
        """Go back to the target opacity ``O``."""
        self.set_tf(self._target, target=False)
        self.refine()

    # ------------------------------------------------------------------ computing
    def compute(self):
        """Render the image and measure the VH (and the region's) for the current state.

        Sets :attr:`image`, :attr:`vh`, :attr:`region_vh` and :attr:`shares`. With a region,
        :attr:`vh` is the sum of the region's VH and the VH of the rest of the image: the VHs
        of a partition of the image add up to the whole image's (to rounding; paper eq. 4 sums
        over pixels), so a region costs no extra pass.

        Returns
        -------
        dict
            Seconds taken by its parts: ``render``, ``histogram`` (the whole image's, or the
            rest's with a region) and ``region`` (0 without a region).
        """
        t0 = time.perf_counter()
        extra = {"shading": True} if self.shading else {}
        img = self._run("image", lambda s: _render(
            self._renderer, self.volume, self._tf, self._camera, sampling=s,
            colormap=self.colormap, **extra))
        t1 = time.perf_counter()
        if self._region is None or self.plan("histogram") is None:
            vh = self._run("histogram", lambda s: self._renderer.visibility_histogram(
                self.volume, self._tf, self._camera, sampling=s))
            t2 = time.perf_counter()
            self.region_vh = self._region_histogram()
            t3 = time.perf_counter()
        else:
            self.region_vh = self._region_histogram()
            t_region = time.perf_counter()
            vh = self._whole_from(self.region_vh)
            t3 = time.perf_counter()
            t2 = t1 + (t3 - t_region)           # "histogram": the rest, "region": the region
        self.image = _plot.Image(img, background=self.background)
        self.vh = vh
        self.shares = vh.component_shares(self._tf)
        return {"render": t1 - t0, "histogram": t2 - t1, "region": t3 - t2}

    def compute_region(self):
        """Measure only the region's VH (:attr:`region_vh`); the image and :attr:`vh` stand.

        Returns
        -------
        dict
            As :meth:`compute`'s, with ``render`` and ``histogram`` 0.
        """
        t0 = time.perf_counter()
        self.region_vh = self._region_histogram()
        return {"render": 0.0, "histogram": 0.0, "region": time.perf_counter() - t0}

    def _region_histogram(self):
        if self._region is None:
            return None
        plan = self.plan("histogram") or self.sampling
        return self._renderer.visibility_histogram(self.volume, self._tf, self._camera,
                                                   sampling=plan, region=self._region)

    def _whole_from(self, region_vh):
        """The whole image's VH from the region's and the rest's (paper eq. 4 sums pixels)."""
        from ..histogram import VisibilityHistogram

        rest = self._rest
        if rest is None:                      # the region is the whole image
            return region_vh
        other = self._renderer.visibility_histogram(self.volume, self._tf, self._camera,
                                                    sampling=self.plan("histogram"),
                                                    region=rest)
        info = dict(other.info)
        info["region"] = None
        for key in ("samples", "seconds"):
            a, b = region_vh.info.get(key), other.info.get(key)
            info[key] = a + b if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
                else None
        return VisibilityHistogram(region_vh.values + other.values, region_vh.value_range,
                                   method=other.method, tf=self._tf, volume=self.volume,
                                   info=info)

    @property
    def _rest(self):
        """The pixels outside :attr:`region` (a bool mask), or None if there are none."""
        W, H = self.size
        r = self._region
        if isinstance(r, tuple):
            rest = np.ones((H, W), bool)
            rest[r[1]:r[3], r[0]:r[2]] = False
        else:
            rest = ~r
        return rest if rest.any() else None

    def optimize(self, **kwargs):
        """Run :func:`vdtf.optimize` from the current TF and make its result the TF (``O``
        stays).

        The target ``O``, the weights, the backend and the sampling are the model's unless
        ``kwargs`` give ``target=`` or ``weights=``; every other keyword goes to
        :func:`vdtf.optimize` (``method=``, ``fit=``, ``visibility_target=``, ``options=``,
        ``callback=``, ...). Sets :attr:`last_result`; call :meth:`compute` to see the result.

        Returns
        -------
        OptimizeResult
        """
        from ..optimization import optimize

        return self._design(optimize, **kwargs)

    def optimize_region(self, **kwargs):
        """Run :func:`vdtf.optimize` for the screen region: the visibility, the shares, the
        context and any ``visibility_target`` are measured on :attr:`region`'s rays only
        (``optimize(..., region=self.region)``); otherwise as :meth:`optimize`.

        Returns
        -------
        OptimizeResult

        Raises
        ------
        ValueError
            Without a region (drag one on the image, or set :attr:`region`).
        """
        if self._region is None:
            raise ValueError("no region to optimize for: drag a rectangle on the image (or set "
                             "region=) first")
        if "region" in kwargs:
            raise TypeError("optimize_region() takes the model's own region; call "
                            "optimize(region=...) for another one")
        return self.optimize(region=self._region, **kwargs)

    def explore(self, parameter, direction=+1, **kwargs):
        """Run :func:`vdtf.explore` on one parameter and make its result the TF (``O`` stays).

        As :meth:`optimize`: the model's target, weights, backend and sampling, unless
        ``kwargs`` give ``target=`` or ``weights=``.

        Returns
        -------
        ExploreResult
        """
        from ..optimization import explore

        return self._design(explore, parameter=parameter, direction=direction, **kwargs)


class Editor2DModel(_Model):
    """The state of the 2D transfer-function editor and what it computes, without widgets.

    Parameters
    ----------
    volume : Volume
    camera : Camera, optional
    tf : GaussianMixture2D, optional
        Default: :func:`vdtf.presets.default_tf` made 2D
        (:meth:`~vdtf.GaussianMixture2D.from_mixture`, wide on the gradient axis).
    renderer : None, "auto", "gpu", "reference" or a backend
    bins : (int, int)
        ``(Nv, Ng)``.
    slices : int or "auto"
    sampling : Sampling, optional
        As :class:`EditorModel`'s.
    size : (int, int)
    colormap : optional
    background : colour
    weights : 3 floats
        The optimizer's ``(β1, β2, β3)``.

    Attributes
    ----------
    volume, size, colormap, background, bins, slices, backend
        As :class:`EditorModel`'s.
    vh : VisibilityHistogram2D or None
    image : vdtf.plot.Image or None
    shares : numpy.ndarray
    last_result : OptimizeResult or None

    Examples
    --------
    >>> import vdtf
    >>> from vdtf.widgets.model import Editor2DModel
    >>> vol = vdtf.datasets.box((8, 8, 8), value=1.0)
    >>> tf = vdtf.GaussianMixture2D([[0.9, 0.5]], [[0.1, 0.4]], [0.5])
    >>> m = Editor2DModel(vol, tf=tf, renderer="reference", bins=(16, 8), slices=8,
    ...                   size=(16, 16))
    >>> m.set_parameter(0, "amplitude", 0.2)
    >>> m.compute()
    >>> float(m.tf.amplitudes[0]), m.vh.values.shape
    (0.2, (16, 8))
    >>> m.close()
    """

    def __init__(self, volume, camera=None, tf=None, renderer=None, *, bins=None,
                 slices=None, size=(256, 256), colormap=None,
                 background=_plot.DEFAULT_BACKGROUND, weights=(0.5, 0.5, 1.0), tolerance=None,
                 sampling=None):
        from ..transfer2d import GaussianMixture2D
        from ..validation import check_bins_2d

        self._setup(volume, camera, size, colormap, background, weights)
        if tf is None:
            from ..presets import default_tf

            tf = GaussianMixture2D.from_mixture(default_tf(volume), 0.5, 1.0)
        if not isinstance(tf, GaussianMixture2D):
            raise TypeError(f"tf must be a vdtf.GaussianMixture2D (one slider row per bell), "
                            f"got {type(tf).__name__}")
        # the 2D passes sample the slice planes
        self._take_sampling(sampling, dict(bins=(128, 32), slices="auto",
                                           integration="sampled", tolerance=None),
                            bins=bins, slices=slices, tolerance=tolerance)
        self.bins = check_bins_2d(self.bins)
        self._tf = tf
        self._target = tf
        self._open(renderer)
        self.vh = None
        self.image = None
        self.shares = np.zeros(tf.n_components)
        self.last_result = None

    @property
    def tf(self):
        """The current :class:`~vdtf.GaussianMixture2D` (set it with :meth:`set_tf`)."""
        return self._tf

    def set_tf(self, tf, *, target):
        """Make ``tf`` the current transfer function; ``target=True`` makes it the optimizer's
        target ``O`` too."""
        from ..transfer2d import GaussianMixture2D

        if not isinstance(tf, GaussianMixture2D):
            raise TypeError(f"tf must be a vdtf.GaussianMixture2D, got {type(tf).__name__}")
        self._tf = tf
        if target:
            self._target = tf

    @property
    def target(self):
        """The optimizer's target opacity ``O``: the TF as last set by a slider."""
        return self._target

    def set_parameter(self, i, key, value):
        """Set parameter ``key`` (one of :data:`PARAMS_2D`; widths as σ, not log10) of bell
        ``i`` to ``value``: a change by hand, so the new TF is ``O`` too."""
        theta = self._tf.params.reshape(-1, len(PARAMS_2D)).copy()
        theta[i, PARAMS_2D.index(key)] = float(value)
        self.set_tf(self._tf.with_params(theta.ravel()), target=True)


    def compute(self):
        """Render the image and measure the 2D VH and the shares for the current state (the
        plans as :meth:`EditorModel.compute` keeps them)."""
        r = self._renderer
        img = self._run("image", lambda s: r.render(self.volume, self._tf, self._camera,
                                                     sampling=s, colormap=self.colormap))
        self.vh = self._run("histogram", lambda s: r.visibility_histogram(
            self.volume, self._tf, self._camera, sampling=s))
        self.image = _plot.Image(img, background=self.background)
        self.shares = self.vh.component_shares(self._tf)

    def optimize(self, **kwargs):
        """Run :func:`vdtf.optimize` over the 2D bins from the current TF and make its result
        the TF (``O`` stays). The model's backend, sampling, weights and target unless
        ``kwargs`` give them; keywords go to :func:`vdtf.optimize`. Returns the result."""
        from ..optimization import optimize

        return self._design(optimize, **kwargs)
