"""Steepest descent and nonlinear conjugate gradients with restarts (paper §4.2), projected."""

from __future__ import annotations

import numpy as np

from ._constraints import FloorConstraints
from ._linesearch import line_search
from ._problem import finite, nothing_visible

__all__ = ["descent", "energy_scale", "projected_gradient"]


def energy_scale(weights, energy=None):
    """The size of an O(1) change of the energy: ``max(β1, β2)`` (``β3`` when both are 0).

    ``E_S`` and ``E_V`` are O(1) wherever the parameters are; ``E_C`` vanishes inside the bounds,
    so its weight does not set the scale. With all three 0 (an image fit, :func:`vdtf.fit_images`)
    the scale is the image term's value at the start ``energy`` (its loss sets what a small
    change is), 1 if that is 0."""
    b1, b2, b3 = weights
    scale = max(b1, b2) if max(b1, b2) > 0 else b3
    if scale == 0.0 and energy is not None and "I" in energy.terms:
        scale = energy.info.get("image_weight", 1.0) * energy.terms["I"]
    return scale if scale > 0.0 else 1.0


def projected_gradient(x, g, lo, hi):
    """``g`` with the components that push ``x`` out through the edge it sits on zeroed."""
    pg = g.copy()
    pg[(x <= lo) & (g > 0)] = 0.0
    pg[(x >= hi) & (g < 0)] = 0.0
    return pg


def descent(run, x0, method, opts):
    """Steepest descent / PR+ conjugate gradients, diagonally scaled, with projection.

    The context floor, when the energy has one, is a constraint the method knows: near the
    floor the direction uses the tangent gradient of the active constraints
    (:class:`~vdtf.optimization._constraints.FloorConstraints`), so the shares held at the
    floor stay there while the rest of the energy goes down.

    Returns ``(x, e, nit, status, message)``.
    """
    prob = run.problem
    obj = run.obj
    lo, hi = prob.domain
    e = run.energy(x0)
    x = e.x
    fscale = energy_scale(obj.weights, e.energy)
    gtol = opts["gtol"] * fscale
    ftol = opts["ftol"]
    cg = method == "cg"

    def scales(e):
        return prob.scales(e) if opts["scaling"] else np.ones(x.size)

    blo, bhi = obj.bounds
    stiff = 2.0 * obj.weights[2] / fscale

    def precond(e, s):
        """Diagonal preconditioner D ≈ (diagonal Hessian)⁻¹ (energy scale 1): 1/s_i² for the
        parameter's natural scale, plus E_C's curvature 2β3 where θ_i is out of its (soft)
        bounds (never a log peak, whose bounds are hard)."""
        if not opts["scaling"]:
            return np.ones(x.size)
        th = e.energy.params
        out = ((th < blo) | (th > bhi)) & ~prob.log
        return 1.0 / (1.0 / (s * s) + stiff * out)

    cons = FloorConstraints(prob)
    cons.enabled = cons.enabled and opts.get("active_set", True)
    run.constraints = cons

    def tangent(e, x, pg, s):
        """The gradient the direction uses (tangent to the active floor constraints), the
        metric, and the active set."""
        dm = precond(e, s)
        if not cons.enabled:
            return pg, dm, []
        return cons.tangent(e, x, pg, dm, lo, hi)

    if not finite(e):
        run.record(0, e, None, 0.0)
        return x, e, 0, 5, "The energy or its gradient at the start is not finite."
    pg = projected_gradient(x, e.grad, lo, hi)
    s = scales(e)
    tg, dm, active = tangent(e, x, pg, s)
    run.record(0, e, tg, 0.0, restart=True, active=active)
    d_prev = pg_prev = z_prev = None
    gamma_prev = slope_prev = None
    force_restart = True
    since_restart = 0
    nit = 0
    status, message = 1, ""
    if np.max(np.abs(s * tg), initial=0.0) <= gtol:
        why = nothing_visible(e.energy)
        if why:
            return x, e, 0, 4, f"Stopped at the start: {why}; the gradient is zero."
        return x, e, 0, 0, "The projected gradient is already below gtol at the start."
    for k in range(1, opts["maxiter"] + 1):
        pg = tg                             # the gradient on the active constraints' tangent
        z = dm * pg                         # preconditioned gradient
        restarted = True
        d = -z
        if cg and not force_restart and since_restart < prob.n_free:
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
        ls = line_search(run, x, e, d, gamma, opts, strong=cg, path=cons.path(x, d))
        if ls is None and not restarted:
            d, restarted = -z, True
            slope = float(pg @ d)
            ls = line_search(run, x, e, d, opts["step"] / float(np.max(np.abs(d / s))), opts,
                              strong=cg, path=cons.path(x, d))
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
        pg = projected_gradient(x, e.grad, lo, hi)
        s = scales(e)
        active_prev = active
        tg, dm, active = tangent(e, x, pg, s)
        run.record(k, e, tg, step, restart=restarted, active=active)
        if run.notify(k, e):
            return x, e, nit, 99, "Stopped by the callback (it raised StopIteration)."
        if np.max(np.abs(s * tg), initial=0.0) <= gtol:
            status, message = 0, ("The projected gradient is below gtol." if not active else
                                  "The projected gradient on the active context floor is "
                                  "below gtol.")
            break
        small = dE <= ftol * max(abs(e.total), abs(e.total + dE), fscale)
        force_restart = small or active != active_prev   # a new active set: a new problem
        if small and restarted:
            status = 2
            message = (f"The energy decreased by less than ftol ({dE:.3g}) along the "
                       "steepest-descent direction.")
            break
    else:
        status = 1
        message = f"Reached maxiter ({opts['maxiter']}) iterations."
    return x, e, nit, status, message
