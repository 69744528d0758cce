"""Write docs/api.md: every public name of vdtf with its signature and one-line description.

The text comes from the docstrings (their first paragraph), so the reference stays in step with
the code. Run from the repository root::

    python docs/make_api.py            # writes docs/api.md
    python docs/make_api.py --check    # exits 1 if docs/api.md is out of date
"""

import argparse
import importlib
import inspect
import sys
from pathlib import Path

# (module, names or None for its __all__, heading, one-line description of the module)
SECTIONS = [
    ("vdtf", ["Volume", "read", "Camera", "Sampling", "GaussianMixture", "PiecewiseLinear",
              "Box", "Triangle", "Sum", "TransferFunctionBase", "TransferFunction",
              "GaussianMixture2D", "TransferFunction2D", "HistogramBase", "VisibilityHistogram",
              "VisibilityHistogram2D", "Renderer", "ReferenceRenderer", "optimize", "explore",
              "fit_images", "best_views"],
     "vdtf", "The top-level names (``import vdtf``)."),
    ("vdtf.sampling", ["Sampling", "VH_TOLERANCE", "IMAGE_TOLERANCE", "INTEGRATIONS",
                       "SlicePlan", "plan_slices", "prepare", "Preparation", "info_record",
                       "INFO_KEYS", "check_region", "PixelRegion"], "vdtf.sampling",
     "How a call integrates: the one plan every layer passes on, the slice plan, the "
     "preparation both backends share."),
    ("vdtf.accuracy", None, "vdtf.accuracy",
     "``slices=\"auto\"``: the plan that meets a tolerance at the least cost."),
    ("vdtf.adjoint", None, "vdtf.adjoint",
     "What the oracle and the GPU share of the adjoint (design §4)."),
    ("vdtf.shading", None, "vdtf.shading", "The headlight model both backends share."),
    ("vdtf.reference", None, "vdtf.reference",
     "The float64 numpy renderer: the oracle for every GPU result."),
    ("vdtf.energy", ["evaluate", "Energy", "Objective", "ImageTerm"], "vdtf.energy",
     "The energy of paper eq. 8 and its gradient."),
    ("vdtf.optimization", ["OptimizeResult", "ExploreResult"], "vdtf.optimization",
     "Results of the optimizers (the functions are ``vdtf.optimize`` and ``vdtf.explore``)."),
    ("vdtf.shares", ["responsibilities", "component_shares", "shares_vjp",
                     "check_visibility_target", "kl_divergence"], "vdtf.shares",
     "Component shares of a mixture and visibility targets."),
    ("vdtf.validation", None, "vdtf.validation", "Every input check, one exception policy."),
    ("vdtf.presets", None, "vdtf.presets", "Default transfer functions."),
    ("vdtf.batch", None, "vdtf.batch", "Batch runs over volumes × views × time steps on Dask."),
    ("vdtf.chunked", None, "vdtf.chunked",
     "zarr stores and OME-Zarr images opened as lazy volumes (docs/large_volumes.md)."),
    ("vdtf.io", None, "vdtf.io", "Reading volumes from files, every header checked first."),
    ("vdtf.fitting", None, "vdtf.fitting", "Transfer functions fitted to pictures."),
    ("vdtf.views", None, "vdtf.views", "Candidate views ranked by their visibility."),
    ("vdtf.transfer", ["colormap_table", "opacity_table", "bin_centers"], "vdtf.transfer",
     "Helpers for transfer-function tables."),
    ("vdtf.transfer2d", None, "vdtf.transfer2d",
     "2D transfer functions over (value, gradient magnitude) (TVCG 2011)."),
    ("vdtf.histogram2d", None, "vdtf.histogram2d",
     "The 2D visibility histogram over (value, gradient magnitude)."),
    ("vdtf.datasets", None, "vdtf.datasets", "Built-in volumes and phantoms."),
    ("vdtf.plot", None, "vdtf.plot", "Pictures: the VH of Fig. 1, convergence, images."),
    ("vdtf.widgets", None, "vdtf.widgets", "The Jupyter transfer-function editor."),
    ("vdtf.protocol", None, "vdtf.protocol",
     "What a backend is: the protocol, the shared base, capabilities."),
    ("vdtf.backend", ["as_backend", "default_backend", "open_renderer", "render",
                      "visibility_histogram", "BACKEND_CHOICES", "ReferenceFallbackWarning"],
     "vdtf.backend", "Choosing a backend: ``renderer=\"auto\"`` and its relatives."),
    ("vdtf.interop", None, "vdtf.interop",
     "Transfer functions to and from VTK, pyvista and ParaView."),
    ("vdtf.cli", ["main", "default_tf", "load_volume", "build_parser"], "vdtf.cli",
     "The ``vdtf`` command line (see ``vdtf --help``)."),
]


def summary(obj):
    doc = inspect.getdoc(obj) or ""
    para = doc.strip().split("\n\n")[0]
    return " ".join(para.split()) or "(no description)"


def signature(name, obj, method=False):
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return name
    params = list(sig.parameters.values())
    if method and params and params[0].name in ("self", "cls"):
        params = params[1:]
    params = [p.replace(annotation=inspect.Parameter.empty) for p in params]
    sig = sig.replace(parameters=params, return_annotation=inspect.Signature.empty)
    return f"{name}{sig}"


def public_methods(cls):
    """The public methods and properties of ``cls``, its own and those it inherits from vdtf's
    classes (a backend's public methods are :class:`vdtf.protocol.BackendBase`'s)."""
    out = []
    seen = set()
    members = []
    for klass in cls.__mro__:
        if not klass.__module__.startswith("vdtf"):
            continue
        for name, member in vars(klass).items():
            if name not in seen:
                seen.add(name)
                members.append((name, member))
    for name, member in members:
        if name.startswith("_"):
            continue
        if isinstance(member, (staticmethod, classmethod)):
            member = member.__func__
        if isinstance(member, property):
            out.append((name, None, summary(member)))
        elif inspect.isfunction(member):
            out.append((name, member, summary(member)))
    return out


def render():
    lines = ["# API reference", "",
             "Generated from the docstrings by `python docs/make_api.py`; see each docstring "
             "(`help(vdtf.X)`) for parameters, equations and examples.", ""]
    for modname, names, heading, desc in SECTIONS:
        mod = importlib.import_module(modname)
        if names is None:
            names = list(getattr(mod, "__all__", []))
        lines += [f"## `{heading}`", "", desc, ""]
        for name in names:
            obj = getattr(mod, name)
            if inspect.ismodule(obj):
                continue
            qual = name if modname == "vdtf" else f"{modname.split('.', 1)[1]}.{name}"
            if inspect.isclass(obj):
                lines.append(f"- **`{signature(qual, obj)}`** — {summary(obj)}")
                for mname, member, text in public_methods(obj):
                    shown = signature(mname, member, method=True) if member is not None \
                        else mname
                    lines.append(f"  - `{shown}` — {text}")
            elif callable(obj):
                lines.append(f"- **`{signature(qual, obj)}`** — {summary(obj)}")
            else:  # a constant: its value (a builtin type's docstring says nothing of it)
                lines.append(f"- **`{qual}`** = `{obj!r}`")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="fail if docs/api.md is out of date")
    p.add_argument("--output", default=str(Path(__file__).with_name("api.md")))
    args = p.parse_args(argv)
    text = render()
    out = Path(args.output)
    if args.check:
        if not out.is_file() or out.read_text() != text:
            print(f"{out} is out of date: run python docs/make_api.py", file=sys.stderr)
            return 1
        return 0
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
