"""The optimizer's view of the energy: the variables ``x`` it moves, and the bookkeeping of a run.

An :class:`~vdtf.energy.Objective` is a function of the transfer function's parameters ``θ``.
The descent methods work on ``x = T(θ)``:

* **Fixed parameters** (``fit=``) have a domain of one point, ``lo_i = hi_i = θ⁰_i``, so the
  projection holds them exactly and their gradient is 0.
* **Hard bounds**: with ``hard_bounds=True`` (the default) the domain is the parameters' own
  domain intersected with the bounds ``[θmin, θmax]``, so no point outside is ever rendered.
* **Log peaks**: with ``options["log_amplitudes"]`` (the default) the amplitude ``a_j`` of a
  Gaussian mixture is moved as ``x_j = ln a_j`` (``a_j >= 1e-9``). The energy's dependence on an
  opacity is scale-free (a feature behind a layer of opacity ``a`` sees ``(1 − a)^n``, and a
  share of 1e-5 needs the occluder 100× fainter), so a step in ``ln a`` is worth the same
  everywhere: a cold start moves a peak from 0.6 to 0.005 in a few line searches, where a linear
  step sized for 0.6 overshoots 0.005 or crawls towards it.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.optimize

from ..energy import fd_scales
from ..transfer import GaussianMixture

__all__ = ["Problem", "Point", "Run", "AMPLITUDE_FLOOR", "finite", "nothing_visible"]

#: Smallest amplitude the log parametrization reaches (``ln 1e-9 ≈ −20.7``).
AMPLITUDE_FLOOR = 1e-9


class Point:
    """One evaluated point: ``x``, the energy there and ``∂E/∂x`` (``None`` if not computed)."""

    __slots__ = ("x", "energy", "grad")

    def __init__(self, x, energy, grad):
        self.x = x
        self.energy = energy
        self.grad = grad

    @property
    def total(self) -> float:
        return self.energy.total


def finite(p):
    """Whether the energy (and its gradient, if computed) is finite."""
    return bool(np.isfinite(p.total) and (p.grad is None or np.all(np.isfinite(p.grad))))


def nothing_visible(e):
    """Why nothing is visible at ``e`` (an :class:`~vdtf.energy.Energy`), or ``""``."""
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


class Problem:
    """``x = T(θ)`` for an objective: its domain, projection, scales and start.

    Parameters
    ----------
    obj : vdtf.energy.Objective
    hard_bounds : bool
        Intersect the domain with the E_C bounds.
    log_amplitudes : bool
        Move the free amplitudes of a Gaussian mixture as ``ln a``.
    """

    def __init__(self, obj, *, hard_bounds=True, log_amplitudes=True):
        self.obj = obj
        lo, hi = (np.array(v, dtype=np.float64) for v in obj.domain)
        if hard_bounds:
            blo, bhi = obj.bounds
            lo, hi = np.maximum(lo, blo), np.minimum(hi, bhi)
            hi = np.maximum(hi, lo)            # bounds that miss the domain: its edge
        theta0 = np.clip(obj.project(obj.tf.params), lo, hi)
        fixed = ~obj.free
        lo[fixed] = hi[fixed] = theta0[fixed]
        self.hard_bounds = bool(hard_bounds)
        self.theta_domain = (lo, hi)
        self.free = obj.free.copy()
        log = np.zeros(obj.n_params, dtype=bool)
        if log_amplitudes and isinstance(obj.tf, GaussianMixture):
            log[2::3] = True
        # a peak that starts at 0 stays on the linear scale (ln 0 has no place to start from)
        self.log = log & self.free & (hi > 0.0) & (theta0 > 0.0)
        self.domain = (self.to_x(lo), self.to_x(hi))
        self.x0 = self.project(self.to_x(theta0))

    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    def to_x(self, theta):
        x = np.array(theta, dtype=np.float64)
        x[self.log] = np.log(np.maximum(x[self.log], AMPLITUDE_FLOOR))
        return x

    def to_theta(self, x):
        th = np.array(x, dtype=np.float64)
        th[self.log] = np.exp(th[self.log])
        return np.clip(th, *self.theta_domain)

    def project(self, x):
        """Clip ``x`` onto the domain (fixed parameters onto their one value)."""
        return np.clip(np.asarray(x, dtype=np.float64), *self.domain)

    def grad_x(self, e):
        """``∂E/∂x`` from ``∂E/∂θ``: times ``a_j`` for a log peak; 0 where fixed."""
        if e.grad is None:
            return None
        g = np.where(self.free, e.grad, 0.0)
        g[self.log] *= e.params[self.log]
        return g

    def scales(self, p):
        """Natural scale of each ``x_i``: ``σ_j`` for a bell's mean and width, 1 for a peak
        (also in ``ln a``, where 1 is a factor e), ``max(1, |θ_i|)`` otherwise."""
        return fd_scales(p.energy.tf)


class Run:
    """Bookkeeping shared by all methods: history, callback, evaluation counts, a small cache."""

    def __init__(self, problem, gradient, callback, bar):
        self.problem = problem
        self.obj = problem.obj
        self.gradient = gradient
        self.callback = callback
        self.bar = bar
        self.t0 = time.perf_counter()
        self.history = []
        self.njev = 0
        self.cache = {}
        self.last_x = None
        self.constraints = None        # the descent methods' FloorConstraints

    def energy(self, x, grad=True):
        """The :class:`Point` at ``x`` (with its gradient when ``grad``)."""
        x = np.asarray(x, dtype=np.float64)
        key = (x.tobytes(), grad)
        hit = self.cache.get(key) or (self.cache.get((x.tobytes(), True)) if not grad else None)
        if hit is not None:
            return hit
        e = self.obj(self.problem.to_theta(x), gradient=self.gradient if grad else None)
        if grad and e.grad is not None:
            self.njev += 1
        if len(self.cache) > 16:
            self.cache.clear()
        p = Point(x.copy(), e, self.problem.grad_x(e))
        self.cache[key] = p
        return p

    def record(self, it, p, pg, step, restart=False, active=None):
        e = p.energy
        entry = {"iteration": int(it), "energy": float(e.total), "terms": dict(e.terms),
                 "grad_norm": float(np.linalg.norm(pg)) if pg is not None else float("nan"),
                 "step": float(step), "nfev": self.obj.nfev, "passes": self.obj.passes,
                 "time": time.perf_counter() - self.t0, "restart": bool(restart)}
        if active is not None:
            entry["active"] = list(active)
        if e.shares is not None:
            entry["shares"] = e.shares.copy()
        self.history.append(entry)
        if self.bar is not None and it > 0:
            self.bar.update(1)
            self.bar.set_postfix(E=f"{e.total:.6g}")
        return entry

    def notify(self, it, p):
        """Call the user's callback; True if it asked to stop."""
        if self.callback is None:
            return False
        e = p.energy
        res = scipy.optimize.OptimizeResult(x=e.params.copy(), fun=float(e.total), nit=int(it),
                                            tf=e.tf, terms=dict(e.terms), jac=e.grad,
                                            shares=e.shares)
        try:
            self.callback(res)
        except StopIteration:
            return True
        return False
