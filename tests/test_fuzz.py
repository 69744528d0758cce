"""Fuzzing the public API with hypothesis (issue 6, "bad input").

Each public function is called with a valid set of arguments in which one argument is replaced
by a value drawn from a pool of awkward values (None, bools, huge and negative integers, NaN,
±inf, strings, bytes, complex numbers, nested lists, arrays of every dtype and of 0 to 3
dimensions with or without elements, plain objects). The call must either succeed with a
valid result or raise ``ValueError``/``TypeError`` whose message names the argument: never
another exception, a warning (warnings are errors in this test suite), a crash or a hang. For
the entry points that check their input through :mod:`vdtf.validation` the exception must also
follow its policy: TypeError when the value has the wrong type (a string where a number is
expected, a float where an integer is, ``bool`` where a number is), ValueError when the type is
right and the value is not (see ``POLICY`` and ``_expected_error``). GL
calls must leave no GL error behind, and the renderer's caches of programs, tables, buffers and
render targets must stay bounded however many bins and image sizes it sees.
"""

import numbers

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays

import vdtf
import vdtf.backend
import vdtf.batch
import vdtf.interop
import vdtf.plot
import vdtf.transfer
from vdtf import reference as ref

ALLOWED = (ValueError, TypeError)
GL_SETTINGS = settings(suppress_health_check=[HealthCheck.function_scoped_fixture])

DTYPES = [np.float32, np.float64, np.float16, np.int8, np.uint8, np.int16, np.uint16, np.int32,
          np.int64, np.uint64, np.bool_, np.complex64]
WEIRD = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 3),
    st.sampled_from([-(2 ** 63), 2 ** 31, 2 ** 63, 2 ** 70, 16385, 65537, 70000]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e-320, 0.5, 2.5, -0.0]),
    st.text(max_size=4),
    st.binary(max_size=3),
    st.complex_numbers(max_magnitude=2),
    st.lists(st.one_of(st.floats(-2, 2), st.integers(-2, 2)), max_size=4).map(tuple),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    arrays(st.sampled_from(DTYPES), array_shapes(min_dims=0, max_dims=3, min_side=0,
                                                 max_side=3)),
    st.sampled_from([object(), {}, {"type": "Nope"}, [[1, 2], [3]], (0, 0, 0), (1, 1, 1),
                     "linear", "nearest", "viridis", "perspective", "orthographic", "compute",
                     "scatter", "gather", "slices", np.int64(5), np.float32(0.25)]),
)


def _vol():
    return vdtf.datasets.noise((6, 7, 8), seed=1, smoothness=1.0)


TF = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.2], [0.5, 0.8])
TF2 = vdtf.GaussianMixture2D([[0.3, 0.2], [0.7, 0.6]], [[0.1, 0.2], [0.2, 0.1]], [0.5, 0.8])
CAM = vdtf.Camera.orbit(30, 20, size=(5, 4))


def _check_result(result):
    """A successful call must return something sane."""
    if isinstance(result, vdtf.VisibilityHistogram):
        assert np.all(np.isfinite(result.values)) and np.all(result.values >= 0)
    if isinstance(result, np.ndarray) and result.dtype.kind == "f":
        assert np.all(np.isfinite(result))
    if isinstance(result, ref.VisibilityGradient):
        assert np.all(np.isfinite(result.grad_opacity)) and np.isfinite(result.value)


def _call(fn, kwargs, arg, names=(), expected=None):
    try:
        result = fn(**kwargs)
    except ALLOWED as exc:
        message = str(exc)
        assert any(n in message for n in (arg,) + tuple(names)), \
            f"{type(exc).__name__} for {arg}={kwargs[arg]!r} does not name it: {message}"
        if expected is not None:
            assert isinstance(exc, expected), (
                f"{arg}={kwargs[arg]!r}: {type(exc).__name__} where the policy wants "
                f"{expected.__name__}: {message}")
        return None
    _check_result(result)
    return result


# ---------------------------------------------------------------------- the policy
# Which kind of value each argument takes, for the entry points of the modules that validate
# through vdtf.validation; "?" means None is accepted too. The classifiers below are written
# from the policy, not from the validation code: each says True (the value has the right type:
# a failure must be a ValueError), False (the wrong type: a TypeError) or None (not clear-cut,
# e.g. an integral float in an image size: either is accepted).
def _is_int(v):
    if isinstance(v, (bool, np.bool_)):
        return False
    if isinstance(v, (int, np.integer)):
        return True
    return isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iu"


def _is_real(v):
    if isinstance(v, (bool, np.bool_)):
        return False
    if isinstance(v, numbers.Real):
        return True
    return isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iuf"


def _real_numbers(v):
    """An array-like of real numbers (booleans are not numbers)?"""
    if v is None or isinstance(v, (str, bytes, dict, complex, bool, np.bool_)):
        return False
    try:
        arr = np.asarray(v)
    except (TypeError, ValueError):           # ragged nesting
        return False
    if arr.dtype.kind == "O":                 # Python ints beyond int64, or objects
        return all(_is_real(x) for x in arr.flat)
    return arr.dtype.kind in "iuf"


def _volume_data(v):
    try:
        arr = np.asarray(v)
    except (TypeError, ValueError):
        return False
    return arr.dtype.kind in "biuf"


def _ints(v):
    if _is_int(v):
        return True                           # one integer where a sequence is expected
    if isinstance(v, np.ndarray):
        return v.dtype.kind in "iu"
    if isinstance(v, (tuple, list)):
        return all(_is_int(x) for x in v)
    return False


def _size(v):
    if _is_int(v):
        return True
    if isinstance(v, np.ndarray):
        return True if v.dtype.kind in "iu" else (None if v.dtype.kind == "f" else False)
    if isinstance(v, (tuple, list)):
        if all(_is_int(x) for x in v):
            return True
        return None if all(_is_real(x) for x in v) else False
    return False


def _positions(v):
    if _is_int(v):
        return True
    if _is_real(v) or isinstance(v, (bool, np.bool_)):
        return False                          # a number that is not a bin count
    return _real_numbers(v)


def _bins_any(v):
    """1D bins (an integer) or 2D bins (a pair of integers)?"""
    if _is_int(v):
        return True
    if isinstance(v, np.ndarray):
        if v.ndim != 1:
            return None                       # the shape of a bin pair: not clear-cut
        items = list(v)
    elif isinstance(v, (tuple, list)):
        items = list(v)
    else:
        return False
    if all(_is_int(x) for x in items):
        return True                           # integers, perhaps not two of them
    return None if len(items) != 2 else False


def _slices(v):
    """A slice count or a name ("auto")?"""
    return True if isinstance(v, str) else _is_int(v)


def _backend(v):
    """A backend name (a backend object, class or factory is not clear-cut here)?"""
    if isinstance(v, str):
        return True
    return None if callable(v) or hasattr(v, "visibility_histogram") else False


CLASSIFY = {
    "int": _is_int,
    "real": _is_real,
    "array": _real_numbers,
    "data": _volume_data,
    "ints": _ints,
    "size": _size,
    "positions": _positions,
    "choice": lambda v: isinstance(v, str),
    "str": lambda v: isinstance(v, str),
    "text": lambda v: isinstance(v, (str, bytes, bytearray)),
    "mapping": lambda v: isinstance(v, dict),
    "colour": lambda v: True if isinstance(v, str) else _real_numbers(v),
    "bins": _bins_any,
    "slices": _slices,
    "backend": _backend,
    "sampling": lambda v: isinstance(v, vdtf.Sampling),
}

_CAMERA = {"projection": "choice", "fov": "real", "size": "size", "height": "real?"}
POLICY = {
    "Volume": {"data": "data", "spacing": "array", "origin": "array", "value_range": "array?"},
    "Volume.data_histogram": {"bins": "int"},
    "Volume.bin_index": {"values": "array", "bins": "int"},
    "GaussianMixture": {"means": "array", "sigmas": "array", "amplitudes": "array"},
    "PiecewiseLinear": {"x": "array", "y": "array"},
    "Box": {"lo": "real", "hi": "real", "amplitude": "real"},
    "Triangle": {"center": "real", "half_width": "real", "amplitude": "real"},
    "tf.opacity": {"bins": "positions"},
    "tf.jacobian": {"bins": "positions"},
    "tf.with_params": {"theta": "array"},
    "tf.from_json": {"s": "text"},
    "tf.from_dict": {"d": "mapping"},
    "bin_centers": {"bins": "int"},
    "add_component": {"mean": "real", "sigma": "real", "amplitude": "real"},
    "Camera.orbit": {"azimuth": "real", "elevation": "real", "distance": "real?", **_CAMERA},
    "Camera.look_at": {"eye": "array", "target": "array", "up": "array", **_CAMERA},
    "Camera.with_size": {"size": "size"},
    "VisibilityHistogram": {"values": "array", "value_range": "array"},
    "datasets.box": {"shape": "ints", "value": "real", "background": "real", "margin": "int",
                     "spacing": "array", "origin": "array"},
    "datasets.noise": {"shape": "ints", "smoothness": "real"},
    "datasets.shells": {"size": "int", "radii": "array", "values": "array",
                        "background": "real", "smooth": "real"},
    "datasets.slabs": {"values": "array", "thicknesses": "ints", "axis": "choice",
                       "cross_section": "ints"},
    "plot.composite": {"image": "array", "background": "colour"},
    "interop.to_paraview_json": {"bins": "int", "name": "str"},
    "GaussianMixture2D": {"means": "array", "sigmas": "array", "amplitudes": "array"},
    "Sampling": {"bins": "bins?", "slices": "slices", "tolerance": "real?",
                 "integration": "choice", "substeps": "int?", "interpolation": "choice",
                 "opacity_unit": "real?", "skip_threshold": "real", "histogram_method": "str",
                 "min_transmittance": "real"},
    "backend.as_backend": {"renderer": "backend"},
    "energy.evaluate": {"sampling": "sampling?"},
    "optimize": {"tolerance": "real?"},
    "reference.ReferenceRenderer.visibility_histogram": {"method": "str"},
}
# The same for the GL renderer's methods (GL_CASES below; the tests that take the ``renderer``
# fixture are marked ``gl``).
GL_POLICY = {
    "visibility_histogram": {"method": "str"},
    "visibility_histogram_2d": {"method": "str"},
    "render": {"method": "str"},
}


def _expected_error(case, arg, value, policy=POLICY):
    """The exception the policy asks for if the call fails, or None where it does not say."""
    kind = policy.get(case, {}).get(arg)
    if kind is None or (kind.endswith("?") and value is None):
        return None
    right = CLASSIFY[kind.rstrip("?")](value)
    return None if right is None else (ValueError if right else TypeError)


# ---------------------------------------------------------------------- numpy-side API
def _as_backend(renderer):
    """``vdtf.backend.as_backend`` on the names and objects that open no GL context (``"auto"``,
    its old spelling ``None`` and ``"gpu"`` make a renderer: test_backend.py covers them), with
    what it made released."""
    if renderer is None or (isinstance(renderer, str) and renderer in ("auto", "gpu")):
        assume(False)
    backend, owned = vdtf.backend.as_backend(renderer, shared=False)
    if owned:
        backend.release()


REFERENCE = vdtf.ReferenceRenderer()


def _cases():
    vol = _vol()
    return {
        "Volume": (vdtf.Volume, dict(data=np.ones((3, 3, 3), np.float32), spacing=(1, 1, 1),
                                     origin=(0, 0, 0), value_range=None, name=None,
                                     metadata=None), {}),
        "GaussianMixture": (vdtf.GaussianMixture, dict(means=[0.5], sigmas=[0.1],
                                                       amplitudes=[0.5], colormap=None), {}),
        "GaussianMixture2D": (vdtf.GaussianMixture2D,
                              dict(means=[[0.5, 0.5]], sigmas=[[0.1, 0.2]], amplitudes=[0.5],
                                   colormap=None), {}),
        "PiecewiseLinear": (vdtf.PiecewiseLinear, dict(x=[0.0, 1.0], y=[0.0, 1.0]), {}),
        "Box": (vdtf.Box, dict(lo=0.2, hi=0.6, amplitude=0.5), {}),
        "Triangle": (vdtf.Triangle, dict(center=0.5, half_width=0.2, amplitude=0.5), {}),
        "tf.opacity": (lambda bins: TF.opacity(bins), dict(bins=16), {}),
        "tf.jacobian": (lambda bins: TF.jacobian(bins), dict(bins=16), {}),
        "tf.with_params": (lambda theta: TF.with_params(theta), dict(theta=TF.params),
                           {"theta": ("theta",)}),
        "tf.from_json": (lambda s: vdtf.TransferFunction.from_json(s), dict(s=TF.to_json()), {}),
        "tf.from_dict": (lambda d: vdtf.TransferFunction.from_dict(d), dict(d=TF.to_dict()),
                         {"d": ("dict", "key", "type")}),
        "add_component": (lambda mean, sigma, amplitude: TF.add_component(mean, sigma, amplitude),
                          dict(mean=0.5, sigma=0.1, amplitude=0.5), {}),
        "Camera.orbit": (vdtf.Camera.orbit, dict(azimuth=30, elevation=20, distance=None,
                                                 projection="perspective", fov=30,
                                                 size=(4, 4), height=None), {}),
        "Camera.look_at": (vdtf.Camera.look_at, dict(eye=(0, -20, 0), target=(0, 0, 0),
                                                     up=(0, 0, 1), projection="orthographic",
                                                     height=None, fov=30, size=(4, 4)),
                           {"eye": ("target",), "target": ("eye",), "up": ("view",)}),
        "VisibilityHistogram": (vdtf.VisibilityHistogram,
                                dict(values=np.ones(4), value_range=(0.0, 1.0)), {}),
        "Volume.data_histogram": (lambda bins: vol.data_histogram(bins), dict(bins=8), {}),
        "Volume.bin_index": (lambda values, bins: vol.bin_index(values, bins),
                             dict(values=[0.1, 0.5], bins=8), {}),
        "bin_centers": (vdtf.transfer.bin_centers, dict(bins=8), {}),
        "Camera.with_size": (lambda size: CAM.with_size(size), dict(size=(4, 3)), {}),
        "datasets.slabs": (vdtf.datasets.slabs, dict(values=(0.0, 1.0), thicknesses=(2, 2),
                                                     axis="z", cross_section=(2, 3)),
                           {"values": ("values", "thicknesses"),
                            "thicknesses": ("thicknesses", "values")}),
        "plot.composite": (vdtf.plot.composite, dict(image=np.zeros((2, 3, 4)),
                                                     background=(0.0, 0.0, 0.0)), {}),
        "interop.to_paraview_json": (
            lambda bins, name: vdtf.interop.to_paraview_json(TF, vol, bins=bins, name=name),
            dict(bins=8, name="t"), {}),
        "reference.visibility_histogram": (
            ref.visibility_histogram,
            dict(volume=vol, tf=TF, camera=CAM, bins=8, slices=4, interpolation="linear",
                 opacity_unit=None, method=None), {}),
        "reference.visibility_histogram_2d": (
            ref.visibility_histogram_2d,
            dict(volume=vol, tf=TF2, camera=CAM, bins=(8, 4), slices=4, interpolation="linear",
                 opacity_unit=None), {}),
        "reference.render": (
            ref.render, dict(volume=vol, tf=TF, camera=CAM, slices=4, colormap=None, bins=8,
                             interpolation="linear", opacity_unit=None, background=None,
                             shading=False, min_transmittance=0.0),
            {"colormap": ("colormap", "colour", "color")}),
        "reference.visibility_gradient": (
            ref.visibility_gradient,
            dict(volume=vol, tf=TF, camera=CAM, importance=TF, normalized=True, bins=8, slices=4,
                 interpolation="linear", opacity_unit=None), {"normalized": ()}),
        "datasets.box": (vdtf.datasets.box, dict(shape=(4, 4, 4), value=1.0, background=0.0,
                                                 margin=1, spacing=(1, 1, 1), origin=(0, 0, 0)),
                         {}),
        "datasets.noise": (vdtf.datasets.noise, dict(shape=(4, 4, 4), smoothness=1.0, seed=0),
                           {}),
        "datasets.shells": (vdtf.datasets.shells, dict(size=6, radii=(0.5,), values=(1.0,),
                                                       background=0.0, smooth=0.0), {}),
        "energy.evaluate": (
            vdtf.energy.evaluate,
            dict(volume=vol, tf=TF, camera=CAM, target=None, importance=None,
                 weights=(0.5, 0.5, 1.0), bounds=None, gradient="adjoint", bins=8, slices=4,
                 sampling=None),
            {}),
        "optimize": (
            vdtf.optimize,
            dict(volume=vol, tf0=TF, camera=CAM, weights=(0.5, 0.5, 1.0), method="cg",
                 gradient="adjoint", options={"maxiter": 1}, bins=8, slices=4, tolerance=None),
            {}),
        "Sampling": (vdtf.Sampling, dict(bins=None, slices="auto", tolerance=None,
                                         integration="auto", substeps=None,
                                         interpolation="linear", opacity_unit=None,
                                         skip_threshold=0.0, histogram_method="auto",
                                         min_transmittance=1e-6, region=None), {}),
        "backend.as_backend": (_as_backend, dict(renderer="reference"), {}),
        "reference.ReferenceRenderer.visibility_histogram": (
            lambda volume, tf, camera, **kw: REFERENCE.visibility_histogram(volume, tf, camera,
                                                                            **kw),
            dict(volume=vol, tf=TF, camera=CAM, bins=8, slices=4, method="auto"), {}),
        "explore": (
            vdtf.explore,
            dict(volume=vol, tf=TF, camera=CAM, parameter=0, direction=1, step=None,
                 max_steps=2, bins=8, slices=4), {}),
    }


CASES = _cases()
# arguments whose awkward values legitimately mean something else (documented behaviour)
SKIP = {("Volume", "name"), ("Volume", "metadata")}


def _reals(value):
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        return np.zeros(0)
    return arr.astype(np.float64).ravel() if arr.dtype.kind in "biuf" else np.zeros(0)


def _huge(limit):
    return lambda v: bool(np.any(np.abs(_reals(v)) > limit))


def _complex_array(v):
    return isinstance(v, np.ndarray) and v.dtype.kind == "c"


def _leave(limit=3e38):
    """Leave out complex arrays (ComplexWarning) and reals beyond ``limit``."""
    return lambda v: _complex_array(v) or _huge(limit)(v)


# Known gaps in modules this suite does not own (reported, with the change wanted): for these
# arguments a ValueError/TypeError is accepted even when its message does not name the
# argument, and the values that raise something else are left out of the pool (a function of
# the value, or None for none). Empty: every public argument is refused clearly.
KNOWN = {}


@pytest.mark.parametrize("case", sorted(CASES))
@given(data=st.data())
def test_bad_arguments_are_refused_clearly(case, data):
    fn, base, aliases = CASES[case]
    arg = data.draw(st.sampled_from(sorted(a for a in base if (case, a) not in SKIP)), "arg")
    value = data.draw(WEIRD, "value")
    kwargs = dict(base, **{arg: value})
    if (case, arg) in KNOWN:
        leave_out = KNOWN[case, arg]
        assume(leave_out is None or not leave_out(value))
        try:
            _check_result(fn(**kwargs))
        except ALLOWED:
            pass
        return
    _call(fn, kwargs, arg, aliases.get(arg, ()), _expected_error(case, arg, value))


def test_policy_covers_every_validated_argument():
    # every argument of the cases above that POLICY lists exists, and every case of a module
    # validated through vdtf.validation has a POLICY entry (so the policy is actually checked)
    for case, kinds in POLICY.items():
        assert case in CASES, case
        assert set(kinds) <= set(CASES[case][1]), (case, set(kinds) - set(CASES[case][1]))
        assert all(k.rstrip("?") in CLASSIFY for k in kinds.values())
    unchecked = {c for c in CASES if not c.startswith(("reference.", "energy.", "optimize",
                                                      "explore"))} - set(POLICY)
    assert not unchecked


@pytest.mark.parametrize("case, arg, value, error", [
    ("Volume.data_histogram", "bins", 2.5, TypeError),
    ("Volume.data_histogram", "bins", 70000, ValueError),
    ("Volume", "value_range", "ab", TypeError),
    ("VisibilityHistogram", "value_range", "ab", TypeError),
    ("Camera.orbit", "size", (4, 4, 4), ValueError),
    ("Camera.orbit", "projection", 3, TypeError),
    ("datasets.box", "margin", 1.5, TypeError),
    ("plot.composite", "background", (2, 0, 0), ValueError),
    ("tf.opacity", "bins", 0.5, TypeError),
])
def test_policy_on_the_examples_of_issue_9(case, arg, value, error):
    # the classifier asks for the policy's exception, and the call raises it
    assert _expected_error(case, arg, value) is error
    fn, base, _ = CASES[case]
    with pytest.raises(error, match=arg):
        fn(**dict(base, **{arg: value}))


@pytest.mark.parametrize("case, arg, value, error", [
    ("Sampling", "slices", "many", ValueError),
    ("Sampling", "slices", 2.5, TypeError),
    ("Sampling", "slices", 0, ValueError),
    ("Sampling", "tolerance", "x", TypeError),
    ("Sampling", "tolerance", 1e-9, ValueError),
    ("Sampling", "bins", "8", TypeError),
    ("Sampling", "bins", (8, 4, 2), ValueError),
    ("Sampling", "integration", 3, TypeError),
    ("Sampling", "integration", "exact", ValueError),
    ("Sampling", "substeps", 1.5, TypeError),
    ("Sampling", "substeps", 0, ValueError),
    ("Sampling", "interpolation", None, TypeError),
    ("Sampling", "opacity_unit", -1.0, ValueError),
    ("Sampling", "skip_threshold", "0", TypeError),
    ("Sampling", "skip_threshold", 1.0, ValueError),
    ("Sampling", "histogram_method", 3, TypeError),
    ("Sampling", "min_transmittance", True, TypeError),
    ("backend.as_backend", "renderer", "vulkan", ValueError),
    ("backend.as_backend", "renderer", object(), TypeError),
    ("energy.evaluate", "sampling", "x", TypeError),
    ("optimize", "tolerance", -1, ValueError),
    ("optimize", "tolerance", "x", TypeError),
    ("reference.ReferenceRenderer.visibility_histogram", "method", 3, TypeError),
    ("reference.ReferenceRenderer.visibility_histogram", "method", "scatter", ValueError),
])
def test_policy_on_the_entry_points_of_one_sampling(case, arg, value, error):
    # Sampling's fields, as_backend, sampling=, tolerance= and a backend's method=: the
    # classifier asks for the policy's exception, and the call raises it
    assert _expected_error(case, arg, value) is error
    fn, base, _ = CASES[case]
    with pytest.raises(error, match=arg):
        fn(**dict(base, **{arg: value}))


@pytest.mark.parametrize("workers, error", [("2", TypeError), (2.5, TypeError),
                                            (True, TypeError), (0, ValueError),
                                            (-1, ValueError)])
def test_policy_on_batch_workers(workers, error):
    # refused before any cluster is made (a valid value would start one, so no fuzzing here)
    assert (ValueError if CLASSIFY["int"](workers) else TypeError) is error
    with pytest.raises(error, match="workers"):
        vdtf.batch.histograms_many(_vol(), TF, CAM, workers=workers, progress=False)


@given(shape=array_shapes(min_dims=0, max_dims=5, min_side=0, max_side=4),
       dtype=st.sampled_from(DTYPES + [np.str_, np.object_]))
def test_volume_shapes_and_dtypes(shape, dtype):
    # fewer than 2 voxels on an axis, not 3-D, complex or non-numeric: refused and explained;
    # otherwise a Volume whose value range is finite and increasing
    data = np.zeros(shape, dtype=dtype)
    try:
        vol = vdtf.Volume(data)
    except ALLOWED as exc:
        assert "data" in str(exc)
        ok_shape = len(shape) == 3 and min(shape) >= 2
        ok_dtype = np.dtype(dtype).kind in "biuf"
        assert not (ok_shape and ok_dtype), str(exc)
        return
    lo, hi = vol.value_range
    assert np.isfinite(lo) and np.isfinite(hi) and lo < hi
    assert min(vol.shape) >= 2


def test_read_refuses_bad_paths(tmp_path):
    for path in (None, 3, b"\0", ["a"]):
        with pytest.raises(TypeError, match="path"):
            vdtf.read(path)
    with pytest.raises(FileNotFoundError):
        vdtf.read(tmp_path / "missing.vti")
    with pytest.raises(ValueError, match="file type|suffix|format"):
        vdtf.read(tmp_path / "volume.xyz")
    raw = tmp_path / "v.raw"
    raw.write_bytes(bytes(10))
    with pytest.raises(ValueError, match="shape"):
        vdtf.read(raw, dtype=np.uint8)
    with pytest.raises(ValueError, match="shape|size|bytes"):
        vdtf.read(raw, shape=(3, 3, 3), dtype=np.uint8)


# ---------------------------------------------------------------------- GL API
GL_CASES = {
    "render": ("render", dict(slices=4, colormap=None, bins=8, interpolation="linear",
                              opacity_unit=None, background=None, method="auto", shading=False,
                              min_transmittance=0.0, integration="sampled", substeps=1,
                              skip_threshold=0.0),
               {"colormap": ("colormap", "colour", "color")}),
    "visibility_histogram": ("visibility_histogram",
                             dict(bins=8, slices=4, interpolation="linear", opacity_unit=None,
                                  method="auto", integration="sampled", substeps=1,
                                  skip_threshold=0.0), {}),
    "visibility_histogram_2d": ("visibility_histogram_2d",
                                dict(bins=(8, 4), slices=4, interpolation="linear",
                                     opacity_unit=None, method="auto"), {}),
    "visibility_gradient": ("visibility_gradient",
                            dict(importance=TF, normalized=True, bins=8, slices=4,
                                 interpolation="linear", opacity_unit=None), {"normalized": ()}),
    "transmittance": ("transmittance", dict(slices=4, bins=8, interpolation="linear",
                                            opacity_unit=None), {}),
}
GL_POSITIONAL = ("volume", "tf", "camera")


def _max_cached():
    from vdtf.gl.resources import MAX_CACHED as _MAX_CACHED

    return _MAX_CACHED


def _bounded(renderer):
    _MAX_CACHED = _max_cached()
    assert len(renderer.resources.programs) <= _MAX_CACHED
    assert len(renderer.resources.tables) <= _MAX_CACHED
    assert len(renderer.resources.targets) <= _MAX_CACHED
    assert len(renderer.resources.buffers) <= 8
    assert len(renderer.resources.vaos) <= 2 * _MAX_CACHED


@pytest.mark.parametrize("case", sorted(GL_CASES))
@GL_SETTINGS
@given(data=st.data())
def test_gl_bad_arguments_are_refused_clearly(renderer, case, data):
    name, base, aliases = GL_CASES[case]
    vol = _vol()
    full = dict(volume=vol, tf=TF, camera=CAM, **base)
    arg = data.draw(st.sampled_from(sorted(full)), "arg")
    value = data.draw(WEIRD, "value")
    kwargs = dict(full, **{arg: value})
    method = getattr(renderer, name)

    def fn(volume, tf, camera, **kw):
        return method(volume, tf, camera, **kw)

    _call(fn, kwargs, arg, aliases.get(arg, ()), _expected_error(case, arg, value, GL_POLICY))
    assert renderer.ctx.error == "GL_NO_ERROR"
    _bounded(renderer)


@pytest.mark.parametrize("case", sorted(GL_POLICY))
@pytest.mark.parametrize("value, error", [(3, TypeError), (2.5, TypeError),
                                          ("magic", ValueError)])
def test_gl_policy_on_the_method(renderer, case, value, error):
    # a method that is not a string is a TypeError, an unknown name a ValueError (as on the
    # reference backend, test_policy_on_the_entry_points_of_one_sampling)
    assert _expected_error(case, "method", value, GL_POLICY) is error
    name, base, _ = GL_CASES[case]
    tf = TF2 if case.endswith("_2d") else TF
    with pytest.raises(error, match="method"):
        getattr(renderer, name)(_vol(), tf, CAM, **dict(base, method=value))
    assert renderer.ctx.error == "GL_NO_ERROR"


@st.composite
def gl_scenes(draw):
    shape = tuple(draw(st.integers(2, 7)) for _ in range(3))
    dtype = draw(st.sampled_from([np.uint8, np.uint16, np.int16, np.int32, np.float32,
                                  np.float64, np.int64, np.bool_]))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 16)))
    raw = rng.random(shape)
    if draw(st.booleans()):
        raw[rng.random(shape) < 0.1] = 0.0
    if np.dtype(dtype).kind == "f":
        data = (raw * draw(st.sampled_from([1.0, 1e-30, 1e30, 1e6]))).astype(dtype)
        if draw(st.booleans()):
            data.reshape(-1)[rng.integers(0, data.size, 2)] = draw(
                st.sampled_from([np.nan, np.inf, -np.inf]))
    elif dtype is np.bool_:
        data = raw > 0.5
    else:
        info = np.iinfo(dtype)
        lo, hi = max(info.min, -(2 ** 40)), min(info.max, 2 ** 40)
        data = (lo + raw * (hi - lo)).astype(dtype)
    try:
        vol = vdtf.Volume(data, spacing=tuple(draw(st.sampled_from([0.5, 1.0, 3.0]))
                                              for _ in range(3)))
    except ValueError:        # every voxel NaN/inf: refused, tested elsewhere
        vol = vdtf.Volume(np.ones(shape, np.float32))
    k = draw(st.integers(1, 4))
    tf = vdtf.GaussianMixture(rng.uniform(-0.2, 1.2, k), rng.uniform(1e-3, 0.5, k),
                              rng.uniform(0, 1, k))
    cam = vdtf.Camera.orbit(draw(st.floats(-180, 180)), draw(st.floats(-90, 90)),
                            projection=draw(st.sampled_from(["perspective", "orthographic"])),
                            fov=draw(st.sampled_from([1.0, 30.0, 120.0])),
                            size=(draw(st.integers(1, 24)), draw(st.integers(1, 24))))
    bins = draw(st.sampled_from([2, 3, 16, 64, 255, 2048, 2049, 4096]))
    slices = draw(st.integers(1, 40))
    interpolation = draw(st.sampled_from(["linear", "nearest"]))
    return vol, tf, cam, bins, slices, interpolation


@settings(GL_SETTINGS, max_examples=30)
@given(scene=gl_scenes(), method=st.sampled_from(["compute", "scatter", "gather"]))
def test_gl_valid_variety(renderer, scene, method):
    # Valid but varied input: every dtype, NaN/inf voxels, any view, bins on both sides of the
    # shared-memory limit, images of one pixel and more. The VH is finite and non-negative, its
    # total equals the rendered image's summed alpha (docs/design.md §2) and the reference's (1e-3,
    # float32 against float64), the gradient is finite, and the caches stay bounded.
    vol, tf, cam, bins, slices, interpolation = scene
    kw = dict(bins=bins, slices=slices, interpolation=interpolation)
    vh = renderer.visibility_histogram(vol, tf, cam, method=method, **kw)
    _check_result(vh)
    img = renderer.render(vol, tf, cam, **kw)
    assert img.shape == (cam.size[1], cam.size[0], 4) and np.all(np.isfinite(img))
    alpha = float(img[..., 3].astype(np.float64).sum())
    assert vh.total == pytest.approx(alpha, rel=1e-4, abs=1e-6)
    expected = ref.visibility_histogram(vol, tf, cam, **kw)
    assert vh.total == pytest.approx(expected.total, rel=1e-3, abs=1e-6)
    g = renderer.visibility_gradient(vol, tf, cam, tf, **kw)
    _check_result(g)
    assert renderer.ctx.error == "GL_NO_ERROR"
    _bounded(renderer)


def test_gl_caches_stay_bounded_over_many_bins_and_sizes(renderer):
    # 30 different bin counts and image sizes through every path (each bin count compiles its
    # own compute programs): at most _MAX_CACHED programs, tables and targets are kept (least
    # recently used go), buffers one per role
    vol = _vol()
    for i in range(30):
        cam = vdtf.Camera.orbit(size=(3 + i % 17, 2 + i % 5))
        bins = 2 + 7 * i
        renderer.visibility_histogram(vol, TF, cam, bins=bins, slices=2, method="compute")
        renderer.visibility_histogram(vol, TF, cam, bins=bins, slices=2, method="gather")
        renderer.render(vol, TF, cam, bins=bins, slices=2, method="slices")
        if i % 6 == 0:
            renderer.visibility_histogram(vol, TF, cam, bins=bins, slices=2, method="scatter")
            renderer.visibility_gradient(vol, TF, cam, TF, bins=bins, slices=2)
        _bounded(renderer)
    assert len(renderer.resources.programs) == len(renderer.resources.tables) == len(renderer.resources.targets) \
        == _max_cached()
    assert renderer.ctx.error == "GL_NO_ERROR"
    # and the renderer still gives the right answer afterwards
    cam = vdtf.Camera.orbit(size=(6, 5))
    expected = ref.visibility_histogram(vol, TF, cam, bins=16, slices=8)
    for method in ("compute", "scatter", "gather"):
        vh = renderer.visibility_histogram(vol, TF, cam, bins=16, slices=8, method=method)
        assert np.abs(vh.values - expected.values).sum() <= 1e-3 * expected.total


def test_renderer_constructor_arguments(gl_context):
    for size in (0, -1, (0, 3), "big", 1.5, (3, 3, 3), 2 ** 40):
        with pytest.raises(ALLOWED, match="size"):
            vdtf.Renderer(size=size, context=gl_context)
    with pytest.raises(ALLOWED, match="context"):
        vdtf.Renderer(context="not a context")
