"""``slices="auto"``: the plan that meets a stated error at the least cost, and its report.

A visibility histogram (paper eq. 4) or an image is a discretization of the integral along each
ray (paper eq. 2). Its error against the converged integral depends on how the ray is cut:

* ``"sampled"`` (the paper's point samples) bins each sample whole, so the VH converges only as
  ``1/slices`` (first order): halving the error doubles the slices;
* ``"preintegrated"`` and ``"quadratic"`` integrate exactly through the bin table along pieces
  between voxel planes (and slab boundaries); what is left is the shape of the value along a
  piece (linear, or quadratic through its ends and middle), which shrinks with the pieces'
  length: ``substeps`` cuts every piece into equal parts.

Which is cheapest depends on the data, the transfer function, the view and the machine, so
:func:`choose` measures instead of guessing. It runs each candidate on a *probe* (below) at
two resolutions ``λ, 2λ``: ``"sampled"`` at 128 and 256 slices (``λ = 2, 4``); the
pre-integrations at :data:`PIECE_SLICES` slices with 1 and 2 substeps (``λ = 1, 2``). The
difference ``d = ‖X_λ − X_2λ‖`` gives the error at ``2λ`` with the order ``p`` of
:data:`ORDERS` (:func:`_finest_error`: Richardson's ``d/(2^p − 1)`` for the pre-integrations,
whose errors are smooth in ``λ``; a half-correlated model for point sampling, whose samples
jump between bins), and any resolution as ``e(μ) = e(2λ)·(2λ/μ)^p``. The cheapest plan whose
predicted error is below ``tolerance/``:data:`SAFETY` is run; its ``error_estimate`` is that
prediction.

The probe
---------
* **Histograms** are probed on the same view at a quarter of the resolution per side (its
  time scales with its rays; with a ``region``, on the region's own rays, every
  :data:`PROBE_STRIDE`-th row and column). A probe with fewer rays shows more error than the
  full image has, since the errors of different rays partly cancel in a histogram, so every
  probe runs in two interleaved halves of its pixels, and ``L(n) = S + c/√n`` (what the rays
  share, and their scatter) measured on one half and on both is evaluated at the call's rays
  (:func:`_histogram_difference`).
* **Images** are probed at a quarter of the resolution per side (the mean absolute error of a
  pixel does not depend on how many pixels there are).
* **Cost.** Each probe call is timed, and a least-squares line through all of them,
  ``t = a + b_i·work`` (one overhead per call, one rate per integration; the work of a ray is
  its samples, or its pieces: slab boundaries and voxel planes crossed, times the substeps),
  predicts a plan's time on this backend and machine at the call's rays (a pre-integrated
  piece costs differently on llvmpipe and on a GPU).
* With ``interpolation="linear"``, ``"preintegrated"`` is not probed: ``"quadratic"`` costs one
  interpolation more per piece and converges faster (docs/accuracy.md); with ``"nearest"`` the
  two coincide and ``"preintegrated"`` is probed.
* Plans are cached per backend (:data:`CACHE_SIZE`), keyed by the volume, the transfer
  function's parameters, the camera, the plan's fields and the goal: a repeated call does not
  probe again. An optimization chooses once, at its start.

Errors are the relative L1 distance ``Σ_b |VH[b] − VH*[b]| / Σ_b VH*[b]`` for a histogram (and
the energy, its gradient and the optimizer) and the mean absolute premultiplied RGBA error for an
image.

When the estimate can be wrong
-------------------------------
* Features smaller than the probe's spacing (a vessel a pixel or two wide) may fall between the
  probe's rays or pixels; the estimate is then that of the rest of the image.
* Outside the asymptotic regime (the coarsest probe already far from converged, a bell narrower
  than the value change over one step) the assumed orders may not hold: a slower convergence
  than assumed makes the estimate too small. The pieces' assumed order 2 is the low end of what
  was observed; where the true order is higher the plan is finer than needed.
* The probe measures the transfer function it is given: an optimization that moves a narrow
  bell far from where it started may need a finer plan at the end than at the start.
* Timings of small probes are noisy: a wrong cost ranking costs time, never accuracy.

This module is numpy only: it calls the backend through the ``run`` function it is given.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict

import numpy as np

from .validation import MAX_SLICES, MAX_SUBSTEPS

__all__ = ["choose", "describe_plan", "histogram_error", "image_error", "SAFETY", "PROBE_STRIDE",
           "PIECE_SLICES", "SAMPLED_SLICES", "ORDERS", "AutoReport", "CACHE_SIZE"]

#: The plan's predicted error must be below ``tolerance / SAFETY``.
SAFETY = 1.25
#: The probe takes every ``PROBE_STRIDE``-th row and column (histograms) or an image that many
#: times smaller per side (images), down to :data:`PROBE_MIN_SIDE` pixels a side.
PROBE_STRIDE = 4
#: Smallest side of a probe, in pixels (a call smaller than that is probed whole).
PROBE_MIN_SIDE = 24
#: The slices of ``"sampled"`` at the probe's first resolution (then ×2, ×4).
SAMPLED_SLICES = 64
#: The slices of the pre-integrations: their pieces are refined by ``substeps``.
PIECE_SLICES = 16
#: The order of convergence assumed for each integration: point sampling bins whole samples
#: and is first order; the pieces are taken as second order in their length, the cautious end
#: of what the study's cases show (observed 1.9–3.2 for the quadratic pieces, which are exact
#: for a value quadratic along a piece): a higher true order only makes the plan finer than
#: needed.
ORDERS = {"sampled": 1.0, "preintegrated": 2.0, "quadratic": 2.0}
#: How much the point-sampled VH's errors at two resolutions are alike (:func:`_finest_error`).
SAMPLED_CORRELATION = 0.5
#: Fewest slices of a chosen ``"sampled"`` plan.
MIN_SLICES = 8
#: Plans kept per backend.
CACHE_SIZE = 32


def histogram_error(vh, reference) -> float:
    """``Σ|vh − reference| / Σ reference`` (0 when both are empty, inf when only the reference
    is)."""
    vh = np.asarray(vh, dtype=np.float64).ravel()
    ref = np.asarray(reference, dtype=np.float64).ravel()
    total = float(ref.sum())
    diff = float(np.abs(vh - ref).sum())
    if total <= 0.0:
        return 0.0 if diff == 0.0 else math.inf
    return diff / total


def image_error(img, reference) -> float:
    """The mean absolute RGBA error of ``img`` against ``reference``."""
    a = np.asarray(img, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    return float(np.mean(np.abs(a - b)))


def describe_plan(info) -> str:
    """A plan in words, from a result's ``info`` (or any mapping with ``slices``,
    ``integration``, ``substeps``, ``error_estimate``): what the command line and the editor
    print.

    Examples
    --------
    >>> describe_plan({"slices": 16, "integration": "quadratic", "substeps": 2,
    ...                "error_estimate": 3e-4})
    '16 slices, quadratic x2, est. error 3.0e-04'
    """
    text = f"{info.get('slices')} slices, {info.get('integration')}"
    if info.get("substeps") not in (None, 1):
        text += f" x{info['substeps']}"
    if info.get("error_estimate") is not None:
        text += f", est. error {info['error_estimate']:.1e}"
    return text


class AutoReport(dict):
    """What ``"auto"`` chose and why: ``slices``, ``integration``, ``substeps``,
    ``error_estimate``, ``tolerance``, ``goal``, ``candidates`` (per integration: the observed
    ``order``, the plan it would need, its predicted ``error_estimate`` and
    ``seconds_estimate``), ``probe_seconds`` and ``cached``."""


def _plan_of(integration, lam, base_substeps):
    """The plan at resolution ``λ`` (a power of two or a real number >= 1)."""
    if integration == "sampled":
        slices = int(min(max(math.ceil(SAMPLED_SLICES * lam / 8.0) * 8, MIN_SLICES),
                         MAX_SLICES))
        return slices, base_substeps
    return PIECE_SLICES, int(min(max(math.ceil(base_substeps * lam), 1), MAX_SUBSTEPS))


def _resolution_of(integration, slices, substeps, base_substeps):
    """The ``λ`` of a plan (the inverse of :func:`_plan_of`)."""
    if integration == "sampled":
        return slices / SAMPLED_SLICES
    return substeps / base_substeps


def _candidates(avail, sampling):
    if sampling.integration != "auto":
        return (sampling.integration,)
    out = [i for i in ("sampled", "preintegrated", "quadratic") if i in avail]
    if "quadratic" in out and "preintegrated" in out:
        # linear: quadratic pieces converge faster at one interpolation more; nearest: the same
        out.remove("preintegrated" if sampling.interpolation == "linear" else "quadratic")
    return tuple(out) or ("sampled",)


def _finest_error(d2, p, integration):
    """The error at the finer of two resolutions ``λ, 2λ`` from ``d2 = ‖X_λ − X_2λ‖``.

    The pre-integrations' errors are smooth in the resolution (``X_λ = X* + C·λ^−p``,
    Richardson): ``e_4 = d2/(2^p − 1)``. Point sampling's are not: a sample's bin jumps as
    the planes move, so its errors at two resolutions are only partly correlated; with a
    correlation of :data:`SAMPLED_CORRELATION` = ½, ``d2² = e_2² + e_4² − e_2·e_4`` and
    ``e_4 = d2/√(4^p − 2^p + 1)`` (fully correlated it would be ``d2/(2^p − 1)``, uncorrelated
    ``d2/√(4^p + 1)``; ½ is what the tooth's and the foot's VHs show, docs/accuracy.md).
    """
    if integration == "sampled":
        rho = SAMPLED_CORRELATION
        return d2 / math.sqrt(4.0 ** p + 1.0 - 2.0 * rho * 2.0 ** p)
    return d2 / (2.0 ** p - 1.0)


def _probe_masks(size, region, stride=None):
    """Two interleaved boolean ``(H, W)`` masks of the probe's pixels (every ``stride``-th row
    and column, default :data:`PROBE_STRIDE`), inside ``region``, and the fraction of the
    region's pixels each holds."""
    from .sampling import check_region

    w, h = size
    base = np.ones((h, w), dtype=bool)
    reg = check_region(region, size)
    if reg is not None:
        base[:] = False
        base.reshape(-1)[reg.pixels(size)] = True
    if stride is None:
        stride = PROBE_STRIDE if min(w, h) >= PROBE_MIN_SIDE * PROBE_STRIDE else 1
    grid = np.zeros((h, w), dtype=bool)
    grid[stride // 2::stride, stride // 2::stride] = True
    probe = base & grid
    if probe.sum() < 64:
        probe = base
    idx = np.flatnonzero(probe.reshape(-1))
    a = np.zeros(h * w, dtype=bool)
    b = np.zeros(h * w, dtype=bool)
    a[idx[0::2]] = True
    b[idx[1::2]] = True
    total = max(int(base.sum()), 1)
    return a.reshape(h, w), b.reshape(h, w), (idx.size / 2.0) / total


def _normalized(x):
    x = np.asarray(x, dtype=np.float64).ravel()
    s = float(x.sum())
    return x / s if s > 0.0 else x


def _histogram_difference(xa1, xb1, xa2, xb2, half_fraction):
    """The full image's estimated ``‖VH_1 − VH_2‖₁/Σ VH`` from the two halves' VHs at two
    resolutions: ``L(n) = S + c/√n`` for ``n`` rays (what the rays share, and their scatter),
    measured on one half (``n``) and on both (``2n``), evaluated at the call's rays."""
    half = 0.5 * (histogram_error(xa1, xa2) + histogram_error(xb1, xb2))
    both = histogram_error(xa1 + xb1, xa2 + xb2)
    k = 1.0 / math.sqrt(2.0)
    noise = (half - both) / (1.0 - k)              # c/√n at one half's rays
    if not noise > 0.0:
        return both
    shared = max(both - k * noise, 0.0)
    return shared + noise * math.sqrt(half_fraction)


def _crossings(volume, camera):
    """About how many voxel planes a ray crosses: ``Σ_i |f_i|·D/s_i`` for the view direction
    ``f``, the box's depth ``D`` along it and the spacings ``s`` (the pieces of the
    pre-integrations beyond the slab boundaries)."""
    from .sampling import plan_slices

    plan = plan_slices(volume, camera, 1)
    depth = plan.ds
    f = np.abs(np.asarray(plan.camera.forward, dtype=np.float64))
    return float(np.sum(f * depth / np.asarray(volume.spacing, dtype=np.float64)))


def _work(integration, slices, substeps, crossings):
    """The work of one ray under a plan, in the unit its cost rate is measured in: samples for
    ``"sampled"``, pieces (slab boundaries and voxel planes, each cut ``substeps`` times) for
    the pre-integrations."""
    if integration == "sampled":
        return float(slices)
    return float((slices + crossings) * substeps)


def _cost_model(timings):
    """``(overhead, {integration: seconds per unit of work})`` by least squares through every
    probe call, ``t = a + b_i·work`` with one overhead ``a`` per call (the dispatch, the tables,
    the read-back) shared by all; where the fit fails, no overhead and each rate from its own
    calls' total."""
    names = sorted(timings)
    rows, ts = [], []
    for j, name in enumerate(names):
        for work, t in timings[name]:
            row = [1.0] + [0.0] * len(names)
            row[1 + j] = work
            rows.append(row)
            ts.append(t)
    try:
        coef = np.linalg.lstsq(np.array(rows), np.array(ts), rcond=None)[0]
    except np.linalg.LinAlgError:  # pragma: no cover - a degenerate design
        coef = None
    if coef is not None and coef[0] >= 0.0 and np.all(coef[1:] > 0.0):
        return float(coef[0]), {n: float(c) for n, c in zip(names, coef[1:])}
    return 0.0, {n: sum(t for _, t in timings[n]) / max(sum(w for w, _ in timings[n]), 1e-300)
                 for n in names}


def _scene_key(volume, tf, camera, sampling, goal, extra):
    params = getattr(tf, "params", None)
    if params is None:
        tf_key = (type(tf).__name__, np.asarray(tf, dtype=np.float64).tobytes())
    else:
        tf_key = (type(tf).__name__, np.asarray(params, dtype=np.float64).tobytes())
    region = sampling.region
    if isinstance(region, np.ndarray):
        region = region.tobytes()
    return (id(volume), tf_key, repr(camera), repr(sampling.replace(region=None)), region,
            goal, extra)


def _cache(owner):
    cache = getattr(owner, "auto_plans", None)
    if cache is None:
        cache = OrderedDict()
        if owner is not None:
            try:
                owner.auto_plans = cache
            except AttributeError:  # an owner that takes no attributes: no cache
                pass
    return cache


def choose(run, volume, tf, camera, sampling, goal="histogram", *, render_options=None,
           integrations=("sampled",), cache_owner=None):
    """The fixed plan that meets ``sampling``'s tolerance at the least predicted cost.

    Parameters
    ----------
    run : callable
        ``run(camera, plan)``: the backend's histogram values or image for a fixed plan (the
        probes).
    volume, tf, camera
        The call's scene (``camera`` with its final image size).
    sampling : Sampling
        With ``slices="auto"``; ``integration`` fixed or ``"auto"``, ``substeps`` fixed (then
        the pre-integrations' plans start there) or ``None`` (1).
    goal : {"histogram", "image"}
        Which error the tolerance bounds.
    render_options : dict, optional
        The image pass's own keywords that change its result (shading), part of the cache key.
    integrations : tuple of str
        The integrations to try under ``integration="auto"`` (those the backend's pass has
        for this call, :meth:`vdtf.backend.Capabilities.integrations_for`).
    cache_owner : object, optional
        Keeps the last :data:`CACHE_SIZE` plans (in an attribute ``auto_plans``).

    Returns
    -------
    plan : Sampling
        ``sampling`` with ``slices``, ``integration`` and ``substeps`` fixed.
    report : AutoReport
    """
    tol = sampling.tolerance_for(goal)
    cache = _cache(cache_owner)
    extra = repr(sorted((render_options or {}).items(), key=lambda kv: kv[0]))
    key = _scene_key(volume, tf, camera, sampling, goal, extra)
    if key in cache:
        cache.move_to_end(key)
        plan, report = cache[key]
        return plan, AutoReport(report, cached=True)
    t_all = time.perf_counter()
    base_sub = 1 if sampling.substeps is None else sampling.substeps
    w, h = camera.size
    side = lambda n: min(n, max(PROBE_MIN_SIDE, int(round(n / PROBE_STRIDE))))  # noqa: E731
    small = camera.with_size((side(w), side(h)))
    if goal == "image":
        probe_cam, masks = small, None
        ratio = (small.size[0] * small.size[1]) / float(w * h)
    elif sampling.region is None:
        # the same view at a quarter of the resolution per side (its time scales with its
        # rays), in two interleaved halves of its pixels
        probe_cam = small
        mask_a, mask_b, _ = _probe_masks(small.size, None, stride=1)
        masks = (mask_a, mask_b)
        half = (mask_a.sum()) / float(w * h)
        ratio = 2.0 * half
    else:
        # a region: its own rays, every PROBE_STRIDE-th row and column of them
        probe_cam = camera
        mask_a, mask_b, half = _probe_masks(camera.size, sampling.region)
        masks = (mask_a, mask_b)
        ratio = 2.0 * half
    base = sampling.replace(region=None)
    crossings = _crossings(volume, camera)
    if masks is not None:
        both = masks[0] | masks[1]
        probe_rays = float(both.sum())
    else:
        probe_rays = float(probe_cam.size[0] * probe_cam.size[1])
    full_rays = probe_rays / ratio
    measured = {}                      # integration -> (p, e4, [(work, seconds), ...])
    for integration in _candidates(integrations, sampling):
        sampled = integration == "sampled"
        levels = (2, 4) if sampled else (1, 2)
        results, timing = [], []
        for lam in levels:
            slices, substeps = _plan_of(integration, lam, base_sub)
            plan = base.replace(slices=slices, integration=integration, substeps=substeps)
            t0 = time.perf_counter()
            if masks is None:
                results.append(np.asarray(run(probe_cam, plan), dtype=np.float64))
            else:           # two halves: what the rays share against their scatter
                results.append(tuple(np.asarray(run(probe_cam, plan.replace(region=m)),
                                                dtype=np.float64) for m in masks))
            timing.append((_work(integration, slices, substeps, crossings) * probe_rays,
                           time.perf_counter() - t0))
        err = image_error if masks is None else histogram_error
        if masks is None:
            diffs = [err(results[i], results[i + 1]) for i in range(len(levels) - 1)]
        else:
            diffs = [_histogram_difference(*results[i], *results[i + 1], half)
                     for i in range(len(levels) - 1)]
        d = diffs[0]
        p = ORDERS[integration]
        # the error at the finer of the two resolutions, predicted below from there
        measured[integration] = (p, _finest_error(d, p, integration), levels[-1], timing, d)
    overhead, rates = _cost_model({k: v[3] for k, v in measured.items()})
    candidates = {}
    for integration, (p, e_top, top, _, diffs) in measured.items():
        target = tol / SAFETY
        lam = top * (e_top / target) ** (1.0 / p) if e_top > 0.0 else 0.0
        slices, substeps = _plan_of(integration, max(lam, 1.0 / 64.0), base_sub)
        lam_plan = _resolution_of(integration, slices, substeps, base_sub)
        cost = overhead + rates[integration] * _work(integration, slices, substeps,
                                                     crossings) * full_rays
        candidates[integration] = {"order": float(p), "slices": slices, "substeps": substeps,
                                   "error_estimate": float(e_top * (top / lam_plan) ** p),
                                   "seconds_estimate": float(cost),
                                   "probe_differences": diffs}
    best = min(candidates, key=lambda k: candidates[k]["seconds_estimate"])
    pick = candidates[best]
    plan = sampling.replace(slices=pick["slices"], integration=best,
                            substeps=pick["substeps"])
    report = AutoReport(slices=pick["slices"], integration=best, substeps=pick["substeps"],
                        error_estimate=pick["error_estimate"], tolerance=tol, goal=goal,
                        candidates=candidates, probe_fraction=float(ratio),
                        probe_seconds=time.perf_counter() - t_all, cached=False)
    cache[key] = (plan, dict(report))
    while len(cache) > CACHE_SIZE:
        cache.popitem(last=False)
    return plan, report
