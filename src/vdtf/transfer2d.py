"""Two-dimensional transfer functions over (value, gradient magnitude) (Correa & Ma, TVCG 2011).

A 2D transfer function classifies a sample by its normalized value ``x = v'`` and its normalized
gradient magnitude ``y = g'`` (:attr:`vdtf.Volume.gradient_range`): ``A(x, y; θ)``. Tabulated at
the centres of ``(Nv, Ng)`` bins it gives an ``(Nv, Ng)`` opacity table; a sample in value bin
``b`` and gradient bin ``c`` takes ``A[b, c]`` (docs/design.md §2 in each axis). Both
renderers work on the flattened table, bin ``b·Ng + c``.

A 1D :class:`~vdtf.TransferFunction` is accepted wherever a 2D one is: it does not depend on the
gradient, so its table is its 1D table broadcast along the gradient axis
(:func:`opacity_table_2d`).

This module is numpy only.
"""

from __future__ import annotations

import numpy as np

from .transfer import TransferFunctionBase, bin_centers, table
from .validation import (MAX_POSITIONS, check_bins_2d, check_instance, check_int, check_real,
                         real_array)

__all__ = ["TransferFunction2D", "GaussianMixture2D", "opacity_table_2d", "table_2d",
           "bin_centers_2d", "is_2d", "types_2d"]

_ZMAX = 40.0  # as in vdtf.transfer: exp(-z²/2) is exactly 0 beyond it


def bin_centers_2d(bins):
    """The ``(Nv, Ng)`` bin centres as two float64 arrays ``(x, y)`` of shapes ``(Nv,)`` and
    ``(Ng,)``: ``(b + ½)/Nv`` and ``(c + ½)/Ng``.

    Examples
    --------
    >>> x, y = bin_centers_2d((4, 2))
    >>> x.tolist(), y.tolist()
    ([0.125, 0.375, 0.625, 0.875], [0.25, 0.75])
    """
    nv, ng = check_bins_2d(bins)
    return bin_centers(nv), bin_centers(ng)


def _grid_or_points(bins):
    """``(points (M, 2), shape)``: the bin-centre grid for a pair of counts (shape ``(Nv, Ng)``),
    or given ``(M, 2)`` positions (shape ``(M,)``)."""
    if isinstance(bins, np.ndarray) and bins.ndim == 2:
        pts = real_array(bins, "bins", what="an (M, 2) array of (value, gradient) positions")
        if pts.shape[1] != 2 or not 1 <= pts.shape[0] <= MAX_POSITIONS:
            raise ValueError(f"bins given as positions must have shape (M, 2) with "
                             f"1 <= M <= {MAX_POSITIONS}, got {pts.shape}")
        return pts, (pts.shape[0],)
    x, y = bin_centers_2d(bins)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel()]), (x.size, y.size)


class TransferFunction2D(TransferFunctionBase):
    """Base of the opacity transfer functions over (value, gradient magnitude) (``ndim`` 2).

    Subclasses provide the unclipped opacity ``Â(x, y)`` at ``(M, 2)`` points and its
    Jacobian; :class:`vdtf.transfer.TransferFunctionBase` clips to ``[0, 1]``, validates
    parameters, builds the tables and colours and writes JSON, in the same format as the 1D
    transfer functions. Transfer functions are immutable.

    Not a :class:`vdtf.TransferFunction` (nor the reverse): a call that takes only a 1D
    transfer function rejects a 2D one with a ``TypeError`` naming the argument. Both derive
    from :class:`vdtf.transfer.TransferFunctionBase`.

    Parameters
    ----------
    colormap : None, str or array_like, optional
        Colour over the value axis (see :class:`vdtf.transfer.TransferFunctionBase`).

    Notes
    -----
    ``opacity(bins)`` and ``jacobian(bins)`` take ``bins = (Nv, Ng)`` (default
    ``(256, 64)``; float64 ``(Nv, Ng)`` and ``(Nv, Ng, P)``) or ``(M, 2)`` normalized positions
    (``(M,)`` and ``(M, P)``); ``table(bins)`` takes a pair only. ``colors(bins)`` is the
    colour map over the value axis, the same for every gradient bin.
    """

    ndim = 2
    _kind = "2D transfer function"
    _default_bins = (256, 64)
    _registry: dict = {}
    #: Number of parameters of each component.
    per_component = 0

    def _points(self, bins):
        return _grid_or_points(bins)


def _vector(value, name, **bounds):
    arr = real_array(value, name, ndim=1, atleast_1d=True, **bounds)
    arr.setflags(write=False)
    return arr


def _pairs(value, name, **bounds):
    arr = real_array(value, name, **bounds)
    if arr.ndim == 1 and arr.size == 2:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (K, 2) (value, gradient per component), got "
                         f"shape {arr.shape}")
    arr = arr + 0.0
    arr.setflags(write=False)
    return arr


class GaussianMixture2D(TransferFunction2D):
    """A mixture of axis-aligned 2D Gaussian bells over (value, gradient magnitude).

    ``A(x, y) = clip(Σ_i a_i·exp(−(x − μx_i)²/(2σx_i²) − (y − μy_i)²/(2σy_i²)), 0, 1)``,
    the 2D form of paper eq. 9 (TVCG 2011) on the normalized axes ``x = v'``, ``y = g'``.

    Parameters
    ----------
    means : array_like, shape (K, 2)
        Centres ``(μx_i, μy_i)`` (finite; may lie outside ``[0, 1]``).
    sigmas : array_like, shape (K, 2)
        Widths ``(σx_i, σy_i) > 0``.
    amplitudes : array_like, shape (K,)
        Peaks ``a_i`` in ``[0, 1]``.
    colormap : None, str or array_like, optional
        Colour over the value axis (see :meth:`colors`).

    Raises
    ------
    TypeError
        If an argument is not numeric.
    ValueError
        For wrong shapes, lengths that differ, no component, non-finite values, a sigma
        ``<= 0`` or an amplitude outside ``[0, 1]``.

    Notes
    -----
    The parameters of component ``i`` are ``[μx_i, μy_i, σx_i, σy_i, a_i]`` (``P = 5K``). With
    ``g_i`` the bell at ``(x, y)``, ``zx = (x − μx)/σx`` and ``zy = (y − μy)/σy``, the
    Jacobian is analytic:
    ``∂A/∂μx = a g zx/σx``, ``∂A/∂μy = a g zy/σy``, ``∂A/∂σx = a g zx²/σx``,
    ``∂A/∂σy = a g zy²/σy``, ``∂A/∂a = g`` (zero where the clip is active).

    Examples
    --------
    >>> tf = GaussianMixture2D([[0.5, 0.8]], [[0.1, 0.2]], [0.7])
    >>> tf.opacity((4, 2)).shape, tf.n_params
    ((4, 2), 5)
    >>> float(tf.opacity(np.array([[0.5, 0.8]]))[0])
    0.7
    """

    _required_keys = ("means", "sigmas", "amplitudes")
    per_component = 5

    def __init__(self, means, sigmas, amplitudes, *, colormap=None):
        m = _pairs(means, "means")
        s = _pairs(sigmas, "sigmas", gt=0.0)
        a = _vector(amplitudes, "amplitudes", ge=0.0, le=1.0)
        if not m.shape[0] == s.shape[0] == a.size:
            raise ValueError(f"means, sigmas and amplitudes must describe the same number of "
                             f"components, got {m.shape[0]}, {s.shape[0]} and {a.size}")
        if a.size == 0:
            raise ValueError("a GaussianMixture2D needs at least 1 component, got 0")
        super().__init__(colormap=colormap)
        self._means, self._sigmas, self._amplitudes = m, s, a

    @property
    def means(self):
        """``(K, 2)`` centres (value, gradient), read-only."""
        return self._means

    @property
    def sigmas(self):
        """``(K, 2)`` widths (value, gradient), read-only."""
        return self._sigmas

    @property
    def amplitudes(self):
        """``(K,)`` peaks, read-only."""
        return self._amplitudes

    @property
    def n_components(self) -> int:
        """Number of bells ``K``."""
        return int(self._amplitudes.size)

    @property
    def params(self):
        """``θ = [μx_0, μy_0, σx_0, σy_0, a_0, μx_1, ...]``, float64 ``(5K,)``."""
        return np.column_stack([self._means, self._sigmas, self._amplitudes]).ravel()

    @property
    def param_names(self):
        names = []
        for i in range(self.n_components):
            names += [f"mean[{i}].value", f"mean[{i}].gradient", f"sigma[{i}].value",
                      f"sigma[{i}].gradient", f"amplitude[{i}]"]
        return names

    def param_domain(self):
        """``(lo, hi, lo_open)`` arrays ``(5K,)``: means free, sigmas > 0, amplitudes in
        ``[0, 1]``."""
        k = self.n_components
        lo = np.tile([-np.inf, -np.inf, 0.0, 0.0, 0.0], k)
        hi = np.tile([np.inf, np.inf, np.inf, np.inf, 1.0], k)
        return lo, hi, np.tile([False, False, True, True, False], k)

    def default_bounds(self):
        """Optimization bounds: means in ``[0, 1]``, sigmas in ``[1e-3, 1]``, amplitudes in
        ``[0, 1]``."""
        k = self.n_components
        return np.tile([0.0, 0.0, 1e-3, 1e-3, 0.0], k), np.tile([1.0] * 5, k)

    def start_bounds(self):
        """The E_C bounds around this start (as :func:`vdtf.energy.start_bounds` for 1D):
        each bell keeps its place ``μ ± σ`` and its widths within a factor 2; peaks free in
        ``[0, 1]``."""
        m, s, k = self._means, self._sigmas, self.n_components
        lo = np.column_stack([m - s, 0.5 * s, np.zeros(k)]).ravel()
        hi = np.column_stack([m + s, np.minimum(2.0 * s, 1e3), np.ones(k)]).ravel()
        return lo, hi

    def fd_scales(self):
        """Natural scale of each parameter: the bell's width for a mean or a width, 1 for a
        peak (sizes finite-difference steps)."""
        s = self._sigmas
        return np.column_stack([s, s, np.ones(self.n_components)]).ravel()

    def _from_params(self, theta):
        t = theta.reshape(-1, 5)
        return GaussianMixture2D(t[:, 0:2], t[:, 2:4], t[:, 4], colormap=self._colormap)

    def _bells(self, pts):
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            zx = (pts[:, 0:1] - self._means[None, :, 0]) / self._sigmas[None, :, 0]
            zy = (pts[:, 1:2] - self._means[None, :, 1]) / self._sigmas[None, :, 1]
        zx = np.clip(zx, -_ZMAX, _ZMAX)
        zy = np.clip(zy, -_ZMAX, _ZMAX)
        return zx, zy, np.exp(-0.5 * (zx * zx + zy * zy))

    def _raw(self, pts):
        return self._bells(pts)[2] @ self._amplitudes

    def _raw_jacobian(self, pts):
        zx, zy, g = self._bells(pts)
        ag = g * self._amplitudes[None, :]
        sx, sy = self._sigmas[None, :, 0], self._sigmas[None, :, 1]
        jac = np.empty((pts.shape[0], self.n_components, 5))
        jac[:, :, 0] = ag * zx / sx
        jac[:, :, 1] = ag * zy / sy
        jac[:, :, 2] = ag * zx * zx / sx
        jac[:, :, 3] = ag * zy * zy / sy
        jac[:, :, 4] = g
        return jac.reshape(pts.shape[0], 5 * self.n_components)

    def components(self, bins=(256, 64)):
        """Each bell's own opacity ``a_i·g_i`` at the bin centres, float64 ``(Nv, Ng, K)``
        (unclipped; the responsibilities of the component shares are built from it)."""
        pts, shape = _grid_or_points(bins)
        return (self._bells(pts)[2] * self._amplitudes[None, :]).reshape(
            shape + (self.n_components,))

    def add_component(self, mean, sigma, amplitude):
        """A new mixture with one more bell ``(mean (2,), sigma (2,), amplitude)``."""
        m = _pairs(mean, "mean")
        s = _pairs(sigma, "sigma", gt=0.0)
        a = check_real(amplitude, "amplitude", ge=0.0, le=1.0)
        if m.shape[0] != 1 or s.shape[0] != 1:
            raise ValueError("mean and sigma must be one (value, gradient) pair each")
        return GaussianMixture2D(np.vstack([self._means, m]), np.vstack([self._sigmas, s]),
                                 np.append(self._amplitudes, a), colormap=self._colormap)

    def remove_component(self, i):
        """A new mixture without bell ``i``.

        Raises
        ------
        IndexError
            If ``i`` is out of range.
        ValueError
            If it is the only bell.
        """
        i = check_int(i, "i")
        k = self.n_components
        if not -k <= i < k:
            raise IndexError(f"i must be a component index in [{-k}, {k - 1}], got {i}")
        if k == 1:
            raise ValueError("cannot remove the only component (i=0)")
        keep = np.arange(k) != (i % k)
        return GaussianMixture2D(self._means[keep], self._sigmas[keep], self._amplitudes[keep],
                                 colormap=self._colormap)

    @classmethod
    def from_mixture(cls, tf, gradient_mean=0.5, gradient_sigma=10.0):
        """A 2D mixture from a 1D :class:`~vdtf.GaussianMixture`: each bell keeps its value
        mean, width and peak, with ``gradient_mean`` and ``gradient_sigma`` on the gradient axis
        (a wide sigma gives nearly the 1D transfer function)."""
        from .transfer import GaussianMixture

        check_instance(tf, "tf", GaussianMixture, what="a vdtf.GaussianMixture")
        k = tf.n_components
        gm = check_real(gradient_mean, "gradient_mean")
        gs = check_real(gradient_sigma, "gradient_sigma", gt=0.0)
        return cls(np.column_stack([tf.means, np.full(k, gm)]),
                   np.column_stack([tf.sigmas, np.full(k, gs)]), tf.amplitudes,
                   colormap=tf.colormap)

    def __repr__(self):
        return (f"GaussianMixture2D(means={self._means.tolist()}, "
                f"sigmas={self._sigmas.tolist()}, "
                f"amplitudes={[float(v) for v in self._amplitudes]}{self._colormap_suffix()})")


def types_2d() -> tuple:
    """The ``type`` names of the 2D transfer functions in JSON (e.g. ``"GaussianMixture2D"``)."""
    return tuple(sorted(TransferFunction2D._registry))


def is_2d(tf) -> bool:
    """Whether ``tf`` is a 2D transfer function."""
    return isinstance(tf, TransferFunction2D)


def table_2d(value, bins, name, *, unit_interval=False):
    """A float64 ``(Nv, Ng)`` table over the 2D bins: :func:`vdtf.transfer.table` with
    ``bins`` a pair.

    ``value`` is a :class:`TransferFunction2D` (tabulated at the bin centres), a 1D
    :class:`~vdtf.TransferFunction` (its ``(Nv,)`` table broadcast along the gradient axis), or
    an array of shape ``(Nv, Ng)`` (or ``(Nv,)``, broadcast likewise) of finite numbers (in
    ``[0, 1]`` with ``unit_interval``). Messages name the argument ``name``.

    Raises
    ------
    TypeError
        If ``bins`` is not a pair (:func:`vdtf.validation.check_bins_2d`; a single integer
        included) or ``value`` is of the wrong type.
    ValueError
        As for :func:`vdtf.transfer.table`.

    Examples
    --------
    >>> from vdtf import GaussianMixture
    >>> t = table_2d(GaussianMixture([0.5], [0.1], [1.0]), (4, 3), "tf")
    >>> t.shape, bool((t[:, 0] == t[:, 2]).all())
    ((4, 3), True)
    """
    return table(value, check_bins_2d(bins), name, unit_interval=unit_interval)


def opacity_table_2d(tf, bins):
    """The opacity ``A[b, c]`` at the 2D bin centres, float64 ``(Nv, Ng)`` (:func:`table_2d`
    with the argument named ``tf`` and values in ``[0, 1]``)."""
    return table_2d(tf, bins, "tf", unit_interval=True)
