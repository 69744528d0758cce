"""What a backend is: the :class:`Backend` protocol, the :class:`BackendBase` both of vdtf's
backends derive from, their :class:`Capabilities` and the :class:`RenderedImage` they return.

:class:`BackendBase` holds the public methods once: one per result, each taking a
:class:`vdtf.Sampling` (``sampling=``) and the sampling fields as keywords, a 1D or a 2D
transfer function alike, ``slices="auto"`` resolved (:mod:`vdtf.accuracy`) and reported in
``info``. :mod:`vdtf.backend` chooses a backend (:func:`vdtf.backend.as_backend`) and
re-exports these names. This module is numpy only and imports no backend.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .sampling import Sampling, check_sampling, resolve_colormap
from .validation import describe

__all__ = ["Backend", "BackendBase", "Capabilities", "RenderedImage", "capabilities_of"]


@dataclass(frozen=True)
class Capabilities:
    """What a backend can do; read by the energy, the command line, the editor and batch runs.

    Attributes
    ----------
    name : str
        ``"gpu"``, ``"reference"`` or a user backend's own name.
    histogram_methods : tuple of str
        The histogram passes (``Sampling.histogram_method``), ``"auto"`` first.
    render_methods : tuple of str
        The image passes (``render(method=...)``).
    integrations : tuple of str
        The integrations of 1D calls.
    integrations_2d : tuple of str
        The integrations of 2D calls (``()``: no 2D transfer functions).
    region : bool
        Whether histograms and gradients take ``region=``.
    gradient : bool
        Whether it has ``visibility_gradient`` (the exact adjoint of design §4).
    auto_slices : bool
        Whether ``slices="auto"`` is estimated (else a fixed plan is run, with a warning).
    precision : str
        ``"float32"`` or ``"float64"``.
    max_bins : int
        Most bins of a table (1D ``N`` or 2D ``Nv·Ng``).
    shading, filtering : bool, tuple of str
        Gradient shading of images; the image pass's interpolation choices.
    image_gradient : bool
        Whether the backend has the image's adjoint (:meth:`BackendBase.render_gradient`).
    piece_methods : tuple of str
        The histogram and image passes that run ``"preintegrated"`` and ``"quadratic"``
        (the others sample the slice planes only).
    """

    def integrations_for(self, two_d=False, method="auto"):
        """The integrations a call can run: 1D or 2D, with the histogram or image pass
        ``method``."""
        ints = self.integrations_2d if two_d else self.integrations
        if method not in self.piece_methods:
            ints = tuple(i for i in ints if i == "sampled")
        return tuple(ints) or ("sampled",)

    name: str
    histogram_methods: tuple = ("auto",)
    render_methods: tuple = ("auto",)
    integrations: tuple = ("sampled",)
    integrations_2d: tuple = ()
    region: bool = False
    gradient: bool = False
    auto_slices: bool = False
    precision: str = "float64"
    max_bins: int = 65536
    shading: bool = False
    filtering: tuple = ("shader",)
    piece_methods: tuple = ("auto",)
    image_gradient: bool = False

    @property
    def two_d(self) -> bool:
        """Whether 2D transfer functions and histograms run here."""
        return bool(self.integrations_2d)

    def as_dict(self) -> dict:
        """The fields (and :attr:`two_d`) as a dict."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["two_d"] = self.two_d
        return out


def capabilities_of(backend) -> Capabilities:
    """``backend.capabilities``, or what can be told from its methods for an object without
    them (a user's own backend)."""
    caps = getattr(backend, "capabilities", None)
    if isinstance(caps, Capabilities):
        return caps
    two_d = callable(getattr(backend, "visibility_histogram_2d", None))
    return Capabilities(name=type(backend).__name__,
                        gradient=callable(getattr(backend, "visibility_gradient", None)),
                        integrations_2d=("sampled",) if two_d else (),
                        precision=str(np.dtype(getattr(backend, "dtype", np.float64))))


@runtime_checkable
class Backend(Protocol):
    """What every vdtf backend provides (:class:`vdtf.Renderer`, :class:`vdtf.ReferenceRenderer`).

    The methods take the same arguments on every backend: ``sampling=`` (a
    :class:`vdtf.Sampling`) and its fields as keywords (``bins``, ``slices``, ``integration``,
    ...), so that a call can be checked against the reference by swapping the object; a 1D or a
    2D transfer function alike. ``isinstance(obj, Backend)`` checks that the members exist.

    Attributes
    ----------
    description : str
        ``"gpu: <GL renderer string>"`` or ``"reference (numpy)"``.
    dtype : numpy.dtype
        The precision of the backend's arithmetic: float32 on the GPU, float64 on the
        reference.
    capabilities : Capabilities
    """

    description: str
    dtype: object
    capabilities: Capabilities

    def render(self, volume, tf, camera, **kwargs):
        """The image, ``(H, W, 4)`` premultiplied RGBA, row 0 at the top."""

    def visibility_histogram(self, volume, tf, camera, **kwargs):
        """The :class:`~vdtf.VisibilityHistogram` (paper eq. 4), 1D or 2D."""

    def visibility_gradient(self, volume, tf, camera, importance, **kwargs):
        """The importance-weighted visibility and its exact gradient (docs/design.md §4)."""

    def transmittance(self, volume, tf, camera, **kwargs):
        """The final transmittance of every pixel, ``(H, W)``."""

    def visibility_histogram_2d(self, volume, tf, camera, **kwargs):
        """:meth:`visibility_histogram` with ``bins=(Nv, Ng)``."""

    def visibility_gradient_2d(self, volume, tf, camera, importance, **kwargs):
        """:meth:`visibility_gradient` with ``bins=(Nv, Ng)``."""

    def render_2d(self, volume, tf, camera, **kwargs):
        """:meth:`render` under a 2D transfer function."""

    def auto_method(self):
        """The histogram method that ``method="auto"`` runs."""

    def release(self):
        """Free what the backend holds; idempotent."""

    def __enter__(self):
        ...

    def __exit__(self, *exc):
        ...


class RenderedImage(np.ndarray):
    """An image as :meth:`Backend.render` returns it: an ``(H, W, 4)`` array with an ``info``
    dict (the plan that ran: ``slices``, ``integration``, ``substeps``, ``error_estimate``,
    ``tolerance``, ``renderer``). Arithmetic on it gives plain arrays."""

    def __new__(cls, array, info=None):
        obj = np.asarray(array).view(cls)
        obj.info = {} if info is None else dict(info)
        return obj

    def __array_finalize__(self, obj):
        self.info = getattr(obj, "info", {})

    def __array_wrap__(self, out_arr, context=None, return_scalar=False):
        # ufunc results are plain arrays: the info describes the rendered image only
        arr = np.asarray(out_arr)
        if return_scalar and arr.ndim == 0:
            return arr[()]
        return arr

    def __reduce__(self):  # pickles (to Dask workers and back) as a plain array
        return (np.array, (np.asarray(self),))


#: Keywords of ``render`` that are not sampling fields.
_RENDER_OWN = ("colormap", "background", "shading", "filtering", "method")
#: ... of ``visibility_gradient``.
_GRADIENT_OWN = ("normalized",)


class BackendBase:
    """The public methods every vdtf backend shares, built on five hooks a subclass provides.

    A subclass implements ``_histogram(volume, tf, camera, s)``,
    ``_gradient(volume, tf, camera, importance, s, normalized)``,
    ``_render(volume, tf, camera, s, **image_options)``, ``_transmittance(volume, tf, camera,
    s)`` (``s`` a fixed :class:`~vdtf.Sampling`, ``camera`` with its final size; ``tf`` a 1D or
    2D transfer function, or a table) and sets ``description``, ``dtype``, ``capabilities`` and
    ``size``. The public methods merge the keywords into one :class:`~vdtf.Sampling`, apply the
    backend's ``size``, resolve ``slices="auto"`` (:func:`vdtf.accuracy.choose`) and add the
    plan and its error estimate to ``info``.
    """

    size = None

    # ---- plumbing ---------------------------------------------------------------------------

    def _sampling(self, sampling, options, where):
        check_sampling(sampling)
        if "method" in options:  # the histogram pass's name in a histogram call
            if options.get("histogram_method") is not None:
                raise TypeError(f"{where}() got both method= and histogram_method=; give one")
            options["histogram_method"] = options.pop("method")
        unknown = [k for k in options if k not in Sampling.fields()]
        if unknown:
            raise TypeError(f"{where}() got an unexpected keyword argument {unknown[0]!r} "
                            f"(it takes sampling= and the fields of vdtf.Sampling: "
                            f"{', '.join(Sampling.fields())})")
        return Sampling.merge(sampling, **options)

    def _final_camera(self, camera):
        from .camera import Camera

        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a vdtf.Camera, got {describe(camera)}")
        return camera if self.size is None else camera.with_size(self.size)

    def _plan(self, volume, tf, camera, s, goal, run, render_options=None, method=None):
        """``(fixed Sampling, report or None)`` for the call (``method``: the pass that will
        run, default the histogram's)."""
        from .volume import Volume

        if not isinstance(volume, Volume):
            raise TypeError(f"volume must be a vdtf.Volume, got {describe(volume)}")
        if not s.auto:
            return s.resolved(), None
        caps = capabilities_of(self)
        if not caps.auto_slices:
            warnings.warn(f"{self.description}: slices='auto' is not estimated on this "
                          f"backend; running the fixed plan of 256 slices", RuntimeWarning,
                          stacklevel=4)
            return s.resolved(), None
        from . import accuracy

        ints = caps.integrations_for(s.is_2d(tf), s.histogram_method if method is None
                                     else method)
        return accuracy.choose(run, volume, tf, camera, s, goal, render_options=render_options,
                               integrations=ints, cache_owner=self)

    @staticmethod
    def _report(info, s, report):
        info["slices"] = s.slices
        info["integration"] = s.integration
        info["substeps"] = s.substeps
        info["tolerance"] = None if report is None else report["tolerance"]
        info["error_estimate"] = None if report is None else report["error_estimate"]
        info["auto"] = report
        info.setdefault("bricks", 1)
        return info

    def _histogram_run(self, volume, tf):
        return lambda cam, plan: self._histogram(volume, tf, cam, plan).values

    # ---- the public methods -----------------------------------------------------------------

    def plan(self, volume, tf, camera, *, sampling=None, goal="histogram", **options):
        """The fixed plan a call would run, without running it: ``(Sampling, report)``.

        Under ``slices="auto"`` the plan :func:`vdtf.accuracy.choose` picks for ``goal``
        (``"histogram"``: the VH's tolerance, also that of the gradient and the energy;
        ``"image"``: an image's, unshaded) and its :class:`~vdtf.accuracy.AutoReport`, cached
        as the calls' own are; a fixed plan comes back resolved with ``report`` ``None``. The
        energy chooses its plan once with this (no histogram is computed for it).
        """
        s = self._sampling(sampling, options, "plan")
        camera = self._final_camera(camera)
        if goal == "image":
            options = dict(colormap=resolve_colormap(None, tf), shading=False,
                           filtering="shader", method="auto")

            def run(cam, plan):
                return self._render(volume, tf, cam, plan, background=None, **options)

            return self._plan(volume, tf, camera, s, "image", run,
                              render_options={"shading": False, "method": "auto"},
                              method="auto")
        if goal != "histogram":
            raise ValueError(f"goal must be 'histogram' or 'image', got {goal!r}")
        return self._plan(volume, tf, camera, s, "histogram", self._histogram_run(volume, tf))

    def visibility_histogram(self, volume, tf, camera, *, sampling=None, **options):
        """The visibility histogram (paper eq. 4) of ``volume`` under ``tf`` seen by ``camera``.

        Parameters
        ----------
        volume : Volume
        tf : TransferFunction, TransferFunction2D or array_like
            A 1D or a 2D transfer function (or its opacity table over the bins); a 2D one (or
            ``bins=(Nv, Ng)``) gives a :class:`~vdtf.VisibilityHistogram2D`.
        camera : Camera
        sampling : Sampling, optional
            How to integrate; the keywords below replace its fields.
        **options
            Any field of :class:`vdtf.Sampling`: ``bins``, ``slices`` (default ``"auto"``),
            ``tolerance``, ``integration``, ``substeps``, ``interpolation``,
            ``opacity_unit``, ``skip_threshold``, ``histogram_method`` (also spelled
            ``method``), ``region``.

        Returns
        -------
        VisibilityHistogram or VisibilityHistogram2D
            ``info`` holds the plan that ran (``slices``, ``integration``, ``substeps``), and
            under ``slices="auto"`` its ``error_estimate`` and ``tolerance``.
        """
        s = self._sampling(sampling, options, "visibility_histogram")
        camera = self._final_camera(camera)

        plan, report = self._plan(volume, tf, camera, s, "histogram",
                                  self._histogram_run(volume, tf))
        vh = self._histogram(volume, tf, camera, plan)
        self._report(vh.info, plan, report)
        return vh

    def visibility_gradient(self, volume, tf, camera, importance, *, sampling=None,
                            normalized=True, **options):
        """``V = Σ_b I[b]·VH[b]`` (normalized or raw) and ``∂V/∂A`` by one adjoint sweep
        (docs/design.md §4); ``sampling`` and ``**options`` as :meth:`visibility_histogram`
        (``"auto"`` chooses the plan by the histogram's tolerance)."""
        s = self._sampling(sampling, options, "visibility_gradient")
        camera = self._final_camera(camera)

        plan, report = self._plan(volume, tf, camera, s, "histogram",
                                  self._histogram_run(volume, tf))
        vg = self._gradient(volume, tf, camera, importance, plan, normalized)
        self._report(vg.histogram.info, plan, report)
        return vg

    def render(self, volume, tf, camera, *, sampling=None, colormap=None, background=None,
               shading=False, filtering="shader", method="auto", **options):
        """Render ``volume``: ``(H, W, 4)`` premultiplied RGBA, row 0 at the top.

        ``tf`` is a 1D or a 2D transfer function. ``sampling`` and ``**options`` as
        :meth:`visibility_histogram` (``min_transmittance`` for early ray termination);
        under ``slices="auto"`` the tolerance bounds the image's mean absolute RGBA error
        (default :data:`vdtf.sampling.IMAGE_TOLERANCE`). Returns a :class:`RenderedImage`
        whose ``info`` holds the plan.
        """
        s = self._sampling(sampling, options, "render")
        camera = self._final_camera(camera)
        image_options = dict(colormap=resolve_colormap(colormap, tf), shading=shading,
                             filtering=filtering, method=method)

        def run(cam, plan):
            return self._render(volume, tf, cam, plan, background=None, **image_options)

        plan, report = self._plan(volume, tf, camera, s, "image", run,
                                  render_options={"shading": bool(shading),
                                                  "method": method}, method=method)
        img = self._render(volume, tf, camera, plan, background=background, **image_options)
        info = self._report({"renderer": self.description}, plan, report)
        return RenderedImage(img, info)

    def render_gradient(self, volume, tf, camera, cotangent, *, sampling=None, colormap=None,
                        background=None, shading=False, **options):
        """The image and the vector-Jacobian product of ``⟨cotangent, image⟩``: how the
        picture changes with the transfer function (docs/design.md §4, "The image's adjoint").

        One forward pass (the image, as :meth:`render` with ``filtering="shader"``) and one
        reverse sweep; no finite differences.

        Parameters
        ----------
        volume, tf, camera, sampling, colormap, background, shading
            As :meth:`render` (1D or 2D ``tf``; under ``slices="auto"`` the plan an image of
            this call gets).
        cotangent : array_like, shape (H, W, 4) or (H, W, 3), or callable
            ``∂L/∂image`` for the image's size (an RGB one weighs the colour only), or a
            function that takes the image (float64 ``(H, W, 4)``) and returns it: a loss's
            gradient at the image the forward pass makes, with no pass more on the GPU.
        **options
            Fields of :class:`vdtf.Sampling`.

        Returns
        -------
        vdtf.adjoint.ImageGradient
            ``image``, ``value`` (``⟨cotangent, image⟩``), ``opacity`` (``∂/∂A`` per bin),
            ``colors`` (``∂/∂C`` per bin of the colour table), ``params`` (``∂/∂θ`` of the
            transfer function's parameters, ``None`` for a table) and ``colormap``
            (``∂/∂`` an ``(M, 3)`` colour map array, ``None`` for a name). The colour table
            is held at its value for the call: where it comes from ``θ`` itself (a mixture's
            categorical table, :func:`vdtf.sampling.resolve_colormap`), ``params`` leaves that
            dependence out (pass ``colormap=`` to fix it explicitly).

        Raises
        ------
        ValueError, TypeError
            For a cotangent of the wrong shape or with NaN/inf, and as :meth:`render`.
        NotImplementedError
            On a backend without the hook (``capabilities.image_gradient`` False).

        Examples
        --------
        >>> import numpy as np, vdtf
        >>> vol = vdtf.datasets.shells(16)
        >>> tf = vdtf.GaussianMixture([0.5], [0.1], [0.5])
        >>> cam = vdtf.Camera.orbit(size=(8, 8))
        >>> r = vdtf.ReferenceRenderer()
        >>> g = r.render_gradient(vol, tf, cam, np.ones((8, 8, 4)), slices=16, bins=32)
        >>> g.params.shape == tf.params.shape, bool(np.isclose(g.value, g.image.sum()))
        (True, True)
        """
        from .adjoint import ImageGradient, colormap_vjp

        hook = getattr(self, "_render_gradient", None)
        if hook is None:
            raise NotImplementedError(f"{self.description} has no image adjoint "
                                      f"(capabilities.image_gradient is False)")
        s = self._sampling(sampling, options, "render_gradient")
        camera = self._final_camera(camera)
        cmap = resolve_colormap(colormap, tf)
        image_options = dict(colormap=cmap, shading=shading, filtering="shader", method="auto")

        def run(cam, plan):
            return self._render(volume, tf, cam, plan, background=None, **image_options)

        plan, report = self._plan(volume, tf, camera, s, "image", run,
                                  render_options={"shading": bool(shading), "method": "auto"},
                                  method="auto")
        img, value, g_op, g_col, info = hook(volume, tf, camera, cotangent, plan,
                                             colormap=cmap, background=background,
                                             shading=shading)
        self._report(info, plan, report)
        params = None
        jac = getattr(tf, "jacobian", None)
        if jac is not None:
            bins = plan.bins_for(tf)
            j = np.asarray(jac(bins), dtype=np.float64)
            params = np.tensordot(np.asarray(g_op), j, axes=g_op.ndim)
        grad_cmap = None
        if isinstance(cmap, (np.ndarray, list, tuple)):
            grad_cmap = colormap_vjp(cmap, g_col)
        return ImageGradient(np.asarray(img), float(value), np.asarray(g_op), np.asarray(g_col),
                             params, grad_cmap, info)

    def transmittance(self, volume, tf, camera, *, sampling=None, **options):
        """Only sample, classify and composite: the final transmittance per pixel ``(H, W)``
        (``"auto"`` plans as :meth:`visibility_histogram`)."""
        s = self._sampling(sampling, options, "transmittance")
        camera = self._final_camera(camera)

        plan, _ = self._plan(volume, tf, camera, s, "histogram", self._histogram_run(volume, tf))
        return self._transmittance(volume, tf, camera, plan)

    # the 2D spellings of the second round: the same methods with pair bins
    def visibility_histogram_2d(self, volume, tf, camera, *, sampling=None, bins=None,
                                **options):
        """:meth:`visibility_histogram` with 2D bins (default ``(256, 64)``)."""
        return self.visibility_histogram(volume, tf, camera, sampling=sampling,
                                         bins=_pair(bins, sampling), **options)

    def visibility_gradient_2d(self, volume, tf, camera, importance, *, sampling=None,
                               bins=None, **options):
        """:meth:`visibility_gradient` with 2D bins (default ``(256, 64)``)."""
        return self.visibility_gradient(volume, tf, camera, importance, sampling=sampling,
                                        bins=_pair(bins, sampling), **options)

    def render_2d(self, volume, tf, camera, *, sampling=None, bins=None, **options):
        """:meth:`render` with 2D bins (default ``(256, 64)``)."""
        return self.render(volume, tf, camera, sampling=sampling, bins=_pair(bins, sampling),
                           **options)


def _pair(bins, sampling):
    if bins is not None:
        from .validation import check_bins_2d

        return check_bins_2d(bins)
    if sampling is not None and sampling.bins is not None:
        from .validation import check_bins_2d

        return check_bins_2d(sampling.bins)
    return (256, 64)


