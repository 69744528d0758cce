"""The entry point :func:`optimize` and its options."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.optimize

from ..energy import Objective, check_gradient, check_tf
from ..validation import check_flag, check_instance, check_int, check_real
from ._descent import descent
from ._linesearch import C1
from ._problem import Problem, Run, nothing_visible
from ._result import OptimizeResult
from ._scipy import SCIPY_METHODS, minimize

__all__ = ["optimize", "DEFAULT_OPTIONS", "check_options", "progress", "FTOL_FLOAT64",
           "FTOL_FLOAT32"]

#: Options of ``"sd"`` and ``"cg"`` and their defaults (see :func:`optimize`).
DEFAULT_OPTIONS = {
    "maxiter": 50,
    "gtol": 1e-6,
    "ftol": None,
    "disp": False,
    "step": 0.05,
    "restart": 0.2,
    "maxls": 12,
    "scaling": True,
    "log_amplitudes": True,
    "c2": None,
    "fd_step": None,
    "active_set": True,
}

#: ``ftol`` by the backend's precision (``options["ftol"] = None``, the default): a decrease
#: below the rounding of the energy (float32 renderers: ~1e-7 relative) is no progress.
FTOL_FLOAT64 = 1e-9
FTOL_FLOAT32 = 1e-7

#: Options that only ``"sd"`` and ``"cg"`` understand.
OWN_ONLY = ("step", "restart", "maxls", "scaling", "log_amplitudes", "c2", "active_set")


def check_options(options, own):
    """Merge ``options`` into the defaults; warn about unknown keys (for our methods)."""
    if options is None:
        options = {}
    check_instance(options, "options", dict)
    opts = dict(DEFAULT_OPTIONS)
    unknown = [k for k in options if k not in DEFAULT_OPTIONS]
    if own and unknown:
        warnings.warn(f"Unknown solver options: {', '.join(map(str, unknown))} (known: "
                      f"{', '.join(DEFAULT_OPTIONS)})", scipy.optimize.OptimizeWarning,
                      stacklevel=3)
    opts.update({k: v for k, v in options.items() if k in DEFAULT_OPTIONS})
    opts["maxiter"] = check_int(opts["maxiter"], "options['maxiter']", minimum=0)
    opts["gtol"] = check_real(opts["gtol"], "options['gtol']", ge=0.0)
    opts["ftol"] = check_real(opts["ftol"], "options['ftol']", ge=0.0, allow_none=True)
    opts["step"] = check_real(opts["step"], "options['step']", gt=0.0)
    opts["restart"] = check_real(opts["restart"], "options['restart'] (Powell's restart "
                                 "threshold)", gt=0.0, le=1.0)
    opts["c2"] = check_real(opts["c2"], "options['c2'] (the curvature constant of the Wolfe "
                            "conditions)", gt=C1, lt=1.0, allow_none=True)
    for key in ("scaling", "log_amplitudes", "disp", "active_set"):
        opts[key] = check_flag(opts[key], f"options[{key!r}]")
    opts["maxls"] = check_int(opts["maxls"], "options['maxls']", minimum=1)
    return opts, unknown


def progress(disp, total, desc):
    """A tqdm progress bar when ``disp``, else None."""
    if not disp:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, leave=False)


def optimize(volume, tf0, camera, *, renderer="auto", sampling=None, target=None,
             importance=None, weights=(0.5, 0.5, 1.0), bounds=None, method="cg",
             gradient="adjoint", callback=None, options=None, visibility_target=None, fit="all",
             context="auto", view_weights=None, hard_bounds=True, visibility_energy="auto",
             region=None, image_target=None, **sampling_options):
    """Fit the transfer function's parameters by minimizing the energy of paper eq. 8.

    Parameters
    ----------
    volume : Volume
    tf0 : TransferFunction
        The starting transfer function; its parameters ``θ`` are optimized.
    camera : Camera or sequence of Camera
        One view, or several that the one transfer function must serve: the visibility term is
        their weighted mean (``view_weights``) and ``res.histogram`` a list.
    renderer : "auto", "gpu", "reference", Backend, backend class or factory
        Where the passes run (:func:`vdtf.backend.as_backend`): ``"auto"`` (default) the GPU
        when an OpenGL context can be made, else the float64 reference with a warning.
        ``res.backend`` names the one that ran.
    sampling : Sampling, optional
        How the backend integrates (:class:`vdtf.Sampling`); the sampling keywords replace
        its fields. Under ``slices="auto"`` (the default) the plan is chosen once, for
        ``tf0``, so the energy is one function throughout; ``res.sampling`` is that plan and
        ``res.error_estimate`` its estimated VH error.
    target : TransferFunction or array_like of shape (bins,), optional
        The user's opacity ``O`` (default: ``tf0``'s opacity).
    importance : TransferFunction or array_like of shape (bins,), optional
        ``I`` in E_V (default ``O``): the feature to reveal.
    visibility_energy : {"auto", "log", "paper", "kl"}
        The visibility term (:func:`vdtf.energy.evaluate`): by default ``E_V = −ln s`` of the
        important share ``s = Σ Î·VHn`` when ``importance`` is given (scale-free: it reveals
        a feature that starts at a share of 1e-5), else the paper's ``−Σ I·VHn`` (eq. 6);
        ``"paper"`` names eq. 6 whatever the importance.
    region : (x0, y0, x1, y1), ndarray of bool, or a sequence of them, optional
        Design for a screen region: the visibility, the shares, the context term and the
        target are measured on the region's rays only (one region for every view, or one per
        view; :func:`vdtf.energy.view_regions`), with the exact adjoint.
    weights : sequence of 3 floats
        ``(β1, β2, β3)`` of E_S, E_V, E_C (all 0 is allowed with an image term).
    image_target : ImageTerm, image or sequence of images, optional
        An image term ``β_I·E_I`` (:class:`vdtf.energy.ImageTerm`: its pictures, weight,
        loss, colour map, background, shading and smoothness; an image or a list of them
        gives the defaults): the renders of the views stay close to these pictures while the
        other terms ask for visibility. :func:`vdtf.fit_images` fits with this term alone.
    bounds : optional
        ``[θmin, θmax]``, as in :func:`vdtf.energy.evaluate`; default from the start
        (:func:`vdtf.energy.start_bounds`: each bell keeps its place, ``μ⁰ ± σ⁰``, and its
        width within a factor 2). Hard by default (see ``hard_bounds``).
    method : str
        ``"cg"`` (default), ``"sd"``, or a :func:`scipy.optimize.minimize` method name
        (``"scipy:<name>"`` forces scipy, e.g. ``"scipy:CG"``).
    gradient : {"adjoint", "fd", None}
        How ``∂E/∂θ`` is computed; ``None`` only for scipy methods (gradient-free ones, or
        scipy's own finite differences).
    visibility_target : array_like, optional
        ``K`` shares (one per component of a mixture) or an ``(N,)`` distribution over the
        bins: what share of the visibility each feature should get. ``E_V`` becomes
        ``KL(target ‖ achieved)`` (:func:`vdtf.energy.evaluate`); ``importance`` must then be
        left out. ``res.shares`` holds what was achieved.
    fit : {"all", "amplitudes", "means", "sigmas"} or array_like of bool
        The parameters that may move; the others stay exactly at ``tf0``'s values.
    context : "auto", float, None or False
        The context term of :func:`vdtf.energy.evaluate`: by default a bell that held at least
        5 % of the visibility at the start is kept above 2 % (the promise: it never ends below
        1 %). ``None`` turns it off. ``"sd"`` and ``"cg"`` treat the floor as a constraint
        (gradient projection on the active shares, :mod:`vdtf.optimization._constraints`);
        scipy methods see it as the penalty.
    view_weights : sequence of float, optional
        Weights of several views.
    hard_bounds : bool
        True (default): every method keeps ``θ`` inside ``bounds`` exactly (``"sd"``/``"cg"``
        by projection, scipy methods that take bounds through them). False: ``"sd"``/``"cg"``
        treat the bounds as the paper's soft penalty E_C (eq. 7) only.
    callback : callable, optional
        ``callback(intermediate_result)`` after each iteration with an
        :class:`scipy.optimize.OptimizeResult` holding ``x``, ``fun``, ``nit``, ``tf``,
        ``terms``, ``jac``. Raising :class:`StopIteration` stops cleanly (status 99).
    options : dict, optional
        For ``"sd"`` and ``"cg"`` (``s = max(β1, β2)`` is the energy scale, see Notes):

        * ``maxiter`` (50): most iterations;
        * ``gtol`` (1e-6): stop when the max-norm of the projected gradient is below ``gtol·s``;
        * ``ftol`` (1e-9 on a float64 backend, 1e-7 on a float32 one, whose energy is rounded
          at ~1e-7 relative): stop when a steepest-descent step lowers the energy by less than
          ``ftol·max(|E|, s)``;
        * ``disp`` (False): a tqdm progress bar when True;
        * ``step`` (0.05): max-norm of the first trial move in ``θ``;
        * ``restart`` (0.2): Powell's threshold, CG restarts along ``−g`` when
          ``|g_k·g_{k−1}| >= restart·|g_k|²``;
        * ``maxls`` (12): most trial points per line search;
        * ``c2`` (0.1 for CG, 0.9 for SD): curvature constant of the Wolfe conditions;
        * ``scaling`` (True): diagonal preconditioning in the parameters' natural units;
        * ``log_amplitudes`` (True): move a mixture's peaks as ``ln a`` (scale-free: hidden
          features need peaks 100× smaller; see :mod:`vdtf.optimization`);
        * ``active_set`` (True): treat the context floor as a constraint (the tangent
          gradient of the shares held at the floor, :mod:`vdtf.optimization._constraints`);
          False leaves it to the penalty E_K alone;
        * ``fd_step``: relative step of ``gradient="fd"`` (:meth:`vdtf.energy.Objective.fd_steps`).

        Unknown keys warn (:class:`scipy.optimize.OptimizeWarning`). For scipy methods
        ``maxiter`` and ``disp`` are used as above, ``gtol``/``ftol`` and unknown keys are passed
        on to scipy (which warns about keys it does not know).
    **sampling_options
        Fields of :class:`vdtf.Sampling`: ``bins``, ``slices``, ``tolerance``,
        ``integration``, ``substeps``, ``interpolation``, ``opacity_unit``,
        ``skip_threshold``, ``histogram_method`` (the histogram pass: ``method`` here is the
        optimizer).

    Returns
    -------
    OptimizeResult
        ``x, fun, jac, nit, nfev, njev, status, success, message`` plus ``tf``, ``terms``,
        ``histogram``, ``shares``, ``start_shares``, ``energy``, ``history``, ``passes``,
        ``fit``, ``backend`` (the backend's description), ``sampling`` (the plan that ran)
        and ``error_estimate``.

    Raises
    ------
    TypeError, ValueError
        For invalid arguments (see :func:`vdtf.energy.evaluate`), an unknown ``method``, or
        ``gradient=None`` with ``"sd"``/``"cg"``.

    Notes
    -----
    Minimizes ``E(θ) = β1·E_S + β2·E_V + β3·E_C`` (paper eq. 8, terms eqs. 5–7 as in
    :mod:`vdtf.energy`). ``"sd"`` and ``"cg"``:

    * **Scaling.** Directions are preconditioned by a diagonal ``D``: ``D_i = s_i²`` with ``s_i``
      the parameter's natural scale (the mean and width of Gaussian ``j`` in units of its width
      ``σ_j``, an amplitude in units of 1), reduced where E_C is active,
      ``D_i = 1/(1/s_i² + 2β3/s)`` for ``θ_i`` out of its bounds. SD steps along ``−D·g``; CG
      uses ``β = max(0, (D g_k)·(g_k − g_{k−1}) / ((D g_{k−1})·g_{k−1}))`` (preconditioned
      Polak–Ribière+). ``options["scaling"] = False`` turns the scaling off.
    * **Projection.** Every trial point is ``P(θ + γ·d)`` (clipped onto the domain, see the
      module docstring); gradient components that push a parameter out through the edge it sits
      on are zeroed (the projected gradient), and so are such components of a CG direction.
    * **Line search.** With ``gradient="adjoint"`` every trial point gets its gradient (one more
      sweep) and the search enforces the strong Wolfe conditions (Armijo 1e-4, curvature
      ``c2`` = 0.1 for CG, 0.9 for SD) with cubic interpolation; with ``"fd"`` trial points get
      values only (a gradient costs ``2P`` sweeps): backtracking to Armijo, then doubling while
      the energy falls. The first trial moves ``θ`` by ``options["step"]`` natural units; later
      ones start from ``γ_{k−1}·(g_{k−1}·d_{k−1})/(g_k·d_k)``.
    * **Restarts (CG).** Along ``−D·g`` at the start, when ``β <= 0``, when the conjugate
      direction is not a descent direction, when ``|(D g_k)·g_{k−1}| >= restart·(D g_k)·g_k``
      (Powell), every ``P`` iterations, after a line search that fails along the conjugate
      direction, and after a conjugate step that lowered ``E`` by less than ``ftol`` (little
      progress, paper §4.2).
    * **Stopping.** After at most ``maxiter`` iterations; earlier when the scaled projected
      gradient ``max|s_i·g_i|`` is below ``gtol·s`` (status 0), when a steepest-descent step
      lowers ``E`` by less than ``ftol·max(|E|, s)`` (status 2), when no decrease is found
      along the steepest-descent direction (3), or when nothing is visible and the gradient
      vanishes (4). The energy scale ``s = max(β1, β2)`` (E_S and E_V are O(1); E_C is 0 inside
      the bounds) makes the tolerances independent of the overall size of the weights.

    Examples
    --------
    >>> import numpy as np, vdtf
    >>> vol = vdtf.Volume(np.linspace(0, 1, 8**3).reshape(8, 8, 8))
    >>> tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.4, 0.8])
    >>> cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    >>> res = vdtf.optimize(vol, tf, cam, bins=32, slices=16, options={"maxiter": 5},
    ...                     renderer="reference")
    >>> bool(res.fun <= res.history[0]["energy"]), res.nit <= 5
    (True, True)
    """
    check_instance(method, "method", str, what="a string ('cg', 'sd' or a "
                   "scipy.optimize.minimize method)")
    check_gradient(gradient)
    name = method.lower()
    own = name in ("sd", "cg")
    scipy_method = method[6:] if name.startswith("scipy:") else method
    if own and gradient is None:
        raise ValueError(f"method {method!r} needs a gradient: gradient must be 'adjoint' or "
                         f"'fd', got None")
    if not own and scipy_method.lower() not in SCIPY_METHODS:
        raise ValueError(f"method must be 'cg', 'sd' or a scipy.optimize.minimize method "
                         f"(e.g. 'L-BFGS-B'), got {method!r}")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {type(callback).__name__}")
    hard_bounds = check_flag(hard_bounds, "hard_bounds")
    opts, _ = check_options(options, own)
    user_options = dict(options or {})
    check_tf(tf0, "tf0")
    with Objective(volume, tf0, camera, renderer=renderer, sampling=sampling, target=target,
                   importance=importance, weights=weights, bounds=bounds,
                   fd_step=opts["fd_step"], visibility_target=visibility_target, fit=fit,
                   context=context, view_weights=view_weights,
                   visibility_energy=visibility_energy, region=region,
                   image_target=image_target, **sampling_options) as obj:
        return _run(obj, method, name, own, scipy_method, gradient, callback, opts,
                    user_options, hard_bounds)


def _run(obj, method, name, own, scipy_method, gradient, callback, opts, user_options,
         hard_bounds):
    """The optimization of :func:`optimize` on a built objective."""
    if opts["ftol"] is None:
        exact = np.dtype(getattr(obj.backend, "dtype", np.float32)) == np.float64
        opts = dict(opts, ftol=FTOL_FLOAT64 if exact else FTOL_FLOAT32)
    prob = Problem(obj, hard_bounds=hard_bounds, log_amplitudes=own and opts["log_amplitudes"])
    bar = progress(opts["disp"], opts["maxiter"], f"vdtf.optimize[{method}]")
    run = Run(prob, gradient, callback, bar)
    try:
        if own:
            x, p, nit, status, message = descent(run, prob.x0, name, opts)
            success = status in (0, 2)
        else:
            p, nit, status, message, success = minimize(run, scipy_method, opts, user_options,
                                                        OWN_ONLY, DEFAULT_OPTIONS)
    finally:
        if bar is not None:
            bar.close()
    e = p.energy
    why = nothing_visible(e)
    if why and status != 4 and e.grad is not None and not np.any(e.grad):
        status, success = 4, False
        message = f"{message} Note: {why}."
    elif why and status != 4:
        message = f"{message} Note: {why}."
    start = run.history[0]
    return OptimizeResult(x=e.params.copy(), fun=float(e.total), jac=e.grad, nit=int(nit),
                          nfev=obj.nfev, njev=run.njev, passes=obj.passes, status=int(status),
                          success=bool(success), message=message, tf=e.tf, terms=dict(e.terms),
                          histogram=e.histogram, shares=e.shares,
                          start_shares=start.get("shares"), energy=e, history=run.history,
                          method=method, gradient=gradient, weights=obj.weights,
                          fit=obj.free.copy(),
                          backend=getattr(obj.backend, "description",
                                          type(obj.backend).__name__),
                          sampling=obj.plans()[0], plans=list(obj.plans()),
                          error_estimate=obj.error_estimate())
