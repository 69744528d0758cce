"""Creating a headless OpenGL context."""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ["create_context", "GLUnavailableError", "REQUIRED_VERSION", "current_egl_context"]

#: Compute shaders and SSBOs need OpenGL 4.3 core.
REQUIRED_VERSION = 430


class GLUnavailableError(RuntimeError):
    """No usable OpenGL context could be created; the message says how to get one."""


_HINT = (
    "vdtf renders headless through EGL and needs an OpenGL {need} core driver. On Linux install "
    "Mesa's EGL and software rasterizer (Debian/Ubuntu: `apt-get install libegl1 libgl1-mesa-dri`; "
    "Fedora: `dnf install mesa-libEGL mesa-dri-drivers`) or a GPU driver that provides libEGL; "
    "in containers make sure libEGL.so.1 is on the library path. The numpy reference "
    "(vdtf.reference) works without any GL."
)


def create_context(*, backend="egl", require=REQUIRED_VERSION, **kwargs):
    """Create a standalone (headless) moderngl context.

    Parameters
    ----------
    backend : str or None
        glcontext backend; ``"egl"`` (default) works without a display, including on Mesa
        llvmpipe. ``None`` lets moderngl choose.
    require : int
        Minimum OpenGL version code (430 = 4.3, needed for compute shaders).
    **kwargs
        Passed to :func:`moderngl.create_context`.

    Returns
    -------
    moderngl.Context

    Raises
    ------
    GLUnavailableError
        When moderngl is missing, libEGL or a driver cannot be loaded, or the driver's OpenGL is
        older than ``require``; the message names the fix.
    """
    try:
        import moderngl
    except ImportError as exc:  # pragma: no cover - moderngl is a dependency
        raise GLUnavailableError(f"moderngl is not installed ({exc}); pip install moderngl") from exc
    opts = dict(standalone=True, require=require, **kwargs)
    if backend is not None:
        opts["backend"] = backend
    try:
        ctx = moderngl.create_context(**opts)
    except Exception as exc:  # glcontext raises plain Exceptions with driver messages
        raise GLUnavailableError(f"could not create an OpenGL context with backend={backend!r}: "
                                 f"{exc}. " + _HINT.format(need=require / 100)) from exc
    return ctx


_EGL = []


def current_egl_context():
    """The handle of the EGL context current on this thread (0 if none), or ``None`` when
    libEGL cannot be loaded. Used to check that a context really became current: glcontext
    ignores a failed ``eglMakeCurrent``."""
    if not _EGL:
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
            lib.eglGetCurrentContext.restype = ctypes.c_void_p
            lib.eglGetCurrentContext.argtypes = []
            _EGL.append(lib)
        except OSError:
            _EGL.append(None)
    lib = _EGL[0]
    if lib is None:
        return None
    return lib.eglGetCurrentContext() or 0
