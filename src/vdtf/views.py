"""Best views: rank candidate cameras by what their visibility histogram shows.

The paper's conclusion names view selection as a use of visibility histograms. A view is scored
by a number computed from its normalized VH (paper eq. 4 divided by its total, ``VHn``) under
the transfer function:

* ``"entropy"``: the viewpoint entropy ``H = −Σ_b VHn[b]·ln VHn[b]`` (Bordoloi & Shen, "View
  Selection for Volume Rendering", IEEE Visualization 2005, who take the entropy of the voxels'
  visibilities; here over the value bins, as the VH divides the image's opacity among the
  values). Higher is better: the view shows many values evenly instead of one occluder.
* ``"importance"``: the important share ``s = Σ_b Î[b]·VHn[b]``, ``Î = I/max I`` (the quantity
  whose logarithm the energy's default visibility term raises, :mod:`vdtf.energy`). Higher is
  better: the view reveals the feature the importance marks.
* ``"target"``: the divergence ``KL(t ‖ s)`` from a visibility target to what the view shows
  (component shares of a mixture, or a bin distribution; :func:`vdtf.shares.kl_divergence`).
  Lower is better.

:func:`best_views` measures every candidate on one backend with one fixed plan (chosen once,
for the first candidate, under ``slices="auto"``), so their scores compare like with like, and
returns a :class:`ViewRanking` (best first). ``refine=`` then improves the best few candidates
continuously over azimuth and elevation with a few Nelder–Mead steps. A transfer function for
the best ``k`` views together is ``vdtf.optimize(volume, tf, ranking.top(k), ...)`` (several
views: the mean visibility term). :func:`best_views_many` ranks the same candidates for many
volumes on Dask through :func:`vdtf.batch.histograms_many`.

This module imports numpy and scipy only (the backend is whatever ``renderer=`` resolves to).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import validation
from .shares import (BIN_TARGET_FLOOR, SHARE_FLOOR, check_visibility_target, component_shares,
                     kl_divergence)

__all__ = ["best_views", "best_views_many", "ViewRanking", "CRITERIA", "viewpoint_entropy",
           "view_direction", "score_histogram"]

#: The criteria of :func:`best_views` (``"auto"``: ``"importance"`` with an importance,
#: ``"target"`` with a visibility target, else ``"entropy"``).
CRITERIA = ("auto", "entropy", "importance", "target")

#: Whether a larger score is better, per criterion.
_HIGHER = {"entropy": True, "importance": True, "target": False}

#: Candidates refined by ``refine=True``, and Nelder–Mead evaluations per refined candidate.
REFINE_DEFAULT = 3
REFINE_EVALUATIONS = 16


def viewpoint_entropy(vhn):
    """The viewpoint entropy of a normalized visibility histogram, in nats.

    ``H = −Σ_b p_b·ln p_b`` over the bins with ``p_b > 0`` (Bordoloi & Shen 2005), between 0
    (all the visibility in one bin) and ``ln N`` (spread evenly over the ``N`` bins).

    Parameters
    ----------
    vhn : array_like
        ``VHn`` (any shape; it is flattened), summing to 1 (or 0: nothing visible, ``H = 0``).

    Returns
    -------
    float

    Examples
    --------
    >>> round(viewpoint_entropy([0.5, 0.5, 0.0]), 6) == round(math.log(2), 6)
    True
    """
    p = np.asarray(vhn, dtype=np.float64).ravel()
    p = p[p > 0.0]
    return float(-(p * np.log(p)).sum())


def view_direction(camera, volume=None):
    """The unit vector from the volume's centre towards the eye (the direction seen from).

    Parameters
    ----------
    camera : Camera
        An orbit camera (its azimuth and elevation give the direction) or a placed one (then
        ``volume`` gives the centre; ``−camera.forward`` without it).
    volume : Volume, optional

    Returns
    -------
    ndarray of shape (3,)
    """
    if camera.is_orbit:
        a, e = math.radians(camera.azimuth), math.radians(camera.elevation)
        return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    if volume is None:
        return -camera.forward
    lo, hi = (np.asarray(b, dtype=np.float64) for b in volume.bounds)
    v = np.asarray(camera.eye, dtype=np.float64) - 0.5 * (lo + hi)
    return v / np.linalg.norm(v)


@dataclass
class ViewRanking:
    """Candidate cameras ranked by a visibility criterion, best first (:func:`best_views`).

    Attributes
    ----------
    cameras : list of Camera
        The candidates, best first (refined cameras in place of the ones they started from).
    scores : ndarray of shape (n,)
        The criterion's value for each, in the same order (higher first for ``"entropy"`` and
        ``"importance"``, lower first for ``"target"``).
    order : ndarray of int, shape (n,)
        Index of each ranked camera in the candidates given.
    criterion : {"entropy", "importance", "target"}
    higher_is_better : bool
    histograms : list of VisibilityHistogram
        Each ranked camera's VH (``None`` for rankings made by :func:`best_views_many`).
    shares : ndarray of shape (n, K) or None
        Each ranked camera's component shares (a mixture), else ``None``.
    refined : list of dict
        One entry per refined candidate: ``start`` (its camera), ``camera`` (the result),
        ``start_score``, ``score``, ``evaluations``.
    passes : int
        Backend calls (histograms) spent.
    backend : str
        The backend's description.
    sampling : Sampling or None
        The fixed plan every candidate ran.
    """

    cameras: list
    scores: np.ndarray
    order: np.ndarray
    criterion: str
    higher_is_better: bool
    histograms: list
    shares: np.ndarray | None = None
    refined: list = field(default_factory=list)
    passes: int = 0
    backend: str = ""
    sampling: object = None

    @property
    def best(self):
        """The best camera (``cameras[0]``)."""
        return self.cameras[0]

    def top(self, k):
        """The best ``k`` cameras (for a transfer function designed for all of them:
        ``vdtf.optimize(volume, tf, ranking.top(k), ...)``)."""
        k = validation.check_int(k, "k (the number of views)", minimum=1,
                                 maximum=len(self.cameras))
        return list(self.cameras[:k])

    def __len__(self):
        return len(self.cameras)

    def __repr__(self):
        head = ", ".join(f"{s:.4g}" for s in self.scores[:3])
        more = ", ..." if len(self.scores) > 3 else ""
        return (f"ViewRanking({len(self.cameras)} views by {self.criterion!r}, scores "
                f"[{head}{more}], best {self.cameras[0]!r})")


# --------------------------------------------------------------------------------------------
# scoring
# --------------------------------------------------------------------------------------------

def _criterion(criterion, importance, visibility_target):
    """The criterion ``"auto"`` stands for, checked against what was given."""
    validation.check_choice(criterion, "criterion", CRITERIA)
    if importance is not None and visibility_target is not None:
        raise ValueError("give importance or visibility_target, not both: the first scores a "
                         "view by the important share, the second by its distance to the "
                         "target")
    if criterion == "auto":
        if importance is not None:
            return "importance"
        return "target" if visibility_target is not None else "entropy"
    if criterion == "importance" and importance is None:
        raise ValueError("criterion='importance' needs importance= (what the view should "
                         "reveal: a transfer function or one number per bin)")
    if criterion == "target" and visibility_target is None:
        raise ValueError("criterion='target' needs visibility_target= (the shares the view "
                         "should show)")
    return criterion


def _importance_table(importance, tf, bins):
    """``Î = I/max I`` over the bins, or a clear error for an importance that is zero
    everywhere or negative somewhere."""
    from .sampling import bin_table

    table = bin_table(importance, bins, "importance")
    if np.any(table < 0.0) or not np.any(table > 0.0):
        raise ValueError(f"importance must be >= 0 and not zero in every one of the {bins} bins "
                         f"(a view is scored by the share of the visibility it marks), got "
                         f"values in [{table.min():.6g}, {table.max():.6g}]")
    return table / table.max()


def score_histogram(vhn, tf, criterion, *, importance=None, target=None):
    """The score of one view from its normalized VH.

    Parameters
    ----------
    vhn : ndarray of shape (N,)
        The view's normalized VH.
    tf : TransferFunction
        The transfer function it was measured with (for component shares).
    criterion : {"entropy", "importance", "target"}
    importance : ndarray of shape (N,), optional
        ``Î`` (for ``"importance"``).
    target : VisibilityTarget, optional
        (for ``"target"``; :func:`vdtf.shares.check_visibility_target`).

    Returns
    -------
    float
        ``H`` (nats), ``s`` (a share in [0, 1]) or ``KL(t ‖ s)``.
    """
    vhn = np.asarray(vhn, dtype=np.float64).ravel()
    if criterion == "entropy":
        return viewpoint_entropy(vhn)
    if criterion == "importance":
        return float(importance @ vhn)
    if target.kind == "shares":
        value, _ = kl_divergence(target.values, component_shares(vhn, tf), SHARE_FLOOR)
        return float(value)
    value, _ = kl_divergence(target.values, vhn, BIN_TARGET_FLOOR)
    return float(value + math.log1p(vhn.size * BIN_TARGET_FLOOR))


def _mixture_shares(vhn, tf):
    from .transfer import GaussianMixture

    return component_shares(vhn, tf) if isinstance(tf, GaussianMixture) else None


# --------------------------------------------------------------------------------------------
# best_views
# --------------------------------------------------------------------------------------------

def best_views(volume, tf, candidates, *, importance=None, visibility_target=None,
               criterion="auto", renderer="auto", sampling=None, refine=False,
               refine_evaluations=REFINE_EVALUATIONS, **sampling_fields):
    """Rank candidate cameras by how well their visibility histogram shows the volume.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction
        The (1D) transfer function the views are judged under.
    candidates : Camera or sequence of Camera
        The views to rank, e.g. ``vdtf.Camera.sphere(48, size=(96, 96))``.
    importance : TransferFunction or array_like of shape (bins,), optional
        What a view should reveal (criterion ``"importance"``): ``>= 0``, not all 0.
    visibility_target : array_like, optional
        The shares a view should show (criterion ``"target"``): ``K`` numbers for a mixture or
        a distribution over the bins, as :func:`vdtf.optimize` takes it.
    criterion : {"auto", "entropy", "importance", "target"}
        See the module docstring; ``"auto"`` is ``"importance"`` with an importance,
        ``"target"`` with a visibility target, else the viewpoint entropy.
    renderer : "auto", "gpu", "reference" or a backend
        Where the histograms run (:func:`vdtf.backend.as_backend`).
    sampling : Sampling, optional
        How they integrate (:class:`vdtf.Sampling`; its fields may be given as keywords).
        Under ``slices="auto"`` the plan is chosen once, for the first candidate, and every
        candidate runs it (one batch: the same plan and error model for all).
    refine : bool or int
        ``True`` refines the best 3 candidates, an integer ``k`` the best ``k``: each orbit
        camera's azimuth and elevation are improved by Nelder–Mead (``refine_evaluations``
        histograms each, the first simplex spanning half the candidates' spacing on the
        sphere). ``False`` (default): the ranking of the candidates as given.
    refine_evaluations : int
        Histograms per refined candidate.
    **sampling_fields
        Fields of :class:`vdtf.Sampling` (``bins``, ``slices``, ``region``, ...).

    Returns
    -------
    ViewRanking
        ``cameras`` (best first), ``scores``, ``order``, ``histograms``, ``shares``,
        ``refined``.

    Raises
    ------
    TypeError
        For candidates that are not cameras, a transfer function that is not one, a 2D
        transfer function.
    ValueError
        For an unknown criterion (or one whose input is missing), an importance that is zero
        everywhere, candidates that see none of the volume (named by index), a transfer
        function under which nothing is visible, or ``refine`` of cameras that are not orbit
        cameras.

    Notes
    -----
    Scores compare views under one transfer function: the entropy is high where the VH spreads
    over many values (context and detail), the important share where the marked feature is
    unoccluded, the divergence low where the shares are those asked for. Viewpoint entropy
    follows Bordoloi & Shen (2005); scoring views by a VH follows Correa & Ma (2009, §6).

    Examples
    --------
    >>> import numpy as np, vdtf
    >>> vol = vdtf.Volume(np.linspace(0, 1, 8**3).reshape(8, 8, 8))
    >>> tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.4, 0.8])
    >>> r = vdtf.best_views(vol, tf, vdtf.Camera.sphere(6, size=(12, 12)), bins=32, slices=16,
    ...                     renderer="reference")
    >>> len(r.cameras), r.criterion, bool(r.scores[0] >= r.scores[-1])
    (6, 'entropy', True)
    """
    from .backend import as_backend
    from .sampling import Sampling

    tf = validation.check_tf(tf)
    if getattr(tf, "ndim", 1) != 1:
        raise TypeError(f"best_views takes a 1D transfer function, got {type(tf).__name__}")
    cams = validation.check_views(candidates, name="candidates")
    crit = _criterion(criterion, importance, visibility_target)
    n_refine = _refine_count(refine, len(cams))
    refine_evaluations = validation.check_int(refine_evaluations, "refine_evaluations",
                                              minimum=3)
    if n_refine:
        flat = [i for i, c in enumerate(cams) if not c.is_orbit]
        if flat:
            raise ValueError(f"refine= moves azimuth and elevation, so it needs orbit cameras "
                             f"(vdtf.Camera.orbit or Camera.sphere); candidates[{flat[0]}] is "
                             f"{cams[flat[0]]!r}")
    s = Sampling.merge(sampling, **sampling_fields)
    bins = s.bins_for(tf)
    if not isinstance(bins, int):
        raise TypeError(f"best_views takes 1D bins, got bins={bins!r}")
    imp = None if importance is None else _importance_table(importance, tf, bins)
    target = (None if visibility_target is None
              else check_visibility_target(visibility_target, tf, bins))
    backend, owned = as_backend(renderer, required=("visibility_histogram",))
    try:
        run = _Scorer(backend, volume, tf, s, crit, imp, target)
        scored = [run(c) for c in cams]
        missing = [i for i, (_, vh) in enumerate(scored) if not vh.total > 0.0]
        if missing:
            raise ValueError(_missing_message(missing, cams, scored))
        scores = np.array([sc for sc, _ in scored])
        cameras = list(cams)
        hists = [vh for _, vh in scored]
        refined = []
        if n_refine:
            first = _rank(scores, _HIGHER[crit])[:n_refine]
            spacing = math.degrees(math.sqrt(4.0 * math.pi / len(cams)))
            for i in first:
                entry = _refine(run, cams[i], scores[i], hists[i], 0.5 * spacing,
                                refine_evaluations, _HIGHER[crit])
                refined.append(entry)
                cameras[i], scores[i], hists[i] = entry["camera"], entry["score"], entry["vh"]
        order = _rank(scores, _HIGHER[crit])
        ranked = [hists[i] for i in order]
        shares = [_mixture_shares(vh.normalized(), tf) for vh in ranked]
        return ViewRanking(cameras=[cameras[i] for i in order], scores=scores[order],
                           order=order, criterion=crit, higher_is_better=_HIGHER[crit],
                           histograms=ranked,
                           shares=None if shares[0] is None else np.array(shares),
                           refined=[{k: v for k, v in e.items() if k != "vh"}
                                    for e in refined],
                           passes=run.passes,
                           backend=getattr(backend, "description", type(backend).__name__),
                           sampling=run.plan)
    finally:
        if owned:
            backend.release()


def _refine_count(refine, n):
    if refine is False or refine is None:
        return 0
    if refine is True:
        return min(REFINE_DEFAULT, n)
    return validation.check_int(refine, "refine (False, True or the number of candidates to "
                                "refine)", minimum=0, maximum=n)


def _rank(scores, higher):
    """Indices best first (stable: ties keep the candidates' order)."""
    key = -scores if higher else scores
    return np.argsort(key, kind="stable")


def _missing_message(missing, cams, scored):
    i = missing[0]
    vh = scored[i][1]
    samples = (getattr(vh, "info", None) or {}).get("samples")
    listed = ", ".join(f"candidates[{j}]" for j in missing[:5])
    if len(missing) > 5:
        listed += f" and {len(missing) - 5} more"
    if samples == 0 or len(missing) < len(cams):
        return (f"{listed} see{'s' if len(missing) == 1 else ''} none of the volume (an empty "
                f"visibility histogram: the view misses it, or sees only where the transfer "
                f"function is 0), e.g. {cams[i]!r}; give cameras that look at the volume "
                f"(vdtf.Camera.orbit or Camera.sphere place them around it)")
    return ("nothing is visible in any candidate under this transfer function (every sampled "
            "value has zero opacity): give a transfer function with some opacity")


class _Scorer:
    """Measure and score one camera with the fixed plan (chosen on the first call)."""

    def __init__(self, backend, volume, tf, sampling, criterion, importance, target):
        self.backend = backend
        self.volume = volume
        self.tf = tf
        self.sampling = sampling
        self.criterion = criterion
        self.importance = importance
        self.target = target
        self.plan = None
        self.passes = 0

    def _plan_for(self, camera):
        s = self.sampling
        if not s.auto:
            return s.resolved()
        planner = getattr(self.backend, "plan", None)
        if callable(planner):
            plan, _ = planner(self.volume, self.tf, camera, sampling=s)
            return plan
        return None                              # the backend chooses per call

    def __call__(self, camera):
        if self.plan is None:
            self.plan = self._plan_for(camera)
        s = self.sampling if self.plan is None else self.plan
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            vh = self.backend.visibility_histogram(self.volume, self.tf, camera, sampling=s)
        self.passes += 1
        if not vh.total > 0.0:
            return (math.nan, vh)
        score = score_histogram(vh.normalized(), self.tf, self.criterion,
                                importance=self.importance, target=self.target)
        return score, vh


def _refine(run, camera, score0, vh0, radius, evaluations, higher):
    """Nelder–Mead over (azimuth, elevation) from an orbit camera; the best point seen."""
    import scipy.optimize

    best = {"score": score0, "camera": camera, "vh": vh0}
    count = [0]

    def at(p):
        az, el = float(p[0]) % 360.0, float(np.clip(p[1], -90.0, 90.0))
        return camera.__class__.orbit(az, el, distance=camera.distance,
                                      projection=camera.projection, fov=camera.fov,
                                      size=camera.size, height=camera.height)

    def f(p):
        cam = at(p)
        count[0] += 1
        score, vh = run(cam)
        if not np.isfinite(score):
            return math.inf
        if (score > best["score"]) if higher else (score < best["score"]):
            best.update(score=score, camera=cam, vh=vh)
        return -score if higher else score

    x0 = np.array([camera.azimuth, camera.elevation], dtype=np.float64)
    simplex = np.array([x0, x0 + [radius, 0.0], x0 + [0.0, radius]])
    scipy.optimize.minimize(f, x0, method="Nelder-Mead",
                            options={"maxfev": evaluations, "initial_simplex": simplex,
                                     "xatol": 0.5, "fatol": 0.0})
    return {"start": camera, "camera": best["camera"], "start_score": float(score0),
            "score": float(best["score"]), "evaluations": count[0], "vh": best["vh"]}


# --------------------------------------------------------------------------------------------
# many volumes on Dask
# --------------------------------------------------------------------------------------------

def best_views_many(volumes, tf, candidates, *, importance=None, visibility_target=None,
                    criterion="auto", client=None, renderer="auto", **keywords):
    """:func:`best_views` for many volumes on Dask: one ranking per volume.

    The histograms of every (volume, candidate) pair run as tasks of
    :func:`vdtf.batch.histograms_many` (on an embedded local cluster with ``client=None``, or
    on the cluster of a :class:`distributed.Client`); each volume's candidates are then scored
    and ranked on the client. There is no ``refine`` here (each refinement step depends on
    the one before).

    Parameters
    ----------
    volumes : sequence of Volume or of paths
        As :func:`vdtf.batch.histograms_many` takes them.
    tf, candidates, importance, visibility_target, criterion
        As for :func:`best_views`.
    client : distributed.Client, optional
    renderer : {"auto", "gpu", "reference"}
    **keywords
        Passed to :func:`vdtf.batch.histograms_many` (``sampling``, ``bins``, ``slices``,
        ``workers``, ``progress``, ``output``, ...).

    Returns
    -------
    list of ViewRanking
        One per volume, in input order (``histograms`` are ``None``: the rows carry the
        normalized VHs only).

    Raises
    ------
    ValueError
        As :func:`best_views`; a candidate that sees none of a volume is named with the volume.
    """
    from . import batch

    tf = validation.check_tf(tf)
    cams = validation.check_views(candidates, name="candidates")
    crit = _criterion(criterion, importance, visibility_target)
    keywords.setdefault("progress", False)
    out = batch.histograms_many(volumes, tf, cams, client=client, renderer=renderer,
                                **keywords)
    per_volume = {}
    for row in out.rows:
        per_volume.setdefault(row["volume_index"], []).append(row)
    rankings = []
    for vi in sorted(per_volume):
        rows = sorted(per_volume[vi], key=lambda r: r["view"])
        bad = [r for r in rows if r.get("error")]
        if bad:
            r = bad[0]
            raise ValueError(f"volume {r['volume']!r}: candidates[{r['view']}] failed: "
                             f"{r['error']}")
        vhns = [np.asarray(r["vh"], dtype=np.float64) for r in rows]
        bins = vhns[0].size
        imp = None if importance is None else _importance_table(importance, tf, bins)
        target = (None if visibility_target is None
                  else check_visibility_target(visibility_target, tf, bins))
        scores = np.array([score_histogram(v, tf, crit, importance=imp, target=target)
                           for v in vhns])
        order = _rank(scores, _HIGHER[crit])
        shares = [_mixture_shares(vhns[i], tf) for i in order]
        rankings.append(ViewRanking(cameras=[cams[i] for i in order], scores=scores[order],
                                    order=order, criterion=crit,
                                    higher_is_better=_HIGHER[crit], histograms=None,
                                    shares=None if shares[0] is None else np.array(shares),
                                    passes=len(rows), backend=str(renderer)))
    return rankings
