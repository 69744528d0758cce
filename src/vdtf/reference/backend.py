"""The reference as a backend object, :class:`ReferenceRenderer`."""

from __future__ import annotations

import numpy as np

from ..sampling import check_skip_threshold
from .adjoint import visibility_gradient
from .forward import DESCRIPTION, render, transmittance, visibility_histogram
from .twod import render_2d, visibility_gradient_2d, visibility_histogram_2d

__all__ = ["ReferenceRenderer"]

_REFERENCE_METHODS = ("auto", "reference")
_FILTERINGS = ("shader", "texture")


def _check_method(method, name="method"):
    if method is None or (isinstance(method, str) and method in _REFERENCE_METHODS):
        return "reference"
    raise ValueError(f"{name} must be 'auto' or 'reference' on the reference backend (it has "
                     f"only method='reference'), got {method!r}")


class ReferenceRenderer:
    """The float64 reference as a backend object, interchangeable with :class:`vdtf.Renderer`.

    Its methods take the same arguments and keywords as the GPU renderer's and return what the
    module functions of :mod:`vdtf.reference` return for the same call, bit for bit; so an
    energy, an optimizer or an editor can be handed either object.

    Parameters
    ----------
    size : (int, int), optional
        Image size ``(width, height)`` that overrides every camera's size (as
        :class:`vdtf.Renderer`'s ``size``).

    Attributes
    ----------
    description : str
        ``"reference (numpy)"``.
    dtype : numpy.dtype
        float64: the precision of its arithmetic and images (finite-difference steps can be
        sized by it).

    Notes
    -----
    It holds no resources: :meth:`release` only marks it released (later calls raise
    ``RuntimeError``, as on a released :class:`vdtf.Renderer`), and it is a context manager.
    The GPU-only choices are accepted so that calls can be swapped: ``method`` may be
    ``"auto"`` or ``"reference"``, ``filtering`` ``"shader"`` or ``"texture"`` (the reference
    always interpolates exactly).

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

    def __init__(self, size=None):
        from ..camera import Camera

        # the camera validates a size as it does its own
        self.size = None if size is None else Camera.orbit(size=size).size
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

    def _camera(self, camera):
        if self._released:
            raise RuntimeError("this ReferenceRenderer has been released; create a new one")
        if self.size is None:
            return camera
        from ..camera import Camera

        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a vdtf.Camera, got {type(camera).__name__}")
        return camera.with_size(self.size)

    def auto_method(self):
        """The histogram method ``"auto"`` runs here: always ``"reference"``."""
        return "reference"

    def visibility_histogram(self, volume, tf, camera, *, bins=256, slices=256,
                             interpolation="linear", opacity_unit=None, method="auto",
                             region=None, integration="sampled", substeps=1,
                             skip_threshold=0.0):
        """:func:`vdtf.reference.visibility_histogram`; ``method`` ``"auto"`` or
        ``"reference"``; ``skip_threshold`` is accepted and checked (the reference never skips:
        it is the exact result that skipping is measured against)."""
        camera = self._camera(camera)
        _check_method(method)
        check_skip_threshold(skip_threshold)
        return visibility_histogram(volume, tf, camera, bins=bins, slices=slices,
                                    interpolation=interpolation, opacity_unit=opacity_unit,
                                    region=region, integration=integration, substeps=substeps)

    def render(self, volume, tf, camera, *, slices=256, colormap=None, bins=256,
               interpolation="linear", opacity_unit=None, background=None, shading=False,
               min_transmittance=1e-6, filtering="shader", method="auto",
               integration="sampled", substeps=1, skip_threshold=0.0):
        """:func:`vdtf.reference.render` (float64 ``(H, W, 4)``); ``filtering``, ``method`` and
        ``skip_threshold`` as :meth:`vdtf.Renderer.render` accepts them, the interpolation
        always exact and nothing skipped."""
        camera = self._camera(camera)
        _check_method(method)
        check_skip_threshold(skip_threshold)
        if not isinstance(filtering, str) or filtering not in _FILTERINGS:
            raise ValueError(f"filtering must be one of {_FILTERINGS}, got {filtering!r}")
        return render(volume, tf, camera, slices=slices, colormap=colormap, bins=bins,
                      interpolation=interpolation, opacity_unit=opacity_unit,
                      background=background, shading=shading,
                      min_transmittance=min_transmittance, integration=integration,
                      substeps=substeps)

    def transmittance(self, volume, tf, camera, *, slices=256, bins=256,
                      interpolation="linear", opacity_unit=None, integration="sampled",
                      substeps=1, skip_threshold=0.0):
        """:func:`vdtf.reference.transmittance` (float64 ``(H, W)``)."""
        camera = self._camera(camera)
        check_skip_threshold(skip_threshold)
        return transmittance(volume, tf, camera, slices=slices, bins=bins,
                             interpolation=interpolation, opacity_unit=opacity_unit,
                             integration=integration, substeps=substeps)

    def visibility_gradient(self, volume, tf, camera, importance, *, normalized=True, bins=256,
                            slices=256, interpolation="linear", opacity_unit=None,
                            region=None, integration="sampled", substeps=1):
        """:func:`vdtf.reference.visibility_gradient`."""
        camera = self._camera(camera)
        return visibility_gradient(volume, tf, camera, importance, normalized=normalized,
                                   bins=bins, slices=slices, interpolation=interpolation,
                                   opacity_unit=opacity_unit, region=region,
                                   integration=integration, substeps=substeps)

    def visibility_histogram_2d(self, volume, tf, camera, *, bins=(256, 64), slices=256,
                                interpolation="linear", opacity_unit=None, method="auto",
                                region=None):
        """:func:`vdtf.reference.visibility_histogram_2d`; ``method`` ``"auto"`` or
        ``"reference"``."""
        camera = self._camera(camera)
        _check_method(method)
        return visibility_histogram_2d(volume, tf, camera, bins=bins, slices=slices,
                                       interpolation=interpolation, opacity_unit=opacity_unit,
                                       region=region)


    def visibility_gradient_2d(self, volume, tf, camera, importance, *, normalized=True,
                               bins=(256, 64), slices=256, interpolation="linear",
                               opacity_unit=None, region=None):
        """:func:`vdtf.reference.visibility_gradient_2d`."""
        camera = self._camera(camera)
        return visibility_gradient_2d(volume, tf, camera, importance, normalized=normalized,
                                      bins=bins, slices=slices, interpolation=interpolation,
                                      opacity_unit=opacity_unit, region=region)


    def render_2d(self, volume, tf, camera, *, bins=(256, 64), slices=256, colormap=None,
                 interpolation="linear", opacity_unit=None, background=None,
                 min_transmittance=1e-6, method="auto"):
        """:func:`vdtf.reference.render_2d`; ``method`` ``"auto"`` or ``"reference"``."""
        camera = self._camera(camera)
        _check_method(method)
        return render_2d(volume, tf, camera, bins=bins, slices=slices, colormap=colormap,
                         interpolation=interpolation, opacity_unit=opacity_unit,
                         background=background, min_transmittance=min_transmittance)
