"""Creating a headless OpenGL context that other EGL users in the process cannot tear down.

vdtf's default context lives on an EGL display of its own: Mesa's *surfaceless* platform
(``EGL_MESA_platform_surfaceless``) where the driver has it and it reaches the machine's GPU
(under libglvnd, Mesa answers it in software even beside an NVIDIA GPU), else an EGL *device*
display
(``EGL_EXT_platform_device``) with reference-counted initialization
(``EGL_KHR_display_reference``) where that exists, else glcontext's EGL backend. The context
has no config (``EGL_KHR_no_config_context``) and no surface
(``EGL_KHR_surfaceless_context``); moderngl is attached to it through a loader object
(:class:`EGLContext`) whose functions come from ``eglGetProcAddress``.

Why a display of its own: EGL displays are process-wide singletons, one per (platform, native
display) pair. VTK's off-screen render window (pyvista's ``Plotter(off_screen=True)``) takes the
device display of device 0, the same one glcontext's EGL backend takes, and calls
``eglTerminate`` on it when the window is finalized, which destroys every context on that
display, vdtf's included. VTK never touches the surfaceless display, so a context there
survives any number of plotters (docs/design.md §5, "The GL context", has the measurements).
vdtf never terminates an untracked display either, for the same reason: someone else in the
process may be using it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import weakref

__all__ = ["create_context", "GLUnavailableError", "REQUIRED_VERSION", "current_egl_context",
           "BACKENDS", "EGLContext", "egl_context", "context_platform", "memory_info",
           "default_memory_budget", "DEFAULT_MEMORY_BUDGET", "SOFTWARE_BUDGET_FRACTION",
           "max_texture_bytes", "SOFTWARE_MAX_TEXTURE_BYTES"]

#: Compute shaders and SSBOs need OpenGL 4.3 core.
REQUIRED_VERSION = 430

#: The values of :func:`create_context`'s ``backend`` (``None`` is moderngl's own choice).
BACKENDS = ("auto", "surfaceless", "device", "egl")

#: The memory budget where the driver reports nothing and is not a software rasterizer (bytes).
DEFAULT_MEMORY_BUDGET = 4 * 2**30

#: The share of the system's available memory a software rasterizer's budget is (its textures
#: live in system memory, beside the host copy of the volume).
SOFTWARE_BUDGET_FRACTION = 0.5


#: The largest texture Mesa's llvmpipe allocates (``LP_MAX_TEXTURE_SIZE``, 1 GiB on 64-bit
#: hosts): a larger one fails with GL_OUT_OF_MEMORY whatever the memory free.
SOFTWARE_MAX_TEXTURE_BYTES = 2**30


def max_texture_bytes(ctx):
    """The bytes of the largest single texture the driver of ``ctx`` holds, where it is known
    (:data:`SOFTWARE_MAX_TEXTURE_BYTES` on a software rasterizer), else ``None``."""
    return SOFTWARE_MAX_TEXTURE_BYTES if _software(ctx) else None


class GLUnavailableError(RuntimeError):
    """No usable OpenGL context could be created; the message says how to get one."""


_HINT = (
    "vdtf renders headless through EGL and needs an OpenGL {need} core driver. On Linux install "
    "Mesa's EGL and software rasterizer (Debian/Ubuntu: `apt-get install libegl1 libgl1-mesa-dri`; "
    "Fedora: `dnf install mesa-libEGL mesa-dri-drivers`) or a GPU driver that provides libEGL; "
    "in containers make sure libEGL.so.1 is on the library path. The numpy reference "
    "(vdtf.reference) works without any GL."
)

# EGL enums (EGL 1.5 and extension registry)
_EGL_NONE = 0x3038
_EGL_TRUE = 1
_EGL_EXTENSIONS = 0x3055
_EGL_OPENGL_API = 0x30A2
_EGL_OPENGL_BIT = 0x0008
_EGL_RENDERABLE_TYPE = 0x3040
_EGL_SURFACE_TYPE = 0x3033
_EGL_PBUFFER_BIT = 0x0001
_EGL_CONTEXT_MAJOR_VERSION = 0x3098
_EGL_CONTEXT_MINOR_VERSION = 0x30FB
_EGL_CONTEXT_OPENGL_PROFILE_MASK = 0x30FD
_EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT = 0x0001
_EGL_PLATFORM_DEVICE_EXT = 0x313F
_EGL_PLATFORM_SURFACELESS_MESA = 0x31DD
_EGL_TRACK_REFERENCES_KHR = 0x3352

# GL enums of the memory queries
_GL_GPU_MEMORY_INFO_TOTAL_AVAILABLE_MEMORY_NVX = 0x9048
_GL_GPU_MEMORY_INFO_CURRENT_AVAILABLE_VIDMEM_NVX = 0x9049
_GL_TEXTURE_FREE_MEMORY_ATI = 0x87FC

_vp = ctypes.c_void_p


class _Egl:
    """libEGL through ctypes, with the prototypes vdtf uses; loaded once."""

    _lib = None

    @classmethod
    def get(cls):
        if cls._lib is None:
            path = ctypes.util.find_library("EGL") or "libEGL.so.1"
            try:
                lib = ctypes.CDLL(path)
            except OSError as exc:
                raise GLUnavailableError(f"libEGL could not be loaded ({exc}). "
                                         + _HINT.format(need=REQUIRED_VERSION / 100)) from exc
            protos = {
                "eglGetError": (ctypes.c_int, []),
                "eglGetProcAddress": (_vp, [ctypes.c_char_p]),
                "eglQueryString": (ctypes.c_char_p, [_vp, ctypes.c_int]),
                "eglInitialize": (ctypes.c_uint, [_vp, _vp, _vp]),
                "eglTerminate": (ctypes.c_uint, [_vp]),
                "eglBindAPI": (ctypes.c_uint, [ctypes.c_uint]),
                "eglChooseConfig": (ctypes.c_uint, [_vp, ctypes.POINTER(ctypes.c_int),
                                                    ctypes.POINTER(_vp), ctypes.c_int,
                                                    ctypes.POINTER(ctypes.c_int)]),
                "eglCreateContext": (_vp, [_vp, _vp, _vp, ctypes.POINTER(ctypes.c_int)]),
                "eglDestroyContext": (ctypes.c_uint, [_vp, _vp]),
                "eglMakeCurrent": (ctypes.c_uint, [_vp, _vp, _vp, _vp]),
                "eglGetCurrentContext": (_vp, []),
            }
            for name, (res, args) in protos.items():
                fn = getattr(lib, name)
                fn.restype, fn.argtypes = res, args
            cls._lib = lib
        return cls._lib


def _extensions(display=None):
    """The EGL extension string of ``display`` (``None``: the client extensions) as a set."""
    s = _Egl.get().eglQueryString(display, _EGL_EXTENSIONS)
    return set(s.decode().split()) if s else set()


def _ext_function(name, restype, *argtypes):
    lib = _Egl.get()
    addr = lib.eglGetProcAddress(name.encode())
    if not addr:
        raise GLUnavailableError(f"this EGL has no {name}")
    return ctypes.CFUNCTYPE(restype, *argtypes)(addr)


_LIBGL = []


def _libgl():
    """libOpenGL/libGL for functions ``eglGetProcAddress`` does not return (EGL without
    ``EGL_KHR_get_all_proc_addresses``), or ``None``."""
    if not _LIBGL:
        lib = None
        for name in ("OpenGL", "GL"):
            path = ctypes.util.find_library(name)
            if path:
                try:
                    lib = ctypes.CDLL(path)
                    break
                except OSError:  # pragma: no cover - a broken install
                    pass
        _LIBGL.append(lib)
    return _LIBGL[0]


class EGLContext:
    """An EGL context on a display of vdtf's own, in the shape moderngl loads OpenGL through.

    Parameters
    ----------
    platform : {"surfaceless", "device"}
        ``"surfaceless"``: Mesa's surfaceless platform (``EGL_MESA_platform_surfaceless``).
        ``"device"``: the display of EGL device ``device_index`` (``EGL_EXT_platform_device``),
        opened with ``EGL_TRACK_REFERENCES_KHR`` where ``EGL_KHR_display_reference`` exists
        (then the display is a handle of its own, initialized and terminated by reference
        count, so another user's ``eglTerminate`` does not end it).
    require : int
        The OpenGL version to ask for (430 = 4.3 core).
    device_index : int
        The EGL device of the ``"device"`` platform.

    Attributes
    ----------
    display, context : int
        The EGL handles.
    platform : str
        ``"surfaceless"``, ``"device"`` or ``"device (tracked references)"``.

    Raises
    ------
    GLUnavailableError
        When the platform, the context without config or surface, or the version is missing.

    Notes
    -----
    moderngl calls :meth:`load_opengl_function`, ``__enter__`` (make the context current;
    :attr:`current_ok` records whether ``eglMakeCurrent`` succeeded), ``__exit__`` and
    :meth:`release`. Other EGL users leave their own context current, so the context must be
    made current again before every use (``moderngl.Context.__enter__``).
    """

    def __init__(self, platform="surfaceless", *, require=REQUIRED_VERSION, device_index=0):
        lib = _Egl.get()
        client = _extensions()
        get_display = None
        if "EGL_EXT_platform_base" in client:
            get_display = _ext_function("eglGetPlatformDisplayEXT", _vp, ctypes.c_uint, _vp,
                                        ctypes.POINTER(ctypes.c_int))
        self._tracked = False
        if platform == "surfaceless":
            if get_display is None or "EGL_MESA_platform_surfaceless" not in client:
                raise GLUnavailableError("this EGL has no surfaceless platform "
                                         "(EGL_MESA_platform_surfaceless)")
            display = get_display(_EGL_PLATFORM_SURFACELESS_MESA, None, None)
            self.platform = "surfaceless"
        elif platform == "device":
            if get_display is None or "EGL_EXT_platform_device" not in client:
                raise GLUnavailableError("this EGL has no device platform (EGL_EXT_platform_device)")
            query = _ext_function("eglQueryDevicesEXT", ctypes.c_uint, ctypes.c_int,
                                  ctypes.POINTER(_vp), ctypes.POINTER(ctypes.c_int))
            devices = (_vp * 16)()
            count = ctypes.c_int(0)
            if not query(16, devices, ctypes.byref(count)) or count.value <= device_index:
                raise GLUnavailableError(f"EGL device {device_index} not found "
                                         f"({count.value} devices)")
            attribs = None
            if "EGL_KHR_display_reference" in client:
                attribs = (ctypes.c_int * 3)(_EGL_TRACK_REFERENCES_KHR, _EGL_TRUE, _EGL_NONE)
                self._tracked = True
            display = get_display(_EGL_PLATFORM_DEVICE_EXT, devices[device_index], attribs)
            self.platform = "device (tracked references)" if self._tracked else "device"
        else:
            raise ValueError(f"platform must be 'surfaceless' or 'device', got {platform!r}")
        if not display:
            raise GLUnavailableError(f"no EGL display on the {platform} platform "
                                     f"(error 0x{lib.eglGetError():x})")
        if not lib.eglInitialize(display, None, None):
            raise GLUnavailableError(f"eglInitialize failed on the {platform} platform "
                                     f"(error 0x{lib.eglGetError():x})")
        self.display = display
        self.context = None
        try:
            self._create(require)
        except GLUnavailableError:
            if self._tracked:
                lib.eglTerminate(display)
            raise
        self.current_ok = True

    def _create(self, require):
        lib = _Egl.get()
        exts = _extensions(self.display)
        if "EGL_KHR_surfaceless_context" not in exts:
            raise GLUnavailableError(f"the {self.platform} display cannot make a context current "
                                     "without a surface (no EGL_KHR_surfaceless_context)")
        config = None
        if not exts & {"EGL_KHR_no_config_context", "EGL_MESA_configless_context"}:
            attribs = (ctypes.c_int * 5)(_EGL_RENDERABLE_TYPE, _EGL_OPENGL_BIT,
                                         _EGL_SURFACE_TYPE, _EGL_PBUFFER_BIT, _EGL_NONE)
            cfg, n = _vp(), ctypes.c_int(0)
            if not lib.eglChooseConfig(self.display, attribs, ctypes.byref(cfg), 1,
                                       ctypes.byref(n)) or n.value < 1:
                raise GLUnavailableError(f"no desktop OpenGL config on the {self.platform} "
                                         "display")
            config = cfg.value
        if not lib.eglBindAPI(_EGL_OPENGL_API):
            raise GLUnavailableError("eglBindAPI(EGL_OPENGL_API) failed: this EGL has no "
                                     "desktop OpenGL")
        attribs = (ctypes.c_int * 7)(_EGL_CONTEXT_MAJOR_VERSION, require // 100,
                                     _EGL_CONTEXT_MINOR_VERSION, require // 10 % 10,
                                     _EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                     _EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, _EGL_NONE)
        ctx = lib.eglCreateContext(self.display, config, None, attribs)
        if not ctx:
            raise GLUnavailableError(f"no OpenGL {require / 100} core context on the "
                                     f"{self.platform} display (error 0x{lib.eglGetError():x})")
        self.context = ctx
        if not lib.eglMakeCurrent(self.display, None, None, ctx):
            lib.eglDestroyContext(self.display, ctx)
            self.context = None
            raise GLUnavailableError(f"the new context on the {self.platform} display cannot "
                                     f"be made current (error 0x{lib.eglGetError():x})")

    # --------------------------------------------------------------- moderngl's loader protocol
    def load_opengl_function(self, name):
        """The address of OpenGL function ``name`` (0 when absent)."""
        addr = _Egl.get().eglGetProcAddress(name.encode())
        if not addr:
            lib = _libgl()
            fn = getattr(lib, name, None) if lib is not None else None
            addr = ctypes.cast(fn, _vp).value if fn is not None else 0
        return addr or 0

    def load(self, name):
        """glcontext's name for :meth:`load_opengl_function`."""
        return self.load_opengl_function(name)

    def __enter__(self):
        """Make the context current (on this thread); never raises."""
        if self.context is None:
            self.current_ok = False
            return self
        self.current_ok = bool(_Egl.get().eglMakeCurrent(self.display, None, None, self.context))
        return self

    def __exit__(self, *exc):
        lib = _Egl.get()
        if self.context is not None and lib.eglGetCurrentContext() == self.context:
            lib.eglMakeCurrent(self.display, None, None, None)

    def is_current(self):
        """Whether this context is the one current on this thread."""
        return self.context is not None and _Egl.get().eglGetCurrentContext() == self.context

    def release(self):
        """Destroy the context (idempotent). A display opened with tracked references is
        terminated (its count goes down); an untracked one is left initialized, as it is shared
        with whoever else in the process uses it."""
        if self.context is None:
            return
        lib = _Egl.get()
        if lib.eglGetCurrentContext() == self.context:
            lib.eglMakeCurrent(self.display, None, None, None)
        lib.eglDestroyContext(self.display, self.context)
        self.context = None
        if self._tracked:
            lib.eglTerminate(self.display)

    def __repr__(self):
        return f"EGLContext({self.platform}, display=0x{self.display or 0:x})"


# moderngl.Context -> its EGLContext (vdtf's own contexts only)
_LOADERS = weakref.WeakKeyDictionary()


def egl_context(ctx):
    """The :class:`EGLContext` under moderngl context ``ctx``, or ``None`` for a context vdtf
    did not make on a display of its own."""
    return _LOADERS.get(ctx)


def context_platform(ctx):
    """Where ``ctx`` lives: ``"surfaceless"``, ``"device"``, ``"device (tracked references)"``
    (vdtf's own displays) or ``"external"`` (glcontext's EGL backend or a context made
    elsewhere)."""
    loader = egl_context(ctx)
    return "external" if loader is None else loader.platform


def _hardware_device_index():
    """The index of the first EGL device that is not Mesa's software rasterizer, or ``None``."""
    try:
        if not {"EGL_EXT_device_enumeration", "EGL_EXT_device_query"} <= _extensions():
            return None
        query = _ext_function("eglQueryDevicesEXT", ctypes.c_uint, ctypes.c_int,
                              ctypes.POINTER(_vp), ctypes.POINTER(ctypes.c_int))
        string = _ext_function("eglQueryDeviceStringEXT", ctypes.c_char_p, _vp, ctypes.c_int)
    except GLUnavailableError:
        return None
    devices = (_vp * 16)()
    count = ctypes.c_int(0)
    if not query(16, devices, ctypes.byref(count)):
        return None
    for i in range(count.value):
        exts = (string(devices[i], _EGL_EXTENSIONS) or b"").decode().split()
        if "EGL_MESA_device_software" not in exts:
            return i
    return None


def _software(ctx):
    renderer = str(ctx.info.get("GL_RENDERER", "")).lower()
    return any(s in renderer for s in ("llvmpipe", "softpipe", "swrast", "swiftshader"))


def _own_context(platform, require, device_index=0):
    import moderngl

    loader = EGLContext(platform, require=require, device_index=device_index)
    try:
        ctx = moderngl.create_context(require=require, context=loader)
    except Exception as exc:
        loader.release()
        raise GLUnavailableError(f"moderngl could not load OpenGL from the {platform} EGL "
                                 f"context: {exc}") from exc
    _LOADERS[ctx] = loader
    return ctx


def create_context(*, backend="auto", require=REQUIRED_VERSION, **kwargs):
    """Create a standalone (headless) moderngl context.

    Parameters
    ----------
    backend : {"auto", "surfaceless", "device", "egl"} or None
        ``"auto"`` (default): a context on a display of vdtf's own — Mesa's surfaceless
        platform where present (unless it only reaches Mesa's software rasterizer while an EGL
        device of another vendor is there, e.g. NVIDIA's beside Mesa under libglvnd), else an
        EGL device display (the first that is not Mesa's software device), else glcontext's
        ``"egl"``.
        ``"surfaceless"`` and ``"device"``: that platform only (see :class:`EGLContext`;
        ``device_index`` may be given). ``"egl"``: glcontext's EGL backend, on the device
        display that VTK's off-screen windows share (and terminate). ``None`` lets moderngl
        choose. ``VDTF_GL_BACKEND`` in the environment overrides ``"auto"``.
    require : int
        Minimum OpenGL version code (430 = 4.3, needed for compute shaders).
    **kwargs
        Passed to :func:`moderngl.create_context` (``"egl"`` and ``None``), or
        ``device_index`` for ``"device"``.

    Returns
    -------
    moderngl.Context

    Raises
    ------
    GLUnavailableError
        When moderngl is missing, libEGL or a driver cannot be loaded, or the driver's OpenGL is
        older than ``require``; the message names the fix.
    ValueError
        For an unknown ``backend``.
    """
    if backend is not None and backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS} or None, got {backend!r}")
    try:
        import moderngl
    except ImportError as exc:  # pragma: no cover - moderngl is a dependency
        raise GLUnavailableError(f"moderngl is not installed ({exc}); pip install moderngl") from exc
    if backend == "auto":
        env = os.environ.get("VDTF_GL_BACKEND", "").strip()
        if env and env != "auto":
            if env not in BACKENDS:
                raise ValueError(f"VDTF_GL_BACKEND must be one of {BACKENDS}, got {env!r}")
            return create_context(backend=env, require=require, **kwargs)
        reasons = []
        hardware = _hardware_device_index()
        index = kwargs.get("device_index", 0 if hardware is None else hardware)
        for platform in ("surfaceless", "device"):
            try:
                ctx = _own_context(platform, require, index)
            except GLUnavailableError as exc:
                reasons.append(f"{platform}: {exc}")
                continue
            if platform == "surfaceless" and hardware is not None and _software(ctx):
                # libglvnd sent the surfaceless platform to Mesa's software rasterizer while
                # the machine has a GPU of another vendor (NVIDIA): the GPU's device display
                ctx.release()
                reasons.append("surfaceless: software only, beside a GPU device")
                continue
            return ctx
        try:
            return create_context(backend="egl", require=require,
                                  **{k: v for k, v in kwargs.items() if k != "device_index"})
        except GLUnavailableError as exc:
            raise GLUnavailableError(f"{exc} (vdtf's own EGL displays: {'; '.join(reasons)})") \
                from exc
    if backend in ("surfaceless", "device"):
        try:
            return _own_context(backend, require, kwargs.get("device_index", 0))
        except GLUnavailableError as exc:
            raise GLUnavailableError(f"could not create an OpenGL context with "
                                     f"backend={backend!r}: {exc}. "
                                     + _HINT.format(need=require / 100)) from exc
    opts = dict(standalone=True, require=require, **kwargs)
    if backend is not None:
        opts["backend"] = backend
    try:
        ctx = moderngl.create_context(**opts)
    except Exception as exc:  # glcontext raises plain Exceptions with driver messages
        raise GLUnavailableError(f"could not create an OpenGL context with backend={backend!r}: "
                                 f"{exc}. " + _HINT.format(need=require / 100)) from exc
    return ctx


def current_egl_context():
    """The handle of the EGL context current on this thread (0 if none), or ``None`` when
    libEGL cannot be loaded. Used to check that a context really became current: glcontext
    ignores a failed ``eglMakeCurrent``."""
    try:
        lib = _Egl.get()
    except GLUnavailableError:
        return None
    return lib.eglGetCurrentContext() or 0


# ------------------------------------------------------------------ memory
def _gl_integers(ctx, pname, count):
    """``glGetIntegerv(pname)`` on ``ctx`` (current), ``count`` values."""
    loader = egl_context(ctx)
    addr = loader.load_opengl_function("glGetIntegerv") if loader is not None else \
        _Egl.get().eglGetProcAddress(b"glGetIntegerv")
    if not addr:
        return None
    fn = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.POINTER(ctypes.c_int))(addr)
    out = (ctypes.c_int * max(count, 4))()
    fn(pname, out)
    return [int(v) for v in out[:count]]


def _meminfo_bytes(field):
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:  # pragma: no cover - not Linux
        pass
    return None


def _cgroup_available():
    """Bytes left under this process's cgroup (v2) memory limit, or ``None`` without one (in a
    container /proc/meminfo shows the host's memory, not the container's)."""
    try:
        with open("/sys/fs/cgroup/memory.max") as f:
            limit = f.read().strip()
        with open("/sys/fs/cgroup/memory.current") as f:
            used = int(f.read().strip())
    except (OSError, ValueError):
        return None
    return None if limit == "max" else max(0, int(limit) - used)


def _system_available():
    avail = _meminfo_bytes("MemAvailable")
    cgroup = _cgroup_available()
    if cgroup is not None:
        avail = cgroup if avail is None else min(avail, cgroup)
    return avail


def memory_info(ctx):
    """What the driver says about its free memory, for the memory budget.

    Parameters
    ----------
    ctx : moderngl.Context
        Current.

    Returns
    -------
    dict
        ``source`` (``"GL_NVX_gpu_memory_info"``, ``"GL_ATI_meminfo"``, ``"system memory"``
        for a software rasterizer, or ``None`` when nothing is known), ``available`` (bytes
        free now, or ``None``), ``total`` (bytes, or ``None``) and ``software`` (bool).
    """
    software = _software(ctx)
    exts = ctx.extensions
    if "GL_NVX_gpu_memory_info" in exts:
        free = _gl_integers(ctx, _GL_GPU_MEMORY_INFO_CURRENT_AVAILABLE_VIDMEM_NVX, 1)
        total = _gl_integers(ctx, _GL_GPU_MEMORY_INFO_TOTAL_AVAILABLE_MEMORY_NVX, 1)
        if free and free[0] > 0:
            return {"source": "GL_NVX_gpu_memory_info", "available": free[0] * 1024,
                    "total": total[0] * 1024 if total else None, "software": software}
    if "GL_ATI_meminfo" in exts:
        free = _gl_integers(ctx, _GL_TEXTURE_FREE_MEMORY_ATI, 4)
        if free and free[0] > 0:
            return {"source": "GL_ATI_meminfo", "available": free[0] * 1024, "total": None,
                    "software": software}
    if software:
        return {"source": "system memory", "available": _system_available(),
                "total": _meminfo_bytes("MemTotal"), "software": True}
    return {"source": None, "available": None, "total": None, "software": False}


def default_memory_budget(ctx):
    """The bytes of volume textures a renderer on ``ctx`` uploads when no budget is given, and
    where that number comes from.

    The free memory the driver reports (``GL_NVX_gpu_memory_info``, ``GL_ATI_meminfo``); on a
    software rasterizer (llvmpipe), :data:`SOFTWARE_BUDGET_FRACTION` of the system's available
    memory (``MemAvailable``, or what is left under a cgroup memory limit if less: textures live
    there beside the host copy of the volume); else
    :data:`DEFAULT_MEMORY_BUDGET` (4 GiB).

    Returns
    -------
    (int, str)
        The budget in bytes and a phrase naming its source.
    """
    info = memory_info(ctx)
    if info["source"] in ("GL_NVX_gpu_memory_info", "GL_ATI_meminfo"):
        return info["available"], f"free GPU memory reported by {info['source']}"
    if info["software"] and info["available"]:
        return int(info["available"] * SOFTWARE_BUDGET_FRACTION), \
            f"{SOFTWARE_BUDGET_FRACTION:.0%} of the available system memory (software renderer)"
    return DEFAULT_MEMORY_BUDGET, "the default budget (the driver reports no memory size)"
