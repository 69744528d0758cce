"""The context floor as a constraint the descent methods know (gradient projection).

The context term of :mod:`vdtf.energy` keeps every bell that held ``>= 5 %`` of a view's
visibility at the start above the floor ``f`` (2 %): ``c_{v,j}(θ) = share_{v,j}(θ) − f >= 0``.
As a penalty alone (``E_K = Σ ([f − share]₊/f)²``, weight β3) the floor is stiff: its curvature
``2β3/f²`` in the share is thousands of times that of E_S and E_V, and its second derivative
jumps at the floor, so once a share reaches it the line searches zig-zag across the kink and
CG crawls along the constraint.

:class:`FloorConstraints` lets ``"sd"`` and ``"cg"`` handle the floor as a constraint instead
(Rosen's gradient projection; Nocedal & Wright, *Numerical Optimization*, §16.7 and §18.6), in
the metric of the diagonal preconditioner ``D``:

* **Linearized constraints.** At each iterate the protected ``(view, bell)`` pairs whose share
  is below ``NEAR·f`` get their exact gradients ``∇share`` (the rows of ``J``: one adjoint
  sweep each, :meth:`vdtf.energy.Objective.share_gradients`). Every trial point of the line
  search is then lifted onto the linearized floor ``share + J·(y − x) >= f`` (the smallest move
  in the metric ``D⁻¹``: :class:`FloorPath`), so no trial point crosses the floor to first
  order and a share that had drifted below it is brought back. The penalty stays in the energy
  and only sees the second-order remainder.
* **Active set.** The pairs within ``[f·(1 − BAND), f·(1 + ABOVE)]`` whose multiplier is
  positive (the energy would push them down) are active: the direction uses the tangent
  gradient ``t = g − Jᵀλ``, ``λ = (J D Jᵀ)⁻¹ J D g`` (a pair whose ``λ <= 0`` is released and
  the fit repeated), so ``d = −D t`` (SD) or the PR+ recursion on ``t`` (CG) moves along the
  active constraints; the stopping test uses ``t`` (it vanishes where the Karush–Kuhn–Tucker
  conditions of the constrained problem hold).

Variables at a bound of the box (``fit``, the hard bounds, the domain) are left out of ``D``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FloorConstraints", "FloorPath", "BAND", "ABOVE", "NEAR"]

#: Active-set candidates: shares down to this fraction below the floor ...
BAND = 0.1
#: ... and up to this fraction above it (a share further above is free to come down to it).
ABOVE = 0.01
#: Pairs whose share is below ``NEAR·f`` are linearized (the line search may reach the floor).
NEAR = 2.5


class FloorPath:
    """The search path ``t ↦ y(t)`` of one line search: ``P(x + t·d)`` lifted onto the
    linearized floor ``s + J·(y − x) >= f`` in the metric ``D``.

    Parameters
    ----------
    problem : Problem
        The box (:meth:`Problem.project`).
    x, d : ndarray
        The iterate and the search direction.
    jac : ndarray of shape (m, n)
        ``∂share/∂x`` of the linearized pairs at ``x``.
    shares : ndarray of shape (m,)
        Their shares at ``x``.
    floor : float
    metric : ndarray of shape (n,)
        ``D`` (0 for variables held at the box).
    """

    def __init__(self, problem, x, d, jac, shares, floor, metric):
        self.problem = problem
        self.x = x
        self.d = d
        self.jac = jac
        self.gap = floor - shares            # J·(y − x) >= gap
        self.metric = metric
        self._last = (None, None)

    def _lift(self, z):
        """``z`` moved onto ``{J·(y − x) >= gap}`` (D-metric projection, a small active set)
        and the rows that hold there."""
        jac, dm = self.jac, self.metric
        act = np.zeros(len(self.gap), dtype=bool)
        y = z
        for _ in range(2 * len(self.gap) + 1):
            r = jac @ (y - self.x) - self.gap
            viol = (r < -1e-15 * (1.0 + np.abs(self.gap))) & ~act
            if not viol.any():
                break
            act |= viol
            ja = jac[act]
            m = (ja * dm[None, :]) @ ja.T
            rhs = -(jac[act] @ (z - self.x) - self.gap[act])
            mu, *_ = np.linalg.lstsq(m, rhs, rcond=1e-12)
            if np.any(mu < 0.0):                # a row the others already satisfy: release it
                idx = np.flatnonzero(act)
                act[idx[mu < 0.0]] = False
                ja = jac[act]
                if not act.any():
                    y = z
                    continue
                m = (ja * dm[None, :]) @ ja.T
                rhs = -(ja @ (z - self.x) - self.gap[act])
                mu, *_ = np.linalg.lstsq(m, rhs, rcond=1e-12)
            y = z + dm * (ja.T @ mu)
        return self.problem.project(y), act

    def point(self, t):
        """``y(t)``."""
        z = self.problem.project(self.x + t * self.d)
        y, act = self._lift(z)
        self._last = (t, act)
        return y

    def direction(self, t):
        """``dy/dt`` at ``t``: ``d`` with the components along the rows held there removed
        (in the metric ``D``)."""
        last_t, act = self._last
        if last_t != t:
            self.point(t)
            act = self._last[1]
        if act is None or not act.any():
            return self.d
        ja = self.jac[act]
        m = (ja * self.metric[None, :]) @ ja.T
        nu, *_ = np.linalg.lstsq(m, ja @ self.d, rcond=1e-12)
        return self.d - self.metric * (ja.T @ nu)


class FloorConstraints:
    """The context floor of an :class:`~vdtf.energy.Objective` as constraints on ``x``.

    Parameters
    ----------
    problem : vdtf.optimization._problem.Problem
        The variables ``x`` (log peaks, fixed parameters, bounds).

    Attributes
    ----------
    enabled : bool
        Whether the objective has a context floor at all (a mixture with the term on and
        ``β3 > 0``).
    sweeps : int
        Adjoint sweeps spent on constraint gradients.
    active : list of (int, int)
        The active pairs at the last iterate.
    """

    def __init__(self, problem):
        self.problem = problem
        self.obj = problem.obj
        self.floor = getattr(self.obj, "context_floor", None)
        # the floor is part of E_C: with β3 = 0 it is off, as the penalty is
        self.enabled = (self.floor is not None and bool(getattr(self.obj, "mixture", False))
                        and self.obj.weights[2] > 0.0)
        self.sweeps = 0
        self.active = []
        self._lin = None            # (pairs, shares, J) at the last iterate

    def _near(self, point):
        """The protected pairs below ``NEAR·f`` and their shares."""
        ctx = point.energy.info.get("context")
        if not ctx or ctx.get("protected") is None or ctx.get("shares") is None:
            return [], np.zeros(0)
        shares = np.asarray(ctx["shares"], dtype=np.float64)
        near = np.asarray(ctx["protected"], dtype=bool) & (shares < NEAR * self.floor)
        pairs = [tuple(int(i) for i in vj) for vj in np.argwhere(near)]
        return pairs, np.array([shares[v, j] for v, j in pairs])

    def jacobian(self, point, pairs):
        """``∂share/∂x`` of ``pairs`` at ``point``, ``(m, n)``: the exact θ-gradients times
        ``dθ/dx`` (``a_j`` for a log peak), 0 where ``x`` is fixed."""
        prob = self.problem
        jac = self.obj.share_gradients(point.energy.params, pairs)
        self.sweeps += len(pairs)
        jac = np.where(prob.free[None, :], jac, 0.0)
        jac[:, prob.log] *= point.energy.params[prob.log][None, :]
        return jac

    def tangent(self, point, x, pg, precond, lo, hi):
        """The tangent gradient at ``point``, the metric without blocked variables, and the
        active set; keeps the linearization of the pairs near the floor for :meth:`path`.

        Parameters
        ----------
        point : Point
        x : ndarray
            The point's variables.
        pg : ndarray
            The box-projected gradient (components pushing out through an edge are 0).
        precond : ndarray
            The diagonal ``D``.
        lo, hi : ndarray
            The box.

        Returns
        -------
        t : ndarray
            ``pg − Jᵀλ`` over the active set (``pg`` itself when it is empty); 0 where a
            variable is blocked at the box.
        metric : ndarray
            ``D`` with the blocked variables set to 0.
        active : list of (int, int)
        """
        blocked = ((x <= lo) & (point.grad > 0)) | ((x >= hi) & (point.grad < 0)) | (lo >= hi)
        dm = np.where(blocked, 0.0, precond)
        self.active = []
        self._lin = None
        pairs, shares = self._near(point)
        if not pairs:
            return pg, dm, []
        jac = self.jacobian(point, pairs)
        self._lin = (x, jac, shares, dm)
        f = self.floor
        keep = (shares >= f * (1.0 - BAND)) & (shares <= f * (1.0 + ABOVE))
        lam = np.zeros(len(pairs))
        while keep.any():
            j = jac[keep]
            m = (j * dm[None, :]) @ j.T
            sol, *_ = np.linalg.lstsq(m, j @ (dm * pg), rcond=1e-10)
            if np.all(sol > 0.0):
                lam[keep] = sol
                break
            idx = np.flatnonzero(keep)
            keep[idx[int(np.argmin(sol))]] = False      # release the least binding pair
        if not keep.any():
            return pg, dm, []
        t = np.where(blocked, 0.0, pg - jac[keep].T @ lam[keep])
        self.active = [p for p, k in zip(pairs, keep) if k]
        return t, dm, list(self.active)

    def path(self, x, d):
        """The :class:`FloorPath` of a line search from ``x`` along ``d`` (``None`` when no
        pair is near the floor at ``x``)."""
        if self._lin is None or self._lin[0] is not x:
            return None
        _, jac, shares, dm = self._lin
        return FloorPath(self.problem, x, d, jac, shares, self.floor, dm)
