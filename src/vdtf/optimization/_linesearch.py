"""Line searches along the projected path ``γ ↦ P(x + γ·d)`` (Nocedal & Wright, ch. 3)."""

from __future__ import annotations

import math

import numpy as np

from ._problem import finite

__all__ = ["line_search", "wolfe", "backtrack", "cubic_min", "path_slope", "C1", "MAX_EXPAND"]

C1 = 1e-4            # Armijo constant
MAX_EXPAND = 8       # line-search expansions


def line_search(run, x, e, d, gamma, opts, strong, path=None):
    """Line search along the projected path ``γ ↦ P(x + γ·d)``.

    With adjoint gradients (every trial point has its gradient): the strong Wolfe conditions
    (Nocedal & Wright, Algorithms 3.5–3.6) with cubic interpolation, Armijo constant 1e-4 and
    curvature constant 0.1 (``strong``, for CG) or 0.9 (SD). With finite differences (a gradient
    costs ``2P`` sweeps, so trial points get values only): backtracking until Armijo holds, then
    doubling while the energy still falls. The slope along the projected path,
    ``φ'(γ) = g(x_γ)·d_γ``, leaves out the components that the projection holds at an edge of
    the domain.

    ``path`` (a :class:`~vdtf.optimization._constraints.FloorPath`) replaces the path by one
    that also keeps the linearized context floor: ``path.point(γ)`` and its direction
    ``path.direction(γ)``.

    Returns ``(x_new, e_new, gamma)`` or ``None`` when no decrease was found.
    """
    if path is None:
        path = _BoxPath(run.problem, x, d)
    if run.gradient == "adjoint":
        c2 = opts["c2"] if opts["c2"] is not None else (0.1 if strong else 0.9)
        return wolfe(run, x, e, d, gamma, opts, c2, path)
    return backtrack(run, x, e, d, gamma, opts, path)


class _BoxPath:
    """``γ ↦ P(x + γ·d)``: the box's projection alone."""

    def __init__(self, problem, x, d):
        self.problem, self.x, self.d = problem, x, d

    def point(self, t):
        return self.problem.project(self.x + t * self.d)

    def direction(self, t):
        return self.d


def path_slope(prob, xt, et, d):
    """``φ'(γ) = g(x_γ)·d_γ`` along the projected path (components held at an edge left out)."""
    lo, hi = prob.domain
    dp = np.where(((xt <= lo) & (d < 0)) | ((xt >= hi) & (d > 0)), 0.0, d)
    return float(et.grad @ dp)


def cubic_min(a, fa, da, b, fb, db):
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


def wolfe(run, x, e, d, gamma, opts, c2, path=None):
    prob = run.problem
    path = _BoxPath(prob, x, d) if path is None else path
    g0 = e.grad
    f0 = e.total
    slope0 = float(g0 @ d)
    budget = [opts["maxls"]]
    best = [None]

    def phi(t):
        xt = path.point(t)
        budget[0] -= 1
        et = run.energy(xt, grad=True)
        if not finite(et):
            return xt, et, np.inf, np.nan, False
        armijo = et.total <= f0 + C1 * float(g0 @ (xt - x))
        if armijo and np.any(xt != x) and (best[0] is None or et.total < best[0][1].total):
            best[0] = (xt, et, t)
        return xt, et, et.total, path_slope(prob, xt, et, path.direction(t)), armijo

    def done():
        return best[0]

    def zoom(alo, flo, dlo, ahi, fhi, dhi):
        while budget[0] > 0 and abs(ahi - alo) > 1e-8 * max(abs(alo), abs(ahi)):
            t = None
            if np.isfinite(fhi) and np.isfinite(dhi):
                t = cubic_min(alo, flo, dlo, ahi, fhi, dhi)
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
    for i in range(MAX_EXPAND + 1):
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
        t_new = cubic_min(a_prev, f_prev, d_prev, t, ft, dt)
        if t_new is None or not (1.5 * t <= t_new <= 4.0 * t):
            t_new = 4.0 * t if t_new is None or t_new > 4.0 * t else 1.5 * t
        if np.array_equal(path.point(t_new), xt):     # the path is blocked
            return done()
        a_prev, f_prev, d_prev = t, ft, dt
        t = t_new
    return done()


def backtrack(run, x, e, d, gamma, opts, path=None):
    prob = run.problem
    path = _BoxPath(prob, x, d) if path is None else path
    g = e.grad
    best = None
    for _ in range(opts["maxls"]):
        xt = path.point(gamma)
        s = xt - x
        if not np.any(s != 0.0):
            return None
        et = run.energy(xt, grad=False)
        dec = float(g @ s)
        if finite(et) and et.total <= e.total + C1 * dec:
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
    for _ in range(MAX_EXPAND):             # the first acceptable step may be far too short
        xt, et, gamma = best
        xn = path.point(2.0 * gamma)
        if np.array_equal(xn, xt):
            break
        en = run.energy(xn, grad=False)
        if not (finite(en) and en.total < et.total):
            break
        best = (xn, en, 2.0 * gamma)
    xt, et, gamma = best
    et = run.energy(xt, grad=True)
    if not finite(et):
        return None
    return xt, et, gamma
