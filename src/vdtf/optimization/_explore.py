"""One-parameter exploration (paper §4.3)."""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..energy import Objective, fd_scales
from ..validation import check_flag, check_int, check_real, describe, is_integer
from ._problem import Problem
from ._result import ExploreResult

__all__ = ["explore", "parameter_index"]

_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))      # 0.381966...


def parameter_index(tf, parameter):
    """The index of ``parameter`` (an index or a name from ``tf.param_names``)."""
    names = tf.param_names
    if isinstance(parameter, str):
        if parameter in names:
            return names.index(parameter)
        raise ValueError(f"parameter {parameter!r} is not one of the transfer function's "
                         f"parameters {names}")
    if not is_integer(parameter):
        raise TypeError(f"parameter must be an index or a name such as {names[0]!r}, got "
                        f"{parameter!r}")
    i = int(parameter)
    if not -len(names) <= i < len(names):
        raise ValueError(f"parameter index {i} is out of range for {len(names)} parameters")
    return i % len(names)


def explore(volume, tf, camera, *, parameter, direction=+1, step=None, max_steps=50,
            renderer="auto", sampling=None, target=None, importance=None,
            weights=(0.5, 0.5, 1.0), bounds=None, xtol=None, visibility_target=None, fit="all",
            context="auto", view_weights=None, hard_bounds=True, visibility_energy="auto",
            region=None, **sampling_options):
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
    renderer, sampling, target, importance, weights, bounds
        As for :func:`vdtf.optimize` (``res.backend``, ``res.sampling`` and
        ``res.error_estimate`` as there).
    visibility_target, context, view_weights, hard_bounds, visibility_energy, region
        As for :func:`vdtf.optimize` (``camera`` may be a sequence of views too; ``region``
        measures the energy on a screen region's rays).
    **sampling_options
        Fields of :class:`vdtf.Sampling` (``bins``, ``slices``, ``integration``, ...).
    fit : str or array_like of bool
        As for :func:`vdtf.optimize`; ``parameter`` must be one of the free ones.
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
    >>> r = vdtf.explore(vol, tf, cam, parameter="amplitude[0]", direction=-1, bins=32, slices=16,
    ...                  renderer="reference")
    >>> bool(r.fun <= r.energies[0]), r.value <= 0.4
    (True, True)
    """
    with Objective(volume, tf, camera, renderer=renderer, sampling=sampling, target=target,
                   importance=importance, weights=weights, bounds=bounds,
                   visibility_target=visibility_target, fit=fit, context=context,
                   view_weights=view_weights, visibility_energy=visibility_energy,
                   region=region, **sampling_options) as obj:
        return _explore(obj, tf, parameter, direction, step, max_steps, xtol, fit, hard_bounds)


def _explore(obj, tf, parameter, direction, step, max_steps, xtol, fit, hard_bounds):
    """The exploration of :func:`explore` on a built objective."""
    hard_bounds = check_flag(hard_bounds, "hard_bounds")
    i = parameter_index(tf, parameter)
    name = tf.param_names[i]
    if not obj.free[i]:
        raise ValueError(f"parameter {name!r} is held fixed by fit={fit!r}: explore a free "
                         f"parameter")
    prob = Problem(obj, hard_bounds=hard_bounds, log_amplitudes=False)
    if isinstance(direction, bool) or not isinstance(direction, numbers.Real):
        raise TypeError(f"direction must be +1 or -1 (a number), got {describe(direction)}")
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    sign = 1.0 if direction > 0 else -1.0
    theta0 = prob.to_theta(prob.x0)
    if step is None:
        step = 0.05 * float(fd_scales(tf)[i])
    step = check_real(step, "step", gt=0.0)
    max_steps = check_int(max_steps, "max_steps", minimum=1)
    xtol = 1e-3 * step if xtol is None else xtol
    xtol = check_real(xtol, "xtol", gt=0.0)
    lo, hi = prob.theta_domain[0][i], prob.theta_domain[1][i]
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
                         terms=dict(e.terms), histogram=e.histogram, shares=e.shares, energy=e,
                         backend=getattr(obj.backend, "description", type(obj.backend).__name__),
                         sampling=obj.plans()[0], error_estimate=obj.error_estimate())
