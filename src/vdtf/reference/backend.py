"""The reference as a backend object, :class:`ReferenceRenderer`."""

from __future__ import annotations

import numpy as np

from ..protocol import BackendBase, Capabilities
from ..sampling import check_skip_threshold
from ..validation import FILTERINGS, INTEGRATIONS, check_choice, check_filtering
from .adjoint import visibility_gradient
from .forward import DESCRIPTION, render, transmittance, visibility_histogram
from .image_adjoint import render_gradient
from .twod import render_2d, visibility_gradient_2d, visibility_histogram_2d
from .voxels import memory_budget

__all__ = ["ReferenceRenderer", "REFERENCE_METHODS"]

#: The histogram methods of the reference (``"auto"`` is ``"reference"``).
REFERENCE_METHODS = ("auto", "reference")
_REFERENCE_METHODS = REFERENCE_METHODS
#: The filterings accepted (the reference always interpolates exactly); the name stays for
#: vdtf.reference, which re-exports it.
_FILTERINGS = FILTERINGS


def _check_method(method, name="histogram_method"):
    """``None`` or one of :data:`REFERENCE_METHODS`, as ``"reference"``: TypeError for a
    non-string, ValueError for another name."""
    if method is None:
        return "reference"
    try:
        check_choice(method, name, REFERENCE_METHODS)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{exc} (the reference backend has only method='reference')") from None
    return "reference"


def _within_budget(method):
    """Run a hook with the reference's reads held to the backend's ``memory_budget``."""
    import functools

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with memory_budget(self.memory_budget):
            return method(self, *args, **kwargs)
    return wrapper


class ReferenceRenderer(BackendBase):
    """The float64 reference as a backend object, interchangeable with :class:`vdtf.Renderer`.

    Its methods (:class:`vdtf.backend.BackendBase`'s) take the same arguments as the GPU
    renderer's: ``sampling=`` and the fields of :class:`vdtf.Sampling` as keywords, a 1D or a
    2D transfer function. With a fixed plan they return what the functions of the modules of
    :mod:`vdtf.reference` compute for the same call, bit for bit; so an energy, an optimizer
    or an editor can be handed either object.

    Parameters
    ----------
    size : (int, int), optional
        Image size ``(width, height)`` that overrides every camera's size (as
        :class:`vdtf.Renderer`'s ``size``).
    memory_budget : int, optional
        Bytes of voxels a call may hold: a volume over it is read brick by brick
        (:mod:`vdtf.reference.voxels`), with the same results bit for bit, and
        ``info["bricks"]`` says how many bricks it has. A lazy volume (zarr, Dask) is always
        read so (512 MiB of bricks kept unless a budget is given). ``None``: no limit.

    Attributes
    ----------
    description : str
        ``"reference (numpy)"``.
    dtype : numpy.dtype
        float64: the precision of its arithmetic and images (finite-difference steps can be
        sized by it).
    capabilities : vdtf.backend.Capabilities

    Notes
    -----
    It holds no resources: :meth:`release` only marks it released (later calls raise
    ``RuntimeError``, as on a released :class:`vdtf.Renderer`), and it is a context manager.
    The GPU-only choices are accepted so that calls can be swapped: ``histogram_method`` (or
    ``method``) may be ``"auto"`` or ``"reference"``, ``filtering`` ``"shader"`` or
    ``"texture"`` (the reference always interpolates exactly), ``skip_threshold`` is checked
    and never skips (it is the exact result that skipping is measured against).

    Examples
    --------
    >>> import vdtf
    >>> vol = vdtf.datasets.box((8, 8, 8), value=1.0)
    >>> tf = vdtf.GaussianMixture([1.0], [0.1], [0.5])
    >>> cam = vdtf.Camera.orbit(0, 0, projection="orthographic", size=(16, 16))
    >>> with vdtf.ReferenceRenderer() as rr:
    ...     vh = rr.visibility_histogram(vol, tf, cam, bins=8, slices=32)
    >>> bool((vh.values == visibility_histogram(vol, tf, cam, bins=8, slices=32).values).all())
    True
    """

    description = DESCRIPTION
    dtype = np.dtype(np.float64)
    capabilities = Capabilities(name="reference", histogram_methods=REFERENCE_METHODS,
                                render_methods=REFERENCE_METHODS,
                                integrations=INTEGRATIONS, integrations_2d=("sampled",),
                                region=True, gradient=True, auto_slices=True,
                                precision="float64", shading=True, filtering=_FILTERINGS,
                                piece_methods=REFERENCE_METHODS, image_gradient=True)

    def __init__(self, size=None, *, memory_budget=None):
        from ..camera import Camera
        from ..validation import check_memory_budget

        # the camera validates a size as it does its own
        self.size = None if size is None else Camera.orbit(size=size).size
        self.memory_budget = check_memory_budget(memory_budget)
        self._released = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    def release(self):
        """Mark this backend released (it holds nothing). Idempotent."""
        self._released = True

    def __repr__(self):
        return f"ReferenceRenderer({'released' if self._released else 'numpy float64'})"

    def _check_alive(self):
        if self._released:
            raise RuntimeError("this ReferenceRenderer has been released; create a new one")

    def auto_method(self):
        """The histogram method ``"auto"`` runs here: always ``"reference"``."""
        return "reference"

    # ---- the hooks of BackendBase (a fixed plan ``s``, the camera at its final size) --------

    @staticmethod
    def _fields(s, tf, region=True):
        kw = dict(bins=s.bins_for(tf), slices=s.slices, interpolation=s.interpolation,
                  opacity_unit=s.opacity_unit)
        if region:
            kw["region"] = s.region
        if not s.is_2d(tf):
            kw.update(integration=s.integration, substeps=s.substeps)
        elif s.integration != "sampled":
            raise ValueError(f"integration={s.integration!r} is not available for 2D bins "
                             f"{s.bins_for(tf)} on the reference (it has 'sampled')")
        return kw

    @_within_budget
    def _histogram(self, volume, tf, camera, s):
        self._check_alive()
        _check_method(s.histogram_method)
        check_skip_threshold(s.skip_threshold)
        fn = visibility_histogram_2d if s.is_2d(tf) else visibility_histogram
        return fn(volume, tf, camera, **self._fields(s, tf))

    @_within_budget
    def _gradient(self, volume, tf, camera, importance, s, normalized):
        self._check_alive()
        fn = visibility_gradient_2d if s.is_2d(tf) else visibility_gradient
        return fn(volume, tf, camera, importance, normalized=normalized, **self._fields(s, tf))

    @_within_budget
    def _render(self, volume, tf, camera, s, *, colormap, background, shading, filtering,
                method):
        self._check_alive()
        _check_method(method, "method")
        check_skip_threshold(s.skip_threshold)
        check_filtering(filtering)
        fn = render_2d if s.is_2d(tf) else render
        return fn(volume, tf, camera, colormap=colormap, background=background,
                  shading=shading, min_transmittance=s.min_transmittance,
                  **self._fields(s, tf, region=False))

    @_within_budget
    def _render_gradient(self, volume, tf, camera, cotangent, s, *, colormap, background,
                         shading):
        self._check_alive()
        kw = self._fields(s, tf, region=False)
        kw.pop("region", None)
        return render_gradient(volume, tf, camera, cotangent, colormap=colormap,
                               background=background, shading=shading,
                               min_transmittance=s.min_transmittance, **kw)

    @_within_budget
    def _transmittance(self, volume, tf, camera, s):
        self._check_alive()
        check_skip_threshold(s.skip_threshold)
        if s.is_2d(tf):
            from .twod import transmittance_2d

            return transmittance_2d(volume, tf, camera, **self._fields(s, tf, region=False))
        return transmittance(volume, tf, camera, **self._fields(s, tf, region=False))
