"""The editor's picture: a PNG on which a mouse drag sets a screen region (an anywidget).

:class:`RegionImage` is a few traits and the ES module ``static/region_image.js``, which ships
as package data and is read through :mod:`importlib.resources` (from a wheel as from an
editable install). Without ``anywidget`` installed, :data:`RegionImage` is ``None`` and the
editor shows a plain ``ipywidgets.Image``.
"""

from __future__ import annotations

__all__ = ["RegionImage", "STAGE_COLOR"]

#: The editor's colours: a dark stage for the image (as in the paper's figures).
STAGE_COLOR = "#101014"


def _static(name):
    """The text of ``name`` in the ``static/`` folder of :mod:`vdtf.widgets` (package data).

    Parameters
    ----------
    name : str
        A file name in ``vdtf/widgets/static/``.

    Returns
    -------
    str
        Its text (UTF-8).
    """
    from importlib.resources import files

    return files(__package__).joinpath("static", name).read_text(encoding="utf-8")


#: The ES module of :class:`RegionImage` (``static/region_image.js``).
_REGION_ESM = _static("region_image.js")


try:
    import anywidget as _anywidget
    import traitlets as _traitlets
except ImportError:  # pragma: no cover - anywidget comes with vdtf[widgets] and vdtf[test]
    _anywidget = None

if _anywidget is not None:
    class RegionImage(_anywidget.AnyWidget):
        """A PNG image on which the mouse drags out a rectangle (the editor's picture).

        Traits (synchronized with the browser): ``value`` (PNG bytes), ``width``/``height``
        (display size, CSS pixels), ``image_width``/``image_height`` (the image's pixels),
        ``background`` (CSS colour behind it) and ``region``: ``[]`` or ``[x0, y0, x1, y1]``
        in image pixels (columns ``x0 <= x < x1``, rows ``y0 <= y < y1``, row 0 at the top),
        set when a drag ends; a click without a drag clears it.
        """

        _esm = _REGION_ESM
        value = _traitlets.Bytes(b"").tag(sync=True)
        width = _traitlets.Int(256).tag(sync=True)
        height = _traitlets.Int(256).tag(sync=True)
        image_width = _traitlets.Int(256).tag(sync=True)
        image_height = _traitlets.Int(256).tag(sync=True)
        background = _traitlets.Unicode(STAGE_COLOR).tag(sync=True)
        region = _traitlets.List(_traitlets.Int(), default_value=[]).tag(sync=True)

        @_traitlets.validate("region")
        def _valid_region(self, proposal):
            r = list(proposal["value"])
            if len(r) not in (0, 4):
                raise _traitlets.TraitError(f"region must be [] or [x0, y0, x1, y1], got {r!r}")
            return r
else:  # pragma: no cover
    RegionImage = None
