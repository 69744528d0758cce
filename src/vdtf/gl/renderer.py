"""The GPU renderer: its lifetime and public methods.

The work is done by the modules beside this one: :mod:`~vdtf.gl.textures` (the volume's
textures, one object), :mod:`~vdtf.gl.resources` (program, table, buffer and target caches),
:mod:`~vdtf.gl.geometry` (slice polygons, numpy), :mod:`~vdtf.gl.compute_pass` (the single-pass
compute path and the adjoint of design §4) and :mod:`~vdtf.gl.slice_pass` (slices, scatter and
gather). Every pass samples through ``shaders/common.glsl``, the GLSL twin of
:mod:`vdtf.reference`: the same slice planes (:func:`vdtf.sampling.plan_slices`), the same
pixel-centre rays, the same trilinear interpolation (done in the shader from ``texelFetch``, so
the texture unit's filtering precision plays no part), the same classification, opacity
correction and compositing step. Results therefore agree with the float64 reference up to
float32 rounding.
"""

from __future__ import annotations

import functools
import time
import warnings

import numpy as np

from ..adjoint import VisibilityGradient, adjoint_weights, dtau_dopacity
from ..protocol import BackendBase, Capabilities
from ..histogram import VisibilityHistogram
from ..sampling import (bin_table, check_background, check_bins, check_flag,
                        check_min_transmittance, check_skip_threshold, info_record,
                        is_preintegrated, prepare)
from ..transfer2d import table_2d as table
from ..validation import FILTERINGS, INTEGRATIONS, check_choice, check_filtering
from ..volume import Volume
from .bricks import QUADRATIC_WIDEN, brick_grid, skipped_fraction, visible_bricks
from .bricked import BrickedTextures, run_bricks
from .compute_pass import run_compute
from .context import (GLUnavailableError, context_platform, create_context,
                      current_egl_context, default_memory_budget, egl_context,
                      max_texture_bytes)
from .resources import Resources
from .slice_pass import composite_slices, gather_histogram, read_image, scatter_histogram
from .textures import (VolumeTextures, check_data_layout, check_memory_budget, check_on_large,
                       gradient_magnitude_bytes, needs_bricks, texture_nbytes)

__all__ = ["Renderer", "HISTOGRAM_METHODS", "RENDER_METHODS", "FILTERINGS"]

HISTOGRAM_METHODS = ("auto", "compute", "scatter", "gather")
RENDER_METHODS = ("auto", "compute", "slices")


def brick_count(tex):
    """``info["bricks"]``: how many bricks the passes ran over (1: the volume in one texture)."""
    return tex.bricks if isinstance(tex, BrickedTextures) else 1


def held_voxels(tex, volume):
    """Voxels of the texture ``tex`` holds for ``volume`` (its downsampled proxy's, if any)."""
    return int(np.prod(tex.sampled(volume).shape))


def _current(method):
    """Make this renderer's context current before a public method runs, so that several
    renderers and contexts can be used side by side. The context stays current afterwards
    (restoring a previous context is unsafe once that context has been released)."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        self._check_alive()
        self._make_current()
        # moderngl rebinds "the current framebuffer" after creating one: make sure that is
        # not a framebuffer some other renderer on this context has released
        self._default_fbo.use()
        return method(self, *args, **kwargs)
    return wrapper


#: Methods of :meth:`Renderer.visibility_histogram_2d` (value × gradient magnitude, TVCG 2011:
#: flat tables of Nv·Ng bins b·Ng + c, the shaders' TF2D blocks in common.glsl).
HISTOGRAM_2D_METHODS = ("auto", "compute", "scatter")


class Renderer(BackendBase):
    """A headless OpenGL renderer for volumes and visibility histograms.

    Parameters
    ----------
    size : (int, int), optional
        Image size ``(width, height)`` that overrides every camera's size; ``None`` uses the
        camera's.
    context : moderngl.Context, optional
        Use this context instead of creating a standalone EGL one (then :meth:`release` frees
        vdtf's GL objects but leaves the context alone).
    memory_budget : int, optional
        Bytes the volume's textures may take on the GPU. ``None`` (default): the free memory
        the driver reports (``GL_NVX_gpu_memory_info``, ``GL_ATI_meminfo``), half the
        available system memory on a software rasterizer (llvmpipe), else 4 GiB
        (:func:`vdtf.gl.context.default_memory_budget`).
    on_large : {"bricks", "error", "downsample"}
        A volume whose textures exceed the budget or the driver's 3-D texture limit (decided
        from its shape and dtype before anything is uploaded, the gradient textures of shading
        and 2D transfer functions counted), or that the driver refuses to hold:
        ``"bricks"`` (default) runs every pass brick by brick in visibility order
        (:mod:`vdtf.gl.bricked`), with the same results as in one texture to float32 rounding,
        and ``info["bricks"]`` gives how many ran; ``"error"`` raises a ``ValueError`` naming
        the size, the budget and these keywords; ``"downsample"`` uploads every ``f``-th voxel
        (the smallest ``f`` that fits) with a :class:`vdtf.gl.textures.DownsampledWarning`,
        and ``vh.info["downsampled"]`` gives the dims that were drawn. Before bricks, a
        refused pair or cell layout falls back to the ``"gather"`` layout (one value a texel).
    data_layout : {"auto", "cell", "voxel", "gather", "pair"}
        How the data texture holds the values: ``"cell"`` a cell's corners a texel, so the
        shader's trilinear interpolation takes one fetch instead of eight for uint8 data up to
        64 MiB of cells (all eight corners, eight times the memory) and two otherwise (a face's
        four, four times the memory); ``"gather"`` one value a texel of a 2-D array texture (a
        layer a z slice), two ``textureGather`` a sample at the voxels' memory; ``"pair"`` the
        same with a voxel and its z neighbour a texel, one ``textureGather`` a sample at twice
        the voxels' memory (8- and 16-bit integer data; other data take ``"gather"``);
        ``"voxel"`` one value a texel of a 3-D texture, eight fetches. ``"auto"`` (default)
        takes cells where they take at most a quarter of ``memory_budget`` and 32 MiB
        (:data:`vdtf.gl.textures.CELL_AUTO_MAX_BYTES`: while they stay in the caches they are
        the fastest), and beyond pairs where they take at most half of ``memory_budget``, else
        ``"gather"`` (a render past the caches is bound by the texture's memory traffic). All
        give bit-identical results (:func:`vdtf.gl.textures.cell_corners`,
        :func:`vdtf.gl.textures.z_pairs`, :func:`vdtf.gl.textures.texel_layout`).

    Attributes
    ----------
    stats : dict
        ``uploads`` (volume uploads), ``contexts`` (contexts used), ``contexts_lost``.
    platform : str
        Where the context lives (:func:`vdtf.gl.context.context_platform`).

    Notes
    -----
    The renderer owns its GL objects; use it as a context manager or call :meth:`release`
    (idempotent). The volume is uploaded once per :class:`~vdtf.Volume` object as a 3-D texture
    in its own dtype (uint8 stays one byte a voxel, 16-bit two; float64 is uploaded as float32)
    and kept until another volume is drawn; if you change ``volume.data`` in place, call
    :meth:`invalidate`. Transfer-function tables are small textures updated in place.

    Examples
    --------
    >>> import vdtf
    >>> vol = vdtf.datasets.box((16, 16, 16), value=1.0)
    >>> tf = vdtf.GaussianMixture([1.0], [0.1], [0.5])
    >>> cam = vdtf.Camera.orbit(30, 20, size=(32, 32))
    >>> with vdtf.Renderer() as r:                          # doctest: +SKIP
    ...     vh = r.visibility_histogram(vol, tf, cam, bins=16, slices=32)
    """

    def __init__(self, size=None, *, context=None, memory_budget=None, on_large="bricks",
                 data_layout="auto"):
        from ..camera import Camera

        # the camera validates a size as it does its own
        self.size = None if size is None else Camera.orbit(size=size).size
        if context is not None:
            import moderngl

            if not isinstance(context, moderngl.Context):
                raise TypeError(f"context must be a moderngl.Context or None, got "
                                f"{type(context).__name__}")
        self.memory_budget = check_memory_budget(memory_budget)
        self.on_large = check_on_large(on_large)
        self.data_layout = check_data_layout(data_layout)
        self._own_context = context is None
        self.ctx = create_context() if context is None else context
        self._released = False
        self.stats = {"uploads": 0, "contexts": 1, "contexts_lost": 0}
        self.platform = context_platform(self.ctx)
        self._auto = None
        self.calibration = {}
        self._textures = None  # VolumeTextures of the volume drawn last
        self.ctx.__enter__()
        self._default_fbo = self.ctx.detect_framebuffer(0)
        self._res = Resources(self.ctx, self._default_fbo)
        # the EGL handle of our context, to check later that it really is current
        self._egl_handle = current_egl_context() or None
        limits = self.ctx.info
        self.max_3d_texture_size = int(limits.get("GL_MAX_3D_TEXTURE_SIZE", 2048))
        self.max_texture_size = int(limits.get("GL_MAX_TEXTURE_SIZE", 8192))
        self.max_array_layers = int(limits.get("GL_MAX_ARRAY_TEXTURE_LAYERS", 256))
        self.renderer_string = f"{limits.get('GL_RENDERER', '?')} | {limits.get('GL_VERSION', '?')}"

    # ------------------------------------------------------------------ lifetime
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    def release(self):
        """Free every GL object (and the context if this renderer created it). Idempotent."""
        if self._released:
            return
        self._released = True
        try:
            self.ctx.__enter__()
        except Exception:  # pragma: no cover - context already gone
            pass
        # glcontext ignores a failed eglMakeCurrent: when our context cannot be made current (its
        # EGL display was torn down, e.g. by VTK) its objects died with it, and releasing them
        # now would delete those of whichever context is current that happen to share the names
        handle = getattr(self, "_egl_handle", None)
        alive = handle is None or current_egl_context() == handle
        try:
            if alive:
                self._default_fbo.use()  # never leave one of ours bound on a shared context
        except Exception:  # pragma: no cover
            pass
        if self._textures is not None and alive:
            self._textures.release()
        self._textures = None
        self._res.release(alive)
        if self._own_context:
            self.ctx.release()

    def _make_current(self):
        """Make the context current and check that it still works.

        Another EGL user in the same process can break it: VTK's off-screen render window
        (pyvista) terminates the shared EGL display. A renderer that owns its context then
        starts over on a new one (its GL objects were lost with the old: the caches and the
        volume's textures are dropped, each as one piece, and the volume goes up again from
        the host copy the textures kept); one given a context raises
        :class:`~vdtf.gl.GLUnavailableError`. vdtf's own contexts live on a display VTK does
        not take (:mod:`vdtf.gl.context`), so this is the fallback where no such display
        exists; it warns once per renderer, and ``stats["contexts_lost"]`` counts.
        """
        self.ctx.__enter__()
        if self._egl_handle is None or current_egl_context() == self._egl_handle:
            return
        if not self._own_context:
            raise GLUnavailableError(
                "the OpenGL context given to this Renderer no longer works: another EGL user in "
                "this process (e.g. a pyvista/VTK off-screen plotter) has torn down the EGL "
                "display. Create a new context, let vdtf.Renderer() own its context, or run "
                "pyvista rendering in a separate process.")
        if not self.stats["contexts_lost"]:
            warnings.warn("vdtf.Renderer: the OpenGL context was lost (another EGL user in this "
                          "process, such as a pyvista off-screen plotter, tore down the EGL "
                          "display); continuing on a new context (this renderer warns once; "
                          "renderer.stats['contexts_lost'] counts)", RuntimeWarning,
                          stacklevel=3)
        self.stats["contexts_lost"] += 1
        self._context_lost()

    def _context_lost(self):
        """Forget every GL object of the dead context (none can be released), destroy its EGL
        context, and start over on a new context with the volume's textures uploaded again."""
        self._res.forget()
        old, self._textures = self._textures, None
        dead = egl_context(self.ctx)
        if dead is not None:
            dead.release()  # its display is gone: only the EGL handle is left to free
        self.ctx = create_context()
        self.stats["contexts"] += 1
        self.platform = context_platform(self.ctx)
        self._default_fbo = self.ctx.detect_framebuffer(0)
        self._res = Resources(self.ctx, self._default_fbo)
        self._egl_handle = current_egl_context() or None
        if old is not None:
            self._textures = old.reupload(self.ctx)  # None if the volume is gone or changed
            self.stats["uploads"] += self._textures is not None

    def _check_alive(self):
        if self._released:
            raise RuntimeError("this Renderer has been released; create a new one")

    def invalidate(self):
        """Forget the uploaded volume (call after changing ``volume.data`` in place)."""
        if self._textures is not None:
            self._textures.key = None  # replaced (and released) by the next upload

    def __repr__(self):
        state = "released" if self._released else self.renderer_string
        return f"Renderer({state})"

    #: The precision of the GPU's arithmetic and images (finite-difference steps can be sized
    #: by it; :attr:`vdtf.ReferenceRenderer.dtype` is float64).
    dtype = np.dtype(np.float32)

    @property
    def description(self):
        """``"gpu: <GL renderer string>"``, as :func:`vdtf.backend.open_renderer` reports it."""
        return f"gpu: {self.renderer_string}"

    @property
    def capabilities(self):
        """What this backend can do (:class:`vdtf.backend.Capabilities`)."""
        return Capabilities(name="gpu", histogram_methods=HISTOGRAM_METHODS,
                            render_methods=RENDER_METHODS, integrations=INTEGRATIONS,
                            integrations_2d=("sampled",), region=True, gradient=True,
                            auto_slices=True, precision="float32",
                            max_bins=self.max_texture_size, shading=True,
                            filtering=FILTERINGS, piece_methods=("auto", "compute"),
                            image_gradient=True)

    @property
    def resources(self):
        """The caches of compiled programs, tables, buffers and targets
        (:class:`vdtf.gl.resources.Resources`; at most
        :data:`vdtf.gl.resources.MAX_CACHED` of each kind are kept)."""
        return self._res

    @property
    def textures(self):
        """The :class:`~vdtf.gl.textures.VolumeTextures` of the volume drawn last, or
        ``None``."""
        return self._textures

    # ------------------------------------------------------------------ common setup
    def _budget(self):
        """The memory budget in bytes (``None``: none) and where it comes from."""
        budget, source = self.memory_budget, "Renderer(memory_budget=...)"
        if getattr(self, "_calibrating", False):  # auto_method's own small scene
            return None, None
        if budget is None:
            budget, source = default_memory_budget(self.ctx)
        return budget, source

    def _upload_volume(self, volume, extra=0):
        """The textures of ``volume``, uploaded unless they are already held: a
        :class:`~vdtf.gl.textures.VolumeTextures` where the data texture and ``extra`` bytes a
        voxel (the gradient copies the call makes) fit the budget, else (``on_large="bricks"``)
        a :class:`~vdtf.gl.bricked.BrickedTextures`."""
        held = self._textures
        budget, source = self._budget()
        if held is not None and held.holds(volume):
            if isinstance(held, BrickedTextures):
                if extra <= held.extra:
                    return held
            elif budget is None or extra == 0 or self.on_large != "bricks" \
                    or held.nbytes + extra * held_voxels(held, volume) <= budget:
                return held
        if held is not None:
            held.release()
            self._textures = None
        bricks = None
        max_bytes = max_texture_bytes(self.ctx)
        if self.on_large == "bricks":
            bricks = needs_bricks(volume, float("inf") if budget is None else budget, extra,
                                  self.max_3d_texture_size, max_bytes)
        if bricks is None:
            try:
                self._textures = VolumeTextures(
                    self.ctx, volume, self.max_3d_texture_size, budget=budget,
                    on_large="error" if self.on_large == "bricks" else self.on_large,
                    budget_source=source, layout=self.data_layout,
                    max_layers=self.max_array_layers, max_bytes=max_bytes)
            except MemoryError as exc:  # the driver refused even the one-value layout
                if self.on_large != "bricks":
                    raise
                bricks = f"the driver refused the texture ({exc})"
                budget = min(budget or volume.nbytes, volume.nbytes) // 2
        if bricks is not None:
            self._textures = BrickedTextures(
                self.ctx, volume, budget=budget if budget is not None else 2 * volume.nbytes,
                budget_source=source, layout=self.data_layout,
                max_size=self.max_3d_texture_size, max_layers=self.max_array_layers,
                extra=extra, reason=bricks, max_bytes=max_bytes)
        self.stats["uploads"] += 1
        return self._textures

    def _compute(self, tex, prep, defines, **kw):
        """One compute pass (:func:`~vdtf.gl.compute_pass.run_compute`), brick by brick where
        the volume went up in bricks."""
        if isinstance(tex, BrickedTextures):
            return run_bricks(self._res, tex, prep, defines, **kw)
        return run_compute(self._res, tex, prep, defines, **kw)

    def memory_report(self):
        """What this renderer holds on the GPU, one row per texture or buffer.

        Returns
        -------
        list of dict
            ``{"what": str, "bytes": int}``: the volume's textures (each resident brick's when
            it went up in bricks), then the pass buffers and tables.
        """
        rows = []
        tex = self._textures
        if isinstance(tex, BrickedTextures):
            rows += tex.memory_report()
        elif tex is not None:
            for name in ("data", "gradient", "filtered", "gradmag"):
                obj = getattr(tex, name, None)
                if obj is not None:
                    rows.append({"what": f"volume {name}", "bytes": texture_nbytes(obj)})
        rows += self._res.memory_report()
        return rows

    def _bricked_method(self, tex, method, requested, name):
        """The pass a bricked volume runs for ``method``: the compute pass. ``"auto"`` takes
        it; the slice passes (the paper's scatter and gather, the slice renderer) need the
        volume in one texture and refuse with a clear error."""
        if not isinstance(tex, BrickedTextures) or method == "compute":
            return method
        if requested == "auto":
            return "compute"
        raise ValueError(f"{name}={requested!r} needs the volume in one texture, and this one "
                         f"goes up in {tex.bricks} bricks ({tex.reason}); use {name}='compute' "
                         f"or 'auto', or raise Renderer(memory_budget=<bytes>)")

    def _prepare(self, volume, tf, camera, s, region=True, extra=0):
        """Validate a call of fixed plan ``s`` (:func:`vdtf.sampling.prepare`), upload the
        volume; the preparation, the volume's textures and the sampling defines of
        ``common.glsl``. ``region=False``: an image pass (every pixel). ``extra``: bytes a
        voxel of the gradient copies the call needs beside the data texture."""
        self._check_alive()
        if not isinstance(volume, Volume):
            raise TypeError(f"volume must be a vdtf.Volume, got {type(volume).__name__}")
        bins = check_bins(s.bins_for(tf))
        if bins > self.max_texture_size:
            # the opacity, colour and histogram tables are textures one bin per texel wide
            raise ValueError(f"bins must be at most {self.max_texture_size} on this driver (its "
                             f"texture width limit), got {bins}")
        s = s.replace(bins=bins, region=s.region if region else None)
        prep = prepare(volume, tf, camera, sampling=s)
        tex = self._upload_volume(volume, extra)
        if tex.proxy is not None:  # a downsampled upload: the passes sample its grid
            # same camera and opacity unit as the volume's own
            prep = prepare(tex.proxy, tf, prep.plan.camera,
                           sampling=s.replace(opacity_unit=prep.plan.unit))
        masked = prep.region is not None and prep.region.mask is not None
        defines = dict(DATA_KIND=tex.kind, INTERP_LINEAR=int(s.interpolation == "linear"),
                       HAS_NONFINITE=int(bool(volume.has_nonfinite) and tex.kind == 0),
                       SHADING=0, HW_FILTER=0, FILTER_PAIRS=0, REGION_MASK=int(masked),
                       CELL_LAYOUT=tex.cell_layout, PAIR_BITS=tex.pair_bits)
        return prep, tex, defines

    def _skip_flags(self, prep, tex, skip_threshold):
        """The brick flags of empty-space skipping for this call (``None`` for threshold 0),
        from the brick grid made once per upload (:mod:`vdtf.gl.bricks`)."""
        threshold = check_skip_threshold(skip_threshold)
        if threshold == 0.0:
            return None
        if isinstance(tex, BrickedTextures) and getattr(prep.volume, "is_lazy", False):
            return None  # the min/max grid would read the whole volume at once
        cache = getattr(self, "_brick_cache", None)
        if cache is None or cache[0] is not tex or cache[1] != tex.key:
            cache = (tex, tex.key, brick_grid(prep.volume))
            self._brick_cache = cache
        # a quadratic piece may overshoot its brick's range (bricks.py)
        widen = QUADRATIC_WIDEN if prep.integration == "quadratic" else 0.0
        flags = visible_bricks(cache[2], prep.volume, prep.opacity, threshold, widen=widen)
        # nothing to skip: the pass without skipping is the same and saves the flag fetches
        return None if flags.all() else flags

    # ------------------------------------------------------------------ public API
    def auto_method(self):
        """The histogram method ``"auto"`` runs: the fastest of the exact methods here.

        Measured once per renderer on a small synthetic scene (``self.calibration`` keeps the
        timings). All three methods meet the accuracy target; the gather method is never faster
        than scatter (it reads every tile once per bin), so the race is compute against scatter.
        On Mesa llvmpipe point setup is slow (~7 Mpoints/s) and compute wins by ~10x.
        """
        if self._auto is None:
            from ..camera import Camera
            from ..transfer import GaussianMixture

            rng = np.random.default_rng(0)
            vol = Volume(rng.random((24, 24, 24)).astype(np.float32))
            tf = GaussianMixture([0.5], [0.2], [0.3])
            cam = Camera.orbit(30, 20, size=(64, 64))
            timings = {}
            self._calibrating = True  # the memory budget is for the user's volumes
            try:
                for m in ("compute", "scatter"):
                    best = float("inf")
                    for _ in range(3):
                        t = time.perf_counter()
                        self.visibility_histogram(vol, tf, cam, bins=64, slices=48,
                                                  histogram_method=m)
                        best = min(best, time.perf_counter() - t)
                    timings[m] = best
            finally:
                self._calibrating = False
            self.calibration = timings
            self._auto = min(timings, key=timings.get)
            self.invalidate()
        return self._auto

    # ------------------------------------------------------------------ the backend's hooks
    # The public methods (visibility_histogram, visibility_gradient, render, transmittance and
    # their _2d spellings) are vdtf.backend.BackendBase's: they merge the keywords into one
    # Sampling, resolve slices="auto" and call these with a fixed plan ``s`` and the camera at
    # its final size.

    @_current
    def _histogram(self, volume, tf, camera, s):
        """The VH of one fixed plan (paper eq. 4); 2D for pair bins or a 2D transfer function.

        The histogram passes (``s.histogram_method``): ``"scatter"``, the paper's method, one
        point per sample into a ``bins × rows`` float target with additive blending (rows split
        by slice and pixel block, summed in float64); ``"gather"``, per-tile local histograms
        reduced hierarchically; ``"compute"``, one compute pass per pixel over all slices,
        accumulating per workgroup in shared memory as 96-bit fixed point (exact to 2⁻⁴⁸ pixel
        per sample and deterministic); ``"auto"``, the fastest here (:meth:`auto_method`).
        ``"preintegrated"`` and ``"quadratic"`` run on the compute pass only. A region is left
        out of the work outside it: the compute pass is dispatched over the region's box only,
        the slice polygons are clipped to it, and the shaders skip pixels outside the mask.
        Empty-space skipping (``s.skip_threshold``) runs on the compute pass only.
        """
        if s.is_2d(tf):
            return self._histogram_2d(volume, tf, camera, s)
        method = check_choice(s.histogram_method, "histogram_method", HISTOGRAM_METHODS)
        if method == "auto":
            method = "compute" if is_preintegrated(s.integration) else self.auto_method()
        prep, tex, defines = self._prepare(volume, tf, camera, s)
        method = self._bricked_method(tex, method, s.histogram_method, "histogram_method")
        skip = self._skip_flags(prep, tex, s.skip_threshold)
        if method != "compute":
            skip = None  # the slice passes never skip
        t0 = time.perf_counter()
        if method == "compute":
            vh = self._compute(tex, prep, defines, histogram=True, skip=skip)["vh"]
        elif method == "scatter":
            vh = scatter_histogram(self._res, tex, prep, defines, self.max_texture_size)
        else:
            vh = gather_histogram(self._res, tex, prep, defines, self.max_texture_size)
        info = info_record(prep, method=method, renderer=self.description,
                           seconds=time.perf_counter() - t0,
                           skipped=0.0 if skip is None else skipped_fraction(skip),
                           downsampled=tex.downsampled)
        info["bricks"] = brick_count(tex)
        return VisibilityHistogram(vh, volume.value_range, method=method, tf=tf, volume=volume,
                                   info=info)

    @_current
    def _render(self, volume, tf, camera, s, *, colormap, background, shading, filtering,
                method):
        """The image of one fixed plan. ``method="slices"`` draws one polygon per
        view-aligned slice with the accumulation ping-ponged between two textures;
        ``"compute"`` walks the same planes per pixel in one pass; ``"auto"`` picks the faster
        here (``"compute"``). ``shading=True`` scales each sample's colour by the headlight
        factor of :func:`vdtf.reference.shading_factor`; only then is a gradient texture made
        (once per volume). A ray stops once its transmittance is at most
        ``s.min_transmittance``. ``filtering="texture"`` lets the texture unit interpolate in
        x and y from a copy of the data in z pairs, and the shader between the pairs in z
        (uint8, uint16, int16 and finite float32 data; otherwise the shader interpolates; a
        3-D copy and its trilinear filter where the pairs do not fit the budget,
        :meth:`VolumeTextures.filtered_texture
        <vdtf.gl.textures.VolumeTextures.filtered_texture>`): meant for GPUs, whose texture
        units filter in hardware (on llvmpipe it costs what the exact path does), but the
        filter's weights may have only 8 fractional bits, so the image can differ from the
        reference's in samples near bin edges. ``"shader"`` interpolates exactly as the
        reference and as every histogram pass does."""
        filtering = check_filtering(filtering)
        stop = check_min_transmittance(s.min_transmittance)
        if s.is_2d(tf):
            check_choice(method, "method (of a 2D render)", ("auto", "compute"))
        else:
            check_choice(method, "method", RENDER_METHODS)
        prep, tex, defines, colours = self._prepare_image(volume, tf, camera, s, colormap,
                                                          shading)
        if prep.bins_2d is None:
            method = self._bricked_method(tex, "compute" if method == "auto" else method,
                                          method, "method")
        w, h = prep.size
        if filtering == "texture" and s.interpolation == "linear" and prep.bins_2d is None:
            if tex.filtered_texture(volume) is not None:
                defines["HW_FILTER"] = 1
                defines["FILTER_PAIRS"] = int(tex.filter_pairs)
        skip = self._skip_flags(prep, tex, s.skip_threshold) if prep.bins_2d is None else None
        if method in ("auto", "compute"):
            img = self._compute(tex, prep, defines, color=colours, min_transmittance=stop,
                                skip=skip)["image"]
        else:
            _, acc = composite_slices(self._res, tex, prep, defines, color=colours,
                                      min_transmittance=stop)
            img = read_image(acc, w, h)
        img = np.array(img, dtype=np.float32)
        if background is not None:
            bg = check_background(background).astype(np.float32)
            img[..., :3] += (1.0 - img[..., 3:4]) * bg
        return img

    def _prepare_image(self, volume, tf, camera, s, colormap, shading):
        """:meth:`_prepare` (or :meth:`_prepare_2d`) of an image pass: every pixel, the
        shading gradient counted in the budget and made where ``shading`` asks for it, and the
        colour table over the flat bins (2D: each value bin's colour for all its gradient
        bins); ``(prep, textures, defines, colours)``."""
        from ..transfer import colormap_table

        shading = check_flag(shading, "shading")
        if s.is_2d(tf):
            prep, tex, defines = self._prepare_2d(volume, tf, camera, s, region=False,
                                                  extra=12 * shading)
            nv, ng = prep.bins_2d
            colours = np.repeat(colormap_table(colormap, nv)[:, None, :], ng,
                                axis=1).reshape(nv * ng, 3)
        else:
            prep, tex, defines = self._prepare(volume, tf, camera, s, region=False,
                                               extra=12 * shading)
            colours = colormap_table(colormap, prep.bins)
        if shading:
            defines["SHADING"] = 1
            tex.gradient_texture(volume)
        return prep, tex, defines, colours

    @_current
    def _transmittance(self, volume, tf, camera, s):
        """Only sample, classify and composite: the final transmittance per pixel ``(H, W)``,
        the lower bound for any histogram pass over the same samples (the benchmarks')."""
        if s.is_2d(tf):
            prep, tex, defines = self._prepare_2d(volume, tf, camera, s, region=False)
        else:
            prep, tex, defines = self._prepare(volume, tf, camera, s, region=False)
        skip = self._skip_flags(prep, tex, s.skip_threshold) if prep.bins_2d is None else None
        return self._compute(tex, prep, defines, bare=True, skip=skip)["transmittance"]

    @_current
    def _gradient(self, volume, tf, camera, importance, s, normalized):
        """``V = Σ I·VH`` (normalized or raw) and ``∂V/∂A`` in two GPU passes (docs/design.md
        §4). The forward pass computes the VH and, per pixel, the summed optical depth and the
        last sample; the adjoint pass walks the rays again, back to front, with
        ``∂L/∂τ_k = T_{k+1}·(w_k − R_{k+1})`` (``R`` the weighted visibility behind sample
        ``k`` as if it started at ``T = 1``, so nothing cancels where ``T`` is tiny), and adds
        ``∂L/∂τ_k · r_k/(1 − A[b_k])`` into per-workgroup float32 histograms (float atomics:
        the order of additions inside a workgroup is not fixed, so the gradient is reproducible
        to float32 rounding, not bit for bit), summed in float64. The weights ``w`` are
        :func:`vdtf.adjoint.adjoint_weights`'s, as on the reference. With ``"preintegrated"``
        or ``"quadratic"`` both passes walk the pieces, the adjoint back from the end of the
        forward walk's last segment. Nothing is skipped here: a bin of tiny opacity can have a
        large derivative ``∂V/∂A[b]``, which skipping its samples would drop."""
        from ..histogram2d import VisibilityHistogram2D

        two_d = s.is_2d(tf)
        if two_d:
            prep, tex, defines = self._prepare_2d(volume, tf, camera, s)
            imp = table(importance, prep.bins_2d, "importance").ravel()
        else:
            prep, tex, defines = self._prepare(volume, tf, camera, s)
            imp = bin_table(importance, prep.bins, "importance")
        normalized = check_flag(normalized, "normalized")
        shape = prep.bins_2d or (prep.bins,)
        t0 = time.perf_counter()
        vh = self._compute(tex, prep, defines, histogram=True, weights=imp)["vh"]
        info = info_record(prep, method="compute", renderer=self.description,
                           seconds=time.perf_counter() - t0, downsampled=tex.downsampled)
        info["bricks"] = brick_count(tex)
        if two_d:
            info["bins"] = prep.bins_2d
            hist = VisibilityHistogram2D(vh.reshape(shape), volume.value_range,
                                         volume.gradient_range, method="compute", tf=tf,
                                         volume=volume, info=info)
        else:
            hist = VisibilityHistogram(vh, volume.value_range, method="compute", tf=tf,
                                       volume=volume, info=info)
        aw = adjoint_weights(imp, vh, normalized)
        if normalized and not aw.visible:  # nothing (measurably) visible
            return VisibilityGradient(hist, 0.0, np.zeros(shape), True, {"visible": False})
        adj = {"w": aw.weights, "dtau": dtau_dopacity(prep.opacity)}
        grad = self._compute(tex, prep, defines, adjoint=adj)["grad"]
        return VisibilityGradient(hist, aw.value, grad.reshape(shape), normalized,
                                  {"visible": aw.visible, "importance_mean": aw.value})

    @_current
    def _render_gradient(self, volume, tf, camera, cotangent, s, *, colormap, background,
                         shading):
        """The image of the compute pass and the adjoint of ``⟨cotangent, image⟩``: a forward
        pass that writes the image and the per-pixel sums, then a reverse sweep with each
        sample's weight ``g_a + G_rgb·s_k·C[b_k]`` (``raycast.comp``'s ``IMAGE_ADJOINT``),
        scattering ``∂L/∂τ_k·r_k/(1 − A[b_k])`` and ``c_k·s_k·G_rgb`` into per-workgroup float32
        histograms of the opacity and the colour table, summed in float64 (docs/design.md §4,
        "The image's adjoint")."""
        from ..adjoint import image_cotangent

        stop = check_min_transmittance(s.min_transmittance)
        bg = None if background is None else check_background(background)
        prep, tex, defines, colours = self._prepare_image(volume, tf, camera, s, colormap,
                                                          shading)
        two_d = prep.bins_2d is not None
        w, h = prep.size
        bins = prep.bins
        t0 = time.perf_counter()
        fwd = self._compute(tex, prep, defines, color=colours, weights=np.zeros(bins),
                            min_transmittance=stop)
        img = np.array(fwd["image"], dtype=np.float64)
        if bg is not None:
            img[..., :3] += (1.0 - img[..., 3:4]) * bg
        if callable(cotangent):  # a loss's gradient at the image just made
            cotangent = cotangent(img.copy())
        g_rgb, g_a = image_cotangent(cotangent, (w, h), bg)
        cot = np.concatenate([g_rgb, g_a[:, None]], axis=1).reshape(h, w, 4)[::-1]
        adj = {"w": np.zeros(bins), "dtau": dtau_dopacity(prep.opacity),
               "cotangent": cot.reshape(-1, 4)}
        back = self._compute(tex, prep, defines, color=colours, adjoint=adj,
                             min_transmittance=stop)
        g = np.asarray(cotangent, dtype=np.float64)
        value = float((g * img[..., :g.shape[2]]).sum())
        info = info_record(prep, method="compute", renderer=self.description,
                           seconds=time.perf_counter() - t0, downsampled=tex.downsampled)
        info["bricks"] = brick_count(tex)
        g_op, g_col = back["grad"], back["gcol"]
        if two_d:
            nv, ng = info["bins"] = prep.bins_2d
            return (img.astype(np.float32), value, g_op.reshape(nv, ng),
                    g_col.reshape(nv, ng, 3).sum(axis=1), info)
        return img.astype(np.float32), value, g_op, g_col, info

    def _prepare_2d(self, volume, tf, camera, s, region=True, extra=0):
        """:meth:`_prepare` over the flat 2D bins ``b·Ng + c`` (TVCG 2011), with the
        gradient-magnitude texture and the shaders' TF2D blocks."""
        from dataclasses import replace

        from ..validation import check_bins_2d

        self._check_alive()
        if not isinstance(volume, Volume):
            raise TypeError(f"volume must be a vdtf.Volume, got {type(volume).__name__}")
        nv, ng = check_bins_2d(s.bins_for(tf))
        if s.integration != "sampled":
            raise ValueError(f"integration={s.integration!r} is not available for 2D bins "
                             f"({nv}, {ng}) on this backend (it has "
                             f"{self.capabilities.integrations_2d}); use 'sampled'")
        if nv * ng > self.max_texture_size:
            raise ValueError(f"bins = ({nv}, {ng}) needs a table of Nv·Ng = {nv * ng} texels, "
                             f"more than this driver's texture width limit "
                             f"{self.max_texture_size}")
        flat = table(tf, (nv, ng), "tf", unit_interval=True).ravel()
        prep, tex, defines = self._prepare(volume, flat, camera, s.replace(bins=nv * ng),
                                           region=region,
                                           extra=extra + gradient_magnitude_bytes(volume))
        if prep.volume is not volume:  # a downsampled upload: its gradient, on the volume's axis
            prep.volume.gradient_range = volume.gradient_range
        tex.gradient_magnitude_texture(prep.volume)
        defines["TF2D"] = 1
        defines["TF2D_PACKED"] = int(tex.gradmag_packed)
        return replace(prep, bins_2d=(nv, ng)), tex, defines

    def _histogram_2d(self, volume, tf, camera, s):
        """The 2D visibility histogram: ``"compute"`` (one compute pass per pixel, 96-bit
        fixed point as the 1D histogram) or ``"scatter"`` (the paper's scatter of one point
        per sample into an ``Nv × Ng`` float target, stacked copies summed in float64);
        ``"auto"``: the method :meth:`auto_method` picks for 1D histograms."""
        from ..histogram2d import VisibilityHistogram2D

        method = check_choice(s.histogram_method, "histogram_method (of a 2D histogram)",
                              HISTOGRAM_2D_METHODS)
        if method == "auto":
            method = "scatter" if self.auto_method() == "scatter" else "compute"
        prep, tex, defines = self._prepare_2d(volume, tf, camera, s)
        method = self._bricked_method(tex, method, s.histogram_method, "histogram_method")
        t0 = time.perf_counter()
        if method == "compute":
            vh = self._compute(tex, prep, defines, histogram=True)["vh"].reshape(prep.bins_2d)
        else:
            from .scatter2d import scatter_histogram_2d

            vh = scatter_histogram_2d(self._res, tex, prep, defines, self.max_texture_size)
        info = info_record(prep, method=method, renderer=self.description,
                           seconds=time.perf_counter() - t0)
        info["bins"] = prep.bins_2d
        info["bricks"] = brick_count(tex)
        return VisibilityHistogram2D(vh, volume.value_range, volume.gradient_range, method=method,
                                     tf=tf, volume=volume, info=info)
