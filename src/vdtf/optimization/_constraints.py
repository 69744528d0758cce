"""The context floor as a constraint the descent methods know (gradient projection).

The context term of :mod:`vdtf.energy` keeps every bell that held ``>= 5 %`` of a view's
visibility at the start above the floor ``f`` (2 %): ``c_{v,j}(θ) = share_{v,j}(θ) − f >= 0``.
As a penalty alone (``E_K = Σ ([f − share]₊/f)²``, weight β3) the floor is stiff: its curvature
``2β3/f²`` in the share is thousands of times that of E_S and E_V, so once a share sits at the
floor every step that is not tangent to ``share = f`` is cut short and CG crawls along the
constraint (the head of ``benchmarks/design_quality.py``: 50 iterations that gain 1e-6 each).

:class:`FloorConstraints` lets ``"sd"`` and ``"cg"`` move *along* the constraints instead
(Rosen's gradient projection, Nocedal & Wright §16.7 and §18.6, in the metric of the diagonal
preconditioner ``D``):

* the **active set** ``𝒜`` holds the protected ``(view, bell)`` pairs whose share lies within
  ``band`` of the floor, ``|share − f| <= band·f``, and whose multiplier is positive (the
  energy would push that share down);
* their gradients ``∇share`` (the rows of ``J``, exact: one adjoint sweep each,
  :meth:`vdtf.energy.Objective.share_gradients`) give the multipliers of the least-squares
  fit ``λ = (J D Jᵀ)⁻¹ J D g``; a pair whose ``λ <= 0`` is released and the fit repeated;
* the direction uses the **tangent gradient** ``t = g − Jᵀλ`` in place of ``g``: ``d = −D t``
  (SD) or the PR+ recursion on ``t`` (CG), so ``J d = 0`` and the active shares stay at the
  floor to first order. Variables at a bound of the box (``fit``, the hard bounds, the
  domain) are left out of ``D``.

The penalty stays in the energy: it is zero on the feasible side and pulls a share that has
drifted below ``f·(1 − band)`` (which then leaves the active set) back up; the line search is
on the energy as before. The stopping test uses ``t``: at a point that satisfies the
Karush–Kuhn–Tucker conditions of the constrained problem the tangent gradient vanishes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FloorConstraints", "ACTIVE_BAND"]

#: Pairs whose share lies within this fraction of the floor are candidates for the active set.
ACTIVE_BAND = 0.1


class FloorConstraints:
    """The context floor of an :class:`~vdtf.energy.Objective` as constraints on ``x``.

    Parameters
    ----------
    problem : vdtf.optimization._problem.Problem
        The variables ``x`` (log peaks, fixed parameters, bounds).
    band : float
        :data:`ACTIVE_BAND`.

    Attributes
    ----------
    enabled : bool
        Whether the objective has a context floor at all (a mixture with the term on).
    sweeps : int
        Adjoint sweeps spent on constraint gradients.
    """

    def __init__(self, problem, band=ACTIVE_BAND):
        self.problem = problem
        self.obj = problem.obj
        self.floor = getattr(self.obj, "context_floor", None)
        self.enabled = self.floor is not None and bool(getattr(self.obj, "mixture", False))
        self.band = float(band)
        self.sweeps = 0
        self.active = []

    def candidates(self, point):
        """The protected ``(view, bell)`` pairs whose share is within the band of the floor."""
        if not self.enabled:
            return []
        ctx = point.energy.info.get("context")
        if not ctx or ctx.get("protected") is None or ctx.get("shares") is None:
            return []
        shares = np.asarray(ctx["shares"], dtype=np.float64)
        near = np.abs(shares - self.floor) <= self.band * self.floor
        return [tuple(int(i) for i in vj) for vj in np.argwhere(ctx["protected"] & near)]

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
        """The tangent gradient at ``point`` and the preconditioner without blocked variables.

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
        d_metric : ndarray
            ``D`` with the blocked variables set to 0.
        active : list of (int, int)
            The active pairs (also kept as :attr:`active`).
        """
        blocked = ((x <= lo) & (point.grad > 0)) | ((x >= hi) & (point.grad < 0)) | (lo >= hi)
        dm = np.where(blocked, 0.0, precond)
        pairs = self.candidates(point)
        if not pairs:
            self.active = []
            return pg, dm, []
        jac = self.jacobian(point, pairs)
        keep = np.ones(len(pairs), dtype=bool)
        lam = np.zeros(len(pairs))
        while keep.any():
            j = jac[keep]
            m = (j * dm[None, :]) @ j.T
            rhs = j @ (dm * pg)
            sol, *_ = np.linalg.lstsq(m, rhs, rcond=1e-10)
            if np.all(sol > 0.0):
                lam[:] = 0.0
                lam[keep] = sol
                break
            idx = np.flatnonzero(keep)
            keep[idx[int(np.argmin(sol))]] = False      # release the least binding pair
        else:
            self.active = []
            return pg, dm, []
        t = pg - jac[keep].T @ lam[keep]
        t = np.where(blocked, 0.0, t)
        self.active = [p for p, k in zip(pairs, keep) if k]
        return t, dm, list(self.active)
