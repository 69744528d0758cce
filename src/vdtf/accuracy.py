"""``slices="auto"``: the plan that meets a stated error at the least cost, and its report.

A visibility histogram (paper eq. 4) or an image is a discretization of the integral along each
ray (paper eq. 2). Its error against the converged integral depends on how the ray is cut:

* ``"sampled"`` (the paper's point samples) bins each sample whole, so the VH converges only as
  ``1/slices`` (first order): halving the error doubles the work;
* ``"preintegrated"`` and ``"quadratic"`` integrate exactly through the bin table along pieces
  between voxel planes; what is left is the shape of the value along a piece (linear or
  quadratic through its ends and middle) and the order of compositing inside a slab, so they
  converge faster per slice but each piece costs more.

Which is cheapest depends on the data, the transfer function, the view and the machine, so
:func:`choose` measures instead of guessing. It runs the candidate integrations on a *probe*:
the same camera at a third of the resolution (at least 24 pixels a side), each at three
resolutions ``n, 2n, 4n``. For each, the differences ``d(n) = ‖X_n − X_2n‖`` give the observed
order ``p = log2(d(n)/d(2n))`` (clamped to the order the method can have) and, by Richardson's
argument (``X_n = X* + C·n^−p``), the error of any resolution ``m``:
``e(m) = d(2n)/(1 − 2^−p) · (2n/m)^p``. The time of each probe call fits the cost line
``t(m) = a + b·m``, scaled to the full image's pixels. The plan is the cheapest ``(integration,
m)`` whose predicted error is below the tolerance with a margin (:data:`SAFETY`); its
``error_estimate`` is that prediction.

Errors are the relative L1 distance ``Σ_b |VH[b] − VH*[b]| / Σ_b VH*[b]`` for a histogram (and
the energy, its gradient and the optimizer) and the mean absolute premultiplied RGBA error for an
image.

When the estimate can be wrong
-------------------------------
* Features smaller than the probe's pixels (a thin vessel seen at a few pixels) are missed by
  the probe, whose error is then that of the rest of the image.
* The probe's error is measured on fewer rays, and errors of different rays partly cancel in a
  histogram: the probe then over-estimates, and the plan is finer (slower) than needed, not
  less accurate.
* Outside the asymptotic regime (the coarsest probe already far from converged, a transfer
  function narrower than a bin step per slice) the observed order is clamped to the method's
  lowest, which again errs on the side of more slices.
* Timings of small probes are noisy; a wrong cost ranking costs time, never accuracy.

This module is numpy only: it calls the backend's own methods with fixed plans.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict

import numpy as np

from .validation import MAX_SLICES

__all__ = ["choose", "histogram_error", "image_error", "SAFETY", "PROBE_FRACTION",
           "PROBE_MIN_SIDE", "LADDERS", "ORDERS", "AutoReport"]

#: The plan's predicted error must be below ``tolerance / SAFETY``.
SAFETY = 1.25
#: The probe's image is this fraction of the call's, per side.
PROBE_FRACTION = 1.0 / 3.0
#: ... and at least this many pixels a side (never more than the call's own).
PROBE_MIN_SIDE = 24
#: The probe's three resolutions per integration (the first of each; then ×2, ×4).
LADDERS = {"sampled": 64, "preintegrated": 16, "quadratic": 16}
#: The orders of convergence each integration can show, ``(lowest, highest)``.
ORDERS = {"sampled": (1.0, 2.0), "preintegrated": (1.0, 3.0), "quadratic": (1.0, 4.0)}
#: Fewest slices of a chosen plan.
MIN_SLICES = 8
#: Plans kept per backend (the probe is repeated only for a new scene or tolerance).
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


class AutoReport(dict):
    """What ``"auto"`` chose and why: the plan's fields, ``error_estimate``, ``tolerance``,
    ``goal``, ``candidates`` (per integration: the observed order, the slices it would need, its
    predicted error and time) and ``probe_seconds``."""


def _probe_camera(camera, size):
    w, h = size
    pw = min(w, max(PROBE_MIN_SIDE, int(round(w * PROBE_FRACTION))))
    ph = min(h, max(PROBE_MIN_SIDE, int(round(h * PROBE_FRACTION))))
    return camera.with_size((pw, ph)), (pw * ph) / float(w * h)


def _candidates(avail, sampling):
    if sampling.integration != "auto":
        return (sampling.integration,)
    out = [i for i in ("sampled", "preintegrated", "quadratic") if i in avail]
    if sampling.interpolation == "nearest" and "quadratic" in out and "preintegrated" in out:
        out.remove("quadratic")  # the value is constant on a piece: the two coincide
    return tuple(out) or ("sampled",)


def _fit_order(d1, d2, integration):
    lo, hi = ORDERS[integration]
    if d2 <= 0.0 or d1 <= 0.0:
        return hi if d2 <= 0.0 else lo
    p = math.log2(d1 / d2)
    if not math.isfinite(p):
        return lo
    return min(max(p, lo), hi)


def _plan_for(n0, d2, p, tol):
    """Fewest slices ``m`` (a multiple of 8) with predicted error ``<= tol``, and that
    prediction: ``e(m) = e(2·n0)·(2·n0/m)^p`` with ``e(2·n0) = d2/(1 − 2^−p)``."""
    e2 = d2 / (1.0 - 2.0 ** (-p))
    m = 2 * n0 * (e2 / tol) ** (1.0 / p) if e2 > 0.0 else MIN_SLICES
    m = int(min(max(math.ceil(m / 8.0) * 8, MIN_SLICES), MAX_SLICES))
    return m, e2 * (2.0 * n0 / m) ** p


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
        With ``slices="auto"``; ``integration`` fixed or ``"auto"``, ``substeps`` fixed or
        ``None`` (then 1).
    goal : {"histogram", "image"}
        Which error the tolerance bounds.
    render_options : dict, optional
        The image pass's own keywords that change its result (shading), part of the cache key.
    integrations : tuple of str
        The integrations to try under ``integration="auto"`` (those the backend's pass has
        for this call, :meth:`vdtf.backend.Capabilities.integrations_for`).
    cache_owner : object, optional
        Keeps the last :data:`CACHE_SIZE` plans (in an attribute ``auto_plans``), so a repeated
        call (the same scene, transfer function, view and tolerance) does not probe again.

    Returns
    -------
    plan : Sampling
        ``sampling`` with ``slices``, ``integration`` and ``substeps`` fixed.
    report : AutoReport
    """
    tol = sampling.tolerance_for(goal)
    cache = getattr(cache_owner, "auto_plans", None)
    if cache is None:
        cache = OrderedDict()
        if cache_owner is not None:
            try:
                cache_owner.auto_plans = cache
            except AttributeError:  # an owner that takes no attributes: no cache
                pass
    extra = repr(sorted((render_options or {}).items(), key=lambda kv: kv[0]))
    key = _scene_key(volume, tf, camera, sampling, goal, extra)
    if key in cache:
        cache.move_to_end(key)
        plan, report = cache[key]
        return plan, AutoReport(report, cached=True)
    size = camera.size
    probe_cam, ratio = _probe_camera(camera, size)
    substeps = 1 if sampling.substeps is None else sampling.substeps
    base = sampling.replace(region=None, slices=64, integration="sampled", substeps=substeps)
    candidates = {}
    t_all = time.perf_counter()
    for integration in _candidates(integrations, sampling):
        n0 = LADDERS[integration]
        results, times = [], []
        for m in (n0, 2 * n0, 4 * n0):
            plan = base.replace(slices=m, integration=integration)
            t0 = time.perf_counter()
            x = np.asarray(run(probe_cam, plan), dtype=np.float64)
            times.append(time.perf_counter() - t0)
            results.append(x)
        err = image_error if goal == "image" else histogram_error
        d1 = err(results[0], results[1])
        d2 = err(results[1], results[2])
        p = _fit_order(d1, d2, integration)
        m, e = _plan_for(n0, d2, p, tol / SAFETY)
        # the cost line t = a + b·m through the probe's timings, scaled to the full image
        ms = np.array([n0, 2 * n0, 4 * n0], dtype=np.float64)
        b, a = np.polyfit(ms, np.array(times), 1)
        b = max(b, 1e-12)
        a = max(a, 0.0)
        cost = a + b * m / ratio
        candidates[integration] = {"order": p, "slices": m, "error_estimate": e,
                                   "seconds_estimate": float(cost), "probe_errors": (d1, d2)}
    best = min(candidates, key=lambda k: candidates[k]["seconds_estimate"])
    pick = candidates[best]
    plan = sampling.replace(slices=pick["slices"], integration=best, substeps=substeps)
    report = AutoReport(slices=pick["slices"], integration=best, substeps=substeps,
                        error_estimate=float(pick["error_estimate"]), tolerance=tol, goal=goal,
                        candidates=candidates, probe_size=probe_cam.size,
                        probe_seconds=time.perf_counter() - t_all, cached=False)
    cache[key] = (plan, dict(report))
    while len(cache) > CACHE_SIZE:
        cache.popitem(last=False)
    return plan, report
