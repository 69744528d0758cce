"""Where the work runs: the GPU renderer or the float64 numpy reference, behind one protocol.

Every backend is an object with the methods of :class:`Backend`: :class:`vdtf.Renderer` (OpenGL)
and :class:`vdtf.ReferenceRenderer` (the float64 oracle of :mod:`vdtf.reference`), or any object
of a user's that has them (it need not subclass anything). Both of vdtf's own derive from
:class:`BackendBase` (:mod:`vdtf.protocol`), which holds what they share.

Every caller resolves a ``renderer`` argument through :func:`as_backend`: ``"auto"`` (the
default everywhere) is a GPU :class:`vdtf.Renderer` when an OpenGL context can be made, else the
reference with a warning that says so. A backend says what it can do in its
:attr:`~Backend.capabilities` (:class:`Capabilities`); the command line, the editor and the batch
runs read that instead of checking types.

This module is numpy only; it imports the GL package when asked for the GPU.
"""

from __future__ import annotations

import atexit
import threading
import warnings

from .protocol import Backend, BackendBase, Capabilities, RenderedImage, capabilities_of
from .validation import describe

__all__ = ["Backend", "BackendBase", "Capabilities", "RenderedImage", "as_backend",
           "capabilities_of", "open_renderer", "render", "visibility_histogram",
           "default_backend", "BACKEND_CHOICES", "ReferenceFallbackWarning"]

#: The names a ``renderer`` argument may be (besides a backend object, class or factory).
BACKEND_CHOICES = ("auto", "gpu", "reference")


class ReferenceFallbackWarning(UserWarning):
    """``renderer="auto"`` found no OpenGL context and runs on the float64 reference."""


# --------------------------------------------------------------------------------------------
# choosing a backend
# --------------------------------------------------------------------------------------------

_DEFAULT = {}
_DEFAULT_LOCK = threading.Lock()


def _release_defaults():
    for backend in list(_DEFAULT.values()):
        try:
            backend.release()
        except Exception:  # pragma: no cover - at interpreter exit
            pass
    _DEFAULT.clear()


atexit.register(_release_defaults)


def default_backend():
    """The process's shared default backend for ``renderer="auto"`` in this thread: one GPU
    :class:`vdtf.Renderer` (made on first use, released at exit) when OpenGL is available, else
    a :class:`vdtf.ReferenceRenderer` with a :class:`ReferenceFallbackWarning`."""
    key = threading.get_ident()
    with _DEFAULT_LOCK:
        backend = _DEFAULT.get(key)
        if backend is not None and not getattr(backend, "_released", False):
            return backend
    backend = _make("auto")
    with _DEFAULT_LOCK:
        _DEFAULT[key] = backend
    return backend


def _make(choice):
    from .reference import ReferenceRenderer

    if choice == "reference":
        return ReferenceRenderer()
    from .gl import GLUnavailableError

    try:
        from .gl.renderer import Renderer

        return Renderer()
    except (GLUnavailableError, ImportError) as exc:
        if choice == "gpu":
            if isinstance(exc, ImportError):  # pragma: no cover - the GL package ships
                raise GLUnavailableError(f"the GPU renderer could not be imported: {exc}") \
                    from exc
            raise
        warnings.warn(f"renderer='auto': no OpenGL context could be made ({exc}); running on "
                      f"the float64 reference (exact, much slower). Pass "
                      f"renderer='reference' to choose it without this warning.",
                      ReferenceFallbackWarning, stacklevel=4)
        return ReferenceRenderer()


def _check_methods(obj, required=("render", "visibility_histogram")):
    for meth in required:
        if not callable(getattr(obj, meth, None)):
            raise TypeError(f"renderer must be 'auto', 'gpu', 'reference', a backend (an object "
                            f"with {', '.join(m + '()' for m in required)}), a backend class or "
                            f"a factory returning one; got {describe(obj)} without {meth}()")


def as_backend(renderer="auto", *, shared=True, required=("render", "visibility_histogram")):
    """Resolve a ``renderer`` argument to ``(backend, owned)``: the one resolution every caller
    uses.

    Parameters
    ----------
    renderer : "auto", "gpu", "reference", None, Backend, backend class or callable
        ``"auto"`` (and ``None``, its old spelling): the GPU :class:`vdtf.Renderer` when an
        OpenGL context can be made, else the reference with a
        :class:`ReferenceFallbackWarning`. ``"gpu"``: a renderer or
        :class:`vdtf.gl.GLUnavailableError`. ``"reference"``: a :class:`vdtf.ReferenceRenderer`.
        A backend object is used as it is; a class or a factory (any callable that is not a
        backend) is called with no arguments.
    shared : bool
        With ``"auto"``: the process's shared default (:func:`default_backend`, never released
        by the caller) instead of a new renderer.
    required : tuple of str
        The methods the backend must have.

    Returns
    -------
    backend : Backend
    owned : bool
        Whether the caller created it and should release it.

    Raises
    ------
    TypeError
        For an object without the required methods (or a factory returning one).
    ValueError
        For an unknown name.
    """
    if renderer is None or isinstance(renderer, str):
        choice = "auto" if renderer is None else renderer
        if choice not in BACKEND_CHOICES:
            raise ValueError(f"renderer must be one of {BACKEND_CHOICES}, a backend, a backend "
                             f"class or a factory; got {renderer!r}")
        if choice == "auto" and shared:
            return default_backend(), False
        backend = _make(choice)
        return backend, choice != "reference"
    if isinstance(renderer, type) or (callable(renderer) and not all(
            callable(getattr(renderer, m, None)) for m in required)):
        backend = renderer()
        _check_methods(backend, required)
        return backend, True
    _check_methods(renderer, required)
    return renderer, False


def open_renderer(renderer=None):
    """``(backend, owned, description)`` for a ``renderer`` argument: :func:`as_backend` with a
    new (owned) GPU renderer for ``"auto"``, and the backend's ``description``.

    Kept for the callers of the second round; new code calls :func:`as_backend`.
    """
    backend, owned = as_backend(renderer, shared=False)
    description = getattr(backend, "description", None)
    if not isinstance(description, str):
        description = f"gpu: {getattr(backend, 'renderer_string', type(backend).__name__)}"
    return backend, owned, description


def render(backend, volume, tf, camera, **kw):
    """``backend.render(...)``, or the reference's when ``backend`` is None."""
    if backend is None:
        from .reference import ReferenceRenderer

        backend = ReferenceRenderer()
    return backend.render(volume, tf, camera, **kw)


def visibility_histogram(backend, volume, tf, camera, **kw):
    """``backend.visibility_histogram(...)``, or the reference's when ``backend`` is None."""
    if backend is None:
        from .reference import ReferenceRenderer

        backend = ReferenceRenderer()
    return backend.visibility_histogram(volume, tf, camera, **kw)
