"""Semi-automatic transfer-function design: minimize the energy of paper eq. 8 (paper §4.2–4.3).

:func:`optimize` follows :func:`scipy.optimize.minimize`'s shape: one entry point with
``method=``, an ``options=`` dict that warns on unknown keys, a result that subclasses
:class:`scipy.optimize.OptimizeResult`, and a ``callback(intermediate_result)`` that may raise
:class:`StopIteration`. Its own methods:

``"sd"``
    Steepest descent, ``θ_{k+1} = P(θ_k − γ_k·g_k)``, with a backtracking (Armijo) line search.
``"cg"``
    Nonlinear conjugate gradients (Polak–Ribière+), restarted along ``−g`` when ``β_PR < 0``,
    when the conjugate direction is not a descent direction, when successive gradients are far
    from orthogonal (Powell's test), every ``P`` iterations, and when a conjugate step makes
    little progress (paper §4.2's "resetting mechanism").

Any other name goes to :func:`scipy.optimize.minimize` (e.g. ``"L-BFGS-B"``, with the E_C
bounds intersected with the parameters' domain as hard bounds); ``"scipy:CG"`` reaches scipy's
own CG.

Domain: a Gaussian's width must stay positive and its amplitude in ``[0, 1]`` whatever the
step. ``"sd"`` and ``"cg"`` keep ``θ`` there by *projection*: every trial point of the line
search is ``P(θ + γ·d)``, the parameters clipped onto the domain (``σ >= max(1e-4, 0.5/bins)``, amplitudes in
``[0, 1]``, means free; :meth:`vdtf.energy.Objective.project`), and the search direction uses
the projected gradient (components that push a parameter out through the edge it sits on are
zeroed). The soft bounds ``[θmin, θmax]`` of E_C are *not* enforced: E_C pulls back.

:func:`explore` (paper §4.3) moves one parameter in one direction until the energy reaches a
local minimum along that line.

This module imports numpy and scipy only.
"""

from __future__ import annotations

import math
import numbers
import time
import warnings

import numpy as np
import scipy.optimize

from .energy import Objective, _check_tf, check_gradient, fd_scales

__all__ = ["optimize", "explore", "OptimizeResult", "ExploreResult", "DEFAULT_OPTIONS"]

#: Options of ``"sd"`` and ``"cg"`` and their defaults (see :func:`optimize`).
DEFAULT_OPTIONS = {
    "maxiter": 50,
    "gtol": 1e-6,
    "ftol": 1e-9,
    "disp": False,
    "step": 0.05,
    "restart": 0.2,
    "maxls": 12,
    "scaling": True,
    "c2": None,
    "fd_step": None,
}

# options that scipy methods also understand (passed on when given explicitly)
_SCIPY_SHARED = ("gtol", "ftol")
_OWN_ONLY = ("step", "restart", "maxls", "scaling", "c2")

# scipy methods that use a gradient / accept bounds
_JAC_METHODS = {"cg", "bfgs", "newton-cg", "l-bfgs-b", "tnc", "slsqp", "dogleg", "trust-ncg",
                "trust-krylov", "trust-exact", "trust-constr"}
_BOUND_METHODS = {"l-bfgs-b", "tnc", "slsqp", "powell", "trust-constr", "nelder-mead", "cobyla",
                  "cobyqa"}

_C1 = 1e-4            # Armijo constant
_MAX_EXPAND = 8       # line-search expansions


class OptimizeResult(scipy.optimize.OptimizeResult):
    """Result of :func:`vdtf.optimize`: a :class:`scipy.optimize.OptimizeResult` with extras.

    Attributes
    ----------
    x : ndarray of shape (P,)
        The optimized parameters ``θ``.
    fun : float
        The energy ``E(θ)`` (paper eq. 8).
    jac : ndarray of shape (P,) or None
        ``∂E/∂θ`` at ``x`` (when a gradient was computed there).
    nit : int
        Iterations done.
    nfev, njev : int
        Energy evaluations, and those of them that also computed the gradient.
    passes : int
        Backend calls (a histogram, or a value+adjoint sweep, counts 1; ``"fd"`` needs ``2P+1``
        per gradient).
    status : int
        0 gradient small, 1 ``maxiter`` reached, 2 energy no longer decreasing (``ftol``),
        3 line search found no decrease, 4 nothing is visible and the gradient vanishes,
        5 non-finite energy, 99 ``callback`` raised ``StopIteration``; other values come from
        scipy methods.
    success : bool
    message : str
        Why it stopped.
    tf : TransferFunction
        The transfer function with parameters ``x``.
    terms : dict
        Unweighted ``{"S": E_S, "V": E_V, "C": E_C}`` at ``x``.
    histogram : VisibilityHistogram
        The VH under ``tf``.
    energy : vdtf.energy.Energy
        Everything known about the final point.
    history : list of dict
        One entry per iteration (entry 0 is the start): ``iteration``, ``energy``, ``terms``,
        ``grad_norm`` (2-norm of the projected gradient, NaN when not computed), ``step``
        (max-norm of the parameter change), ``nfev``, ``passes``, ``time`` (seconds since the
        start) and ``restart`` (CG: whether the step went along ``−g``).
    method, gradient : str
        What was run.
    """


class ExploreResult(scipy.optimize.OptimizeResult):
    """Result of :func:`vdtf.explore`.

    Attributes
    ----------
    tf : TransferFunction
        The transfer function at the minimum found along the line.
    x : ndarray of shape (P,)
        Its parameters.
    fun : float
        Its energy.
    parameter : int
        Index of the parameter that moved; ``name`` is its name (e.g. ``"amplitude[1]"``).
    start : float
        The parameter's starting value; ``value`` its final value.
    parameter_values, energies : list of float
        Every value of the parameter evaluated, in order, and the energy there (the start
        first, then the growing steps, then the refinement).
    steps : list of float
        The signed steps of the growing phase (each twice the one before).
    nfev : int
    success : bool
    message : str
    terms : dict
    histogram : VisibilityHistogram
    energy : vdtf.energy.Energy
    """


# --------------------------------------------------------------------------------------------
# options
# --------------------------------------------------------------------------------------------

def _check_options(options, own):
    """Merge ``options`` into the defaults; warn about unknown keys (for our methods)."""
    if options is None:
        options = {}
    if not isinstance(options, dict):
        raise TypeError(f"options must be a dict, got {type(options).__name__}")
    opts = dict(DEFAULT_OPTIONS)
    unknown = [k for k in options if k not in DEFAULT_OPTIONS]
    if own and unknown:
        warnings.warn(f"Unknown solver options: {', '.join(map(str, unknown))} (known: "
                      f"{', '.join(DEFAULT_OPTIONS)})", scipy.optimize.OptimizeWarning,
                      stacklevel=3)
    opts.update({k: v for k, v in options.items() if k in DEFAULT_OPTIONS})
    maxiter = opts["maxiter"]
    if isinstance(maxiter, bool) or not isinstance(maxiter, (numbers.Integral, np.integer)) \
            or maxiter < 0:
        raise ValueError(f"options['maxiter'] must be an integer >= 0, got {maxiter!r}")
    opts["maxiter"] = int(maxiter)
    for key in ("gtol", "ftol"):
        v = opts[key]
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not v >= 0 \
                or not math.isfinite(v):
            raise ValueError(f"options[{key!r}] must be a finite number >= 0, got {v!r}")
    v = opts["step"]
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not v > 0 or not math.isfinite(v):
        raise ValueError(f"options['step'] must be a finite number > 0, got {v!r}")
    v = opts["restart"]
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0 < v <= 1:
        raise ValueError(f"options['restart'] (Powell's restart threshold) must lie in (0, 1], "
                         f"got {v!r}")
    v = opts["c2"]
    if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real)
                          or not _C1 < v < 1):
        raise ValueError(f"options['c2'] (the curvature constant of the Wolfe conditions) must "
                         f"lie in ({_C1}, 1), got {v!r}")
    v = opts["maxls"]
    if isinstance(v, bool) or not isinstance(v, (numbers.Integral, np.integer)) or v < 1:
        raise ValueError(f"options['maxls'] must be an integer >= 1, got {v!r}")
    return opts, unknown


def _progress(disp, total, desc):
    if not disp:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, leave=False)


# --------------------------------------------------------------------------------------------
# the driver
# --------------------------------------------------------------------------------------------

class _Run:
    """Bookkeeping shared by all methods: history, callback, evaluation counts."""

    def __init__(self, obj, gradient, callback, bar):
        self.obj = obj
        self.gradient = gradient
        self.callback = callback
        self.bar = bar
        self.t0 = time.perf_counter()
        self.history = []
        self.njev = 0
        self.cache = {}
        self.last_x = None

    def energy(self, x, grad=True):
        x = np.asarray(x, dtype=np.float64)
        key = (x.tobytes(), grad)
        hit = self.cache.get(key) or (self.cache.get((x.tobytes(), True)) if not grad else None)
        if hit is not None:
            return hit
        e = self.obj(x, gradient=self.gradient if grad else None)
        if grad and e.grad is not None:
            self.njev += 1
        if len(self.cache) > 16:
            self.cache.clear()
        self.cache[key] = e
        return e

    def record(self, it, e, pg, step, restart=False):
        entry = {"iteration": int(it), "energy": float(e.total), "terms": dict(e.terms),
                 "grad_norm": float(np.linalg.norm(pg)) if pg is not None else float("nan"),
                 "step": float(step), "nfev": self.obj.nfev, "passes": self.obj.passes,
                 "time": time.perf_counter() - self.t0, "restart": bool(restart)}
        self.history.append(entry)
        if self.bar is not None and it > 0:
            self.bar.update(1)
            self.bar.set_postfix(E=f"{e.total:.6g}")
        return entry

    def notify(self, it, e):
        """Call the user's callback; True if it asked to stop."""
        if self.callback is None:
            return False
        res = scipy.optimize.OptimizeResult(x=e.params.copy(), fun=float(e.total), nit=int(it),
                                            tf=e.tf, terms=dict(e.terms), jac=e.grad)
        try:
            self.callback(res)
        except StopIteration:
            return True
        return False


def _energy_scale(weights):
    """The size of an O(1) change of the energy: ``max(β1, β2)`` (``β3`` when both are 0).

    ``E_S`` and ``E_V`` are O(1) wherever the parameters are; ``E_C`` vanishes inside the bounds,
    so its weight does not set the scale."""
    b1, b2, b3 = weights
    return max(b1, b2) if max(b1, b2) > 0 else b3


def _projected_gradient(x, g, lo, hi):
    pg = g.copy()
    pg[(x <= lo) & (g > 0)] = 0.0
    pg[(x >= hi) & (g < 0)] = 0.0
    return pg


def _nothing_visible(e):
    if e.visible:
        return ""
    samples = e.info.get("samples")
    if samples == 0:
        return ("the camera sees none of the volume (no samples), so the visibility histogram "
                "is zero and E_V and its gradient vanish")
    if samples is None:             # the backend does not count samples
        return ("nothing is visible (the visibility histogram is zero: the camera sees none of "
                "the volume, or every sampled value has zero opacity), so E_V and its gradient "
                "vanish")
    return ("nothing is visible under this transfer function (the visibility histogram is zero: "
            "every sampled value has zero opacity), so E_V and its gradient vanish")


def _line_search(run, x, e, d, gamma, opts, strong):
    """Line search along the projected path ``γ ↦ P(x + γ·d)``.

    With adjoint gradients (every trial point has its gradient): the strong Wolfe conditions
    (Nocedal & Wright, Algorithms 3.5–3.6) with cubic interpolation, Armijo constant 1e-4 and
    curvature constant 0.1 (``strong``, for CG) or 0.9 (SD). With finite differences (a gradient
    costs ``2P`` sweeps, so trial points get values only): backtracking until Armijo holds, then
    doubling while the energy still falls. The slope along the projected path,
    ``φ'(γ) = g(x_γ)·d_γ``, leaves out the components that the projection holds at an edge of
    the domain.

    Returns ``(x_new, e_new, gamma)`` or ``None`` when no decrease was found.
    """
    if run.gradient == "adjoint":
        c2 = opts["c2"] if opts["c2"] is not None else (0.1 if strong else 0.9)
        return _wolfe(run, x, e, d, gamma, opts, c2)
    return _backtrack(run, x, e, d, gamma, opts)


def _path_slope(obj, xt, et, d):
    lo, hi = obj.domain
    dp = np.where(((xt <= lo) & (d < 0)) | ((xt >= hi) & (d > 0)), 0.0, d)
    return float(et.grad @ dp)


def _cubic_min(a, fa, da, b, fb, db):
    """Minimizer of the cubic through (a, fa, da), (b, fb, db), or None."""
    d1 = da + db - 3.0 * (fa - fb) / (a - b)
    disc = d1 * d1 - da * db
    if not np.isfinite(disc) or disc < 0:
        return None
    d2 = np.sign(b - a) * math.sqrt(disc)
    den = db - da + 2.0 * d2
    if den == 0 or not np.isfinite(den):
        return None
    t = b - (b - a) * (db + d2 - d1) / den
    return float(t) if np.isfinite(t) else None


def _wolfe(run, x, e, d, gamma, opts, c2):
    obj = run.obj
    g0 = e.grad
    f0 = e.total
    slope0 = float(g0 @ d)
    budget = [opts["maxls"]]
    best = [None]

    def phi(t):
        xt = obj.project(x + t * d)
        budget[0] -= 1
        et = run.energy(xt, grad=True)
        if not _finite(et):
            return xt, et, np.inf, np.nan, False
        armijo = et.total <= f0 + _C1 * float(g0 @ (xt - x))
        if armijo and np.any(xt != x) and (best[0] is None or et.total < best[0][1].total):
            best[0] = (xt, et, t)
        return xt, et, et.total, _path_slope(obj, xt, et, d), armijo

    def done():
        return best[0]

    def zoom(alo, flo, dlo, ahi, fhi, dhi):
        while budget[0] > 0 and abs(ahi - alo) > 1e-8 * max(abs(alo), abs(ahi)):
            t = None
            if np.isfinite(fhi) and np.isfinite(dhi):
                t = _cubic_min(alo, flo, dlo, ahi, fhi, dhi)
            lo_, hi_ = min(alo, ahi), max(alo, ahi)
            w = hi_ - lo_
            if t is None or not (lo_ + 0.1 * w <= t <= hi_ - 0.1 * w):
                t = 0.5 * (alo + ahi)
            _, _, ft, dt, armijo = phi(t)
            if not armijo or ft >= flo:
                ahi, fhi, dhi = t, ft, dt
            else:
                if abs(dt) <= -c2 * slope0:
                    return
                if dt * (ahi - alo) >= 0:
                    ahi, fhi, dhi = alo, flo, dlo
                alo, flo, dlo = t, ft, dt

    a_prev, f_prev, d_prev = 0.0, f0, slope0
    t = gamma
    for i in range(_MAX_EXPAND + 1):
        if budget[0] <= 0:
            break
        xt, _, ft, dt, armijo = phi(t)
        if i == 0 and not np.any(xt != x):
            return None
        if not armijo or (i > 0 and ft >= f_prev):
            zoom(a_prev, f_prev, d_prev, t, ft, dt)
            return done()
        if abs(dt) <= -c2 * slope0:
            return done()
        if dt >= 0:
            zoom(t, ft, dt, a_prev, f_prev, d_prev)
            return done()
        # still descending steeply: extrapolate (cubic, kept within [1.5γ, 4γ])
        t_new = _cubic_min(a_prev, f_prev, d_prev, t, ft, dt)
        if t_new is None or not (1.5 * t <= t_new <= 4.0 * t):
            t_new = 4.0 * t if t_new is None or t_new > 4.0 * t else 1.5 * t
        if np.array_equal(obj.project(x + t_new * d), xt):     # the path is blocked
            return done()
        a_prev, f_prev, d_prev = t, ft, dt
        t = t_new
    return done()


def _backtrack(run, x, e, d, gamma, opts):
    obj = run.obj
    g = e.grad
    best = None
    for _ in range(opts["maxls"]):
        xt = obj.project(x + gamma * d)
        s = xt - x
        if not np.any(s != 0.0):
            return None
        et = run.energy(xt, grad=False)
        dec = float(g @ s)
        if _finite(et) and et.total <= e.total + _C1 * dec:
            best = (xt, et, gamma)
            break
        # quadratic interpolation, safeguarded to [0.1γ, 0.5γ]
        slope = dec / gamma
        curv = et.total - e.total - slope * gamma
        gq = (-slope * gamma * gamma / (2.0 * curv) if np.isfinite(curv) and curv > 0
              else 0.5 * gamma)
        gamma = min(max(gq, 0.1 * gamma), 0.5 * gamma)
    if best is None:
        return None
    for _ in range(_MAX_EXPAND):             # the first acceptable step may be far too short
        xt, et, gamma = best
        xn = obj.project(x + 2.0 * gamma * d)
        if np.array_equal(xn, xt):
            break
        en = run.energy(xn, grad=False)
        if not (_finite(en) and en.total < et.total):
            break
        best = (xn, en, 2.0 * gamma)
    xt, et, gamma = best
    et = run.energy(xt, grad=True)
    if not _finite(et):
        return None
    return xt, et, gamma


def _finite(e):
    """Whether the energy (and its gradient, if computed) is finite."""
    return bool(np.isfinite(e.total) and (e.grad is None or np.all(np.isfinite(e.grad))))


def _descent(run, x0, method, opts):
    """Steepest descent / PR+ conjugate gradients, diagonally scaled, with projection.

    Returns ``(x, e, nit, status, message)``.
    """
    obj = run.obj
    lo, hi = obj.domain
    fscale = _energy_scale(obj.weights)
    gtol = opts["gtol"] * fscale
    ftol = opts["ftol"]
    cg = method == "cg"
    e = run.energy(x0)
    x = e.params

    def scales(e):
        return fd_scales(e.tf) if opts["scaling"] else np.ones(x.size)

    blo, bhi = obj.bounds
    stiff = 2.0 * obj.weights[2] / fscale

    def precond(e, s):
        """Diagonal preconditioner D ≈ (diagonal Hessian)⁻¹ (energy scale 1): 1/s_i² for the
        parameter's natural scale, plus E_C's curvature 2β3 where θ_i is out of its bounds."""
        if not opts["scaling"]:
            return np.ones(x.size)
        th = e.params
        out = (th < blo) | (th > bhi)
        return 1.0 / (1.0 / (s * s) + stiff * out)

    if not _finite(e):
        run.record(0, e, None, 0.0)
        return x, e, 0, 5, "The energy or its gradient at the start is not finite."
    pg = _projected_gradient(x, e.grad, lo, hi)
    s = scales(e)
    run.record(0, e, pg, 0.0, restart=True)
    d_prev = pg_prev = z_prev = None
    gamma_prev = slope_prev = None
    force_restart = True
    since_restart = 0
    nit = 0
    status, message = 1, ""
    if np.max(np.abs(s * pg), initial=0.0) <= gtol:
        why = _nothing_visible(e)
        if why:
            return x, e, 0, 4, f"Stopped at the start: {why}; the gradient is zero."
        return x, e, 0, 0, "The projected gradient is already below gtol at the start."
    for k in range(1, opts["maxiter"] + 1):
        z = precond(e, s) * pg              # preconditioned gradient
        restarted = True
        d = -z
        if cg and not force_restart and since_restart < x.size:
            beta = float(z @ (pg - pg_prev)) / float(z_prev @ pg_prev)          # PR+
            orthogonal = abs(float(z @ pg_prev)) < opts["restart"] * float(z @ pg)  # Powell
            if beta > 0.0 and orthogonal:
                dc = -z + beta * d_prev
                dc[(x <= lo) & (dc < 0)] = 0.0
                dc[(x >= hi) & (dc > 0)] = 0.0
                if float(pg @ dc) < -1e-12 * np.linalg.norm(pg) * np.linalg.norm(dc):
                    d, restarted = dc, False
        slope = float(pg @ d)
        dmax = float(np.max(np.abs(d / s)))           # largest move in natural units
        if gamma_prev is None:
            gamma = opts["step"] / dmax
        else:
            gamma = gamma_prev * slope_prev / slope
        gamma = min(gamma, 1.0 / dmax)
        ls = _line_search(run, x, e, d, gamma, opts, strong=cg)
        if ls is None and not restarted:
            d, restarted = -z, True
            slope = float(pg @ d)
            ls = _line_search(run, x, e, d, opts["step"] / float(np.max(np.abs(d / s))), opts,
                              strong=cg)
        if ls is None:
            nit = k - 1
            status = 3
            message = ("The line search found no decrease along the steepest-descent direction "
                       f"(projected gradient norm {np.linalg.norm(pg):.3g}): a minimum to the "
                       "precision of the energy.")
            break
        x_new, e_new, gamma = ls
        nit = k
        dE = e.total - e_new.total
        step = float(np.max(np.abs(x_new - x)))
        since_restart = 0 if restarted else since_restart + 1
        pg_prev, z_prev, d_prev = pg, z, d
        gamma_prev, slope_prev = gamma, slope
        x, e = x_new, e_new
        pg = _projected_gradient(x, e.grad, lo, hi)
        s = scales(e)
        run.record(k, e, pg, step, restart=restarted)
        if run.notify(k, e):
            return x, e, nit, 99, "Stopped by the callback (it raised StopIteration)."
        if np.max(np.abs(s * pg), initial=0.0) <= gtol:
            status, message = 0, "The projected gradient is below gtol."
            break
        small = dE <= ftol * max(abs(e.total), abs(e.total + dE), fscale)
        force_restart = small
        if small and restarted:
            status = 2
            message = (f"The energy decreased by less than ftol ({dE:.3g}) along the "
                       "steepest-descent direction.")
            break
    else:
        status = 1
        message = f"Reached maxiter ({opts['maxiter']}) iterations."
    return x, e, nit, status, message


def _scipy(run, x0, method, opts, user_options, bounds_hard):
    """Pass through to scipy.optimize.minimize."""
    obj = run.obj
    name = method.lower()
    use_jac = name in _JAC_METHODS and run.gradient is not None

    def fun(x):
        xp = obj.project(x)
        ev = run.energy(xp, grad=use_jac)
        if use_jac:
            return ev.total, ev.grad
        return ev.total

    state = {"it": 0, "stopped": False}

    class _Stop(Exception):
        pass

    def cb(intermediate_result):
        xk = getattr(intermediate_result, "x", intermediate_result)
        xp = obj.project(np.asarray(xk, dtype=np.float64))
        ev = run.energy(xp, grad=use_jac)
        state["it"] += 1
        run.record(state["it"], ev, ev.grad, float(np.max(np.abs(xp - run.last_x))))
        run.last_x = xp
        if run.notify(state["it"], ev):
            state["stopped"] = True
            raise _Stop

    sopts = {k: v for k, v in user_options.items() if k not in DEFAULT_OPTIONS}
    for k in _SCIPY_SHARED:
        if k in user_options:
            sopts[k] = user_options[k]
    sopts["maxiter"] = opts["maxiter"]
    given_own = [k for k in _OWN_ONLY if k in user_options]
    if given_own:
        warnings.warn(f"options {', '.join(given_own)} apply only to methods 'sd' and 'cg'; "
                      f"ignored by {method!r}", scipy.optimize.OptimizeWarning, stacklevel=3)
    kw = {}
    if name in _BOUND_METHODS:
        kw["bounds"] = scipy.optimize.Bounds(*bounds_hard)
        x0 = np.clip(x0, *bounds_hard)
    e0 = run.energy(x0, grad=use_jac)
    run.record(0, e0, e0.grad, 0.0)
    run.last_x = x0
    try:
        res = scipy.optimize.minimize(fun, x0, method=method, jac=True if use_jac else None,
                                      callback=cb, options=sopts, **kw)
    except _Stop:
        res = None
    if state["stopped"] or res is None:
        x = run.last_x
        return x, run.energy(x, grad=use_jac), state["it"], 99, \
            "Stopped by the callback (it raised StopIteration).", False
    x = obj.project(res.x)
    e = run.energy(x, grad=use_jac)
    nit = int(getattr(res, "nit", state["it"]))
    msg = res.message if isinstance(res.message, str) else str(res.message)
    return x, e, nit, int(getattr(res, "status", 0)), msg, bool(res.success)


def optimize(volume, tf0, camera, *, renderer=None, target=None, importance=None,
             weights=(0.5, 0.5, 1.0), bounds=None, method="cg", gradient="adjoint",
             callback=None, options=None, bins=256, slices=256, interpolation="linear",
             opacity_unit=None):
    """Fit the transfer function's parameters by minimizing the energy of paper eq. 8.

    Parameters
    ----------
    volume : Volume
    tf0 : TransferFunction
        The starting transfer function; its parameters ``θ`` are optimized.
    camera : Camera
    renderer : Renderer, optional
        GPU backend; ``None`` runs on the float64 reference (exact, slow).
    target : TransferFunction or array_like of shape (bins,), optional
        The user's opacity ``O`` (default: ``tf0``'s opacity).
    importance : TransferFunction or array_like of shape (bins,), optional
        ``I`` in E_V (default ``O``).
    weights : sequence of 3 floats
        ``(β1, β2, β3)`` of E_S, E_V, E_C.
    bounds : optional
        ``[θmin, θmax]`` of E_C, as in :func:`vdtf.energy.evaluate` (default
        ``tf0.default_bounds()``). Soft for ``"sd"``/``"cg"`` (E_C pulls back), hard for scipy
        methods that take bounds.
    method : str
        ``"cg"`` (default), ``"sd"``, or a :func:`scipy.optimize.minimize` method name
        (``"scipy:<name>"`` forces scipy, e.g. ``"scipy:CG"``).
    gradient : {"adjoint", "fd", None}
        How ``∂E/∂θ`` is computed; ``None`` only for scipy methods (gradient-free ones, or
        scipy's own finite differences).
    callback : callable, optional
        ``callback(intermediate_result)`` after each iteration with an
        :class:`scipy.optimize.OptimizeResult` holding ``x``, ``fun``, ``nit``, ``tf``,
        ``terms``, ``jac``. Raising :class:`StopIteration` stops cleanly (status 99).
    options : dict, optional
        For ``"sd"`` and ``"cg"`` (``s = max(β1, β2)`` is the energy scale, see Notes):

        * ``maxiter`` (50): most iterations;
        * ``gtol`` (1e-6): stop when the max-norm of the projected gradient is below ``gtol·s``;
        * ``ftol`` (1e-9): stop when a steepest-descent step lowers the energy by less than
          ``ftol·max(|E|, s)``;
        * ``disp`` (False): a tqdm progress bar when True;
        * ``step`` (0.05): max-norm of the first trial move in ``θ``;
        * ``restart`` (0.2): Powell's threshold, CG restarts along ``−g`` when
          ``|g_k·g_{k−1}| >= restart·|g_k|²``;
        * ``maxls`` (12): most trial points per line search;
        * ``c2`` (0.1 for CG, 0.9 for SD): curvature constant of the Wolfe conditions;
        * ``scaling`` (True): diagonal preconditioning in the parameters' natural units;
        * ``fd_step``: relative step of ``gradient="fd"`` (:meth:`vdtf.energy.Objective.fd_steps`).

        Unknown keys warn (:class:`scipy.optimize.OptimizeWarning`). For scipy methods
        ``maxiter`` and ``disp`` are used as above, ``gtol``/``ftol`` and unknown keys are passed
        on to scipy (which warns about keys it does not know).
    bins, slices, interpolation, opacity_unit
        Sampling, passed to the backend.

    Returns
    -------
    OptimizeResult
        ``x, fun, jac, nit, nfev, njev, status, success, message`` plus ``tf``, ``terms``,
        ``histogram``, ``energy``, ``history``, ``passes``.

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
    >>> res = vdtf.optimize(vol, tf, cam, bins=32, slices=16, options={"maxiter": 5})
    >>> bool(res.fun <= res.history[0]["energy"]), res.nit <= 5
    (True, True)
    """
    if not isinstance(method, str):
        raise TypeError(f"method must be a string ('cg', 'sd' or a scipy.optimize.minimize "
                        f"method), got {type(method).__name__}")
    check_gradient(gradient)
    name = method.lower()
    own = name in ("sd", "cg")
    scipy_method = method[6:] if name.startswith("scipy:") else method
    if own and gradient is None:
        raise ValueError(f"method {method!r} needs a gradient: gradient must be 'adjoint' or "
                         f"'fd', got None")
    if not own:
        known = {"nelder-mead", "powell", "cg", "bfgs", "newton-cg", "l-bfgs-b", "tnc",
                 "cobyla", "cobyqa", "slsqp", "trust-constr", "dogleg", "trust-ncg",
                 "trust-exact", "trust-krylov"}
        if scipy_method.lower() not in known and not callable(scipy_method):
            raise ValueError(f"method must be 'cg', 'sd' or a scipy.optimize.minimize method "
                             f"(e.g. 'L-BFGS-B'), got {method!r}")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable, got {type(callback).__name__}")
    opts, _ = _check_options(options, own)
    user_options = dict(options or {})
    _check_tf(tf0, "tf0")
    obj = Objective(volume, tf0, camera, renderer=renderer, target=target, importance=importance,
                    weights=weights, bounds=bounds, bins=bins, slices=slices,
                    interpolation=interpolation, opacity_unit=opacity_unit,
                    fd_step=opts["fd_step"])
    bar = _progress(opts["disp"], opts["maxiter"], f"vdtf.optimize[{method}]")
    run = _Run(obj, gradient, callback, bar)
    x0 = obj.project(tf0.params)
    try:
        if own:
            x, e, nit, status, message = _descent(run, x0, name, opts)
            success = status in (0, 2)
        else:
            dlo, dhi = obj.domain
            blo, bhi = obj.bounds
            hard = (np.maximum(dlo, blo), np.minimum(dhi, bhi))
            x, e, nit, status, message, success = _scipy(run, x0, scipy_method, opts,
                                                         user_options, hard)
    finally:
        if bar is not None:
            bar.close()
    why = _nothing_visible(e)
    if why and status != 4 and e.grad is not None and not np.any(e.grad):
        status, success = 4, False
        message = f"{message} Note: {why}."
    elif why and status != 4:
        message = f"{message} Note: {why}."
    return OptimizeResult(x=x.copy(), fun=float(e.total), jac=e.grad, nit=int(nit),
                          nfev=obj.nfev, njev=run.njev, passes=obj.passes, status=int(status),
                          success=bool(success), message=message, tf=e.tf, terms=dict(e.terms),
                          histogram=e.histogram, energy=e, history=run.history, method=method,
                          gradient=gradient, weights=obj.weights)


# --------------------------------------------------------------------------------------------
# exploration (paper §4.3)
# --------------------------------------------------------------------------------------------

_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))      # 0.381966...


def _parameter_index(tf, parameter):
    names = tf.param_names
    if isinstance(parameter, str):
        if parameter in names:
            return names.index(parameter)
        raise ValueError(f"parameter {parameter!r} is not one of the transfer function's "
                         f"parameters {names}")
    if isinstance(parameter, bool) or not isinstance(parameter, (numbers.Integral, np.integer)):
        raise TypeError(f"parameter must be an index or a name such as {names[0]!r}, got "
                        f"{parameter!r}")
    i = int(parameter)
    if not -len(names) <= i < len(names):
        raise ValueError(f"parameter index {i} is out of range for {len(names)} parameters")
    return i % len(names)


def explore(volume, tf, camera, *, parameter, direction=+1, step=None, max_steps=50,
            renderer=None, target=None, importance=None, weights=(0.5, 0.5, 1.0), bounds=None,
            bins=256, slices=256, interpolation="linear", opacity_unit=None, xtol=None):
    """Move one parameter in one direction until the energy reaches a local minimum (paper §4.3).

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction
        The starting transfer function (also the default target ``O``).
    camera : Camera
    parameter : int or str
        Index into ``tf.params`` or a name from ``tf.param_names`` (e.g. ``"amplitude[1]"``).
    direction : {+1, -1}
        Increase or decrease the parameter.
    step : float, optional
        First step (> 0); default ``0.05·s`` with ``s`` the parameter's scale (``σ_j`` for the
        mean and width of Gaussian ``j``, 1 for an amplitude).
    max_steps : int
        Most steps of the growing phase (each twice the one before).
    renderer, target, importance, weights, bounds, bins, slices, interpolation, opacity_unit
        As for :func:`vdtf.optimize`.
    xtol : float, optional
        Width at which the refinement stops (default ``step·1e-3``).

    Returns
    -------
    ExploreResult
        ``tf``, ``x``, ``fun``, ``parameter_values`` and ``energies`` (all evaluations in
        order), ``steps``, ``value``, ``message`` and more.

    Notes
    -----
    The parameter ``t`` moves from its start by steps ``step, 2·step, 4·step, …`` (kept inside
    its domain) while the energy (eq. 8; value only, no gradient) decreases. When it rises
    again, the minimum lies between the last three points and golden-section search refines it
    to ``xtol``. If the energy rises at once, the refinement searches between the start and the
    first step; if it is still falling at the domain's edge or after ``max_steps``, that point is
    returned. Everything else in ``θ`` stays fixed.

    Examples
    --------
    >>> import numpy as np, vdtf
    >>> vol = vdtf.Volume(np.linspace(0, 1, 8**3).reshape(8, 8, 8))
    >>> tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.4, 0.8])
    >>> cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    >>> r = vdtf.explore(vol, tf, cam, parameter="amplitude[0]", direction=-1, bins=32, slices=16)
    >>> bool(r.fun <= r.energies[0]), r.value <= 0.4
    (True, True)
    """
    obj = Objective(volume, tf, camera, renderer=renderer, target=target, importance=importance,
                    weights=weights, bounds=bounds, bins=bins, slices=slices,
                    interpolation=interpolation, opacity_unit=opacity_unit)
    i = _parameter_index(tf, parameter)
    name = tf.param_names[i]
    if isinstance(direction, bool) or not isinstance(direction, numbers.Real) \
            or direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    sign = 1.0 if direction > 0 else -1.0
    theta0 = obj.project(tf.params)
    if step is None:
        step = 0.05 * float(fd_scales(tf)[i])
    if isinstance(step, bool) or not isinstance(step, numbers.Real) or not step > 0 \
            or not math.isfinite(step):
        raise ValueError(f"step must be a finite number > 0, got {step!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (numbers.Integral, np.integer)) \
            or max_steps < 1:
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    xtol = 1e-3 * step if xtol is None else xtol
    if isinstance(xtol, bool) or not isinstance(xtol, numbers.Real) or not xtol > 0:
        raise ValueError(f"xtol must be a number > 0, got {xtol!r}")
    lo, hi = obj.domain[0][i], obj.domain[1][i]
    values, energies, steps = [], [], []
    cache = {}

    def f(t):
        t = float(min(max(t, lo), hi))
        if t not in cache:
            th = theta0.copy()
            th[i] = t
            cache[t] = obj(th, gradient=None)
            values.append(t)
            energies.append(cache[t].total)
        return cache[t].total

    t0 = float(theta0[i])
    f(t0)
    edge = hi if sign > 0 else lo
    points = [t0]
    message = ""
    refine = None
    if t0 == edge:
        message = f"{name} is already at the edge of its domain ({edge!r}) in this direction."
    else:
        s = float(step)
        for _ in range(int(max_steps)):
            t_new = min(max(points[-1] + sign * s, lo), hi)
            steps.append(t_new - points[-1])
            points.append(t_new)
            if f(t_new) >= f(points[-2]):
                break
            if t_new == edge:
                break
            s *= 2.0
        last, prev = points[-1], points[-2]
        if f(last) >= f(prev):
            a = points[-3] if len(points) >= 3 else prev
            refine = (a, last)
        elif last == edge:
            message = (f"The energy still decreases at the edge of the domain of {name} "
                       f"({edge!r}); stopped there.")
        else:
            message = (f"The energy was still decreasing after max_steps={max_steps} steps; "
                       "stopped at the last point.")
    if refine is not None:
        a, c = sorted(refine)
        # golden-section search on [a, c]
        x1 = a + _GOLDEN * (c - a)
        x2 = c - _GOLDEN * (c - a)
        f1, f2 = f(x1), f(x2)
        for _ in range(200):
            if c - a <= xtol:
                break
            if f1 <= f2:
                c, x2, f2 = x2, x1, f1
                x1 = a + _GOLDEN * (c - a)
                f1 = f(x1)
            else:
                a, x1, f1 = x1, x2, f2
                x2 = c - _GOLDEN * (c - a)
                f2 = f(x2)
        message = (f"Found a local minimum of the energy along {name} (refined to a bracket of "
                   f"{c - a:.3g}).")
    best_t = min(cache, key=lambda t: (cache[t].total, abs(t - t0)))
    if refine is not None and best_t == t0:
        message = (f"The energy rises at once when {name} moves in this direction: the start is "
                   "a local minimum along it.")
    e = cache[best_t]
    return ExploreResult(tf=e.tf, x=e.params.copy(), fun=float(e.total), parameter=i, name=name,
                         start=t0, value=float(best_t), parameter_values=values,
                         energies=energies,
                         steps=steps, nfev=obj.nfev, success=True, message=message,
                         terms=dict(e.terms), histogram=e.histogram, energy=e)
