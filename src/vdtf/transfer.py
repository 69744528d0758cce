"""Parametric opacity transfer functions on the normalized value axis (paper §4.1–4.2).

A transfer function (TF) maps a normalized scalar value ``x`` in ``[0, 1]`` (docs/design.md §2:
``x = clip((v - lo)/(hi - lo), 0, 1)``) to an opacity ``A(x)`` in ``[0, 1]``. Every TF here is a
function of a flat parameter vector ``θ`` (:attr:`TransferFunction.params`) and provides the
analytic Jacobian ``∂A/∂θ`` that the exact energy gradient (docs/design.md §4) needs. The
contract is :class:`TransferFunctionBase`, shared with the 2D transfer functions of
:mod:`vdtf.transfer2d`.

Bins follow design §2: with ``N`` bins, bin ``b`` holds the values ``[b/N, (b+1)/N)`` and its
opacity is the TF evaluated at the bin centre ``(b + 0.5)/N``.

Classes
-------
TransferFunctionBase
    The contract of every transfer function, 1D and 2D (:class:`vdtf.TransferFunction2D`):
    parameters, evaluation, Jacobian, tables, colours, JSON, ``ndim``.
TransferFunction
    Abstract base of the 1D transfer functions (``ndim == 1``).
GaussianMixture
    ``A(x) = clip(Σ_i a_i·exp(-(x - μ_i)²/(2σ_i²)), 0, 1)`` (paper eq. 9).
PiecewiseLinear
    Linear interpolation between fixed nodes; the parameters are the node values.
Box, Triangle
    The rectangular and triangular primitives the paper names in §4.1.
Sum
    ``A = clip(Σ_j A_j, 0, 1)`` of any transfer functions.

Functions
---------
colormap_table
    Colour table ``(N, 3)`` from a matplotlib colormap name, object, or an RGB(A) array.
table
    The one table over 1D bins ``N`` or 2D bins ``(Nv, Ng)`` of a transfer function (1D or 2D)
    or an array, with errors that name the argument.
opacity_table
    :func:`table` of an opacity (values in ``[0, 1]``), for 1D or 2D bins.
bin_centers
    The normalized bin centres ``(b + 0.5)/N``.

This module imports numpy only; matplotlib is imported inside :func:`colormap_table`, and only
when a colormap name or object has to be resolved.
"""

from __future__ import annotations

import abc
import difflib
import json
import numbers
import os
import sys
from collections.abc import Mapping

import numpy as np

from .validation import (MAX_BINS, MAX_POSITIONS, MIN_BINS, check_bins, check_bins_2d,
                         check_instance, check_int, check_real, describe, is_integer,
                         real_array)

__all__ = [
    "CATEGORICAL_COLORS",
    "check_colormap",
    "colormap_to_json",
    "Box",
    "GaussianMixture",
    "PiecewiseLinear",
    "Sum",
    "TransferFunction",
    "TransferFunctionBase",
    "Triangle",
    "bin_centers",
    "colormap_table",
    "opacity_table",
    "table",
]

# |z| = |x - μ|/σ beyond which exp(-z²/2) is exactly 0.0 in float64 (exp(-800) underflows);
# clipping z there changes no value and keeps z² and the Jacobian free of overflow.
_ZMAX = 40.0


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------

def _as_vector(value, name, **bounds):
    """Finite float64 1-D array (scalars become length 1), read-only, with -0.0 made 0.0."""
    arr = real_array(value, name, ndim=1, atleast_1d=True, **bounds)
    arr.setflags(write=False)
    return arr


def bin_centers(bins):
    """Normalized bin centres ``(b + 0.5)/N`` for ``b = 0 .. N-1`` (docs/design.md §2).

    Parameters
    ----------
    bins : int
        Number of bins ``N >= 2``.

    Returns
    -------
    numpy.ndarray
        float64 ``(N,)``.

    Raises
    ------
    TypeError
        If ``bins`` is not an integer.
    ValueError
        If ``bins`` lies outside [2, 65536] (:func:`vdtf.validation.check_bins`).

    Examples
    --------
    >>> bin_centers(4).tolist()
    [0.125, 0.375, 0.625, 0.875]
    """
    n = check_bins(bins)
    return (np.arange(n, dtype=np.float64) + 0.5) / n


def _positions(bins, name="bins"):
    """Evaluation positions: bin centres for an int, else a finite 1-D float64 array."""
    if is_integer(bins):
        return bin_centers(check_bins(bins, name))
    expected = (f"an int in [{MIN_BINS}, {MAX_BINS}] (number of bins) or a 1-D array of "
                f"normalized positions")
    if not isinstance(bins, (list, tuple, np.ndarray)) or (isinstance(bins, np.ndarray)
                                                            and bins.ndim == 0):
        raise TypeError(f"{name} must be {expected}, got {describe(bins)}")
    return real_array(bins, name, ndim=1, min_size=1, max_size=MAX_POSITIONS, what=expected)


def _check_color_array(value, name):
    """Validated (M, 3) or (M, 4) float64 array in [0, 1], read-only."""
    expected = "a colormap name or an (M, 3)/(M, 4) array of RGB(A) values in [0, 1]"
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be {expected}, got {describe(value)}")
    arr = real_array(value, name, ge=0.0, le=1.0, what=expected)
    if arr.ndim != 2 or arr.shape[1] not in (3, 4) or not 1 <= arr.shape[0] <= MAX_BINS:
        raise ValueError(f"{name} as an array must have shape (M, 3) or (M, 4) with "
                         f"1 <= M <= {MAX_BINS}, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def check_colormap(colormap):
    """The colormap attribute of a TF: None, a non-empty name, or an RGB(A) array (a
    registered matplotlib ``Colormap`` becomes its name, another one its 256-entry table)."""
    if colormap is None:
        return None
    if isinstance(colormap, str):
        if not colormap:
            raise ValueError("colormap name must be a non-empty string, got ''")
        return colormap
    mcolors = sys.modules.get("matplotlib.colors")
    if mcolors is not None and isinstance(colormap, mcolors.Colormap):
        # a Colormap object implies matplotlib is loaded already; keep something JSON can hold
        import matplotlib

        registered = matplotlib.colormaps.get(colormap.name)
        if registered is not None and registered == colormap:
            return colormap.name
        table = np.asarray(colormap(bin_centers(256)), dtype=np.float64)[:, :3]
        return _check_color_array(table, "colormap")
    return _check_color_array(colormap, "colormap")


def colormap_to_json(colormap):
    """A TF's colormap as JSON: None, a name, or a list of RGB rows."""
    if colormap is None or isinstance(colormap, str):
        return colormap
    return [[float(v) for v in row] for row in colormap]


def _json_value(value):
    """A field for JSON: an array as (nested) lists of Python numbers, a number as a Python
    float, anything else as it is."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (numbers.Real, np.floating)) and not isinstance(value, bool):
        return float(value)
    return value


def _colormap_repr(colormap):
    if colormap is None:
        return ""
    if isinstance(colormap, str):
        return f", colormap={colormap!r}"
    return f", colormap=<{colormap.shape[0]}x{colormap.shape[1]} array>"


def _list_repr(arr, limit=6):
    vals = [repr(float(v)) for v in arr]
    if len(vals) > limit:
        vals = vals[:3] + ["..."] + vals[-2:]
    return "[" + ", ".join(vals) + "]"


# what a transfer function read from JSON may hold: no more numbers per key than the most bins
# it can be drawn on (a colour table four columns of them), and no more text than they take
_JSON_MAX_VALUES = MAX_BINS
_JSON_MAX_CHARS = 16 * 2 ** 20


def _json_values(value):
    """How many numbers (or other leaves) a parsed JSON value holds, nested lists counted."""
    count, stack = 0, [value]
    while stack:
        item = stack.pop()
        if isinstance(item, (list, tuple)):
            stack.extend(item)
        elif isinstance(item, Mapping):
            stack.extend(item.values())
        else:
            count += 1
    return count


def _check_json_sizes(d, kind):
    for key, value in d.items():
        if key == "terms" or not isinstance(value, (list, tuple)):
            continue
        limit = 4 * _JSON_MAX_VALUES if key == "colormap" else _JSON_MAX_VALUES
        n = _json_values(value)
        if n > limit:
            raise ValueError(f"{kind} key {key!r} holds {n} values, more than the {limit} a "
                             f"transfer function may have (vdtf.validation.MAX_BINS = {MAX_BINS}"
                             f"{' RGBA rows' if key == 'colormap' else ''})")


def _check_keys(d, kind, required, optional=("colormap",)):
    for key in required:
        if key not in d:
            raise ValueError(f"{kind} dict is missing key {key!r} (expected keys "
                             f"{sorted(set(required) | set(optional) | {'type'})})")
    allowed = set(required) | set(optional) | {"type"}
    for key in d:
        if key not in allowed:
            raise ValueError(f"{kind} dict has unknown key {key!r} (expected keys "
                             f"{sorted(allowed)})")


# --------------------------------------------------------------------------------------------
# base classes
# --------------------------------------------------------------------------------------------

class TransferFunctionBase(abc.ABC):
    """The contract every transfer function satisfies, 1D and 2D alike.

    A transfer function maps a normalized sample to an opacity ``A(·; θ)`` in ``[0, 1]``: on
    the value axis ``x = v'`` (:class:`TransferFunction`, ``ndim == 1``, paper §4.1) or on
    (value, gradient magnitude) ``(x, y) = (v', g')`` (:class:`vdtf.TransferFunction2D`,
    ``ndim == 2``, TVCG 2011). It is a function of a flat parameter vector ``θ``
    (:attr:`params`), the vector the energy of paper eq. 8 is minimized over, and provides the
    analytic Jacobian ``∂A/∂θ`` that the exact gradient needs (docs/design.md §4).

    Parameters
    ----------
    colormap : None, str or array_like, optional
        Colour to go with the opacity, over the value axis: ``None`` (the renderer's
        default), a matplotlib colormap name (resolved lazily by :func:`colormap_table`, so an
        unknown name is reported only when it is used), or an ``(M, 3)``/``(M, 4)`` array of
        RGB(A) values in ``[0, 1]`` (see :func:`colormap_table` for how an array is
        resampled). A matplotlib ``Colormap`` object is stored by its name when it is the
        registered colormap of that name, else as its colours at 256 bin centres, so that it
        can be written to JSON. Kept by :meth:`with_params` and by the JSON round trip.

    Attributes
    ----------
    ndim : int
        1 for a transfer function of the value alone, 2 for one of (value, gradient
        magnitude). Code that takes either kind dispatches on it (or on
        ``isinstance(tf, TransferFunction)`` / ``isinstance(tf, TransferFunction2D)``, which
        stay disjoint).

    Notes
    -----
    Written once here: the clip ``A = clip(Â, 0, 1)`` of the subclass's unclipped function
    ``Â`` and the zeroed Jacobian rows where it is active (:meth:`opacity`,
    :meth:`jacobian`), the tables over bins (:meth:`table`, :meth:`colors`), the parameter
    checks (:meth:`with_params`) and JSON (:meth:`to_dict`, :meth:`from_dict`,
    :meth:`to_json`, :meth:`from_json`, :meth:`save`, :meth:`load`). A subclass provides
    :attr:`params`, :attr:`param_names`, :meth:`param_domain`, :meth:`default_bounds`,
    ``_points``, ``_raw``, ``_raw_jacobian`` and ``_from_params``, and names its JSON fields
    in ``_required_keys`` and ``_optional_keys`` (each a property and a constructor
    argument; a structure that is more than numbers, such as :class:`Sum`'s terms, overrides
    ``_fields`` and ``_from_fields``).

    Each family root (:class:`TransferFunction`, :class:`vdtf.TransferFunction2D`) keeps its
    own registry of ``type`` names for :meth:`from_dict`; called on this base,
    :meth:`from_dict` reads either kind.

    Transfer functions are immutable: :meth:`with_params` and helpers such as
    :meth:`GaussianMixture.add_component` return new objects. Equal transfer functions (same
    type, parameters, fixed structure and colormap) compare equal and hash alike.

    Examples
    --------
    >>> tf = GaussianMixture([0.5], [0.1], [0.8])
    >>> isinstance(tf, TransferFunctionBase), tf.ndim, tf.table(4).shape, tf.table((4, 2)).shape
    (True, 1, (4,), (4, 2))
    """

    #: 1 (value) or 2 (value, gradient magnitude); set by the family roots.
    ndim: int = 0
    #: How error messages call this family.
    _kind = "transfer function"
    #: What :meth:`opacity` and :meth:`jacobian` evaluate at when ``bins`` is not given.
    _default_bins = None
    #: The keys of :meth:`to_dict` beside ``type`` (checked by :meth:`from_dict`).
    _required_keys: tuple[str, ...] = ()
    _optional_keys: tuple[str, ...] = ("colormap",)
    #: The family roots, each with its own ``_registry``.
    _families: list = []

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "_registry" in cls.__dict__:
            TransferFunctionBase._families.append(cls)
            return
        registry = getattr(cls, "_registry", None)
        if registry is not None:
            registry[cls.__name__] = cls

    def __init__(self, *, colormap=None):
        self._colormap = check_colormap(colormap)

    # ---- to be provided by subclasses -------------------------------------------------------

    @property
    @abc.abstractmethod
    def params(self) -> np.ndarray:
        """Flat parameter vector ``θ``, float64 ``(P,)`` (a copy)."""

    @property
    @abc.abstractmethod
    def param_names(self) -> list[str]:
        """Names of the ``P`` entries of :attr:`params`, e.g. ``"mean[0]"``."""

    @abc.abstractmethod
    def param_domain(self):
        """Where each parameter is valid: ``(lo, hi, lo_open)``, arrays ``(P,)``.

        ``θ_i`` must lie in ``[lo_i, hi_i]``, and strictly above ``lo_i`` where ``lo_open_i``
        (a width must be > 0). :meth:`with_params` rejects anything outside; optimizers
        project onto it.
        """

    @abc.abstractmethod
    def default_bounds(self):
        """Box bounds ``(lo, hi)`` for optimization, each float64 ``(P,)``."""

    @abc.abstractmethod
    def _points(self, bins):
        """``(points, shape)``: where :meth:`opacity` evaluates for ``bins`` and the shape of
        its result."""

    @abc.abstractmethod
    def _raw(self, points):
        """Unclipped opacity at finite points -> ``(M,)``."""

    @abc.abstractmethod
    def _raw_jacobian(self, points):
        """Jacobian of :meth:`_raw` w.r.t. θ at the points -> ``(M, P)`` (a fresh array)."""

    @abc.abstractmethod
    def _from_params(self, theta):
        """New transfer function of the same type from a validated θ (colormap kept)."""

    # ---- evaluation ---------------------------------------------------------------------------

    @property
    def n_params(self) -> int:
        """Number of parameters ``P``."""
        return len(self.param_names)

    @property
    def colormap(self):
        """The colormap: ``None``, a matplotlib name, or a read-only ``(M, 3|4)`` array."""
        return self._colormap

    def opacity(self, bins=None):
        """Opacity at the bin centres, or at given positions.

        Parameters
        ----------
        bins : int, pair of int or array_like
            For a 1D transfer function an int ``2 <= N <= 65536``: evaluate at the bin
            centres ``(b + 0.5)/N`` (design §2); or a 1-D array of at most ``2**20``
            normalized positions (finite; values outside ``[0, 1]`` are allowed; an integer
            *array* is read as positions, not as bin indices). For a 2D transfer function a
            pair ``(Nv, Ng)`` (default ``(256, 64)``), or an ``(M, 2)`` array of
            (value, gradient) positions.

        Returns
        -------
        numpy.ndarray
            float64 in ``[0, 1]``: ``(N,)`` (1D), ``(Nv, Ng)`` or ``(M,)`` (2D).

        Raises
        ------
        TypeError
            If ``bins`` is of the wrong kind.
        ValueError
            If a count is out of range or the positions are not finite numbers of the right
            shape.

        See Also
        --------
        table : the bin-centre table for int or pair bins, of either kind.

        Examples
        --------
        >>> tf = GaussianMixture([0.5], [0.1], [0.8])
        >>> float(tf.opacity(np.array([0.5]))[0])
        0.8
        """
        points, shape = self._points(self._default_bins if bins is None else bins)
        return np.clip(self._raw(points), 0.0, 1.0).reshape(shape)

    def jacobian(self, bins=None):
        """Analytic Jacobian ``∂A/∂θ`` at the same positions as :meth:`opacity`.

        Parameters
        ----------
        bins : int, pair of int or array_like
            As for :meth:`opacity`.

        Returns
        -------
        numpy.ndarray
            float64 ``opacity(bins).shape + (P,)``; the last axis follows :attr:`param_names`.

        Raises
        ------
        TypeError, ValueError
            As for :meth:`opacity`.

        Notes
        -----
        ``A = clip(Â, 0, 1)``. Where the clip is active (``Â < 0`` or ``Â > 1``) ``A`` is locally
        constant and the row is zero. At the clip's kinks (``Â`` exactly 0 or 1) the derivative of
        ``Â`` is kept, i.e. the one-sided derivative from inside ``[0, 1]``. Kinks of the
        primitives themselves (a triangle's peak and feet) take the subgradient 0 where the
        one-sided derivatives have opposite signs.

        Examples
        --------
        >>> tf = GaussianMixture([0.5], [0.1], [0.8])
        >>> tf.jacobian(np.array([0.5])).tolist()   # ∂/∂μ, ∂/∂σ, ∂/∂a at the mean
        [[0.0, 0.0, 1.0]]
        """
        points, shape = self._points(self._default_bins if bins is None else bins)
        raw = self._raw(points)
        jac = np.array(self._raw_jacobian(points), dtype=np.float64)
        jac[(raw < 0.0) | (raw > 1.0), :] = 0.0
        return jac.reshape(tuple(shape) + (self.n_params,))

    def table(self, bins):
        """The opacity table over ``bins``: :func:`table` of this transfer function.

        Parameters
        ----------
        bins : int or (int, int)
            ``N`` (1D bins) or ``(Nv, Ng)`` (2D bins).

        Returns
        -------
        numpy.ndarray
            float64 ``(N,)`` or ``(Nv, Ng)`` in ``[0, 1]``; a 1D transfer function on 2D bins
            is broadcast along the gradient axis.

        Raises
        ------
        TypeError
            If ``bins`` is neither, or a 2D transfer function is given 1D bins.
        ValueError
            If a count is out of range.

        Examples
        --------
        >>> Box(0.0, 0.5).table(4).tolist()
        [1.0, 1.0, 0.0, 0.0]
        """
        return table(self, bins, "tf", unit_interval=True)

    def colors(self, bins=None, default="viridis"):
        """Colour table over the bins: the colormap over the value axis.

        Parameters
        ----------
        bins : int or (int, int)
            ``N`` (1D bins) or ``(Nv, Ng)`` (2D bins; default ``(256, 64)`` for a 2D transfer
            function).
        default : str or array_like, optional
            The colormap used when this transfer function has none. Default ``"viridis"``.

        Returns
        -------
        numpy.ndarray
            float64 ``(N, 3)``, or ``(Nv, Ng, 3)``: the same colour for every gradient bin (a
            sample's colour follows its material, its opacity its boundary).

        Raises
        ------
        TypeError, ValueError
            For bins that are neither an int nor a pair (:func:`table`), or an invalid
            ``default``.

        Examples
        --------
        >>> Box(0.0, 0.5, colormap=[[0, 0, 0], [1, 1, 1]]).colors((2, 3)).shape
        (2, 3, 3)
        """
        shape = _table_shape(self._default_bins if bins is None else bins)
        cmap = self._colormap if self._colormap is not None else default
        c = colormap_table(cmap, shape[0])
        if len(shape) == 2:
            c = np.repeat(c[:, None, :], shape[1], axis=1)
        return c

    # ---- parameters ---------------------------------------------------------------------------

    def with_params(self, theta):
        """A new transfer function of the same type with parameters ``θ``.

        Parameters
        ----------
        theta : array_like
            ``(P,)`` values in the order of :attr:`param_names`.

        Returns
        -------
        TransferFunctionBase
            Same type, same fixed structure and colormap.

        Raises
        ------
        TypeError
            If ``theta`` is not numeric.
        ValueError
            If ``theta`` has the wrong length, a NaN/inf entry, or an entry outside its domain
            (the message names the entry, e.g. ``theta[4] (sigma[1])``, and the value).

        Examples
        --------
        >>> tf = GaussianMixture([0.5], [0.1], [0.8])
        >>> tf.with_params([0.3, 0.05, 1.0])
        GaussianMixture(means=[0.3], sigmas=[0.05], amplitudes=[1.0])
        """
        names = self.param_names
        arr = real_array(theta, "theta", finite=False,
                         what=f"an array of {len(names)} real numbers")
        if arr.ndim != 1 or arr.size != len(names):
            shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
            raise ValueError(f"theta must be a 1-D array of {len(names)} values ({shown}), got "
                             f"shape {arr.shape}")
        lo, hi, lo_open = self.param_domain()
        nonfinite = np.flatnonzero(~np.isfinite(arr))
        if nonfinite.size:
            i = int(nonfinite[0])
            raise ValueError(f"theta[{i}] ({names[i]}) must be finite, got {float(arr[i])!r}")
        outside = np.flatnonzero((arr < lo) | (arr > hi) | (lo_open & (arr <= lo)))
        if outside.size:
            i = int(outside[0])
            left = "(" if lo_open[i] else "["
            right = ")" if hi[i] == np.inf else "]"
            raise ValueError(f"theta[{i}] ({names[i]}) must lie in "
                             f"{left}{float(lo[i])!r}, {float(hi[i])!r}{right}, "
                             f"got {float(arr[i])!r}")
        return self._from_params(arr + 0.0)

    # ---- serialization ------------------------------------------------------------------------

    def _fields(self) -> dict:
        """JSON fields other than ``type`` and ``colormap``: the properties named by
        ``_required_keys`` and ``_optional_keys``, as Python floats and (nested) lists."""
        keys = [k for k in self._required_keys + self._optional_keys if k != "colormap"]
        return {k: _json_value(getattr(self, k)) for k in keys}

    @classmethod
    def _from_fields(cls, d):
        """Instance from a dict whose keys were checked by the caller: the required keys in
        order as positional arguments, the optional ones present as keywords."""
        return cls(*(d[k] for k in cls._required_keys),
                   **{k: d[k] for k in cls._optional_keys if k in d})

    def to_dict(self) -> dict:
        """A JSON-ready dict: ``{"type": ..., <fields>..., "colormap": ...}``.

        Floats are Python floats, so ``json`` writes them with ``repr`` and reading them back is
        exact. The format is the same for 1D and 2D transfer functions; the ``type`` says
        which.

        Examples
        --------
        >>> Box(0.2, 0.4, 0.5).to_dict()
        {'type': 'Box', 'lo': 0.2, 'hi': 0.4, 'amplitude': 0.5, 'colormap': None}
        """
        d = {"type": type(self).__name__}
        d.update(self._fields())
        d["colormap"] = colormap_to_json(self._colormap)
        return d

    @classmethod
    def _family(cls):
        """The family root above ``cls`` (the class that holds its registry), or None for
        :class:`TransferFunctionBase` itself."""
        return next((k for k in cls.__mro__ if "_registry" in k.__dict__), None)

    @classmethod
    def from_dict(cls, d):
        """Rebuild a transfer function from :meth:`to_dict` output.

        Called on a family root (:class:`TransferFunction`, :class:`vdtf.TransferFunction2D`)
        it dispatches on ``d["type"]`` within that family; on :class:`TransferFunctionBase`
        within both; called on a subclass it also checks that the type matches.

        Parameters
        ----------
        d : Mapping
            As written by :meth:`to_dict`.

        Returns
        -------
        TransferFunctionBase

        Raises
        ------
        TypeError
            If ``d`` is not a mapping.
        ValueError
            If ``type`` is missing or unknown, a key is missing or unexpected (the message names
            the key), a value is invalid, or a key holds more numbers than
            :data:`vdtf.validation.MAX_BINS` (a colormap: 4 × that many).

        Examples
        --------
        >>> TransferFunction.from_dict({"type": "Triangle", "center": 0.5, "half_width": 0.25})
        Triangle(center=0.5, half_width=0.25, amplitude=1.0)
        """
        check_instance(d, "d", Mapping, what="a dict as written by to_dict()")
        kind = cls._kind
        if "type" not in d:
            raise ValueError(f"{kind} dict is missing key 'type'")
        root = cls._family()
        registry = {}
        for family in ([root] if root is not None else TransferFunctionBase._families):
            registry.update(family._registry)
        name = d["type"]
        sub = registry.get(name) if isinstance(name, str) else None
        if sub is None or getattr(sub, "__abstractmethods__", None):
            known = sorted(k for k, v in registry.items()
                           if not getattr(v, "__abstractmethods__", None))
            raise ValueError(f"unknown {kind} type {name!r} in key 'type' "
                             f"(known types: {', '.join(known)})")
        if not issubclass(sub, cls):
            raise ValueError(f"key 'type' is {name!r}, expected {cls.__name__!r}")
        _check_keys(d, name, sub._required_keys, sub._optional_keys)
        _check_json_sizes(d, name)
        return sub._from_fields(d)

    def to_json(self, *, indent=None) -> str:
        """JSON text of :meth:`to_dict` (exact round trip through :meth:`from_json`).

        Parameters
        ----------
        indent : int, optional
            Passed to :func:`json.dumps`.

        Returns
        -------
        str

        Examples
        --------
        >>> tf = GaussianMixture([0.1], [0.2], [0.3], colormap="bone")
        >>> TransferFunction.from_json(tf.to_json()) == tf
        True
        """
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def _dict_from_text(cls, text, path=None):
        """The JSON object in ``text``; the messages start with ``path`` (read by
        :meth:`load`) or name the argument ``s`` (:meth:`from_json`)."""
        lead, where = ("s is", "s must hold") if path is None else (f"{path}:", f"{path}: expected")
        if len(text) > _JSON_MAX_CHARS:
            size = str(len(text)) if path is None else f"more than {_JSON_MAX_CHARS}"
            raise ValueError(f"{lead} {size} characters of JSON; a {cls._kind} takes at most "
                             f"{_JSON_MAX_CHARS}")
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{lead} not valid JSON: {exc}") from exc
        except RecursionError:
            raise ValueError(f"{lead} JSON nested too deeply to be a {cls._kind}") from None
        if not isinstance(d, dict):
            raise ValueError(f"{where} a JSON object describing a {cls._kind}, got "
                             f"{type(d).__name__}")
        return d

    @classmethod
    def from_json(cls, s):
        """Rebuild a transfer function from :meth:`to_json` text.

        Parameters
        ----------
        s : str or bytes
            JSON text of one object.

        Returns
        -------
        TransferFunctionBase

        Raises
        ------
        TypeError
            If ``s`` is not text.
        ValueError
            If ``s`` is not valid JSON (or nested too deeply, or longer than 16 MiB), not an
            object, or not a valid transfer function dict.
        """
        check_instance(s, "s", (str, bytes, bytearray), what="JSON text (str)")
        return cls.from_dict(cls._dict_from_text(s))

    def save(self, path):
        """Write :meth:`to_json` (indented) to ``path`` as UTF-8.

        Parameters
        ----------
        path : str or os.PathLike
        """
        with open(os.fspath(path), "w", encoding="utf-8") as fh:
            fh.write(self.to_json(indent=2))
            fh.write("\n")

    @classmethod
    def load(cls, path):
        """Read a transfer function written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike

        Returns
        -------
        TransferFunctionBase

        Raises
        ------
        OSError
            If the file cannot be read.
        ValueError
            If the file is not UTF-8 JSON, holds more than 16 MiB of it, or is not a valid
            transfer function; the message starts with the path.
        """
        path = os.fspath(path)
        try:
            with open(path, encoding="utf-8") as fh:
                text = fh.read(_JSON_MAX_CHARS + 1)     # never more than a TF's JSON takes
        except UnicodeDecodeError as exc:
            raise ValueError(f"{path}: not UTF-8 text ({exc})") from None
        d = cls._dict_from_text(text, path)
        try:
            return cls.from_dict(d)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from exc

    # ---- comparison ---------------------------------------------------------------------------

    def _colormap_suffix(self) -> str:
        """``", colormap=..."`` for a ``repr`` (empty without a colormap)."""
        return _colormap_repr(self._colormap)

    def __eq__(self, other):
        if not isinstance(other, TransferFunctionBase):
            return NotImplemented
        return type(self) is type(other) and self.to_dict() == other.to_dict()

    def __hash__(self):
        return hash(self.to_json())


class TransferFunction(TransferFunctionBase):
    """Abstract opacity transfer function ``A(x; θ)`` on the normalized value axis (``ndim``
    1, paper §4.1–4.2).

    Subclasses define the unclipped function and its Jacobian at positions ``x``;
    :class:`TransferFunctionBase` clips to ``[0, 1]``, validates parameters, and handles JSON.

    Parameters
    ----------
    colormap : None, str or array_like, optional
        See :class:`TransferFunctionBase`.

    Notes
    -----
    The opacity is ``A(x) = clip(Â(x; θ), 0, 1)`` with ``Â`` the subclass's unclipped function;
    ``θ`` is :attr:`params`, the vector the energy of paper eq. 8 is minimized over.

    Not a :class:`vdtf.TransferFunction2D` (nor the reverse): both derive from
    :class:`TransferFunctionBase`.
    """

    ndim = 1
    _registry: dict[str, type] = {}

    @abc.abstractmethod
    def _param_domain(self):
        """(lo, hi, lo_open): arrays (P,) describing where each θ_i is valid."""

    def param_domain(self):
        """Where each parameter is valid: ``(lo, hi, lo_open)``, arrays ``(P,)``.

        ``θ_i`` must lie in ``[lo_i, hi_i]``, and strictly above ``lo_i`` where ``lo_open_i``
        (a width must be > 0). :meth:`with_params` rejects anything outside;
        optimizers project onto it.
        """
        return self._param_domain()

    def _points(self, bins):
        x = _positions(bins)
        return x, x.shape

    # ---- operators ----------------------------------------------------------------------------

    def __add__(self, other):
        """``a + b`` is :class:`Sum` of both (nested sums are flattened).

        The result takes the left operand's colormap, or the right one's if the left has none.
        """
        if not isinstance(other, TransferFunction):
            return NotImplemented
        terms = (self.terms if isinstance(self, Sum) else (self,)) + \
                (other.terms if isinstance(other, Sum) else (other,))
        cmap = self._colormap if self._colormap is not None else other._colormap
        return Sum(*terms, colormap=cmap)

    def __radd__(self, other):
        # lets the builtin sum() start from 0
        if isinstance(other, numbers.Number) and not isinstance(other, bool) and other == 0:
            return self
        return NotImplemented


# --------------------------------------------------------------------------------------------
# Gaussian mixture
# --------------------------------------------------------------------------------------------

#: The categorical colours of mixture components, in component order (matplotlib's ``tab10``):
#: component ``j`` of a :class:`GaussianMixture` without a colormap is drawn in
#: ``CATEGORICAL_COLORS[j % 10]`` (see :meth:`GaussianMixture.color_table`). Read-only ``(10, 3)``.
CATEGORICAL_COLORS = np.array([
    [0x1f, 0x77, 0xb4], [0xff, 0x7f, 0x0e], [0x2c, 0xa0, 0x2c], [0xd6, 0x27, 0x28],
    [0x94, 0x67, 0xbd], [0x8c, 0x56, 0x4b], [0xe3, 0x77, 0xc2], [0x7f, 0x7f, 0x7f],
    [0xbc, 0xbd, 0x22], [0x17, 0xbe, 0xcf]], dtype=np.float64) / 255.0
CATEGORICAL_COLORS.setflags(write=False)


class GaussianMixture(TransferFunction):
    """Mixture of Gaussian bells on the normalized axis (paper eq. 9).

    ``A(x) = clip(Σ_i a_i·exp(-(x - μ_i)²/(2σ_i²)), 0, 1)``

    Parameters
    ----------
    means : array_like, shape (K,)
        Centres ``μ_i`` in normalized units; finite, may lie outside ``[0, 1]``.
    sigmas : array_like, shape (K,)
        Standard deviations ``σ_i > 0`` in normalized units.
    amplitudes : array_like, shape (K,)
        Peak heights ``a_i`` in ``[0, 1]``.
    colormap : None, str or array_like, optional
        See :class:`TransferFunction`.

    Raises
    ------
    TypeError
        If an argument is not numeric.
    ValueError
        If the lengths differ, there is no component, a value is NaN/inf, a sigma is ``<= 0`` or
        an amplitude lies outside ``[0, 1]``.

    Notes
    -----
    The paper writes ``A(x) = Σ_i α_i G_{μ_i,σ_i}(x)`` (eq. 9); here ``G`` is the *unnormalized*
    bell (peak 1), so ``a_i`` is the peak opacity of bell ``i`` and the sum is clipped to
    ``[0, 1]``. The parameter vector interleaves the components::

        θ = [μ_0, σ_0, a_0, μ_1, σ_1, a_1, ...]      (P = 3K)

    with names ``"mean[i]"``, ``"sigma[i]"``, ``"amplitude[i]"``. The paper's Θ = (μ_i, σ_i);
    the amplitudes are included so that opacity levels can be fitted too (fix them through
    :meth:`default_bounds` if they should not move).

    Evaluation uses ``z = (x - μ)/σ`` clipped to ``|z| <= 40`` (where ``exp(-z²/2)`` is already
    exactly 0.0), so values and Jacobian stay finite and exact for any ``σ`` from far narrower
    than a bin (``1e-4``) to far wider than the axis (``1e3``) and for hundreds of components.
    The Jacobian is analytic::

        ∂A/∂μ_i = a_i g_i (x - μ_i)/σ_i²,  ∂A/∂σ_i = a_i g_i (x - μ_i)²/σ_i³,  ∂A/∂a_i = g_i

    with ``g_i = exp(-(x - μ_i)²/(2σ_i²))``, zeroed where the clip is active.

    Examples
    --------
    >>> tf = GaussianMixture([0.25, 0.75], [0.05, 0.1], [0.5, 1.0])
    >>> tf.n_components, tf.n_params
    (2, 6)
    >>> tf.param_names[:3]
    ['mean[0]', 'sigma[0]', 'amplitude[0]']
    >>> A = tf.opacity(256)
    >>> A.shape, bool(A.min() >= 0.0), bool(A.max() <= 1.0)
    ((256,), True, True)
    """

    _required_keys = ("means", "sigmas", "amplitudes")

    def __init__(self, means, sigmas, amplitudes, *, colormap=None):
        super().__init__(colormap=colormap)
        m = _as_vector(means, "means")
        s = _as_vector(sigmas, "sigmas", gt=0.0)
        a = _as_vector(amplitudes, "amplitudes", ge=0.0, le=1.0)
        if not (m.size == s.size == a.size):
            raise ValueError(f"means, sigmas and amplitudes must have the same length, got "
                             f"{m.size}, {s.size} and {a.size}")
        if m.size == 0:
            raise ValueError("means, sigmas and amplitudes must hold at least 1 component, "
                             "got 0")
        self._means, self._sigmas, self._amplitudes = m, s, a

    # ---- properties -------------------------------------------------------------------------

    @property
    def means(self) -> np.ndarray:
        """Centres ``μ_i``, read-only float64 ``(K,)``."""
        return self._means

    @property
    def sigmas(self) -> np.ndarray:
        """Standard deviations ``σ_i``, read-only float64 ``(K,)``."""
        return self._sigmas

    @property
    def amplitudes(self) -> np.ndarray:
        """Peak heights ``a_i``, read-only float64 ``(K,)``."""
        return self._amplitudes

    @property
    def n_components(self) -> int:
        """Number of bells ``K``."""
        return int(self._means.size)

    @property
    def params(self) -> np.ndarray:
        return np.stack([self._means, self._sigmas, self._amplitudes], axis=1).ravel()

    @property
    def param_names(self) -> list[str]:
        names = []
        for i in range(self.n_components):
            names += [f"mean[{i}]", f"sigma[{i}]", f"amplitude[{i}]"]
        return names

    # ---- maths ------------------------------------------------------------------------------

    def _bells(self, x):
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            d = x[:, None] - self._means[None, :]
            z = d / self._sigmas[None, :]
        z = np.clip(z, -_ZMAX, _ZMAX)
        g = np.exp(-0.5 * z * z)
        return z, g

    def _raw(self, x):
        _, g = self._bells(x)
        return g @ self._amplitudes

    def _raw_jacobian(self, x):
        z, g = self._bells(x)
        ag = g * self._amplitudes[None, :]
        jac = np.empty((x.size, self.n_components, 3))
        with np.errstate(over="ignore"):
            jac[:, :, 0] = ag * z / self._sigmas
            jac[:, :, 1] = ag * (z * z) / self._sigmas
        jac[:, :, 2] = g
        return jac.reshape(x.size, 3 * self.n_components)

    def _param_domain(self):
        k = self.n_components
        lo = np.tile([-np.inf, 0.0, 0.0], k)
        hi = np.tile([np.inf, np.inf, 1.0], k)
        lo_open = np.tile([False, True, False], k)
        return lo, hi, lo_open

    def default_bounds(self):
        """Box bounds for optimization: mean ``[0, 1]``, sigma ``[1e-3, 1]``, amplitude ``[0, 1]``.

        Returns
        -------
        lo, hi : numpy.ndarray
            float64 ``(3K,)`` each, interleaved like :attr:`params`.

        Examples
        --------
        >>> lo, hi = GaussianMixture([0.5], [0.1], [1.0]).default_bounds()
        >>> lo.tolist(), hi.tolist()
        ([0.0, 0.001, 0.0], [1.0, 1.0, 1.0])
        """
        k = self.n_components
        return np.tile([0.0, 1e-3, 0.0], k), np.tile([1.0, 1.0, 1.0], k)

    def _from_params(self, theta):
        t = theta.reshape(-1, 3)
        return GaussianMixture(t[:, 0], t[:, 1], t[:, 2], colormap=self._colormap)

    # ---- editing ----------------------------------------------------------------------------

    def add_component(self, mean, sigma, amplitude):
        """A new mixture with one more bell appended (index ``K``).

        Parameters
        ----------
        mean, sigma, amplitude : float
            As for the constructor (``sigma > 0``, ``amplitude`` in ``[0, 1]``).

        Returns
        -------
        GaussianMixture

        Examples
        --------
        >>> GaussianMixture([0.2], [0.1], [0.5]).add_component(0.8, 0.05, 1.0).n_components
        2
        """
        mean = check_real(mean, "mean")
        sigma = check_real(sigma, "sigma", gt=0.0)
        amplitude = check_real(amplitude, "amplitude", ge=0.0, le=1.0)
        return GaussianMixture(np.append(self._means, mean), np.append(self._sigmas, sigma),
                               np.append(self._amplitudes, amplitude), colormap=self._colormap)

    def remove_component(self, i):
        """A new mixture without bell ``i`` (negative indices count from the end).

        Parameters
        ----------
        i : int

        Returns
        -------
        GaussianMixture

        Raises
        ------
        TypeError
            If ``i`` is not an integer.
        IndexError
            If ``i`` is out of range.
        ValueError
            If the mixture has only one component (a mixture needs at least one).

        Examples
        --------
        >>> GaussianMixture([0.2, 0.8], [0.1, 0.1], [0.5, 1.0]).remove_component(0)
        GaussianMixture(means=[0.8], sigmas=[0.1], amplitudes=[1.0])
        """
        i = check_int(i, "i")
        k = self.n_components
        if not -k <= i < k:
            raise IndexError(f"i must be a component index in [{-k}, {k - 1}], got {i}")
        if k == 1:
            raise ValueError("cannot remove the only component (i=0): a GaussianMixture needs "
                             "at least 1 component")
        keep = np.arange(k) != (i % k)
        return GaussianMixture(self._means[keep], self._sigmas[keep], self._amplitudes[keep],
                               colormap=self._colormap)

    # ---- colour -----------------------------------------------------------------------------

    def component_colors(self, colors=None):
        """One RGB colour per component, float64 ``(K, 3)``.

        Parameters
        ----------
        colors : array_like, optional
            An ``(M, 3)``/``(M, 4)`` array of RGB(A) values in ``[0, 1]`` (``M >= 1``, alpha
            dropped); default :data:`CATEGORICAL_COLORS`. Component ``j`` takes row ``j % M``.

        Returns
        -------
        numpy.ndarray

        Examples
        --------
        >>> GaussianMixture([0.2, 0.8], [0.1, 0.1], [1, 1]).component_colors([[1, 0, 0]]).tolist()
        [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
        """
        if isinstance(colors, (str, bytes)):
            raise TypeError(f"colors must be an (M, 3)/(M, 4) array of RGB(A) values in [0, 1] "
                            f"(one colour per component), got {colors!r}")
        table = CATEGORICAL_COLORS if colors is None else _check_color_array(colors, "colors")
        return np.array(table[np.arange(self.n_components) % table.shape[0], :3])

    def _colour_weights(self, bins):
        """``r_j(x) = a_j g_j(x) / Σ_i a_i g_i(x)``, float64 ``(N, K)``, rows summing to 1.

        The responsibilities of :func:`vdtf.shares.responsibilities` (transposed), computed
        from ``log a_j − z_j²/2`` (a softmax) so that far out in the tails, where every ``g_j``
        underflows to 0, a value still takes the colour of the bell whose tail dominates there
        (the limit of the ratio) instead of none; bells with ``a_j = 0`` weigh 0 unless every
        amplitude is 0, and then all weigh equally.
        """
        x = _positions(bins)
        a = self._amplitudes
        if not np.any(a > 0.0):
            return np.full((x.size, self.n_components), 1.0 / self.n_components)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            z = (x[:, None] - self._means[None, :]) / self._sigmas[None, :]
            z = np.clip(np.nan_to_num(z, nan=0.0), -1e150, 1e150)   # z² stays finite
            logw = np.where(a > 0.0, np.log(np.where(a > 0.0, a, 1.0)), -np.inf)[None, :] \
                - 0.5 * z * z
        logw -= logw.max(axis=1, keepdims=True)
        w = np.exp(logw)
        return w / w.sum(axis=1, keepdims=True)

    def color_table(self, bins, colors=None):
        """The categorical colour table: each bell in its own colour, float64 ``(N, 3)``.

        ``C[b] = Σ_j r_j[b]·c_j`` with the responsibilities
        ``r_j[b] = a_j g_j(x_b) / Σ_i a_i g_i(x_b)`` (as in :func:`vdtf.shares.responsibilities`;
        in the far tails, where every ``g_i`` underflows, the limit of that ratio: the colour
        of the bell whose tail dominates) and the component colours ``c_j`` of
        :meth:`component_colors`. A value where one bell dominates takes that bell's colour;
        where bells overlap the colours blend in proportion to their opacities. This is the
        renderers' colour when neither ``colormap=`` nor the TF's own colormap is given, as
        in the paper's figures, where each bell is coloured apart.

        Parameters
        ----------
        bins : int or array_like
            As for :meth:`TransferFunction.opacity`.
        colors : array_like, optional
            As for :meth:`component_colors`.

        Returns
        -------
        numpy.ndarray

        Examples
        --------
        >>> tf = GaussianMixture([0.2, 0.8], [0.05, 0.05], [1.0, 1.0])
        >>> c = tf.color_table(64)
        >>> bool(np.allclose(c[12], CATEGORICAL_COLORS[0]) and np.allclose(c[51],
        ...                                                                CATEGORICAL_COLORS[1]))
        True
        """
        return self._colour_weights(bins) @ self.component_colors(colors)

    # ---- representation ---------------------------------------------------------------------

    def __repr__(self):
        return (f"GaussianMixture(means={_list_repr(self._means)}, "
                f"sigmas={_list_repr(self._sigmas)}, "
                f"amplitudes={_list_repr(self._amplitudes)}"
                f"{_colormap_repr(self._colormap)})")


# --------------------------------------------------------------------------------------------
# piecewise linear
# --------------------------------------------------------------------------------------------

class PiecewiseLinear(TransferFunction):
    """Linear interpolation between nodes ``(x_j, y_j)``, constant outside them.

    Parameters
    ----------
    x : array_like, shape (M,)
        Node positions in normalized units, ``M >= 2``, strictly increasing, finite; they may
        extend beyond ``[0, 1]``.
    y : array_like, shape (M,)
        Opacity at the nodes, in ``[0, 1]``.
    colormap : None, str or array_like, optional
        See :class:`TransferFunction`.

    Raises
    ------
    TypeError
        If an argument is not numeric.
    ValueError
        If ``x`` and ``y`` differ in length, ``M < 2``, ``x`` is not strictly increasing, or a
        ``y`` lies outside ``[0, 1]``.

    Notes
    -----
    ``θ = y`` (``P = M``, names ``"y[j]"``); the node positions ``x`` are fixed structure, not
    parameters (moving a node changes which bins it interpolates between, and a fitted TF is
    usually wanted on a fixed grid of nodes). Left of ``x_0`` the opacity is ``y_0`` and right of
    ``x_{M-1}`` it is ``y_{M-1}``. Since ``A(x) = Σ_j w_j(x)·y_j`` with hat-function weights
    ``w_j``, the Jacobian is exactly the matrix of interpolation weights; a convex combination
    of values in ``[0, 1]`` never needs the clip.

    Examples
    --------
    >>> tf = PiecewiseLinear([0.0, 0.5, 1.0], [0.0, 1.0, 0.0])
    >>> tf.opacity(np.array([0.25, 0.5, 2.0])).tolist()
    [0.5, 1.0, 0.0]
    >>> tf.jacobian(np.array([0.25])).tolist()
    [[0.5, 0.5, 0.0]]
    """

    _required_keys = ("x", "y")

    def __init__(self, x, y, *, colormap=None):
        super().__init__(colormap=colormap)
        xs = _as_vector(x, "x")
        ys = _as_vector(y, "y", ge=0.0, le=1.0)
        if xs.size != ys.size:
            raise ValueError(f"x and y must have the same length, got {xs.size} and {ys.size}")
        if xs.size < 2:
            raise ValueError(f"x and y must hold at least 2 nodes, got {xs.size}")
        bad = np.flatnonzero(xs[1:] <= xs[:-1])
        if bad.size:
            j = int(bad[0])
            raise ValueError(f"x must be strictly increasing, got x[{j}]={float(xs[j])!r} and "
                             f"x[{j + 1}]={float(xs[j + 1])!r}")
        self._x, self._y = xs, ys

    @property
    def x(self) -> np.ndarray:
        """Node positions (fixed), read-only float64 ``(M,)``."""
        return self._x

    @property
    def y(self) -> np.ndarray:
        """Node opacities (the parameters), read-only float64 ``(M,)``."""
        return self._y

    @property
    def params(self) -> np.ndarray:
        return self._y.copy()

    @property
    def param_names(self) -> list[str]:
        return [f"y[{j}]" for j in range(self._y.size)]

    def _segments(self, p):
        xs = self._x
        i = np.clip(np.searchsorted(xs, p, side="right") - 1, 0, xs.size - 2)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            t = (p - xs[i]) / (xs[i + 1] - xs[i])
        t = np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0)
        return i, t

    def _raw(self, x):
        i, t = self._segments(x)
        y0, y1 = self._y[i], self._y[i + 1]
        return y0 + t * (y1 - y0)

    def _raw_jacobian(self, x):
        i, t = self._segments(x)
        jac = np.zeros((x.size, self._y.size))
        rows = np.arange(x.size)
        jac[rows, i] = 1.0 - t
        jac[rows, i + 1] += t
        return jac

    def _param_domain(self):
        m = self._y.size
        return np.zeros(m), np.ones(m), np.zeros(m, dtype=bool)

    def default_bounds(self):
        """Box bounds ``[0, 1]`` for every node value.

        Returns
        -------
        lo, hi : numpy.ndarray
            float64 ``(M,)`` each.
        """
        m = self._y.size
        return np.zeros(m), np.ones(m)

    def _from_params(self, theta):
        return PiecewiseLinear(self._x, theta, colormap=self._colormap)

    def __repr__(self):
        return (f"PiecewiseLinear(x={_list_repr(self._x)}, y={_list_repr(self._y)}"
                f"{_colormap_repr(self._colormap)})")


# --------------------------------------------------------------------------------------------
# box and triangle
# --------------------------------------------------------------------------------------------

class Box(TransferFunction):
    """Rectangular primitive: ``A(x) = amplitude`` for ``lo <= x < hi``, 0 elsewhere.

    Parameters
    ----------
    lo, hi : float
        Edges in normalized units, finite, ``lo < hi`` (may extend beyond ``[0, 1]``).
    amplitude : float, optional
        Opacity inside, in ``[0, 1]``. Default 1.
    colormap : None, str or array_like, optional
        See :class:`TransferFunction`.

    Raises
    ------
    TypeError
        If an argument is not a real number.
    ValueError
        If a value is NaN/inf, ``lo >= hi`` or ``amplitude`` lies outside ``[0, 1]``.

    Notes
    -----
    ``θ = [amplitude]`` only. The edges are fixed structure: the derivative of a step with
    respect to its edge is a Dirac delta, zero at every bin centre except where an edge crosses
    one, so it carries no usable gradient. The interval is half-open like the bins of design §2.

    Examples
    --------
    >>> Box(0.25, 0.5, 0.8).opacity(4).tolist()
    [0.0, 0.8, 0.0, 0.0]
    """

    _required_keys = ("lo", "hi")
    _optional_keys = ("amplitude", "colormap")

    def __init__(self, lo, hi, amplitude=1.0, *, colormap=None):
        super().__init__(colormap=colormap)
        lo = check_real(lo, "lo")
        hi = check_real(hi, "hi")
        amplitude = check_real(amplitude, "amplitude", ge=0.0, le=1.0)
        if not lo < hi:
            raise ValueError(f"lo must be < hi, got lo={lo!r} and hi={hi!r}")
        self._lo, self._hi, self._amplitude = lo, hi, amplitude

    @property
    def lo(self) -> float:
        """Left edge (inclusive, fixed)."""
        return self._lo

    @property
    def hi(self) -> float:
        """Right edge (exclusive, fixed)."""
        return self._hi

    @property
    def amplitude(self) -> float:
        """Opacity inside the box (the parameter)."""
        return self._amplitude

    @property
    def params(self) -> np.ndarray:
        return np.array([self._amplitude])

    @property
    def param_names(self) -> list[str]:
        return ["amplitude"]

    def _inside(self, x):
        return (x >= self._lo) & (x < self._hi)

    def _raw(self, x):
        return np.where(self._inside(x), self._amplitude, 0.0)

    def _raw_jacobian(self, x):
        return self._inside(x).astype(np.float64)[:, None]

    def _param_domain(self):
        return np.array([0.0]), np.array([1.0]), np.array([False])

    def default_bounds(self):
        """Box bounds ``[0, 1]`` for the amplitude.

        Returns
        -------
        lo, hi : numpy.ndarray
            float64 ``(1,)`` each.
        """
        return np.array([0.0]), np.array([1.0])

    def _from_params(self, theta):
        return Box(self._lo, self._hi, theta[0], colormap=self._colormap)

    def __repr__(self):
        return (f"Box(lo={self._lo!r}, hi={self._hi!r}, amplitude={self._amplitude!r}"
                f"{_colormap_repr(self._colormap)})")


class Triangle(TransferFunction):
    """Triangular primitive: ``A(x) = amplitude·max(0, 1 - |x - center|/half_width)``.

    Parameters
    ----------
    center : float
        Peak position in normalized units (finite; may lie outside ``[0, 1]``).
    half_width : float
        Distance from the peak to each foot, ``> 0``.
    amplitude : float, optional
        Peak opacity in ``[0, 1]``. Default 1.
    colormap : None, str or array_like, optional
        See :class:`TransferFunction`.

    Raises
    ------
    TypeError
        If an argument is not a real number.
    ValueError
        If a value is NaN/inf, ``half_width <= 0`` or ``amplitude`` lies outside ``[0, 1]``.

    Notes
    -----
    ``θ = [center, half_width, amplitude]``. With ``r = |x - c|/w`` and inside ``r < 1``::

        ∂A/∂c = a·sign(x - c)/w,  ∂A/∂w = a·|x - c|/w²,  ∂A/∂a = 1 - r

    and 0 outside. At the peak (``x = c``) ``∂A/∂c`` takes the subgradient 0; at the feet
    (``r = 1``) all derivatives are taken as 0.

    Examples
    --------
    >>> Triangle(0.5, 0.25, 0.8).opacity(np.array([0.5, 0.625, 0.75])).tolist()
    [0.8, 0.4, 0.0]
    """

    _required_keys = ("center", "half_width")
    _optional_keys = ("amplitude", "colormap")

    def __init__(self, center, half_width, amplitude=1.0, *, colormap=None):
        super().__init__(colormap=colormap)
        center = check_real(center, "center")
        half_width = check_real(half_width, "half_width", gt=0.0)
        amplitude = check_real(amplitude, "amplitude", ge=0.0, le=1.0)
        self._center, self._half_width, self._amplitude = center, half_width, amplitude

    @property
    def center(self) -> float:
        """Peak position."""
        return self._center

    @property
    def half_width(self) -> float:
        """Distance from the peak to each foot."""
        return self._half_width

    @property
    def amplitude(self) -> float:
        """Peak opacity."""
        return self._amplitude

    @property
    def params(self) -> np.ndarray:
        return np.array([self._center, self._half_width, self._amplitude])

    @property
    def param_names(self) -> list[str]:
        return ["center", "half_width", "amplitude"]

    def _geometry(self, x):
        d = x - self._center
        with np.errstate(over="ignore"):
            r = np.abs(d) / self._half_width
        return d, r, r < 1.0

    def _raw(self, x):
        _, r, inside = self._geometry(x)
        return np.where(inside, self._amplitude * (1.0 - np.minimum(r, 1.0)), 0.0)

    def _raw_jacobian(self, x):
        d, r, inside = self._geometry(x)
        a, w = self._amplitude, self._half_width
        jac = np.zeros((x.size, 3))
        jac[inside, 0] = a * np.sign(d[inside]) / w
        jac[inside, 1] = a * np.abs(d[inside]) / (w * w)
        jac[inside, 2] = 1.0 - r[inside]
        return jac

    def _param_domain(self):
        return (np.array([-np.inf, 0.0, 0.0]), np.array([np.inf, np.inf, 1.0]),
                np.array([False, True, False]))

    def default_bounds(self):
        """Box bounds: center ``[0, 1]``, half_width ``[1e-3, 1]``, amplitude ``[0, 1]``.

        Returns
        -------
        lo, hi : numpy.ndarray
            float64 ``(3,)`` each.
        """
        return np.array([0.0, 1e-3, 0.0]), np.array([1.0, 1.0, 1.0])

    def _from_params(self, theta):
        return Triangle(theta[0], theta[1], theta[2], colormap=self._colormap)

    def __repr__(self):
        return (f"Triangle(center={self._center!r}, half_width={self._half_width!r}, "
                f"amplitude={self._amplitude!r}{_colormap_repr(self._colormap)})")


# --------------------------------------------------------------------------------------------
# sum
# --------------------------------------------------------------------------------------------

class Sum(TransferFunction):
    """Sum of transfer functions: ``A = clip(Σ_j A_j, 0, 1)``.

    Parameters
    ----------
    *tfs : TransferFunction
        One or more terms (each already clipped to ``[0, 1]``).
    colormap : None, str or array_like, optional
        Colormap of the sum (the terms' own colormaps are kept but not used). See
        :class:`TransferFunction`.

    Raises
    ------
    TypeError
        If a term is not a :class:`TransferFunction`.
    ValueError
        If there is no term.

    Notes
    -----
    ``θ`` concatenates the terms' parameters in order; the names carry the term index as a
    prefix, ``"<j>.<name>"`` (e.g. ``"1.sigma[0]"``). The Jacobian stacks the terms' Jacobians
    side by side and zeroes the rows where the sum is clipped. ``a + b`` builds a flat
    :class:`Sum`; ``Sum(Sum(a, b), c)`` keeps the nesting (names ``"0.1.mean[0]"``).

    Examples
    --------
    >>> tf = GaussianMixture([0.3], [0.1], [0.5]) + Box(0.6, 0.8, 0.25)
    >>> type(tf).__name__, tf.n_params
    ('Sum', 4)
    >>> tf.param_names
    ['0.mean[0]', '0.sigma[0]', '0.amplitude[0]', '1.amplitude']
    """

    _required_keys = ("terms",)

    def __init__(self, *tfs, colormap=None):
        super().__init__(colormap=colormap)
        if not tfs:
            raise ValueError("tfs must hold at least 1 transfer function, got none")
        for j, tf in enumerate(tfs):
            if not isinstance(tf, TransferFunction):
                raise TypeError(f"tfs[{j}] must be a TransferFunction, got {describe(tf)}")
        self._terms = tuple(tfs)

    @property
    def terms(self) -> tuple:
        """The terms, in order."""
        return self._terms

    @property
    def params(self) -> np.ndarray:
        return np.concatenate([tf.params for tf in self._terms])

    @property
    def param_names(self) -> list[str]:
        return [f"{j}.{name}" for j, tf in enumerate(self._terms) for name in tf.param_names]

    def _raw(self, x):
        return np.sum([tf.opacity(x) for tf in self._terms], axis=0)

    def _raw_jacobian(self, x):
        return np.concatenate([tf.jacobian(x) for tf in self._terms], axis=1)

    def _param_domain(self):
        parts = [tf._param_domain() for tf in self._terms]
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))

    def default_bounds(self):
        """The terms' bounds, concatenated like :attr:`params`.

        Returns
        -------
        lo, hi : numpy.ndarray
            float64 ``(P,)`` each.
        """
        parts = [tf.default_bounds() for tf in self._terms]
        return (np.concatenate([p[0] for p in parts]).astype(np.float64),
                np.concatenate([p[1] for p in parts]).astype(np.float64))

    def _from_params(self, theta):
        out, start = [], 0
        for tf in self._terms:
            n = tf.n_params
            out.append(tf.with_params(theta[start:start + n]))
            start += n
        return Sum(*out, colormap=self._colormap)

    def _fields(self):
        return {"terms": [tf.to_dict() for tf in self._terms]}

    @classmethod
    def _from_fields(cls, d):
        terms = d["terms"]
        if not isinstance(terms, (list, tuple)) or not terms:
            raise ValueError(f"key 'terms' must be a non-empty list of transfer function dicts, "
                             f"got {describe(terms)}")
        built = []
        for j, item in enumerate(terms):
            try:
                built.append(TransferFunction.from_dict(item))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"terms[{j}]: {exc}") from exc
        return cls(*built, colormap=d.get("colormap"))

    def __repr__(self):
        inner = ", ".join(repr(tf) for tf in self._terms)
        return f"Sum({inner}{_colormap_repr(self._colormap)})"


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------

_COMMON_CMAPS = ("viridis", "gray", "bone", "magma", "inferno", "plasma", "hot", "jet")


def colormap_table(colormap, bins):
    """Colour table at the bin centres, float64 ``(N, 3)`` in ``[0, 1]``.

    Parameters
    ----------
    colormap : str, matplotlib.colors.Colormap or array_like
        A matplotlib colormap name (``"viridis"``, ``"gray"``, ``"bone"``, ...), a matplotlib
        ``Colormap`` object, or an ``(M, 3)``/``(M, 4)`` array of RGB(A) values in ``[0, 1]``
        (the alpha column is dropped).
    bins : int or array_like
        As for :meth:`TransferFunction.opacity`: ``N >= 2`` bins evaluated at their centres
        ``(b + 0.5)/N``, or a 1-D array of normalized positions (clipped to ``[0, 1]``).

    Returns
    -------
    numpy.ndarray
        float64 ``(N, 3)``.

    Raises
    ------
    TypeError
        If ``colormap`` is of an unsupported type or ``bins`` is invalid (see
        :meth:`TransferFunction.opacity`).
    ValueError
        If a name is unknown (the message lists valid names), or an array has the wrong shape
        or values outside ``[0, 1]``.

    Notes
    -----
    A name or ``Colormap`` is evaluated with matplotlib itself (``cmap(x)``), so the colours
    match matplotlib's plots. An array's entry ``j`` sits at ``(j + 0.5)/M``, the centre of the
    ``j``-th of ``M`` equal bins, and is interpolated linearly (constant beyond the first and
    last entries); an ``(N, 3)`` table therefore comes back unchanged for ``N`` bins.

    Examples
    --------
    >>> colormap_table([[0, 0, 0], [1, 1, 1]], 4).tolist()
    [[0.0, 0.0, 0.0], [0.25, 0.25, 0.25], [0.75, 0.75, 0.75], [1.0, 1.0, 1.0]]
    >>> colormap_table("gray", 256).shape
    (256, 3)
    """
    x = np.clip(_positions(bins), 0.0, 1.0)
    if isinstance(colormap, str):
        import matplotlib

        try:
            cmap = matplotlib.colormaps[colormap]
        except KeyError:
            names = list(matplotlib.colormaps)
            close = difflib.get_close_matches(colormap, names, n=3)
            hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
            common = [n for n in _COMMON_CMAPS if n in names]
            raise ValueError(f"colormap {colormap!r} is not a known matplotlib colormap name; "
                             f"{hint}valid names include {', '.join(map(repr, common))} "
                             f"(see matplotlib.colormaps)") from None
        return np.asarray(cmap(x), dtype=np.float64)[:, :3]
    if isinstance(colormap, (np.ndarray, list, tuple)):
        table = _check_color_array(colormap, "colormap")[:, :3]
        m = table.shape[0]
        if m == 1:
            return np.repeat(table, x.size, axis=0)
        s = bin_centers(m)
        return np.stack([np.interp(x, s, table[:, c]) for c in range(3)], axis=1)
    if colormap is not None and callable(colormap):
        import matplotlib.colors

        if isinstance(colormap, matplotlib.colors.Colormap):
            return np.asarray(colormap(x), dtype=np.float64)[:, :3]
    raise TypeError(f"colormap must be a matplotlib colormap name, a matplotlib Colormap or an "
                    f"(M, 3)/(M, 4) array of RGB(A) values in [0, 1], got {describe(colormap)}")


def _table_shape(bins, name="bins"):
    """The shape of a table over ``bins``: ``(N,)`` for an integer (1D bins,
    :func:`~vdtf.validation.check_bins`), ``(Nv, Ng)`` for a pair (2D bins,
    :func:`~vdtf.validation.check_bins_2d`)."""
    if is_integer(bins):
        return (check_bins(bins, name),)
    expected = (f"an integer N in [{MIN_BINS}, {MAX_BINS}] (1D bins) or a pair (Nv, Ng) of "
                f"integers (2D bins)")
    if not isinstance(bins, (tuple, list, np.ndarray)) or (isinstance(bins, np.ndarray)
                                                            and bins.ndim != 1):
        raise TypeError(f"{name} must be {expected}, got {describe(bins)}")
    if len(bins) != 2:
        raise ValueError(f"{name} must be {expected}, got {len(bins)} entries: "
                         f"{describe(bins)}")
    return check_bins_2d(bins, name)


def table(value, bins, name, *, unit_interval=False):
    """A float64 table over the bins: a transfer function at the bin centres, or an array.

    The one conversion of whatever is given as an opacity ``A``, a target ``O`` or an
    importance ``I`` (paper §4.1, docs/design.md §3) into the table the renderers and the
    energy work on, for 1D bins ``N`` and 2D bins ``(Nv, Ng)`` alike.

    Parameters
    ----------
    value : TransferFunctionBase or array_like
        A 1D :class:`TransferFunction` (tabulated at the ``N`` bin centres; on 2D bins its
        ``(Nv,)`` table is broadcast along the gradient axis), a 2D transfer function
        (:class:`vdtf.TransferFunction2D`, 2D bins only), or an array of finite real numbers
        of shape ``(N,)``, or ``(Nv, Ng)`` (``(Nv,)`` is broadcast likewise).
    bins : int or (int, int)
        ``N`` in ``[2, 65536]`` or ``(Nv, Ng)`` (:func:`vdtf.validation.check_bins_2d`).
    name : str
        The argument's name, for the messages (``"tf"``, ``"importance"``, ...).
    unit_interval : bool, optional
        Require an array's entries to lie in ``[0, 1]`` (opacities). A transfer function's
        table always does.

    Returns
    -------
    numpy.ndarray
        float64 ``(N,)`` or ``(Nv, Ng)``, a fresh array.

    Raises
    ------
    TypeError
        If ``bins`` is neither an integer nor a pair, ``value`` is neither a transfer
        function nor numeric, or a 2D transfer function is given 1D bins.
    ValueError
        If a bin count is out of range, or the array has the wrong shape, a NaN/inf entry or
        (with ``unit_interval``) an entry outside ``[0, 1]``. Messages name ``name``, say what
        was given and what was expected.

    See Also
    --------
    opacity_table : ``table(tf, bins, "tf", unit_interval=True)``.
    vdtf.transfer2d.table_2d : the same, for 2D bins only.

    Examples
    --------
    >>> tf = GaussianMixture([0.5], [0.1], [1.0])
    >>> table(tf, 4, "tf").round(4).tolist()
    [0.0009, 0.4578, 0.4578, 0.0009]
    >>> t = table(tf, (4, 3), "tf")
    >>> t.shape, bool((t[:, 0] == t[:, 2]).all())
    ((4, 3), True)
    >>> table([0.0, 0.5], (2, 2), "importance").tolist()
    [[0.0, 0.0], [0.5, 0.5]]
    """
    shape = _table_shape(bins)
    two_d = len(shape) == 2
    if isinstance(value, TransferFunctionBase):
        if value.ndim == 1:
            a = np.asarray(value.opacity(shape[0]), dtype=np.float64)
            return np.repeat(a[:, None], shape[1], axis=1) if two_d else a
        if not two_d:
            raise TypeError(f"{name} is a {value.ndim}D transfer function "
                            f"({type(value).__name__}), but this call takes a 1D one (a "
                            f"TransferFunction or an array of {shape[0]} numbers); use the _2d "
                            f"call with bins=(Nv, Ng), e.g. visibility_histogram_2d")
        return np.array(value.opacity(shape), dtype=np.float64)
    if two_d:
        kinds = "a 2D transfer function, a 1D TransferFunction or an array of shape"
        expected = f"{shape} (or ({shape[0]},))"
    else:
        kinds = "a TransferFunction or an array of"
        expected = f"{shape[0]} numbers"
    raw = None if value is None or isinstance(value, (str, bytes)) else np.asarray(value)
    if raw is None or raw.dtype.kind not in "biufO":
        raise TypeError(f"{name} must be {kinds} {expected}, got {describe(value)}")
    try:
        arr = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be {kinds} {expected}, got {describe(value)}") from None
    if two_d and arr.shape == shape[:1]:
        arr = np.repeat(arr[:, None], shape[1], axis=1)
    if arr.shape != shape:
        want = f"{shape} (or ({shape[0]},))" if two_d else f"({shape[0]},)"
        got = shape if two_d else shape[0]
        raise ValueError(f"{name} must have shape {want} to match bins={got}, got shape "
                         f"{arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = np.unravel_index(bad[0], arr.shape)
        where = ", ".join(str(int(k)) for k in i)
        raise ValueError(f"{name} must hold finite numbers, got {float(arr[i])!r} at "
                         f"[{where}] ({bad.size} of {arr.size} entries are not finite)")
    if unit_interval and (arr.min() < 0.0 or arr.max() > 1.0):
        raise ValueError(f"{name} given as an array of opacities must lie in [0, 1], got "
                         f"values in [{float(arr.min())!r}, {float(arr.max())!r}]")
    return arr


def opacity_table(tf, bins):
    """The opacity table ``A`` over the bins, checked: :func:`table` with ``unit_interval``.

    The one opacity-table call for 1D and 2D bins: the renderers classify a sample in bin
    ``b`` (or ``(b, c)``) by this table (docs/design.md §2).

    Parameters
    ----------
    tf : TransferFunctionBase or array_like
        A 1D or 2D transfer function, or an array of opacities in ``[0, 1]`` of shape ``(N,)``
        or ``(Nv, Ng)`` (as for :func:`table`; a 1D one is broadcast along the gradient axis
        on 2D bins).
    bins : int or (int, int)
        ``N`` or ``(Nv, Ng)``. To evaluate at arbitrary positions, call
        :meth:`TransferFunction.opacity` with them.

    Returns
    -------
    numpy.ndarray
        float64 ``(N,)`` or ``(Nv, Ng)`` in ``[0, 1]``.

    Raises
    ------
    TypeError
        If ``tf`` is neither a transfer function nor numeric, ``bins`` is neither an integer
        nor a pair, or a 2D transfer function is given 1D bins.
    ValueError
        If ``bins`` is out of range, or an array has the wrong shape or values outside
        ``[0, 1]``.

    Examples
    --------
    >>> opacity_table(Box(0.0, 0.5), 4).tolist()
    [1.0, 1.0, 0.0, 0.0]
    >>> opacity_table(Box(0.0, 0.5), (4, 2)).tolist()
    [[1.0, 1.0], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0]]
    """
    return table(tf, bins, "tf", unit_interval=True)
