"""Transfer functions fitted to pictures: :func:`fit_images`.

Given pictures of a volume from known cameras (made by vdtf, by pyvista or read from files),
find the transfer function — and, with ``colormap="free"``, its colour table — whose renders
reproduce them. It is DiffDVR's reconstruction (Weiss & Westermann 2021) with vdtf's pieces:
the loss is the image term of the energy (:class:`vdtf.energy.ImageTerm`), its gradient the
image's adjoint (:meth:`vdtf.backend.BackendBase.render_gradient`: one forward and one
reverse sweep, no finite differences), and the optimizer :func:`vdtf.optimize`'s
(``method="cg"`` by default, the paper's nonlinear conjugate gradients), so the result is an
:class:`~vdtf.optimization.OptimizeResult` with its history, passes and backend as elsewhere.
With ``colormap="free"`` rounds alternate: the parameters by the optimizer with the colours
held, then the colour table by projected gradient steps onto ``[0, 1]`` with the opacity held.
"""

from __future__ import annotations

import numpy as np

from .validation import check_choice, check_int, check_real, describe

__all__ = ["fit_images", "load_picture", "COLORMAP_MODES"]

#: ``colormap=`` of :func:`fit_images`.
COLORMAP_MODES = ("fixed", "free")


def load_picture(picture):
    """A picture as a float64 ``(H, W, 3|4)`` array in ``[0, 1]``: an array (uint8 counts
    as ``/255``), or an image file (PNG, JPEG, ... read by matplotlib)."""
    import os

    if isinstance(picture, (str, os.PathLike)):
        import matplotlib.image

        try:
            picture = matplotlib.image.imread(os.fspath(picture))
        except (OSError, ValueError, SyntaxError) as exc:
            raise ValueError(f"cannot read the picture {os.fspath(picture)!r}: {exc}") from exc
    arr = np.asarray(picture)
    if arr.dtype.kind not in "uif":
        raise TypeError(f"a picture must be an array of numbers or an image file, got "
                        f"{describe(picture)}")
    if arr.dtype == np.uint8:
        arr = arr / 255.0
    elif arr.dtype.kind in "ui":
        arr = arr / float(np.iinfo(arr.dtype).max)
    return np.asarray(arr, dtype=np.float64)


def _wide_bounds(tf, bins):
    """Bounds that let a mixture's bells go anywhere on the value axis (a fit starts far from
    the answer): means in [0, 1], widths from half a bin to 1, peaks in [0, MAX_PEAK]; other
    transfer functions keep the energy's default."""
    from .energy import MAX_PEAK, start_bounds
    from .transfer import GaussianMixture

    if not isinstance(tf, GaussianMixture):
        return start_bounds(tf)
    k = tf.n_components
    lo = np.tile([0.0, 0.5 / bins, 0.0], k)
    hi = np.tile([1.0, 1.0, MAX_PEAK], k)
    return lo, hi


def fit_images(volume, tf0, cameras, images, *, loss="l2", fit="all", colormap="fixed",
               smoothness=0.0, method="cg", renderer="auto", sampling=None, background=None,
               shading=False, bounds=None, options=None, rounds=4, color_steps=5,
               callback=None, **sampling_options):
    """The transfer function (and optionally its colour table) whose renders reproduce
    ``images``.

    Parameters
    ----------
    volume : Volume
    tf0 : TransferFunction
        The start; its parameters ``θ`` are fitted (``fit`` names the free ones).
    cameras : Camera or sequence of Camera
        The views the pictures were taken from (DiffDVR: 8 on a Fibonacci sphere,
        :meth:`vdtf.Camera.sphere`).
    images : array_like, path, or a sequence of them (one per camera)
        The pictures: ``(H, W, 3)`` RGB or ``(H, W, 4)`` premultiplied RGBA arrays in
        ``[0, 1]`` (uint8 counts as ``/255``) or image files, each of its camera's size.
    loss : {"l2", "l1"} or callable
        The image loss (:class:`vdtf.energy.ImageTerm`); a callable ``loss(image, picture)``
        returns ``(value, ∂value/∂image)``.
    fit : str or array_like of bool
        As :func:`vdtf.optimize`.
    colormap : {"fixed", "free"} or str or array_like
        ``"fixed"``: the colours of ``tf0`` (its colour map, else the default of
        :func:`vdtf.sampling.resolve_colormap`) are held; a name or an ``(M, 3)`` array holds
        those; ``"free"``: the colour table (one entry a bin, starting from those colours) is
        fitted too, in rounds with the parameters.
    smoothness : float
        ``λ`` of the opacity table's smoothness prior ``λ·Σ (A[b+1] − A[b])²``.
    method : str
        The optimizer of :func:`vdtf.optimize` (``"cg"``, ``"sd"``, ``"L-BFGS-B"``, ...).
    renderer, sampling, **sampling_options
        As :func:`vdtf.optimize`; under ``slices="auto"`` the plan is chosen once, for
        ``tf0``.
    background : sequence of 3 float, optional
        The colour the pictures were composited over (``None``: premultiplied over black, or
        RGBA pictures with their alpha).
    shading : bool
        Whether the pictures are shaded (headlight).
    bounds : optional
        Hard bounds of ``θ``; default: a mixture's bells anywhere on the value axis (means in
        ``[0, 1]``, widths from half a bin to 1, peaks up to ``MAX_PEAK``).
    options : dict, optional
        The optimizer's options (``maxiter`` 100 by default here; per round with
        ``colormap="free"``).
    rounds, color_steps : int
        ``colormap="free"``: alternations, and projected gradient steps on the colours in
        each.
    callback : callable, optional
        As :func:`vdtf.optimize`.

    Returns
    -------
    OptimizeResult
        As :func:`vdtf.optimize` (``fun`` the image loss, ``terms["I"]``, ``history``,
        ``passes``, ``backend``; no visibility histogram is computed, so ``histogram`` and
        ``shares`` are ``None``), plus ``colormap`` (the colour table used, ``(N, 3)`` with
        ``"free"``), ``images`` (the final renders) and ``image_loss`` (the loss per view).

    Raises
    ------
    TypeError, ValueError
        For pictures of the wrong size or channel count, non-finite values, a loss that does
        not return a scalar and a gradient of the image's shape, and as :func:`vdtf.optimize`.

    Examples
    --------
    >>> import numpy as np, vdtf
    >>> vol = vdtf.datasets.shells(16, smooth=1.5)
    >>> cams = vdtf.Camera.sphere(2, size=(16, 16))
    >>> true = vdtf.GaussianMixture([0.3, 0.7], [0.08, 0.1], [0.6, 0.8], colormap="viridis")
    >>> pics = [vdtf.ReferenceRenderer().render(vol, true, c, bins=32, slices=24) for c in cams]
    >>> start = vdtf.GaussianMixture([0.35, 0.65], [0.1, 0.1], [0.3, 0.5], colormap="viridis")
    >>> res = vdtf.fit_images(vol, start, cams, pics, renderer="reference", bins=32,
    ...                       slices=24, options={"maxiter": 10})
    >>> bool(res.fun < 0.5 * res.history[0]["energy"])
    True
    """
    from .energy import ImageTerm
    from .optimization import optimize
    from .sampling import Sampling, resolve_colormap
    from .transfer import colormap_table
    from .validation import check_cameras

    cams, _, _ = check_cameras(cameras, None)
    if isinstance(images, (list, tuple)):
        pics = [load_picture(p) for p in images]
    else:
        arr = load_picture(images)
        pics = list(arr) if arr.ndim == 4 else [arr]
    smoothness = check_real(smoothness, "smoothness", ge=0.0)
    rounds = check_int(rounds, "rounds", minimum=1)
    color_steps = check_int(color_steps, "color_steps", minimum=0)
    s = Sampling.merge(sampling, **sampling_options)
    bins = s.bins_for(tf0)
    nv = bins[0] if isinstance(bins, tuple) else int(bins)
    free_colors = isinstance(colormap, str) and colormap == "free"
    if isinstance(colormap, str) and colormap in COLORMAP_MODES:
        cmap = resolve_colormap(None, tf0, bins=nv)
    else:
        cmap = colormap
    if free_colors:
        cmap = colormap_table(cmap, nv)
    opts = {"maxiter": 100}
    opts.update(options or {})
    if bounds is None:
        bounds = _wide_bounds(tf0, nv)

    def term(cm):
        return ImageTerm(pics, loss=loss, colormap=cm, background=background, shading=shading,
                         smoothness=smoothness)

    def run(tf, cm, maxiter):
        return optimize(volume, tf, cameras, renderer=renderer, sampling=s,
                        weights=(0.0, 0.0, 0.0), context=None, fit=fit, method=method,
                        bounds=bounds, image_target=term(cm), callback=callback,
                        options=dict(opts, maxiter=maxiter))

    if not free_colors:
        res = run(tf0, cmap, opts["maxiter"])
        return _finish(res, cmap, pics, loss)
    check_choice(colormap, "colormap", COLORMAP_MODES)
    per_round = max(1, int(opts["maxiter"]) // rounds)
    history, tf, res = [], tf0, None
    nit = nfev = passes = 0
    for _ in range(rounds):
        res = run(tf, cmap, per_round)
        tf = res.tf
        history += res.history if not history else res.history[1:]
        nit, nfev, passes = nit + res.nit, nfev + res.nfev, passes + res.passes
        cmap, extra = _color_steps(volume, tf, cams, pics, cmap, term, renderer, res.sampling,
                                   color_steps)
        passes += extra
    res = run(tf, cmap, per_round)   # the parameters once more, at the final colours
    history += res.history[1:]
    res.history = history
    res.nit, res.nfev, res.passes = nit, nfev + res.nfev, passes + res.passes
    return _finish(res, cmap, pics, loss)


def _color_steps(volume, tf, cams, pics, cmap, term, renderer, plan, steps):
    """Projected gradient steps on the colour table (entries in [0, 1]) with ``tf`` held, each
    with a backtracking (Armijo) line search; ``(table, passes)``."""
    from .backend import as_backend

    backend, owned = as_backend(renderer, required=("render_gradient",))
    passes = 0
    try:
        it = term(cmap).bind(cams, getattr(backend, "size", None))

        def loss_grad(table):
            nonlocal passes
            total, grad = 0.0, np.zeros_like(table)
            w = 1.0 / len(cams)
            for v, cam in enumerate(cams):
                seen = {}

                def cot(img, v=v, seen=seen):
                    seen["l"], g = it.loss_and_grad(img, v)
                    return g

                rg = backend.render_gradient(volume, tf, cam, cot, sampling=plan,
                                             colormap=table, background=it.background,
                                             shading=it.shading)
                passes += 1
                total += w * seen["l"]
                grad += w * rg.colormap
            return total, grad

        f, g = loss_grad(cmap)
        step = 1.0 / max(float(np.abs(g).max()), 1e-12) * 0.05
        for _ in range(steps):
            for _ in range(8):
                trial = np.clip(cmap - step * g, 0.0, 1.0)
                ft, gt = loss_grad(trial)
                if ft <= f - 1e-4 * float(np.sum(g * (cmap - trial))):
                    cmap, f, g = trial, ft, gt
                    step *= 2.0
                    break
                step *= 0.5
            else:
                break
    finally:
        if owned:
            backend.release()
    return cmap, passes


def _finish(res, cmap, pics, loss):
    res.colormap = cmap
    images = res.energy.info.get("images", [])
    res.images = images
    if not callable(loss):
        res.image_loss = [float(np.mean(np.abs(np.asarray(i)[..., :p.shape[2]] - p) ** (
            2 if loss == "l2" else 1))) for i, p in zip(images, pics)]
    else:
        res.image_loss = None
    return res
