"""vdtf: visibility-driven transfer functions on the GPU.

An implementation of Correa & Ma, "Visibility-Driven Transfer Functions" (PacificVis 2009):
render a volume with view-aligned slices, measure how visible each scalar value is in the image
(the visibility histogram), and fit a Gaussian-mixture opacity transfer function so that the values
a user cares about become visible.

``import vdtf`` creates no OpenGL context and imports no GL module: the GPU renderer
(:class:`vdtf.Renderer`) and the heavier modules load on first use.
"""

from importlib import import_module as _import_module

from .camera import Camera
from .histogram import HistogramBase, VisibilityHistogram
from .histogram2d import VisibilityHistogram2D
from .sampling import Sampling
from .transfer import (
    Box,
    GaussianMixture,
    PiecewiseLinear,
    Sum,
    TransferFunction,
    TransferFunctionBase,
    Triangle,
)
from .transfer2d import GaussianMixture2D, TransferFunction2D
from .volume import Volume

__version__ = "0.1.0"

# name -> (module, attribute or None for the module itself)
_LAZY = {
    "read": ("vdtf.io", "read"),
    "Renderer": ("vdtf.gl.renderer", "Renderer"),
    "ReferenceRenderer": ("vdtf.reference", "ReferenceRenderer"),
    "optimize": ("vdtf.optimization", "optimize"),
    "explore": ("vdtf.optimization", "explore"),
    "best_views": ("vdtf.views", "best_views"),
    "fit_images": ("vdtf.fitting", "fit_images"),
    "fitting": ("vdtf.fitting", None),
    "chunked": ("vdtf.chunked", None),
    "views": ("vdtf.views", None),
    "optimization": ("vdtf.optimization", None),
    "reference": ("vdtf.reference", None),
    "energy": ("vdtf.energy", None),
    "datasets": ("vdtf.datasets", None),
    "plot": ("vdtf.plot", None),
    "interop": ("vdtf.interop", None),
    "widgets": ("vdtf.widgets", None),
    "cli": ("vdtf.cli", None),
    "backend": ("vdtf.backend", None),
    "io": ("vdtf.io", None),
    "transfer": ("vdtf.transfer", None),
    "volume": ("vdtf.volume", None),
    "camera": ("vdtf.camera", None),
    "sampling": ("vdtf.sampling", None),
    "transfer2d": ("vdtf.transfer2d", None),
    "histogram2d": ("vdtf.histogram2d", None),
    "histogram": ("vdtf.histogram", None),
    "shares": ("vdtf.shares", None),
    "validation": ("vdtf.validation", None),
    "presets": ("vdtf.presets", None),
    "batch": ("vdtf.batch", None),
    "accuracy": ("vdtf.accuracy", None),
    "adjoint": ("vdtf.adjoint", None),
    "protocol": ("vdtf.protocol", None),
    "shading": ("vdtf.shading", None),
}


def __getattr__(name):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'vdtf' has no attribute {name!r}") from None
    mod = _import_module(module)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "Box",
    "Camera",
    "GaussianMixture",
    "GaussianMixture2D",
    "HistogramBase",
    "PiecewiseLinear",
    "ReferenceRenderer",
    "Renderer",
    "Sampling",
    "Sum",
    "TransferFunction",
    "TransferFunction2D",
    "TransferFunctionBase",
    "Triangle",
    "VisibilityHistogram",
    "VisibilityHistogram2D",
    "Volume",
    "accuracy",
    "adjoint",
    "backend",
    "batch",
    "best_views",
    "camera",
    "chunked",
    "cli",
    "datasets",
    "energy",
    "explore",
    "fit_images",
    "fitting",
    "histogram",
    "histogram2d",
    "interop",
    "io",
    "optimization",
    "optimize",
    "plot",
    "presets",
    "protocol",
    "read",
    "reference",
    "sampling",
    "shading",
    "shares",
    "transfer",
    "transfer2d",
    "validation",
    "views",
    "volume",
    "widgets",
]
