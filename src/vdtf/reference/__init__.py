"""The float64 numpy reference renderer: the oracle for every GPU result.

It follows docs/design.md §2 literally and simply, one slice at a time, vectorized over pixels:

* samples from :func:`vdtf.sampling.plan_slices` (view-aligned planes, pixel-centre rays, only
  samples inside the box);
* trilinear (``"linear"``) or ``"nearest"`` interpolation with clamp to edge, in the data's own
  units; NaN voxels make a sample empty, ±inf voxels count as the ends of the value range;
* classification ``b = min(floor(v'·N), N − 1)``, ``α = 1 − (1 − A[b])^(Δs/(u·cos θ))``;
* front-to-back compositing: ``c_k = T_k·α_k`` goes to bin ``b_k`` (paper eq. 4), and
  ``T_{k+1} = T_k·(1 − α_k)``.

The same loop gives the image (:func:`render`), the visibility histogram
(:func:`visibility_histogram`) and the exact gradient of the visibility energy by the adjoint
sweep of docs/design.md §4 (:func:`visibility_gradient`). Nothing here knows of OpenGL.

Every name is importable from :mod:`vdtf.reference` itself; the package is laid out as

* :mod:`~vdtf.reference.geometry`: the rays in the box, interpolation, :func:`samples` and
  :func:`segments` (with the quadratic pieces);
* :mod:`vdtf.shading` (beside the package, shared with the GPU's shaders):
  :func:`gradient_field`, :func:`shading_factor`;
* :mod:`~vdtf.reference.forward`: the forward sweep, :func:`visibility_histogram`,
  :func:`render`, :func:`transmittance`;
* :mod:`~vdtf.reference.adjoint`: :func:`visibility_gradient` and the adjoint sweep, with the
  weights of :mod:`vdtf.adjoint` (shared with the GPU path);
* :mod:`~vdtf.reference.twod`: the 2D functions (value × gradient magnitude);
* :mod:`~vdtf.reference.backend`: :class:`ReferenceRenderer`.
"""

from __future__ import annotations

from ..adjoint import (OPACITY_CLAMP, AdjointWeights, VisibilityGradient, adjoint_weights,
                       dtau_dopacity)
from ..histogram import VisibilityHistogram
from ..sampling import (bin_table, check_background, check_flag, check_min_transmittance,
                        check_skip_threshold, info_record, is_preintegrated, prepare,
                        resolve_colormap)
from . import adjoint as _adjoint_module
from . import forward as _forward_module
from . import twod as _twod_module
from .adjoint import _adjoint_sweep
from .backend import _FILTERINGS, _REFERENCE_METHODS, ReferenceRenderer, _check_method
from .forward import DESCRIPTION, _forward, _info, _pixels, _setup
from .geometry import (_EMPTY_C, _EMPTY_F, _EMPTY_I, _finite_ends, _interpolate,
                       _monotone_parts, _quadratic, _quadratic_root, _rays_in_box, _stream,
                       samples, segments)
from ..shading import AMBIENT, DIFFUSE, gradient_field, shading_factor
from .twod import _forward_2d, _info_2d, _setup_2d, gradient_bins, samples_2d

__all__ = ["render", "visibility_histogram", "visibility_gradient", "transmittance",
           "VisibilityGradient", "ReferenceRenderer", "AdjointWeights", "adjoint_weights",
           "dtau_dopacity", "samples", "OPACITY_CLAMP", "gradient_field", "shading_factor",
           "DESCRIPTION", "segments"]
__all__ += ["visibility_histogram_2d", "visibility_gradient_2d", "render_2d", "samples_2d",
            "gradient_bins"]


_NOTE = """
    Runs through :class:`ReferenceRenderer`, so it also takes ``sampling=`` (a
    :class:`vdtf.Sampling`) and every field of it as a keyword; ``slices`` defaults to
    ``"auto"`` (the plan that meets the tolerance, :mod:`vdtf.accuracy`), and a fixed
    ``slices=N`` means exactly ``N``. A 2D transfer function or ``bins=(Nv, Ng)`` gives the 2D
    result.
"""


def _through_backend(impl, method):
    def call(volume, tf, camera, *args, sampling=None, **options):
        return getattr(ReferenceRenderer(), method)(volume, tf, camera, *args,
                                                    sampling=sampling, **options)

    call.__name__ = call.__qualname__ = impl.__name__
    call.__module__ = __name__
    doc = impl.__doc__ or ""
    first, _, rest = doc.partition("\n")
    call.__doc__ = first + "\n" + _NOTE + rest
    return call


visibility_histogram = _through_backend(_forward_module.visibility_histogram,
                                        "visibility_histogram")
render = _through_backend(_forward_module.render, "render")
transmittance = _through_backend(_forward_module.transmittance, "transmittance")
visibility_gradient = _through_backend(_adjoint_module.visibility_gradient,
                                       "visibility_gradient")
visibility_histogram_2d = _through_backend(_twod_module.visibility_histogram_2d,
                                           "visibility_histogram_2d")
visibility_gradient_2d = _through_backend(_twod_module.visibility_gradient_2d,
                                          "visibility_gradient_2d")
render_2d = _through_backend(_twod_module.render_2d, "render_2d")
