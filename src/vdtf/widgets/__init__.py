"""A Jupyter transfer-function editor with live visibility feedback (paper §4, Figs. 1a–b).

:class:`TransferFunctionEditor` shows the rendered image and its visibility histogram next to
one row of sliders per Gaussian of a :class:`~vdtf.GaussianMixture`. Every change (a slider, the
view, adding or removing a bell) renders the image and the VH again, so that the user sees at
once how the opacity they set is shared out among the values in the picture (paper §4:
"manual transfer function design with immediate feedback"). An "Optimize" button runs
:func:`vdtf.optimize` with the β weights set by sliders (paper §4.1–4.2), and "−"/"+" buttons
next to each slider run :func:`vdtf.explore` on that one parameter (paper §4.3).

Drag a rectangle on the image to see the visibility histogram of that screen region (a local
VH: "what is visible *here*?") drawn over the whole image's; click without dragging to clear it,
or set :attr:`TransferFunctionEditor.region` from code. The mouse drag needs ``anywidget`` (a
small, well-kept package for custom widgets: :class:`RegionImage` is a few lines of JavaScript);
without it the image is a plain ``ipywidgets.Image`` and the region can only be set from code.

Needs ``ipywidgets`` (``pip install vdtf[widgets]``, which brings ``anywidget`` too); works
without a browser, which is how most of it is tested: set a slider's ``value`` and read
:attr:`TransferFunctionEditor.vh`. ``tests/test_browser.py`` drives it in a real browser.

The package has three parts, and every name is imported from here: :mod:`vdtf.widgets.model`
holds an editor's state and computes (no widgets: :class:`~vdtf.widgets.model.EditorModel`,
:class:`~vdtf.widgets.model.Editor2DModel`), :mod:`vdtf.widgets.view` builds the widgets and
draws (the editors), and :mod:`vdtf.widgets.region` is the picture on which the mouse drags
(:class:`RegionImage`, whose JavaScript is the package data file ``static/region_image.js``).
"""

from __future__ import annotations

from ..backend import open_renderer
# the slider ranges, parameter orders and colours were names of the module this package
# replaces: still importable from here
from .model import PARAMS, PARAMS_2D  # noqa: F401
from .region import STAGE_COLOR, RegionImage  # noqa: F401
from .view import (AMPLITUDE_RANGE, MEAN_RANGE, REGION_COLOR,  # noqa: F401
                   WIDTH_LOG_RANGE, TransferFunction2DEditor, TransferFunctionEditor)

__all__ = ["TransferFunctionEditor", "RegionImage", "open_renderer", "TransferFunction2DEditor"]
