"""Where the work runs: the GPU renderer or the float64 numpy reference.

The editor, the command line and the examples accept ``renderer=None | "auto" | "gpu" |
"reference" | Renderer``; :func:`open_renderer` resolves it, and :func:`render` /
:func:`visibility_histogram` call whichever backend it gave (``None`` is the reference).
"""

from __future__ import annotations

__all__ = ["open_renderer", "render", "visibility_histogram"]


def open_renderer(renderer=None):
    """Resolve a ``renderer`` argument to ``(backend, owned, description)``.

    Parameters
    ----------
    renderer : None, "auto", "gpu", "reference" or Renderer
        ``None`` or ``"auto"``: a new GPU :class:`vdtf.Renderer` if OpenGL is available, else
        the numpy reference. ``"gpu"``: a new renderer, or an error. ``"reference"``: the numpy
        reference (:mod:`vdtf.reference`). A renderer object is used as it is.

    Returns
    -------
    backend : Renderer or None
        ``None`` stands for the reference (what :func:`vdtf.optimize` expects).
    owned : bool
        Whether the caller created it and should release it.
    description : str
        ``"gpu: <GL renderer string>"`` or ``"reference (numpy)"``.

    Raises
    ------
    vdtf.gl.GLUnavailableError
        With ``"gpu"`` when no OpenGL context can be made.
    ValueError
        For an unknown string.
    """
    if renderer is None or isinstance(renderer, str):
        choice = "auto" if renderer is None else renderer
        if choice not in ("auto", "gpu", "reference"):
            raise ValueError(f"renderer must be None, 'auto', 'gpu', 'reference' or a "
                             f"vdtf.Renderer, got {renderer!r}")
        if choice == "reference":
            return None, False, "reference (numpy)"
        from .gl import GLUnavailableError

        try:
            from .gl.renderer import Renderer
        except ImportError as exc:  # pragma: no cover - the GL package ships with vdtf
            if choice == "gpu":
                raise GLUnavailableError(f"the GPU renderer could not be imported: {exc}") \
                    from exc
            return None, False, "reference (numpy)"
        try:
            r = Renderer()
        except GLUnavailableError:
            if choice == "gpu":
                raise
            return None, False, "reference (numpy)"
        return r, True, f"gpu: {getattr(r, 'renderer_string', 'OpenGL')}"
    for meth in ("render", "visibility_histogram"):
        if not callable(getattr(renderer, meth, None)):
            raise TypeError(f"renderer must be None, 'auto', 'gpu', 'reference' or a "
                            f"vdtf.Renderer with a {meth}() method, got "
                            f"{type(renderer).__name__}")
    return renderer, False, f"gpu: {getattr(renderer, 'renderer_string', type(renderer).__name__)}"


def render(backend, volume, tf, camera, **kw):
    """``backend.render(...)``, or :func:`vdtf.reference.render` when ``backend`` is None."""
    if backend is None:
        from . import reference

        return reference.render(volume, tf, camera, **kw)
    return backend.render(volume, tf, camera, **kw)


def visibility_histogram(backend, volume, tf, camera, **kw):
    """``backend.visibility_histogram(...)``, or the reference's when ``backend`` is None."""
    if backend is None:
        from . import reference

        return reference.visibility_histogram(volume, tf, camera, **kw)
    return backend.visibility_histogram(volume, tf, camera, **kw)
