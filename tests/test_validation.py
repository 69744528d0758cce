"""vdtf.validation: one policy (TypeError for a wrong type, ValueError for a wrong value), one
limit per quantity, and the same answer from every module that takes the quantity."""

import ast
import pathlib

import numpy as np
import pytest

import vdtf
from vdtf import camera, cli, interop, plot, presets, sampling, transfer
from vdtf import validation as v

SRC = pathlib.Path(vdtf.__file__).parent


# ---------------------------------------------------------------------- each check
@pytest.mark.parametrize("value, error", [
    (2, None), (65536, None), (np.int16(300), None), (np.array(7), None),
    (1, ValueError), (0, ValueError), (-5, ValueError), (65537, ValueError),
    (70000, ValueError), (2 ** 70, ValueError),
    (2.5, TypeError), (2.0, TypeError), (True, TypeError), (np.bool_(True), TypeError),
    ("8", TypeError), (None, TypeError), ([8], TypeError), (np.float32(4), TypeError),
])
def test_check_bins(value, error):
    if error is None:
        assert v.check_bins(value) == int(value) and type(v.check_bins(value)) is int
        return
    with pytest.raises(error, match=r"bins must be an integer in \[2, 65536\]"):
        v.check_bins(value)


def test_check_int_bounds_and_message():
    assert v.check_int(0, "margin", minimum=0) == 0
    assert v.check_int(-3, "offset") == -3
    with pytest.raises(ValueError, match=r"ncols must be an integer >= 1, got 0 \(int\)"):
        v.check_int(0, "ncols", minimum=1)
    with pytest.raises(ValueError, match=r"k must be an integer <= 4, got 5"):
        v.check_int(5, "k", maximum=4)
    with pytest.raises(TypeError, match=r"ncols must be an integer >= 1, got '3' \(str\)"):
        v.check_int("3", "ncols", minimum=1)


@pytest.mark.parametrize("value, kw, out", [
    (30, dict(gt=0, lt=180), 30.0), (np.float32(0.5), {}, 0.5), (np.array(2.0), {}, 2.0),
    (-0.0, {}, 0.0), (0, dict(ge=0, lt=1), 0.0), (None, dict(allow_none=True), None),
])
def test_check_real_accepts(value, kw, out):
    got = v.check_real(value, "x", **kw)
    assert got == out and (got is None or type(got) is float)
    if out == 0.0:
        assert np.copysign(1.0, got) == 1.0          # -0.0 made 0.0


@pytest.mark.parametrize("value, kw, error", [
    (180, dict(gt=0, lt=180), ValueError), (0, dict(gt=0), ValueError),
    (1.0, dict(ge=0, lt=1), ValueError), (-1e-300, dict(ge=0), ValueError),
    (np.nan, {}, ValueError), (np.inf, {}, ValueError), (10 ** 400, {}, ValueError),
    (True, {}, TypeError), ("1", {}, TypeError), (None, {}, TypeError), (1j, {}, TypeError),
    ([1.0], {}, TypeError), (np.ones(1), {}, TypeError),
])
def test_check_real_refuses(value, kw, error):
    with pytest.raises(error, match="fov must be a finite number"):
        v.check_real(value, "fov", **kw)


def test_check_real_message_shows_the_interval():
    with pytest.raises(ValueError, match=r"fov must be a finite number of degrees in \(0, 180\)"
                                         r", got 200 \(int\)"):
        v.check_real(200, "fov", gt=0, lt=180, unit=" of degrees")
    with pytest.raises(ValueError, match=r"in \[0, 1\), got 1.0"):
        v.check_real(1.0, "min_transmittance", ge=0, lt=1)


def test_check_flag():
    assert v.check_flag(True, "shading") is True
    assert v.check_flag(np.bool_(False), "shading") is False
    assert v.check_flag(1, "shading") is True
    for bad in (2, "yes", None, 0.0, [True]):
        with pytest.raises(TypeError, match="shading must be True or False"):
            v.check_flag(bad, "shading")


def test_check_choice():
    assert v.check_choice("nearest", "interpolation", v.INTERPOLATIONS) == "nearest"
    with pytest.raises(ValueError, match=r"interpolation must be one of 'linear', 'nearest', "
                                         r"got 'cubic'"):
        v.check_interpolation("cubic")
    for bad in (0, None, b"linear", ["linear"]):
        with pytest.raises(TypeError, match="interpolation must be one of"):
            v.check_interpolation(bad)


def test_check_instance_and_attributes():
    vol = vdtf.datasets.box((4, 4, 4))
    assert v.check_instance(vol, "volume", vdtf.Volume) is vol
    assert v.check_instance(None, "volume", vdtf.Volume, allow_none=True) is None
    with pytest.raises(TypeError, match=r"volume must be a vdtf.Volume or None, got 3 \(int\)"):
        v.check_instance(3, "volume", vdtf.Volume, allow_none=True)
    with pytest.raises(TypeError, match=r"vh must be a histogram \(an object with \.values, "
                                        r"\.bins\)"):
        v.check_attributes(object(), "vh", ("values", "bins"), what="a histogram")
    assert v.check_path("a.vti") == "a.vti"
    with pytest.raises(TypeError, match="path must be a str or os.PathLike"):
        v.check_path(b"a.vti")


def test_real_array_names_the_bad_element():
    out = v.real_array([1, 2.5], "radii", gt=0)
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.5]
    with pytest.raises(ValueError, match=r"radii\[1\] must be > 0, got 0.0"):
        v.real_array([1, 0], "radii", gt=0)
    with pytest.raises(ValueError, match=r"y\[0, 1\] must be finite, got nan"):
        v.real_array([[0, np.nan]], "y")
    with pytest.raises(ValueError, match=r"means must be an array of real numbers \(1-D\)"):
        v.real_array(np.zeros((2, 2)), "means", ndim=1)
    assert v.real_array(3, "means", atleast_1d=True, ndim=1).shape == (1,)
    # wrong types: text, None, objects, complex, booleans (unless allowed), ragged nesting
    for bad in ("abc", None, object(), [1j], np.zeros(2, complex), [True, False], [[1, 2], [3]],
                {"a": 1}, [None, 1]):
        with pytest.raises(TypeError, match="means must be an array of real numbers"):
            v.real_array(bad, "means")
    assert v.real_array([True], "m", allow_bool=True).tolist() == [1.0]
    # Python integers beyond int64 are numbers: the value, not the type, is checked
    assert v.real_array([2 ** 70], "m").tolist() == [2.0 ** 70]


def test_check_vector3():
    assert v.check_vector3((1, 2, 3), "eye").tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match=r"spacing must be > 0 on every axis"):
        v.check_vector3((1, 0, 1), "spacing", positive=True)
    for bad in (5, (1, 2), (1, 2, 3, 4), (1, np.inf, 0)):
        with pytest.raises(ValueError, match="eye must be 3"):
            v.check_vector3(bad, "eye")
    for bad in ("abc", None, (1, "2", 3), (True, False, True)):
        with pytest.raises(TypeError, match="eye must be 3 numbers"):
            v.check_vector3(bad, "eye")


def test_check_ints():
    assert v.check_ints((4, np.int64(5), 6), "shape", length=3, minimum=2) == (4, 5, 6)
    assert v.check_ints(np.array([2, 3]), "cross_section", length=2) == (2, 3)
    for bad in ((4, 4), (4, 1, 4), 4, np.ones((3, 1), int), []):
        with pytest.raises(ValueError, match="shape must be 3 integers"):
            v.check_ints(bad, "shape", length=3, minimum=2)
    for bad in ((4.0, 4, 4), "444", None, np.ones(3), (4, None, 4), {1: 2}):
        with pytest.raises(TypeError, match="shape must be 3 integers"):
            v.check_ints(bad, "shape", length=3, minimum=2)


@pytest.mark.parametrize("value, error", [
    ((0, 255), None), ([np.float32(-1), 1], None), (np.array([0.0, 1e300]), None),
    ((5, 5), ValueError), ((6, 5), ValueError), ((0, np.nan), ValueError), ((1,), ValueError),
    ((1, 2, 3), ValueError), (3.0, ValueError), ((-1e308, 1e308), ValueError),
    ("ab", TypeError), (None, TypeError), ((0, "1"), TypeError), ((0, 1j), TypeError),
    ((False, True), TypeError),
])
def test_check_value_range(value, error):
    if error is None:
        lo, hi = v.check_value_range(value)
        assert (lo, hi) == tuple(float(x) for x in value)
        return
    with pytest.raises(error, match="value_range"):
        v.check_value_range(value)


@pytest.mark.parametrize("value, out", [(64, (64, 64)), ((320, 240), (320, 240)),
                                        ([3, 2.0], (3, 2)), (np.array([5, 6]), (5, 6)),
                                        ((16384, 1), (16384, 1))])
def test_check_size_accepts(value, out):
    assert v.check_size(value) == out


@pytest.mark.parametrize("value, error", [
    (0, ValueError), (-1, ValueError), ((0, 3), ValueError), ((3, 3, 3), ValueError),
    ((16385, 4), ValueError), (2 ** 40, ValueError), (np.ones((2, 2), int), ValueError),
    ("big", TypeError), (1.5, TypeError), (64.0, TypeError), ((3, 2.5), TypeError),
    (None, TypeError), (True, TypeError), ((True, 3), TypeError), ({"w": 3}, TypeError),
])
def test_check_size_refuses(value, error):
    with pytest.raises(error, match=r"size must be an integer or two integers \(width, height\) "
                                    r"in \[1, 16384\] pixels"):
        v.check_size(value)


def test_check_color_and_background():
    assert v.check_color("white") == (1.0, 1.0, 1.0)
    assert v.check_color("#ff0000") == (1.0, 0.0, 0.0)
    assert v.check_color(np.array([[0, 0.5, 1]])) == (0.0, 0.5, 1.0)
    bg = v.check_background((0, 0.5, 1))
    assert bg.dtype == np.float64 and bg.tolist() == [0.0, 0.5, 1.0]
    for bad in ((2, 0, 0), (0, 0), (0, 0, 0, 1), (np.nan, 0, 0), "no-such-colour", 0.5):
        with pytest.raises(ValueError, match="background must be a matplotlib colour name or 3"):
            v.check_background(bad)
    for bad in (None, object(), (0, "0", 0), [0j, 0, 0]):
        with pytest.raises(TypeError, match="background must be a matplotlib colour name or 3"):
            v.check_background(bad)


def test_check_dtype():
    assert v.check_dtype("uint16") == np.uint16
    with pytest.raises(ValueError, match="dtype must be a numpy integer or float dtype, got "
                                         "complex128"):
        v.check_dtype(complex)
    with pytest.raises(ValueError, match="dtype must be a numpy bool or integer or float dtype"):
        v.check_dtype("U3", kinds="biuf")
    with pytest.raises(TypeError, match="dtype must be a numpy dtype"):
        v.check_dtype("no-such-dtype")


def test_describe_is_short():
    assert v.describe(2.5) == "2.5 (float)"
    assert v.describe("x" * 200).endswith("... (str)") and len(v.describe("x" * 200)) < 100
    assert v.describe(np.zeros((300, 300))) == ("array of shape (300, 300) and dtype float64 "
                                                "(ndarray)")


# ---------------------------------------------------------------------- the same everywhere
VOL = vdtf.datasets.box((4, 4, 4), value=1.0)
TF = vdtf.GaussianMixture([0.5], [0.1], [0.5])

BIN_TAKERS = {
    "validation.check_bins": v.check_bins,
    "sampling.check_bins": sampling.check_bins,
    "transfer.bin_centers": transfer.bin_centers,
    "TransferFunction.opacity": TF.opacity,
    "Volume.data_histogram": VOL.data_histogram,
    "Volume.bin_index": lambda bins: VOL.bin_index([0.5], bins),
    "interop.to_paraview_json": lambda bins: interop.to_paraview_json(TF, VOL, bins=bins),
}


@pytest.mark.parametrize("where", sorted(BIN_TAKERS))
def test_one_bin_limit_everywhere(where):
    # the examples of issue 9: bins=2.5 raised ValueError in Volume.data_histogram and
    # TypeError in sampling.check_bins; 70000 was accepted by one and refused by the other
    take = BIN_TAKERS[where]
    for bins in (1, 0, 65537, 70000):
        with pytest.raises(ValueError, match="bins"):
            take(bins)
    for bins in (2.5, "8", True, None):
        with pytest.raises(TypeError, match="bins"):
            take(bins)
    take(2)
    take(65536)


def test_histogram_bins_share_the_limit():
    # a VisibilityHistogram's bin count is the length of its values: the same [2, 65536]
    for n in (2, 65536):
        assert vdtf.VisibilityHistogram(np.ones(n), (0, 1)).bins == n
    for n in (0, 1, 65537):
        with pytest.raises(ValueError, match="values"):
            vdtf.VisibilityHistogram(np.ones(n), (0, 1))


@pytest.mark.parametrize("bad, error", [("ab", TypeError), ((0, "1"), TypeError),
                                        ((1, 0), ValueError), ((0, np.inf), ValueError),
                                        ((0, 1, 2), ValueError)])
def test_value_range_same_in_volume_and_histogram(bad, error):
    # issue 9: ValueError in volume.py and TypeError in histogram.py for the same value
    with pytest.raises(error, match="value_range"):
        vdtf.Volume(np.zeros((2, 2, 2)), value_range=bad)
    with pytest.raises(error, match="value_range"):
        vdtf.VisibilityHistogram(np.ones(4), bad)


@pytest.mark.parametrize("bad, error", [((2, 0, 0), ValueError), ("no-such-colour", ValueError),
                                        (None, TypeError), ((0, "a", 0), TypeError)])
def test_background_same_in_plot_and_renderers(bad, error):
    image = np.zeros((2, 2, 4))
    with pytest.raises(error, match="background"):
        plot.composite(image, background=bad)
    if bad is not None:                       # None means "no background" for a render
        with pytest.raises(error, match="background"):
            sampling.check_background(bad)


def test_old_names_are_the_new_checks():
    # kept so that code importing them keeps working (cli, gl)
    assert camera._size is v.check_size
    assert plot._check_background("white") == v.check_color("white")
    with pytest.raises(ValueError, match="background"):
        plot._check_background((2, 0, 0))
    for name in ("check_bins", "check_slices", "check_interpolation", "check_flag",
                 "check_background"):
        assert getattr(sampling, name) is getattr(v, name)
    assert sampling.INTERPOLATIONS == v.INTERPOLATIONS
    assert sampling.check_min_transmittance(0.5) == 0.5
    with pytest.raises(ValueError, match="min_transmittance"):
        sampling.check_min_transmittance(1.0)
    with pytest.raises(TypeError, match="min_transmittance"):
        sampling.check_min_transmittance("0.5")


def test_presets():
    assert cli.default_tf is presets.default_tf
    assert cli.DEMO_TF is presets.DEMO_TF
    tooth = vdtf.Volume(np.zeros((2, 2, 2)), name="tooth")
    assert presets.default_tf(tooth).means.tolist() == presets.DEMO_TF["means"]
    generic = presets.default_tf(VOL)
    assert generic == vdtf.GaussianMixture(**presets.GENERIC_TF)
    assert presets.default_tf() is not presets.default_tf()        # a new object each time


# ---------------------------------------------------------------------- imports
def _imports():
    """{module: {(imported module, name), ...}} for every relative import in the package,
    at module level or inside a function."""
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        mod = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        pkg = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = ".".join(pkg[:len(pkg) - node.level + 1] + ([node.module]
                                                                   if node.module else []))
                for alias in node.names:
                    sub = base + "." + alias.name
                    is_module = (SRC.parent / (sub.replace(".", "/") + ".py")).exists()
                    found.add((sub, None) if is_module else (base, alias.name))
        out[mod] = found
    return out


def test_no_import_cycle():
    # module-level and deferred imports alike; the package __init__ (which imports its
    # modules to re-export them) is left out
    graph = {m: {t for t, _ in found if t not in ("vdtf", m)}
             for m, found in _imports().items() if m != "vdtf"}
    seen, done = set(), set()

    def visit(m, path):
        if m in done:
            return
        assert m not in seen, f"import cycle: {' -> '.join(path + [m])}"
        seen.add(m)
        for t in sorted(graph.get(m, ())):
            visit(t, path + [m])
        done.add(m)

    for m in sorted(graph):
        visit(m, [])
    # the one edge between the histogram and its plot points one way
    assert "vdtf.plot" in graph["vdtf.histogram"]
    assert "vdtf.histogram" not in graph["vdtf.plot"]


VALIDATED = ("volume", "transfer", "camera", "histogram", "plot", "datasets", "io", "interop",
             "presets", "validation", "sampling")


@pytest.mark.parametrize("module", VALIDATED)
def test_no_private_name_imported(module):
    found = _imports()[f"vdtf.{module}"]
    private = sorted(f"{t}.{n}" for t, n in found if n and n.startswith("_"))
    assert not private


def test_validation_imports_numpy_only():
    tree = ast.parse((SRC / "validation.py").read_text(encoding="utf-8"))
    top = {a.name.split(".")[0] for node in tree.body if isinstance(node, ast.Import)
           for a in node.names}
    top |= {node.module.split(".")[0] for node in tree.body
            if isinstance(node, ast.ImportFrom) and node.module and not node.level}
    assert top <= {"math", "numbers", "os", "numpy", "__future__"}


# ---------------------------------------------------------------------- one home
# The check_* functions that are defined outside vdtf.validation, each for a reason; every other
# module takes its checks from vdtf.validation (an import or ``check_x = validation.check_x``).
OWN_HOME = {
    # builds a PixelRegion (the pixels of one image size), which sampling.py defines
    "sampling.check_region",
    # the check of the Sampling class defined beside it (sampling.py is not numpy-only
    # validation: it needs the class to build merged values)
    "sampling.check_sampling",
    # binds the energy's own default for None, start_bounds (vdtf.validation.check_bounds does
    # the checking)
    "energy.check_bounds",
    # builds a VisibilityTarget from the component shares of a mixture (vdtf.shares)
    "shares.check_visibility_target",
    # merges the optimizer's DEFAULT_OPTIONS and warns with scipy's OptimizeWarning
    "optimization._optimize.check_options",
    # a transfer function's colormap attribute: matplotlib Colormaps and the TF's colour tables
    "transfer.check_colormap",
}


CAM = vdtf.Camera.orbit(size=(4, 4))


def _module_name(path):
    return ".".join(path.relative_to(SRC).with_suffix("").parts)


def test_every_check_lives_in_validation():
    defined, aliases = set(), []
    for path in sorted(SRC.rglob("*.py")):
        module = _module_name(path)
        if module == "validation":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                    and node.name.startswith("check_"):
                defined.add(f"{module}.{node.name}")
        for node in tree.body:                 # check_x = ...: a re-export of validation's
            if isinstance(node, ast.Assign):
                for target in node.targets:
                    if isinstance(target, ast.Name) and target.id.startswith("check_"):
                        aliases.append((module, target.id, node.value))
    assert defined - OWN_HOME == set(), "checks defined outside vdtf.validation"
    assert OWN_HOME <= defined, OWN_HOME - defined        # the list stays short and true
    for module, name, value in aliases:
        assert isinstance(value, ast.Attribute) and isinstance(value.value, ast.Name) \
            and value.value.id == "validation" and value.attr == name, (module, name)


def test_moved_checks_are_the_same_objects():
    from vdtf import batch, energy
    from vdtf.gl import textures
    from vdtf.reference import backend as reference_backend

    for name in ("check_weights", "check_gradient", "check_tf", "check_cameras", "check_fit",
                 "check_context", "GRADIENTS", "FIT_CHOICES", "CONTEXT_FLOOR",
                 "CONTEXT_MIN_SHARE"):
        assert getattr(energy, name) is getattr(v, name), name
        assert name in energy.__all__
    for name in ("check_memory_budget", "check_on_large", "check_data_layout", "ON_LARGE",
                 "DATA_LAYOUTS"):
        assert getattr(textures, name) is getattr(v, name), name
        assert name in textures.__all__
    assert reference_backend._FILTERINGS is v.FILTERINGS
    assert vdtf.reference._FILTERINGS is v.FILTERINGS
    # energy.check_bounds: validation's with the energy's default
    tf = vdtf.GaussianMixture([0.5], [0.1], [0.5])
    lo, hi = energy.check_bounds(None, tf)
    np.testing.assert_array_equal(lo, energy.start_bounds(tf)[0])
    np.testing.assert_array_equal(hi, energy.start_bounds(tf)[1])
    np.testing.assert_array_equal(v.check_bounds([(0, 1)] * 3, tf)[1], np.ones(3))
    assert batch._check_positive_int(None, "workers") is None
    assert batch._check_positive_int(np.int64(3), "workers") == 3


@pytest.mark.parametrize("call, error, words", [
    (lambda: v.check_weights("abc"), TypeError, "weights must be three numbers"),
    (lambda: v.check_weights(("1", "1", "1")), TypeError, "weights"),
    (lambda: v.check_weights([True, True, True]), TypeError, "weights"),
    (lambda: v.check_weights((1, 1)), ValueError, "three numbers"),
    (lambda: v.check_weights((1, -1, 1)), ValueError, ">= 0"),
    (lambda: v.check_weights((0, 0, 0)), ValueError, "not all be zero"),
    (lambda: v.check_gradient(3), TypeError, "gradient"),
    (lambda: v.check_gradient("exact"), ValueError, "or None for no gradient"),
    (lambda: v.check_tf("tf"), TypeError, "tf must be a vdtf TransferFunction"),
    (lambda: v.check_cameras(42), TypeError, "camera must be a vdtf.Camera or a sequence"),
    (lambda: v.check_cameras("front"), TypeError, "camera"),
    (lambda: v.check_cameras([]), ValueError, "empty"),
    (lambda: v.check_cameras([CAM, 3]), TypeError, r"camera\[1\]"),
    (lambda: v.check_cameras([CAM], view_weights="1"), TypeError, "view_weights"),
    (lambda: v.check_cameras([CAM], view_weights=[1, 2]), ValueError, "one weight per view"),
    (lambda: v.check_cameras([CAM, CAM], view_weights=[0, 0]), ValueError, "not all 0"),
    (lambda: v.check_views([[CAM], "x"], sets=True), TypeError, r"cameras\[1\]"),
    (lambda: v.check_views([[]], sets=True), TypeError, r"cameras\[0\]"),
    (lambda: v.check_fit("peaks", TF), ValueError, "fit must be one of"),
    (lambda: v.check_fit([1, 0, 1], TF), TypeError, "boolean mask"),
    (lambda: v.check_fit([[True], [True, False]], TF), TypeError, "fit"),
    (lambda: v.check_fit(np.ones(2, bool), TF), ValueError, "one entry per parameter"),
    (lambda: v.check_context("yes"), ValueError, "context"),
    (lambda: v.check_context(True), TypeError, "context"),
    (lambda: v.check_context(0.5), ValueError, "context"),
    (lambda: v.check_bounds(3, TF), TypeError, "bounds"),
    (lambda: v.check_bounds((["a"] * 3, [1] * 3), TF), TypeError, "bounds"),
    (lambda: v.check_bounds((np.zeros(2), np.ones(2)), TF), ValueError, "bounds must give"),
    (lambda: v.check_bounds((np.ones(3), np.zeros(3)), TF), ValueError, "lo > hi"),
    (lambda: v.check_bounds((np.nan, 1), TF), ValueError, "NaN"),
    (lambda: v.check_memory_budget("1GB"), TypeError, "memory_budget"),
    (lambda: v.check_memory_budget(0), ValueError, "memory_budget"),
    (lambda: v.check_on_large(1), TypeError, "on_large"),
    (lambda: v.check_on_large("crash"), ValueError, "on_large"),
    (lambda: v.check_data_layout(None), TypeError, "data_layout"),
    (lambda: v.check_data_layout("tiled"), ValueError, "data_layout"),
    (lambda: v.check_int("2", "workers", minimum=1, allow_none=True), TypeError,
     "workers must be an integer >= 1 or None"),
    (lambda: v.check_int(0, "workers", minimum=1, allow_none=True), ValueError, "workers"),
    (lambda: v.check_items(5, "volumes", what="paths", one="path"), TypeError, "volumes"),
    (lambda: v.check_items(np.array(3), "volumes", what="paths", one="path"), TypeError,
     "volumes"),
    (lambda: v.check_keywords({"nope": 1}, ("bins",), "f"), TypeError, r"f\(\) got unexpected"),
])
def test_moved_checks_follow_the_policy(call, error, words):
    with pytest.raises(error, match=words):
        call()


def test_method_checks_follow_the_policy():
    # a backend's method that is not a string: TypeError (it was a ValueError); an unknown
    # name: ValueError
    from vdtf import batch
    from vdtf.reference import _check_method

    assert _check_method(None) == _check_method("auto") == "reference"
    with pytest.raises(TypeError, match="method"):
        _check_method(3)
    with pytest.raises(ValueError, match="has only method='reference'"):
        _check_method("scatter")
    with pytest.raises(TypeError, match="workers"):
        batch._check_positive_int("2", "workers")
    with pytest.raises(TypeError, match="workers"):
        batch._check_positive_int(2.0, "workers")
    with pytest.raises(ValueError, match="workers"):
        batch._check_positive_int(0, "workers")
