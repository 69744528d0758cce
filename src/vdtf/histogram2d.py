"""The 2D visibility histogram over (value, gradient magnitude) (Correa & Ma, TVCG 2011)."""

from __future__ import annotations

import numpy as np

from .histogram import HistogramBase, VisibilityHistogram
from .transfer import TransferFunction
from .validation import (MAX_BINS_2D, MAX_GRADIENT_BINS, MIN_BINS, check_value_range,
                         real_array)

__all__ = ["VisibilityHistogram2D"]


class VisibilityHistogram2D(HistogramBase):
    """Visibility of each (value, gradient magnitude) bin from one viewpoint.

    ``values[b, c]`` is the summed visibility ``c_k = T_k·α_k`` (paper eq. 4) of every sample
    whose value falls in bin ``b`` and whose gradient magnitude falls in bin ``c``, over all
    pixels, in pixel units: ``values.sum()`` is the image's summed alpha, and summing over the
    gradient axis gives the 1D VH (:meth:`marginal`).

    Parameters
    ----------
    values : array_like, shape (Nv, Ng)
        Finite, ``>= 0``; ``Nv >= 2``, ``2 <= Ng <= 1024``, ``Nv·Ng <= 65536``.
    value_range : (float, float)
        The volume's value normalization ``(lo, hi)`` (data units).
    gradient_range : (float, float)
        The volume's gradient normalization (:attr:`vdtf.Volume.gradient_range`, data units per
        world unit).
    method, tf, volume, info
        As :class:`vdtf.VisibilityHistogram` (:class:`vdtf.histogram.HistogramBase`).

    Raises
    ------
    TypeError
        If ``values`` or a range is not made of real numbers.
    ValueError
        If ``values`` is not 2-D with finite, non-negative entries within the bin limits, or
        a range is not two finite numbers ``lo < hi``.

    Notes
    -----
    The shared contract (``values``, ``total``, ``normalized()``, ``value_edges``,
    ``component_shares``, ``to_dict``, ``to_csv``, ``plot``, ``method``, ``info``, ``ndim``)
    is :class:`vdtf.histogram.HistogramBase`'s; this class adds the gradient axis.

    Examples
    --------
    >>> vh = VisibilityHistogram2D(np.array([[1.0, 1.0], [0.0, 2.0]]), (0, 1), (0, 4))
    >>> vh.total, vh.marginal().values.tolist(), vh.marginal("gradient").tolist()
    (4.0, [2.0, 2.0], [1.0, 3.0])
    >>> vh.gradient_edges.tolist()
    [0.0, 2.0, 4.0]
    """

    ndim = 2
    _plot = "plot_histogram_2d"

    def __init__(self, values, value_range, gradient_range, *, method="reference", tf=None,
                 volume=None, info=None):
        values = real_array(values, "values", ndim=2, ge=0.0,
                            what="a 2-D array (Nv, Ng) of finite visibilities >= 0")
        nv, ng = values.shape
        if nv < MIN_BINS or not MIN_BINS <= ng <= MAX_GRADIENT_BINS or nv * ng > MAX_BINS_2D:
            raise ValueError(f"values must have shape (Nv, Ng) with Nv >= {MIN_BINS}, "
                             f"{MIN_BINS} <= Ng <= {MAX_GRADIENT_BINS} and Nv·Ng <= "
                             f"{MAX_BINS_2D}, got {values.shape}")
        super().__init__(values, value_range, method=method, tf=tf, volume=volume, info=info)
        self.gradient_range = check_value_range(gradient_range, "gradient_range")

    @property
    def gradient_edges(self) -> np.ndarray:
        """Gradient-magnitude bin edges (data units per world unit), ``(Ng + 1,)``."""
        return self._edges(self.gradient_range, self._values.shape[1])

    def marginal(self, axis="value"):
        """The visibility per value bin (a 1D :class:`vdtf.VisibilityHistogram`, summed over
        the gradient axis), or with ``axis="gradient"`` the float64 ``(Ng,)`` visibility per
        gradient bin.

        Raises
        ------
        ValueError
            For another ``axis``.
        """
        if axis == "value":
            return VisibilityHistogram(self._values.sum(axis=1), self.value_range,
                                       method=self.method, volume=self.volume,
                                       tf=self.tf if isinstance(self.tf, TransferFunction)
                                       else None,
                                       info=self.info)
        if axis == "gradient":
            return self._values.sum(axis=0)
        raise ValueError(f"axis must be 'value' or 'gradient', got {axis!r}")

    def _axes(self):
        return [("gradient", self.gradient_edges)]

    def _shares(self, normalized, tf):
        from .shares import component_shares_2d

        return component_shares_2d(normalized, tf)
