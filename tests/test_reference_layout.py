"""vdtf.reference as a package: every name it exposed as a single module is still there, and
the adjoint's weights live in the neutral vdtf.adjoint (shared with the GPU path)."""

import importlib

import numpy as np

import vdtf
import vdtf.adjoint
from vdtf import reference as ref

#: What ``vdtf.reference`` exposed as one module (``reference.py``), public and private.
NAMES = [
    # __all__
    "render", "visibility_histogram", "visibility_gradient", "transmittance",
    "VisibilityGradient", "ReferenceRenderer", "AdjointWeights", "adjoint_weights",
    "dtau_dopacity", "samples", "OPACITY_CLAMP", "gradient_field", "shading_factor",
    "DESCRIPTION", "segments", "visibility_histogram_2d", "visibility_gradient_2d", "render_2d",
    "samples_2d", "gradient_bins",
    # other public names
    "AMBIENT", "DIFFUSE", "VisibilityHistogram", "bin_table", "check_background", "check_flag",
    "check_min_transmittance", "check_skip_threshold", "info_record", "is_preintegrated",
    "prepare", "resolve_colormap",
    # private helpers
    "_EMPTY_C", "_EMPTY_F", "_EMPTY_I", "_FILTERINGS", "_REFERENCE_METHODS", "_adjoint_sweep",
    "_check_method", "_finite_ends", "_forward", "_forward_2d", "_info", "_info_2d",
    "_interpolate", "_monotone_parts", "_pixels", "_quadratic", "_quadratic_root",
    "_rays_in_box", "_setup", "_setup_2d", "_stream",
]

ALL = ["render", "visibility_histogram", "visibility_gradient", "transmittance",
       "VisibilityGradient", "ReferenceRenderer", "AdjointWeights", "adjoint_weights",
       "dtau_dopacity", "samples", "OPACITY_CLAMP", "gradient_field", "shading_factor",
       "DESCRIPTION", "segments", "visibility_histogram_2d", "visibility_gradient_2d",
       "render_2d", "samples_2d", "gradient_bins"]


def test_reference_still_exposes_every_name():
    missing = [n for n in NAMES if not hasattr(ref, n)]
    assert not missing
    assert ref.__all__ == ALL
    ns = {}
    exec("from vdtf.reference import *", ns)
    assert set(ALL) <= set(ns)
    assert vdtf.ReferenceRenderer is ref.ReferenceRenderer
    assert ref.DESCRIPTION == "reference (numpy)" and (ref.AMBIENT, ref.DIFFUSE) == (0.3, 0.7)


def test_reference_is_a_package_of_submodules():
    assert hasattr(ref, "__path__")
    for sub in ("geometry", "forward", "adjoint", "twod", "backend"):
        importlib.import_module(f"vdtf.reference.{sub}")


def test_adjoint_weights_live_in_vdtf_adjoint():
    for name in ("AdjointWeights", "adjoint_weights", "dtau_dopacity", "OPACITY_CLAMP",
                 "VisibilityGradient"):
        assert getattr(ref, name) is getattr(vdtf.adjoint, name), name
    assert vdtf.adjoint.AdjointWeights.__module__ == "vdtf.adjoint"
    assert vdtf.adjoint.VisibilityGradient.__module__ == "vdtf.adjoint"
    assert vdtf.adjoint.OPACITY_CLAMP == 1.0 - 1e-6
    aw = vdtf.adjoint.adjoint_weights(np.array([1.0, 0.0]), np.array([1.0, 3.0]))
    assert (aw.value, aw.weights.tolist()) == (0.25, [0.1875, -0.0625])
    assert vdtf.adjoint.dtau_dopacity(np.array([0.5, 1.0]))[0] == 2.0


def test_vdtf_adjoint_is_neutral():
    # plain numpy: neither the reference nor the GPU path
    import ast
    import inspect
    tree = ast.parse(inspect.getsource(vdtf.adjoint))
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(m and ("reference" in m or "gl" in m.split(".")) for m in mods)
