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
search is ``P(x + γ·d)``, the variables clipped onto the domain (``σ >= max(1e-4, 0.5/bins)``,
amplitudes in ``[0, 1]``, means free; :meth:`vdtf.energy.Objective.project`), intersected
with the bounds ``[θmin, θmax]`` (``hard_bounds=True``, the default) and with a single point
for every parameter that ``fit=`` holds fixed. The search direction uses the projected gradient
(components that push a variable out through the edge it sits on are zeroed). With
``hard_bounds=False`` the bounds are the paper's soft E_C only (it pulls back). The peaks of a
mixture move as ``ln a`` (``options["log_amplitudes"]``; see :mod:`._problem`).

The context floor of the energy (a bell that held 5 % of the visibility keeps 2 %) is a
constraint ``"sd"`` and ``"cg"`` know: near it the trial points are lifted onto its
linearization and the direction follows the tangent of the shares held there (gradient
projection, ``_constraints``; ``options["active_set"]``).

The package follows :mod:`scipy.optimize`'s layout: ``_linesearch`` (strong Wolfe and
backtracking along the projected path), ``_descent`` (SD and CG), ``_constraints`` (the context
floor as a constraint), ``_scipy`` (the bridge to scipy), ``_explore`` (paper §4.3),
``_problem`` (the variables and the run's bookkeeping) and ``_result`` (the result types); this
module re-exports the public names.

:func:`explore` (paper §4.3) moves one parameter in one direction until the energy reaches a
local minimum along that line.

This package imports numpy and scipy only.
"""

from ._explore import explore
from ._optimize import DEFAULT_OPTIONS, optimize
from ._result import ExploreResult, OptimizeResult

__all__ = ["optimize", "explore", "OptimizeResult", "ExploreResult", "DEFAULT_OPTIONS"]
