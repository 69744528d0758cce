"""Input checks shared by every module: one policy, one limit per quantity.

Every public function of vdtf validates its arguments through this module, so the same bad
value gets the same exception and the same kind of message wherever it is passed.

Policy
------
* **TypeError for a wrong type**: the value is not the kind of object the argument takes
  (a string or ``None`` where a number is expected, a float where an integer is expected, a
  complex, object or string array where real numbers are expected, a non-string where a name
  is expected). ``bool`` is not a number: it is refused wherever an integer or a real number is
  expected (flags take it, see :func:`check_flag`).
* **ValueError for a wrong value**: the type is right but the value is not (out of range,
  not finite, the wrong shape or length, a name that is not one of the choices).
* Every message names the argument, says what was expected and shows the value received
  (:func:`describe`).

A 0-d array counts as the number it holds; an array's *shape* and a sequence's *length* are part
of its value (a number where 3 numbers are expected is a ValueError, a string a TypeError).

Limits (one per quantity)
-------------------------
======================  ===========================  ======================================
quantity                accepted                     constant
======================  ===========================  ======================================
bins                    integer in [2, 65536]        :data:`MIN_BINS`, :data:`MAX_BINS`
slices                  integer in [1, 65536]        :data:`MAX_SLICES`
image side (pixels)     integer in [1, 16384]        :data:`MAX_IMAGE_SIDE`
TF positions per call   at most 2**20                :data:`MAX_POSITIONS`
colour / background     3 finite numbers in [0, 1]   (or a matplotlib colour name)
value range             2 finite numbers, lo < hi    finite width ``hi - lo``
======================  ===========================  ======================================

This module needs numpy only (matplotlib is imported only to resolve a colour *name*). It
imports no vdtf module (every one of them imports it): the checks of vdtf objects (a
:class:`~vdtf.Camera`, a transfer function) test against the classes of the vdtf modules
already loaded (:func:`_classes`), which is exact, since a class whose module was never imported
has no instances.

Examples
--------
>>> check_bins(256)
256
>>> check_bins(2.5)
Traceback (most recent call last):
    ...
TypeError: bins must be an integer in [2, 65536], got 2.5 (float)
>>> check_bins(70000)
Traceback (most recent call last):
    ...
ValueError: bins must be an integer in [2, 65536], got 70000 (int)
"""

from __future__ import annotations

import math
import numbers
import os

import numpy as np

__all__ = [
    "MIN_BINS", "MAX_BINS", "MAX_SLICES", "MAX_IMAGE_SIDE", "MAX_POSITIONS", "INTERPOLATIONS",
    "describe", "is_integer", "check_int", "check_real", "check_flag", "check_choice",
    "check_instance", "check_attributes", "check_path", "numeric_array", "real_array",
    "check_vector3", "check_ints",
    "check_value_range", "check_bins", "check_slices", "check_interpolation", "check_size",
    "check_color", "check_background", "check_dtype", "check_opacity_unit",
    "MAX_GRADIENT_BINS", "MAX_BINS_2D", "check_bins_2d",
    "INTEGRATIONS", "PREINTEGRATIONS", "MAX_SUBSTEPS", "FILTERINGS", "MIN_TOLERANCE",
    "check_integration", "check_substeps", "check_skip_threshold", "check_min_transmittance",
    "check_tolerance", "check_slices_or_auto", "check_bins_any", "check_filtering",
    "check_items", "check_keywords", "check_views",
    "GRADIENTS", "FIT_CHOICES", "CONTEXT_MIN_SHARE", "CONTEXT_FLOOR", "check_weights",
    "check_gradient", "check_bounds", "check_tf", "check_cameras", "check_fit", "check_context",
    "ON_LARGE", "DATA_LAYOUTS", "check_memory_budget", "check_on_large", "check_data_layout",
]

#: Fewest and most histogram / transfer-function bins.
MIN_BINS = 2
MAX_BINS = 65536
#: Most gradient-magnitude bins ``Ng`` of a 2D histogram or transfer function table.
MAX_GRADIENT_BINS = 1024
#: Most bins ``Nv·Ng`` of a 2D histogram (its flattened table is a 1D table of that length).
MAX_BINS_2D = 65536
#: Most slice planes (or ray steps) of one pass.
MAX_SLICES = 65536
#: Most pixels along one side of an image.
MAX_IMAGE_SIDE = 16384
#: Most positions a transfer function is evaluated at in one call.
MAX_POSITIONS = 2 ** 20
#: The sampling filters: trilinear or nearest-voxel.
INTERPOLATIONS = ("linear", "nearest")
#: The integrations along a ray: ``"sampled"`` (the paper's point samples on the slice planes),
#: ``"preintegrated"`` (exact for a value linear along each piece between voxel planes) and
#: ``"quadratic"`` (exact for a value quadratic along each piece, through its ends and its
#: middle); see :func:`vdtf.reference.segments`.
INTEGRATIONS = ("sampled", "preintegrated", "quadratic")
#: The integrations that walk the pieces between voxel planes instead of the slice planes.
PREINTEGRATIONS = ("preintegrated", "quadratic")
#: Largest ``substeps`` (equal pieces per segment of pre-integration).
MAX_SUBSTEPS = 64
#: How an image pass interpolates: in the shader (exact) or by the texture unit.
FILTERINGS = ("shader", "texture")
#: Smallest accuracy tolerance: float32 compositing over thousands of slices rounds at about
#: 1e-6 relative, so a tolerance below 1e-5 cannot be checked on a GPU backend.
MIN_TOLERANCE = 1e-5
#: Accepted values of the energy's ``gradient=`` (:mod:`vdtf.energy`).
GRADIENTS = ("adjoint", "fd", None)
#: Accepted names of ``fit=``; a boolean mask over θ is accepted too.
FIT_CHOICES = ("all", "amplitudes", "means", "sigmas")
_FIT_PREFIX = {"amplitudes": "amplitude[", "means": "mean[", "sigmas": "sigma["}
#: A bell whose share of the visibility is at least this large at the start is *context*.
CONTEXT_MIN_SHARE = 0.05
#: The share below which a context bell is pulled back (default of ``context=``).
CONTEXT_FLOOR = 0.02
#: What a renderer does with a volume over its memory budget or texture limit
#: (:data:`vdtf.gl.textures.ON_LARGE`).
ON_LARGE = ("bricks", "error", "downsample")
#: Layouts of the GPU renderer's data texture (:data:`vdtf.gl.textures.DATA_LAYOUTS`).
DATA_LAYOUTS = ("auto", "cell", "voxel", "gather", "pair")


def describe(value, limit=80):
    """A short text for an error message: ``repr`` (cut to ``limit`` characters) and type name.

    Examples
    --------
    >>> describe(2.5)
    '2.5 (float)'
    >>> describe(np.zeros((2, 3)))
    'array of shape (2, 3) and dtype float64 (ndarray)'
    """
    if isinstance(value, np.ndarray) and value.ndim > 0:
        text = f"array of shape {value.shape} and dtype {value.dtype}"
    else:
        text = repr(value)
        if len(text) > limit:
            text = text[:limit - 3] + "..."
    return f"{text} ({type(value).__name__})"


def is_integer(value) -> bool:
    """True for a Python or numpy integer (or a 0-d integer array); False for ``bool`` and
    everything else."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (numbers.Integral, np.integer)):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu"


def _is_real(value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, numbers.Real):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


def _interval(minimum, maximum):
    if minimum is not None and maximum is not None:
        return f" in [{minimum}, {maximum}]"
    if minimum is not None:
        return f" >= {minimum}"
    if maximum is not None:
        return f" <= {maximum}"
    return ""


def check_int(value, name, *, minimum=None, maximum=None, allow_none=False):
    """An integer ``minimum <= value <= maximum`` (either bound optional) as a Python int
    (``None`` for ``None`` with ``allow_none``).

    Raises
    ------
    TypeError
        If ``value`` is not an integer (``bool`` and integral floats such as ``2.0`` included).
    ValueError
        If it lies outside the bounds.

    Examples
    --------
    >>> check_int(3, "ncols", minimum=1)
    3
    >>> check_int("2", "workers", minimum=1, allow_none=True)
    Traceback (most recent call last):
        ...
    TypeError: workers must be an integer >= 1 or None, got '2' (str)
    """
    if value is None and allow_none:
        return None
    expected = (f"{name} must be an integer{_interval(minimum, maximum)}"
                f"{' or None' if allow_none else ''}")
    if not is_integer(value):
        raise TypeError(f"{expected}, got {describe(value)}")
    out = int(value)
    if (minimum is not None and out < minimum) or (maximum is not None and out > maximum):
        raise ValueError(f"{expected}, got {describe(value)}")
    return out


def _real_interval(ge, gt, le, lt):
    lo = f"[{ge}" if ge is not None else (f"({gt}" if gt is not None else None)
    hi = f"{le}]" if le is not None else (f"{lt})" if lt is not None else None)
    if lo and hi:
        return f" in {lo}, {hi}"
    if lo:
        return f" >= {ge}" if ge is not None else f" > {gt}"
    if hi:
        return f" <= {le}" if le is not None else f" < {lt}"
    return ""


def _outside(x, ge, gt, le, lt):
    """Boolean mask (or bool) of the values outside the interval."""
    bad = np.zeros(np.shape(x), dtype=bool)
    if ge is not None:
        bad |= np.less(x, ge)
    if gt is not None:
        bad |= np.less_equal(x, gt)
    if le is not None:
        bad |= np.greater(x, le)
    if lt is not None:
        bad |= np.greater_equal(x, lt)
    return bad


def check_real(value, name, *, ge=None, gt=None, le=None, lt=None, allow_none=False,
               unit=""):
    """A finite real number within optional bounds, as a Python float (``-0.0`` made ``0.0``).

    Parameters
    ----------
    value : object
    name : str
        The argument's name, for messages.
    ge, gt, le, lt : float, optional
        Bounds: ``value >= ge``, ``> gt``, ``<= le``, ``< lt``.
    allow_none : bool
        Return ``None`` for ``None``.
    unit : str
        Unit named in messages (``" degrees"``, ``" voxels"``).

    Raises
    ------
    TypeError
        If ``value`` is not a real number (``bool``, strings, arrays of more than 0-d...).
    ValueError
        If it is not finite or lies outside the bounds.

    Examples
    --------
    >>> check_real(30, "fov", gt=0, lt=180)
    30.0
    """
    if value is None and allow_none:
        return None
    expected = f"{name} must be a finite number{unit}{_real_interval(ge, gt, le, lt)}"
    if not _is_real(value):
        raise TypeError(f"{expected}, got {describe(value)}")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out) or bool(_outside(out, ge, gt, le, lt)):
        raise ValueError(f"{expected}, got {describe(value)}")
    return out + 0.0


def check_flag(value, name):
    """A switch: ``True``/``False`` (numpy bools and the integers 0 and 1 too), as a bool.

    Raises
    ------
    TypeError
        For anything else.
    """
    if isinstance(value, (bool, np.bool_)) or (is_integer(value) and value in (0, 1)):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {describe(value)}")


def check_choice(value, name, choices):
    """One of the strings ``choices``.

    Raises
    ------
    TypeError
        If ``value`` is not a string.
    ValueError
        If it is not one of ``choices``.

    Examples
    --------
    >>> check_choice("nearest", "interpolation", INTERPOLATIONS)
    'nearest'
    """
    expected = f"{name} must be one of {', '.join(map(repr, choices))}"
    if not isinstance(value, str):
        raise TypeError(f"{expected}, got {describe(value)}")
    if value not in choices:
        raise ValueError(f"{expected}, got {value!r}")
    return value


def check_instance(value, name, types, *, what=None, allow_none=False):
    """``value`` itself, if it is an instance of ``types`` (or ``None`` with ``allow_none``).

    ``what`` describes the expected type in messages (default: the class names).

    Raises
    ------
    TypeError
        Otherwise.
    """
    if value is None and allow_none:
        return None
    if isinstance(value, types):
        return value
    if what is None:
        classes = types if isinstance(types, tuple) else (types,)
        what = " or ".join(f"a {c.__module__.split('.')[0]}.{c.__name__}"
                           if c.__module__.startswith("vdtf") else f"a {c.__name__}"
                           for c in classes)
    suffix = " or None" if allow_none else ""
    raise TypeError(f"{name} must be {what}{suffix}, got {describe(value)}")


def check_attributes(value, name, attributes, *, what):
    """``value`` itself, if it has every attribute in ``attributes`` (duck typing).

    Raises
    ------
    TypeError
        Otherwise; the message says ``what`` was expected and which attribute is missing.
    """
    missing = [a for a in attributes if not hasattr(value, a)]
    if missing:
        raise TypeError(f"{name} must be {what} (an object with "
                        f"{', '.join('.' + a for a in attributes)}), got {describe(value)}")
    return value


def check_path(value, name="path"):
    """A file-system path: ``str`` or :class:`os.PathLike` (bytes are refused).

    Raises
    ------
    TypeError
        Otherwise.
    """
    return check_instance(value, name, (str, os.PathLike), what="a str or os.PathLike")


def _numbers(value, name, expected, *, allow_bool=False):
    """``value`` as a numpy array of real numbers (not yet float64), or TypeError."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise TypeError(f"{expected}, got {describe(value)}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:         # ragged nesting, objects numpy refuses
        raise TypeError(f"{expected}, got {describe(value)}") from exc
    kinds = "biuf" if allow_bool else "iuf"
    if arr.dtype.kind == "O":                      # Python ints beyond int64 land here
        if not all(_is_real(v) for v in arr.flat):
            raise TypeError(f"{expected}, got {describe(value)}")
        with np.errstate(over="ignore"):
            try:
                arr = np.array([float(v) for v in arr.flat]).reshape(arr.shape)
            except OverflowError:
                raise ValueError(f"{expected}, got {describe(value)} (beyond float64)") from None
    elif arr.dtype.kind not in kinds:
        raise TypeError(f"{expected}, got {describe(value)}")
    return arr


def numeric_array(value, name, *, allow_bool=False, what=None):
    """``value`` as a numpy array of real numbers in its own dtype (integer or float), unchecked
    otherwise (no copy when it is one already).

    Raises
    ------
    TypeError
        If ``value`` is not an array of real numbers (strings, ``None``, objects, complex;
        booleans unless ``allow_bool``).
    """
    return _numbers(value, name, f"{name} must be {what or 'an array of real numbers'}",
                    allow_bool=allow_bool)


def real_array(value, name, *, ndim=None, shape=None, min_size=None, max_size=None,
               atleast_1d=False, finite=True, ge=None, gt=None, le=None, lt=None,
               allow_bool=False, what=None):
    """``value`` as a new float64 array of real numbers, checked.

    Parameters
    ----------
    value : array_like
    name : str
    ndim : int, optional
        Required number of dimensions (after ``atleast_1d``).
    shape : tuple, optional
        Required shape.
    min_size, max_size : int, optional
        Bounds on the number of elements.
    atleast_1d : bool
        Make a scalar a length-1 array first.
    finite : bool
        Refuse NaN and ±inf.
    ge, gt, le, lt : float, optional
        Bounds every element must satisfy.
    allow_bool : bool
        Accept a boolean array (as 0 and 1).
    what : str, optional
        What is expected, for messages (default: "an array of real numbers").

    Raises
    ------
    TypeError
        If ``value`` is not an array of real numbers (strings, ``None``, objects, complex).
    ValueError
        For a wrong shape or size, a non-finite element or one outside the bounds (the message
        gives its index).

    Examples
    --------
    >>> real_array([1, 2], "radii", gt=0).tolist()
    [1.0, 2.0]
    """
    expected = f"{name} must be {what or 'an array of real numbers'}"
    arr = _numbers(value, name, expected, allow_bool=allow_bool)
    if atleast_1d:
        arr = np.atleast_1d(arr)
    if (ndim is not None and arr.ndim != ndim) or (shape is not None and arr.shape != shape):
        want = f"shape {shape}" if shape is not None else f"{ndim}-D"
        raise ValueError(f"{expected} ({want}), got {describe(value)} of shape {arr.shape}")
    if (min_size is not None and arr.size < min_size) or (max_size is not None
                                                          and arr.size > max_size):
        raise ValueError(f"{expected} with {_interval(min_size, max_size).strip()} elements, "
                         f"got {arr.size}")
    arr = np.array(arr, dtype=np.float64)
    checks = []
    if finite:
        checks.append((~np.isfinite(arr), "must be finite"))
    if any(b is not None for b in (ge, gt, le, lt)):
        with np.errstate(invalid="ignore"):
            checks.append((_outside(arr, ge, gt, le, lt),
                           f"must be{_real_interval(ge, gt, le, lt)}"))
    for bad, text in checks:
        if bad.any():
            i = tuple(int(k) for k in np.argwhere(bad)[0])
            label = name if arr.ndim == 0 else f"{name}[{', '.join(map(str, i))}]"
            raise ValueError(f"{label} {text}, got {float(arr[i])!r}")
    return arr + 0.0


def check_vector3(value, name, *, positive=False):
    """3 finite numbers ``(x, y, z)`` as a new float64 ``(3,)`` array (``> 0`` with ``positive``).

    Raises
    ------
    TypeError
        If ``value`` is not made of real numbers.
    ValueError
        If it does not hold exactly 3, or one is not finite (or not > 0).
    """
    arr = real_array(value, name, what="3 numbers (x, y, z)", finite=False)
    if arr.size != 3:
        raise ValueError(f"{name} must be 3 numbers (x, y, z), got {describe(value)}")
    arr = arr.reshape(3)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers (x, y, z), got {describe(value)}")
    if positive and not np.all(arr > 0):
        raise ValueError(f"{name} must be > 0 on every axis, got {describe(value)}")
    return arr


def check_ints(value, name, *, length=None, minimum=None, maximum=None, what=None):
    """A sequence of integers (``length`` of them if given) within bounds, as a tuple of ints.

    Raises
    ------
    TypeError
        If ``value`` is not a sequence (tuple, list, integer array) or an element is not an
        integer.
    ValueError
        For the wrong length (a single integer, a 2-D array) or an element outside the bounds.

    Examples
    --------
    >>> check_ints((4, 5, 6), "shape", length=3, minimum=2)
    (4, 5, 6)
    """
    count = f"{length} integers" if length is not None else "a sequence of integers"
    expected = f"{name} must be {what or count}{_interval(minimum, maximum)}"
    if is_integer(value):                      # one integer where a sequence is expected
        raise ValueError(f"{expected}, got {describe(value)}")
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iu":
            raise TypeError(f"{expected}, got {describe(value)}")
        if value.ndim != 1:
            raise ValueError(f"{expected}, got {describe(value)}")
        items = value.tolist()
    elif isinstance(value, (tuple, list, range)):
        items = list(value)
        if not all(is_integer(v) for v in items):
            raise TypeError(f"{expected}, got {describe(value)}")
    else:
        raise TypeError(f"{expected}, got {describe(value)}")
    if (length is not None and len(items) != length) or (length is None and not items):
        raise ValueError(f"{expected}, got {describe(value)}")
    out = tuple(int(v) for v in items)
    if (minimum is not None and min(out) < minimum) or (maximum is not None
                                                        and max(out) > maximum):
        raise ValueError(f"{expected}, got {describe(value)}")
    return out


def check_value_range(value, name="value_range"):
    """A value range ``(lo, hi)``: 2 finite numbers with ``lo < hi`` and a finite ``hi - lo``.

    Returns
    -------
    tuple of 2 floats

    Raises
    ------
    TypeError
        If ``value`` is not made of real numbers.
    ValueError
        If it does not hold exactly 2, or they are not finite, ``lo >= hi``, or ``hi - lo``
        overflows float64.

    Examples
    --------
    >>> check_value_range((0, 255))
    (0.0, 255.0)
    """
    expected = "a pair (lo, hi) of finite numbers with lo < hi"
    arr = real_array(value, name, what=expected, finite=False)
    if arr.shape != (2,):
        raise ValueError(f"{name} must be {expected}, got {describe(value)}")
    lo, hi = float(arr[0]), float(arr[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{name} must be {expected}, got {describe(value)}")
    if not math.isfinite(hi - lo):
        raise ValueError(f"{name} must have a finite width hi - lo, got {describe(value)} "
                         f"(hi - lo overflows float64)")
    return lo + 0.0, hi + 0.0


def check_bins(bins, name="bins"):
    """A bin count: an integer in [:data:`MIN_BINS`, :data:`MAX_BINS`] = [2, 65536]."""
    return check_int(bins, name, minimum=MIN_BINS, maximum=MAX_BINS)


def check_bins_2d(bins, name="bins"):
    """2D bin counts ``(Nv, Ng)``: a pair of integers, ``Nv`` in [2, 65536], ``Ng`` in
    [2, :data:`MAX_GRADIENT_BINS`] = [2, 1024], with ``Nv·Ng <= MAX_BINS_2D`` = 65536.

    Raises
    ------
    TypeError
        If ``bins`` is not a pair (a single integer included: a 2D histogram needs both
        counts) or an entry is not an integer.
    ValueError
        If a count is out of its range or their product exceeds :data:`MAX_BINS_2D`.

    Examples
    --------
    >>> check_bins_2d((256, 64))
    (256, 64)
    >>> check_bins_2d(256)
    Traceback (most recent call last):
        ...
    TypeError: bins must be a pair (Nv, Ng) of integers for a 2D histogram, got 256 (int)
    """
    if isinstance(bins, (str, bytes)) or not hasattr(bins, "__len__") or isinstance(
            bins, np.ndarray) and bins.ndim != 1:
        raise TypeError(f"{name} must be a pair (Nv, Ng) of integers for a 2D histogram, got "
                        f"{describe(bins)}")
    if len(bins) != 2:
        raise ValueError(f"{name} must be a pair (Nv, Ng) of integers for a 2D histogram, got "
                         f"{len(bins)} entries: {describe(bins)}")
    nv = check_int(bins[0], f"{name}[0] (value bins Nv)", minimum=MIN_BINS, maximum=MAX_BINS)
    ng = check_int(bins[1], f"{name}[1] (gradient bins Ng)", minimum=MIN_BINS,
                   maximum=MAX_GRADIENT_BINS)
    if nv * ng > MAX_BINS_2D:
        raise ValueError(f"{name} = ({nv}, {ng}) has {nv * ng} bins; a 2D histogram holds at "
                         f"most Nv·Ng = {MAX_BINS_2D}")
    return nv, ng


def check_slices(slices, name="slices"):
    """A slice count: an integer in [1, :data:`MAX_SLICES`] = [1, 65536]."""
    return check_int(slices, name, minimum=1, maximum=MAX_SLICES)


def check_slices_or_auto(slices, name="slices"):
    """``"auto"`` (the backend picks the plan that meets a tolerance) or a slice count
    (:func:`check_slices`)."""
    if isinstance(slices, str):
        if slices != "auto":
            raise ValueError(f"{name} must be 'auto' or an integer in [1, {MAX_SLICES}], got "
                             f"{describe(slices)}")
        return slices
    return check_slices(slices, name)


def check_bins_any(bins, name="bins"):
    """Bins of a 1D histogram (an integer, :func:`check_bins`) or of a 2D one (a pair,
    :func:`check_bins_2d`)."""
    if is_integer(bins):
        return check_bins(bins, name)
    if isinstance(bins, (tuple, list, np.ndarray)):
        return check_bins_2d(bins, name)
    raise TypeError(f"{name} must be an integer (1D bins N) or a pair (Nv, Ng) (2D bins), got "
                    f"{describe(bins)}")


def check_integration(value, name="integration", *, allow_auto=False):
    """The integration along a ray: one of :data:`INTEGRATIONS` (or ``"auto"``)."""
    if allow_auto and isinstance(value, str) and value == "auto":
        return value
    return check_choice(value, name, INTEGRATIONS + (("auto",) if allow_auto else ()))


def check_substeps(value, name="substeps", *, allow_none=False):
    """Pieces per pre-integration segment: an integer in [1, :data:`MAX_SUBSTEPS`]."""
    if allow_none and value is None:
        return None
    return check_int(value, name, minimum=1, maximum=MAX_SUBSTEPS)


def check_skip_threshold(value, name="skip_threshold"):
    """The empty-space skipping threshold: a finite opacity in [0, 1) (0 skips nothing)."""
    return check_real(value, name, ge=0.0, lt=1.0)


def check_min_transmittance(value, name="min_transmittance"):
    """The early-ray-termination threshold of an image pass: a number in [0, 1)."""
    return check_real(value, name, ge=0.0, lt=1.0)


def check_filtering(value, name="filtering"):
    """How an image pass interpolates: one of :data:`FILTERINGS`."""
    return check_choice(value, name, FILTERINGS)


def check_tolerance(value, name="tolerance"):
    """An accuracy tolerance: ``None`` (the call's default) or a finite number in
    [:data:`MIN_TOLERANCE`, 1).

    Examples
    --------
    >>> check_tolerance(2e-3)
    0.002
    >>> check_tolerance(1e-9)
    Traceback (most recent call last):
        ...
    ValueError: tolerance must be at least 1e-05: below that float32 compositing cannot deliver (or check) it, got 1e-09
    """
    if value is None:
        return None
    tol = check_real(value, name, gt=0.0, lt=1.0)
    if tol < MIN_TOLERANCE:
        raise ValueError(f"{name} must be at least {MIN_TOLERANCE:g}: below that float32 "
                         f"compositing cannot deliver (or check) it, got {value!r}")
    return tol


def check_interpolation(interpolation, name="interpolation"):
    """The sampling filter: ``"linear"`` (trilinear) or ``"nearest"``."""
    return check_choice(interpolation, name, INTERPOLATIONS)


def check_opacity_unit(value, name="opacity_unit"):
    """The opacity unit ``u``: ``None`` (the caller's default) or a finite distance > 0."""
    return check_real(value, name, gt=0, allow_none=True)


def check_size(size, name="size"):
    """An image size ``(width, height)`` in pixels, each in [1, :data:`MAX_IMAGE_SIDE`].

    An integer ``n`` means ``(n, n)``; the two entries may be integers or integral floats.

    Returns
    -------
    tuple of 2 ints

    Raises
    ------
    TypeError
        If ``size`` is neither an integer nor a pair, or an entry is not an integer.
    ValueError
        If the pair does not hold 2 entries, or an entry lies outside [1, 16384].

    Examples
    --------
    >>> check_size(64)
    (64, 64)
    >>> check_size((320, 240.0))
    (320, 240)
    """
    expected = (f"{name} must be an integer or two integers (width, height) in "
                f"[1, {MAX_IMAGE_SIDE}] pixels")
    if is_integer(size):
        items = [size, size]
    elif isinstance(size, (tuple, list)):
        items = list(size)
    elif isinstance(size, np.ndarray) and size.dtype.kind in "iuf":
        if size.ndim != 1:
            raise ValueError(f"{expected}, got {describe(size)}")
        items = list(size)
    else:
        raise TypeError(f"{expected}, got {describe(size)}")
    out = []
    for v in items:
        if not is_integer(v):
            if _is_real(v) and math.isfinite(float(v)) and float(v).is_integer():
                v = int(v)
            else:
                raise TypeError(f"{expected}, got {describe(size)}")
        out.append(int(v))
    if len(out) != 2 or not all(1 <= v <= MAX_IMAGE_SIDE for v in out):
        raise ValueError(f"{expected}, got {describe(size)}")
    return tuple(out)


def check_color(value, name="colour"):
    """A colour: a matplotlib colour name or 3 finite numbers ``(r, g, b)`` in [0, 1].

    Returns
    -------
    tuple of 3 floats

    Raises
    ------
    TypeError
        If ``value`` is neither a string nor made of real numbers.
    ValueError
        For an unknown colour name, a count other than 3, or numbers outside [0, 1].

    Examples
    --------
    >>> check_color("white")
    (1.0, 1.0, 1.0)
    >>> check_color((0, 0.5, 1))
    (0.0, 0.5, 1.0)
    """
    want = "a matplotlib colour name or 3 numbers (r, g, b) in [0, 1]"
    expected = f"{name} must be {want}"
    if isinstance(value, str):
        from matplotlib.colors import to_rgb

        try:
            return tuple(float(c) for c in to_rgb(value))
        except ValueError:
            raise ValueError(f"{expected}, got {value!r}") from None
    arr = real_array(value, name, what=want, finite=False)
    if arr.size != 3 or not np.all(np.isfinite(arr)) or arr.min() < 0 or arr.max() > 1:
        raise ValueError(f"{expected}, got {describe(value)}")
    return tuple(float(c) + 0.0 for c in arr.reshape(3))


def check_background(value, name="background"):
    """A background colour (see :func:`check_color`) as a float64 ``(3,)`` array."""
    return np.array(check_color(value, name), dtype=np.float64)


def check_dtype(dtype, name="dtype", kinds="uif"):
    """A numpy dtype whose kind is one of ``kinds`` (default: integer or float).

    Raises
    ------
    TypeError
        If numpy does not understand ``dtype``.
    ValueError
        If its kind is not one of ``kinds``.
    """
    try:
        dt = np.dtype(dtype)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numpy dtype, got {describe(dtype)}") from exc
    if dt.kind not in kinds:
        names = {"b": "bool", "u": "integer", "i": "integer", "f": "float"}
        allowed = " or ".join(dict.fromkeys(names.get(k, k) for k in kinds))
        raise ValueError(f"{name} must be a numpy {allowed} dtype, got {dt}")
    return dt


# --------------------------------------------------------------------------------------------
# sequences and keywords
# --------------------------------------------------------------------------------------------

def check_items(value, name, *, what, one):
    """``value`` as a non-empty list: any iterable but a string or bytes.

    ``what`` describes the expected value and ``one`` an element, for messages.

    Raises
    ------
    TypeError
        If ``value`` is a string, bytes or not iterable.
    ValueError
        If it holds nothing.

    Examples
    --------
    >>> check_items((1, 2), "views", what="a sequence of views", one="view")
    [1, 2]
    >>> check_items([], "views", what="a sequence of views", one="view")
    Traceback (most recent call last):
        ...
    ValueError: views must hold at least one view, got an empty list
    """
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise TypeError(f"{name} must be {what}, got {describe(value)}")
    try:
        items = list(value)
    except TypeError:                          # a 0-d array, an object refusing iteration
        raise TypeError(f"{name} must be {what}, got {describe(value)}") from None
    if not items:
        raise ValueError(f"{name} must hold at least one {one}, got an empty "
                         f"{type(value).__name__}")
    return items


def check_keywords(keywords, allowed, function):
    """Refuse the keywords of a call to ``function`` that are not in ``allowed``.

    Raises
    ------
    TypeError
        Naming the unknown keywords (as Python does for a call) and the known ones.
    """
    unknown = [k for k in keywords if k not in allowed]
    if unknown:
        raise TypeError(f"{function}() got unexpected keyword(s) {', '.join(unknown)} (known: "
                        f"{', '.join(allowed)})")


# --------------------------------------------------------------------------------------------
# vdtf objects (looked up among the loaded modules: this module imports none of them)
# --------------------------------------------------------------------------------------------

def _classes(*names):
    """The classes ``"module.Class"`` of vdtf whose modules are loaded, as a tuple.

    Every vdtf module imports this one, so it cannot import them. An instance of a class exists
    only once its module has been imported, so ``isinstance(value, _classes(...))`` is exact.
    """
    import sys

    found = []
    for qualified in names:
        module, cls = qualified.rsplit(".", 1)
        loaded = sys.modules.get(f"vdtf.{module}")
        if loaded is not None:
            found.append(getattr(loaded, cls))
    return tuple(found)


def check_views(cameras, sets=False, name="cameras"):
    """A list of views: a :class:`~vdtf.Camera` or a non-empty sequence of them; with ``sets``
    an entry may also be a non-empty list of Cameras (views optimized together).

    Raises
    ------
    TypeError
        If ``cameras`` is neither a Camera nor a sequence, or an entry is not a Camera (or, with
        ``sets``, a list of them).
    ValueError
        For an empty sequence.
    """
    camera = _classes("camera.Camera")
    if isinstance(cameras, camera):
        return [cameras]
    what = "a vdtf.Camera or a list of Cameras" if sets else "a vdtf.Camera"
    cams = check_items(cameras, name, what="a vdtf.Camera or a sequence of Cameras",
                       one="Camera")
    for i, c in enumerate(cams):
        if sets and isinstance(c, (list, tuple)):
            if not c or not all(isinstance(ci, camera) for ci in c):
                raise TypeError(f"{name}[{i}] must be a vdtf.Camera or a non-empty list of "
                                f"Cameras (views optimized together), got {describe(c)}")
            cams[i] = list(c)
        elif not isinstance(c, camera):
            raise TypeError(f"{name}[{i}] must be {what}, got {describe(c)}")
    return cams


def check_cameras(camera, view_weights=None):
    """``camera=`` of the energy as a list of cameras and their weights ``ω_v`` (summing to 1).

    Parameters
    ----------
    camera : Camera or sequence of Camera
        One view, or several views that one transfer function must serve.
    view_weights : sequence of float, optional
        One weight ``>= 0`` per view (not all 0), normalized to sum 1; default equal weights.

    Returns
    -------
    cameras : list of Camera
    weights : numpy.ndarray
        float64 ``(V,)`` summing to 1.
    several : bool
        Whether ``camera`` was a sequence.
    """
    several = not isinstance(camera, _classes("camera.Camera"))
    cams = check_views(camera, name="camera")
    if view_weights is None:
        return cams, np.full(len(cams), 1.0 / len(cams)), several
    w = real_array(view_weights, "view_weights", finite=False,
                   what=f"{len(cams)} numbers (one weight per view)").reshape(-1)
    if w.size != len(cams):
        raise ValueError(f"view_weights must hold one weight per view ({len(cams)}), got "
                         f"{w.size}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or not w.sum() > 0:
        raise ValueError(f"view_weights must be finite, >= 0 and not all 0, got "
                         f"{describe(view_weights)}")
    return cams, w / w.sum(), several


def check_tf(tf, name="tf"):
    """``tf`` itself if it is a :class:`~vdtf.TransferFunction` or a
    :class:`~vdtf.TransferFunction2D` (the energy is a function of its parameters θ).

    Raises
    ------
    TypeError
        Otherwise.
    """
    return check_instance(tf, name, _classes("transfer.TransferFunction",
                                             "transfer2d.TransferFunction2D"),
                          what="a vdtf TransferFunction or TransferFunction2D (its parameters θ "
                               "are what the energy is a function of)")


# --------------------------------------------------------------------------------------------
# the energy (vdtf.energy)
# --------------------------------------------------------------------------------------------

def check_weights(weights):
    """``(β1, β2, β3)`` of the energy: three finite numbers ``>= 0``, not all zero, as a tuple of
    floats.

    Raises
    ------
    TypeError
        If ``weights`` is not made of real numbers.
    ValueError
        If it does not hold 3, or one is not finite or is negative, or all are zero.

    Examples
    --------
    >>> check_weights((0.5, 0.5, 1))
    (0.5, 0.5, 1.0)
    """
    expected = "three numbers (β1, β2, β3) for E_S, E_V, E_C"
    w = real_array(weights, "weights", what=expected, finite=False)
    if w.shape != (3,):
        raise ValueError(f"weights must be {expected}, got {describe(weights)}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be finite and >= 0, got {describe(weights)}")
    if not np.any(w > 0):
        raise ValueError(f"weights must not all be zero, got {describe(weights)}")
    return tuple(float(v) for v in w)


def check_gradient(gradient):
    """``gradient=``: ``"adjoint"``, ``"fd"`` or ``None`` (:data:`GRADIENTS`)."""
    if gradient is None:
        return None
    try:
        return check_choice(gradient, "gradient", GRADIENTS[:2])
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{exc} (or None for no gradient)") from None


def _is_pair(s):
    try:
        return len(s) == 2
    except TypeError:
        return False


def check_bounds(bounds, tf, *, default=None):
    """Bounds ``(θmin, θmax)`` of E_C as two float64 ``(P,)`` arrays.

    Accepts ``None`` (``default(tf)``, or ``tf.default_bounds()`` without ``default``;
    :func:`vdtf.energy.check_bounds` passes :func:`vdtf.energy.start_bounds`), a pair
    ``(lo, hi)`` of ``(P,)`` arrays (or scalars, broadcast), a sequence of ``P`` pairs
    ``(lo_i, hi_i)`` as in :func:`scipy.optimize.minimize` (``None`` for no bound), or a
    :class:`scipy.optimize.Bounds`. When ``P = 2`` both readings fit a 2×2 input: a ``list`` is
    read as pairs (scipy's convention), anything else as ``(lo, hi)``.

    Raises
    ------
    TypeError
        If ``bounds`` is not iterable or its values are not real numbers.
    ValueError
        For the wrong number of values, NaN, or ``lo > hi``.
    """
    p = tf.n_params
    if bounds is None:
        if default is not None:
            return default(tf)
        lo, hi = tf.default_bounds()
        return np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):          # scipy.optimize.Bounds
        pair = (bounds.lb, bounds.ub)
        pairs = None
    else:
        try:
            seq = list(bounds)
        except TypeError:
            raise TypeError(f"bounds must be (lo, hi) arrays or a sequence of {p} (lo, hi) pairs, "
                            f"got {describe(bounds)}") from None
        pairs_ok = len(seq) == p and all(_is_pair(s) for s in seq)
        if pairs_ok and (p != 2 or isinstance(bounds, list)):
            pairs, pair = seq, None
        elif len(seq) == 2:
            pairs, pair = None, seq
        else:
            raise ValueError(f"bounds must be (lo, hi) arrays or a sequence of {p} (lo, hi) "
                             f"pairs for the {p} parameters, got {len(seq)} entries")
    if pairs is not None:
        lo = [-np.inf if s[0] is None else s[0] for s in pairs]
        hi = [np.inf if s[1] is None else s[1] for s in pairs]
    else:
        lo, hi = pair
        lo = -np.inf if lo is None else lo
        hi = np.inf if hi is None else hi
    what = (f"{p} lower and {p} upper values (one per parameter {tf.param_names[:3]}...) or "
            f"None")
    lo = real_array(lo, "bounds", what=what, finite=False)
    hi = real_array(hi, "bounds", what=what, finite=False)
    try:
        lo = np.broadcast_to(lo, (p,)).copy()
        hi = np.broadcast_to(hi, (p,)).copy()
    except ValueError:
        raise ValueError(f"bounds must give {what}, got {describe(bounds)}") from None
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ValueError("bounds must not contain NaN (use None or ±inf for no bound)")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"bounds for theta[{i}] ({tf.param_names[i]}) have lo > hi: "
                         f"({lo[i]!r}, {hi[i]!r})")
    return lo, hi


def check_fit(fit, tf):
    """``fit=`` as a boolean mask over ``tf.params``: which parameters may move.

    Parameters
    ----------
    fit : {"all", "amplitudes", "means", "sigmas"} or array_like of bool, shape (P,)
        A name (:data:`FIT_CHOICES`) picks a kind of parameter of a
        :class:`~vdtf.GaussianMixture` (by ``param_names``; for other transfer functions only
        ``"all"`` and ``"amplitudes"`` — the opacity values of a :class:`~vdtf.PiecewiseLinear`
        — have a meaning); a mask picks parameters one by one.

    Returns
    -------
    numpy.ndarray
        bool ``(P,)`` with at least one True.

    Raises
    ------
    TypeError
        If ``fit`` is neither a string nor a boolean mask.
    ValueError
        For an unknown name, a name that selects nothing, a mask of the wrong length or one
        that holds no True.
    """
    names = tf.param_names
    p = len(names)
    if isinstance(fit, str):
        if fit not in FIT_CHOICES:
            raise ValueError(f"fit must be one of {', '.join(map(repr, FIT_CHOICES))} or a "
                             f"boolean mask of {p} values, got {fit!r}")
        if fit == "all":
            return np.ones(p, dtype=bool)
        prefix = _FIT_PREFIX[fit]
        mask = np.array([n.startswith(prefix) for n in names])
        if fit == "amplitudes" and not mask.any() and all(n.startswith("y[") for n in names):
            mask[:] = True               # a piecewise-linear TF's node values are its opacities
        if not mask.any():
            raise ValueError(f"fit={fit!r} selects no parameter of {type(tf).__name__} "
                             f"(its parameters are {names[:4]}...)")
        return mask
    expected = f"fit must be a name ({', '.join(FIT_CHOICES)}) or a boolean mask"
    try:
        arr = np.asarray(fit)
    except (TypeError, ValueError):              # ragged nesting
        raise TypeError(f"{expected}, got {describe(fit)}") from None
    if arr.dtype != bool:
        raise TypeError(f"{expected}, got {describe(fit)}")
    if arr.shape != (p,):
        raise ValueError(f"fit as a mask must have one entry per parameter ({p}), got shape "
                         f"{arr.shape}")
    if not arr.any():
        raise ValueError("fit must leave at least one parameter free, got a mask of all False")
    return arr.copy()


def check_context(context):
    """``context=``: ``"auto"`` (the floor :data:`CONTEXT_FLOOR`), a floor in ``(0, 0.05]``
    (:data:`CONTEXT_MIN_SHARE`), or ``None``/``False`` (off). Returns the floor or ``None``.

    Examples
    --------
    >>> check_context("auto"), check_context(0.01), check_context(False)
    (0.02, 0.01, None)
    """
    if context is None or context is False:
        return None
    if isinstance(context, str):
        check_choice(context, "context (or a share floor, None or False)", ("auto",))
        return CONTEXT_FLOOR
    return check_real(context, "context (the share floor of a context bell)", gt=0.0,
                      le=CONTEXT_MIN_SHARE)


# --------------------------------------------------------------------------------------------
# the GPU renderer's upload (vdtf.gl.textures)
# --------------------------------------------------------------------------------------------

def check_memory_budget(value):
    """A memory budget: ``None`` (the driver's, see
    :func:`vdtf.gl.context.default_memory_budget`) or a number of bytes > 0, as an int."""
    out = check_real(value, "memory_budget", gt=0, allow_none=True, unit=" of bytes")
    return None if out is None else max(1, int(out))


def check_on_large(value):
    """``on_large``: one of :data:`ON_LARGE`."""
    return check_choice(value, "on_large", ON_LARGE)


def check_data_layout(value):
    """``data_layout``: one of :data:`DATA_LAYOUTS`."""
    return check_choice(value, "data_layout", DATA_LAYOUTS)
