"""The visibility histogram: how much each scalar value contributes to an image (paper §3).

Classes
-------
HistogramBase
    The contract of every visibility histogram, 1D and 2D (:class:`vdtf.VisibilityHistogram2D`):
    ``values``, ``total``, ``normalized()``, ``edges``, ``component_shares``, ``to_dict``,
    ``to_csv``, ``plot``, ``method``, ``info`` and ``ndim``.
VisibilityHistogram
    Visibility per value bin (``ndim == 1``, paper eq. 4).
"""

from __future__ import annotations

import numpy as np

from .validation import MAX_BINS, MIN_BINS, check_value_range, real_array

__all__ = ["HistogramBase", "VisibilityHistogram"]


class HistogramBase:
    """The contract of a visibility histogram, 1D or 2D (paper eqs. 2 and 4).

    ``values`` holds the summed visibility ``c_k = T_k·α_k`` of the samples in each bin, over
    all pixels, in *pixel units*: ``values.sum()`` is the summed alpha of the image rendered
    with the same inputs (docs/design.md §2). The bins are value bins (:class:`VisibilityHistogram`,
    ``ndim == 1``) or (value, gradient magnitude) bins (:class:`vdtf.VisibilityHistogram2D`,
    ``ndim == 2``, TVCG 2011).

    Parameters
    ----------
    values : numpy.ndarray
        The visibilities, float64, already checked by the subclass (made read-only here).
    value_range : tuple of float
        ``(lo, hi)`` of the volume's value normalization, in data units.
    method : str, optional
        Which computation produced it (``"reference"``, ``"scatter"``, ``"gather"``,
        ``"compute"``).
    tf : TransferFunctionBase, optional
        The transfer function it was measured under (used by :meth:`plot` and
        :meth:`component_shares`).
    volume : Volume, optional
        The volume it was measured on (used by :meth:`plot` for the data histogram).
    info : dict, optional
        Extra facts about the computation (slice count, sample count, timings).

    Attributes
    ----------
    ndim : int
        1 or 2: the number of bin axes (``values.ndim``).
    value_range, method, tf, volume, info
        As given.

    Notes
    -----
    Written once here: :attr:`values`, :attr:`shape`, :attr:`total`, :meth:`normalized`,
    :attr:`value_edges`, :attr:`edges`, :meth:`component_shares`, :meth:`to_dict`, :meth:`to_csv`,
    :meth:`plot` and ``repr``. A subclass checks ``values`` and names what differs: the
    edges of its axes beyond the value axis (``_axes``, each with an ``<axis>_range``
    attribute), its shares function (``_shares``) and its plot function (``_plot``).
    """

    #: Number of bin axes; set by the subclasses.
    ndim: int = 0
    #: The name of the :mod:`vdtf.plot` function that draws it.
    _plot = ""

    def __init__(self, values, value_range, *, method="reference", tf=None, volume=None,
                 info=None):
        values.setflags(write=False)
        self._values = values
        self.value_range = check_value_range(value_range)
        self.method = str(method)
        self.tf = tf
        self.volume = volume
        self.info = dict(info or {})

    # ---- what differs -------------------------------------------------------------------

    def _axes(self):
        """``[(name, edges), ...]``: the bin edges of each axis beyond the value axis (none in
        1D), in data units."""
        return []

    def _shares(self, normalized, tf):
        """The component shares of a normalized VH under ``tf``."""
        raise NotImplementedError

    # ---- values -------------------------------------------------------------------------

    @property
    def values(self) -> np.ndarray:
        """Visibility per bin, float64, in pixel units (read-only)."""
        return self._values

    @property
    def shape(self) -> tuple:
        """The shape of :attr:`values`: ``(N,)`` or ``(Nv, Ng)``."""
        return self._values.shape

    @property
    def bins(self):
        """The bins: their number ``N`` (an int) in 1D, ``(Nv, Ng)`` in 2D."""
        return self._values.size if self.ndim == 1 else self._values.shape

    @property
    def total(self) -> float:
        """``Σ VH``: the summed alpha of the image, in pixels."""
        return float(self._values.sum())

    def normalized(self) -> np.ndarray:
        """The VH divided by its total so that it sums to 1 (all zeros if the total is 0)."""
        t = self.total
        if t <= 0.0:
            return np.zeros_like(self._values)
        return self._values / t

    @staticmethod
    def _edges(lohi, n):
        """``n + 1`` equal bin edges over ``lohi = (lo, hi)``: ``lo + (hi - lo)·k/n``."""
        lo, hi = lohi
        return lo + (hi - lo) * np.arange(n + 1) / n

    @property
    def value_edges(self) -> np.ndarray:
        """Value bin edges in data units, ``(Nv + 1,)``: ``lo + (hi - lo)·k/Nv``."""
        return self._edges(self.value_range, self._values.shape[0])

    @property
    def edges(self):
        """Bin edges in data units: ``(N + 1,)`` in 1D (:attr:`value_edges`); in 2D the tuple
        ``(value_edges (Nv + 1,), gradient_edges (Ng + 1,))``."""
        axes = self._axes()
        if not axes:
            return self.value_edges
        return (self.value_edges,) + tuple(e for _, e in axes)

    # ---- the shares of the components ---------------------------------------------------

    def component_shares(self, tf=None):
        """The share of the visibility that falls to each component of a Gaussian mixture.

        ``share_j = Σ_b VHn[b]·r_j[b]`` with the responsibilities
        ``r_j[b] = a_j·g_j(x_b)/Σ_i a_i·g_i(x_b)`` at the bin centres (0 where every bell is 0):
        where bells overlap, a bin's visibility is split in proportion to their opacities
        (:func:`vdtf.shares.component_shares`, :func:`vdtf.shares.component_shares_2d`; the
        shares the visibility target of the energy compares, docs/design.md §3).

        Parameters
        ----------
        tf : GaussianMixture or GaussianMixture2D, optional
            Default: the transfer function the histogram was measured with.

        Returns
        -------
        numpy.ndarray
            float64 ``(K,)``, summing to 1 when something is visible (0 otherwise).

        Raises
        ------
        ValueError
            If no ``tf`` is given and the histogram does not know its own.

        Examples
        --------
        >>> import numpy as np, vdtf
        >>> tf = vdtf.GaussianMixture([0.25, 0.75], [0.05, 0.05], [0.5, 0.5])
        >>> vh = vdtf.VisibilityHistogram(np.array([3.0, 0.0, 0.0, 1.0]), (0, 1), tf=tf)
        >>> vh.component_shares().round(6).tolist()
        [0.75, 0.25]
        """
        tf = self.tf if tf is None else tf
        if tf is None:
            raise ValueError("component_shares needs the transfer function (tf=): this "
                             "histogram does not know the one it was measured with")
        return self._shares(self.normalized(), tf)

    # ---- export -------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """A JSON-ready dict: the method, the ranges, the bin edges (``edges`` in 1D;
        ``value_edges`` and ``gradient_edges`` in 2D), the values (rows: value bins), the
        normalized values and the total."""
        axes = self._axes()
        d = {"method": self.method, "value_range": list(self.value_range)}
        d.update((f"{axis}_range", list(getattr(self, f"{axis}_range"))) for axis, _ in axes)
        d["value_edges" if axes else "edges"] = self.value_edges.tolist()
        d.update((f"{axis}_edges", e.tolist()) for axis, e in axes)
        d["values"] = self._values.tolist()
        d["normalized"] = self.normalized().tolist()
        d["total"] = self.total
        return d

    def to_csv(self, path) -> None:
        """Write one row per bin: its edges on each axis, its visibility and its normalized
        visibility.

        1D: ``lo,hi,visibility,normalized``; 2D: ``value_lo,value_hi,gradient_lo,gradient_hi,
        visibility,normalized`` (value bins outer, gradient bins inner).

        Parameters
        ----------
        path : str, os.PathLike or file
            Where to write (as :func:`numpy.savetxt`).
        """
        axes = [("value", self.value_edges)] + self._axes()
        index = np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij")
        columns, header = [], []
        for (axis, e), i in zip(axes, index):
            i = i.ravel()
            columns += [e[i], e[i + 1]]
            header += [f"{axis}_lo", f"{axis}_hi"] if len(axes) > 1 else ["lo", "hi"]
        columns += [self._values.ravel(), self.normalized().ravel()]
        header += ["visibility", "normalized"]
        np.savetxt(path, np.column_stack(columns), delimiter=",", header=",".join(header),
                   comments="", fmt="%.10g")

    def plot(self, ax=None, tf=None, data_histogram=True, **kwargs):
        """Draw the VH: as the paper's Fig. 1 in 1D (:func:`vdtf.plot.plot_histogram`), as an
        image under the transfer function's contours beside the data's 2D histogram in 2D
        (:func:`vdtf.plot.plot_histogram_2d`).

        Returns
        -------
        What the plot function returns (the matplotlib axes).
        """
        from . import plot

        draw = getattr(plot, self._plot)
        return draw(self, ax=ax, tf=tf, data_histogram=data_histogram, **kwargs)

    def __repr__(self):
        extra = "".join(f", {axis}_range={getattr(self, f'{axis}_range')}"
                        for axis, _ in self._axes())
        return (f"{type(self).__name__}(bins={self.bins}, total={self.total:.6g}, "
                f"method={self.method!r}, value_range={self.value_range}{extra})")


class VisibilityHistogram(HistogramBase):
    """Visibility of each scalar bin from one viewpoint (paper eq. 2 and 4).

    ``values[b]`` is the summed visibility ``c_k = T_k·α_k`` of every sample in bin ``b``,
    over all pixels, in *pixel units*: ``values.sum()`` equals the summed alpha of the image
    rendered with the same inputs (docs/design.md §2).

    Parameters
    ----------
    values : array_like, shape (N,)
        Visibility per bin, ``2 <= N <= 65536`` (the bin-count limit of
        :mod:`vdtf.validation`), finite and ``>= 0``; converted to float64.
    value_range : tuple of float
        ``(lo, hi)`` of the volume's normalization, in data units, finite with ``lo < hi``
        and a finite ``hi - lo``; the bin edges are ``lo + (hi - lo)·k/N``.
    method : str, optional
        Which computation produced it (``"reference"``, ``"scatter"``, ``"gather"``,
        ``"compute"``).
    tf : TransferFunction, optional
        The transfer function it was measured under (used by :meth:`plot`).
    volume : Volume, optional
        The volume it was measured on (used by :meth:`plot` for the data histogram).
    info : dict, optional
        Extra facts about the computation (slice count, sample count, timings).

    Raises
    ------
    TypeError
        If ``values`` or ``value_range`` is not made of real numbers (bools included).
    ValueError
        If ``values`` is not 1-D with 2 to 65536 finite, non-negative bins, or
        ``value_range`` is not two finite numbers ``lo < hi``.

    Examples
    --------
    >>> import numpy as np
    >>> vh = VisibilityHistogram(np.array([1.0, 3.0, 0.0, 0.0]), (0.0, 255.0))
    >>> vh.normalized()
    array([0.25, 0.75, 0.  , 0.  ])
    >>> vh.edges[:2]
    array([ 0.  , 63.75])

    Notes
    -----
    The shared contract (``values``, ``total``, ``normalized()``, ``edges``,
    ``component_shares``, ``to_dict``, ``to_csv``, ``plot``, ``method``, ``info``, ``ndim``)
    is :class:`HistogramBase`'s; this class adds :attr:`centers` and :meth:`interval`.
    """

    ndim = 1
    _plot = "plot_histogram"

    def __init__(self, values, value_range, *, method="reference", tf=None, volume=None,
                 info=None):
        values = real_array(values, "values", ndim=1, min_size=MIN_BINS, max_size=MAX_BINS,
                            ge=0.0, what="a 1-D array of finite visibilities >= 0, one a bin")
        super().__init__(values, value_range, method=method, tf=tf, volume=volume, info=info)

    @property
    def centers(self) -> np.ndarray:
        """Bin centres in data units, ``(N,)``."""
        e = self.edges
        return 0.5 * (e[:-1] + e[1:])

    def interval(self, lo, hi, *, normalized=True) -> float:
        """Visibility of the bins whose centres lie in ``[lo, hi]`` (data units).

        With ``normalized=True`` (default) it is the share of the image's opacity that the
        interval receives.
        """
        v = self.normalized() if normalized else self._values
        c = self.centers
        return float(v[(c >= lo) & (c <= hi)].sum())

    def _shares(self, normalized, tf):
        from .shares import component_shares

        return component_shares(normalized, tf)
