"""The results of :func:`vdtf.optimize` and :func:`vdtf.explore` (scipy's result type)."""

from __future__ import annotations

import scipy.optimize

__all__ = ["OptimizeResult", "ExploreResult"]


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
        Unweighted ``{"S": E_S, "V": E_V, "C": E_C}`` at ``x`` (and ``"I": E_I`` with an image
        term, :class:`vdtf.energy.ImageTerm`).
    histogram : VisibilityHistogram or list of VisibilityHistogram
        The VH under ``tf``; one per view when the camera was a sequence.
    shares : ndarray of shape (K,) or None
        The component shares of a mixture at ``x`` (``share_j = Σ_b VHn[b]·r_j[b]``, the
        weighted mean over the views); ``None`` for other transfer functions.
    start_shares : ndarray of shape (K,) or None
        The same at the start.
    energy : vdtf.energy.Energy
        Everything known about the final point.
    history : list of dict
        One entry per iteration (entry 0 is the start): ``iteration``, ``energy``, ``terms``,
        ``grad_norm`` (2-norm of the projected gradient, NaN when not computed), ``step``
        (max-norm of the parameter change), ``nfev``, ``passes``, ``time`` (seconds since the
        start) and ``restart`` (CG: whether the step went along ``−g``).
    method, gradient : str
        What was run.
    fit : ndarray of bool, shape (P,)
        The parameters that were free.
    backend : str
        The ``description`` of the backend that ran (``"gpu: ..."``, ``"reference (numpy)"``).
    sampling : vdtf.Sampling
        The fixed plan of the (first) view, chosen once at the start under ``slices="auto"``;
        ``plans`` holds one per view.
    error_estimate : float or None
        The estimated relative L1 error of the VHs under that plan (``None`` for a fixed
        plan, :mod:`vdtf.accuracy`).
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
