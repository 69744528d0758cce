"""The ``vdtf`` command line: render, measure visibility, optimize transfer functions, demo, bench.

Run ``vdtf --help`` or ``vdtf COMMAND --help``. The same program runs as ``python -m vdtf``.
:func:`main` is the entry point (``main(argv) -> exit status``), so the commands can also be
called from Python and tested without a subprocess.

Exit status: 0 on success, 2 for bad input (a wrong option, a missing or unreadable file, an
invalid transfer function), 1 when something else fails (for example ``--renderer gpu`` without
OpenGL). Errors are printed as one line, ``vdtf: error: ...``, never as a traceback (set the
environment variable ``VDTF_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from .presets import DEMO_TF, GENERIC_TF, default_tf  # the presets live in vdtf.presets
from .sampling import IMAGE_TOLERANCE, INTEGRATIONS, VH_TOLERANCE

__all__ = ["main", "default_tf", "load_volume", "build_parser", "DEMO_TF"]

#: The demo's image tolerance under ``--slices auto``: its after.png is then within 3e-4 mean
#: absolute of a converged render (the margin of :data:`vdtf.accuracy.SAFETY` included).
DEMO_IMAGE_TOLERANCE = 2e-4

#: Slices of ``vdtf bench`` under ``--slices auto`` (its methods are compared at one plan).
BENCH_SLICES = 128

#: Built-in volume names accepted in place of a file.
BUILTIN = ("tooth", "neghip")

EPILOG = """\
examples:
  vdtf demo --output demo/                  the whole pipeline on the built-in tooth
  vdtf render tooth --output tooth.png      render with the default transfer function
  vdtf histogram tooth --tf tf.json --output vh.csv --plot vh.png
  vdtf optimize foot.nrrd --tf tf.json --output tf_opt.json --image after.png
  vdtf render scan.raw --shape 161,94,103 --dtype uint8 --output scan.png
  vdtf bench --size 128 --slices 128

VOLUME is a file vdtf.read understands (.vti .vtk .nrrd .mhd .mha .nii .npy .npz, or .raw with
--shape and --dtype) or a built-in name: tooth, neghip. A transfer function file (--tf) is the
JSON written by TransferFunction.save, e.g.
  {"type": "GaussianMixture", "means": [0.3, 0.6], "sigmas": [0.04, 0.04],
   "amplitudes": [0.2, 0.8]}
on the normalized value axis [0, 1] (0 = the volume's smallest value, 1 = its largest).
Without --tf a default is used (see 'vdtf render --help').
"""


class _Error(Exception):
    """A user-facing error: message and exit status."""

    def __init__(self, message, status=2):
        super().__init__(message)
        self.status = status


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``vdtf: error: ...``."""

    def error(self, message):
        raise _Error(f"{message} (see '{self.prog} --help')", 2)


def _formatter(prog):
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=30, width=96)


# ----------------------------------------------------------------------------- small parsers
def _floats(text, n, name):
    """``n`` comma-separated finite numbers (``n=None``: one or more)."""
    count = "one or more" if n is None else n
    try:
        vals = [float(v) for v in str(text).replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} must be {count} comma-separated numbers, got "
                                         f"{text!r}") from None
    if (len(vals) != n if n is not None else not vals) or not all(np.isfinite(vals)):
        raise argparse.ArgumentTypeError(f"{name} must be {count} comma-separated finite "
                                         f"numbers, got {text!r}")
    return tuple(vals)


def _weights(text):
    vals = _floats(text, 3, "--weights")
    if min(vals) < 0 or max(vals) == 0:
        raise argparse.ArgumentTypeError(f"--weights must be 3 numbers >= 0, not all 0 "
                                         f"(β1,β2,β3), got {text!r}")
    return vals


def _shares_arg(text):
    """``--visibility-target`` as K shares ``S1,S2,...`` (>= 0, normalized to sum 1 by the
    optimizer)."""
    vals = _floats(text, None, "--visibility-target")
    if min(vals) < 0 or not sum(vals) > 0:
        raise argparse.ArgumentTypeError(f"--visibility-target must be shares >= 0, not all 0, "
                                         f"got {text!r}")
    return vals


def _size(text):
    parts = str(text).lower().replace("x", ",").split(",")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size must be N or WxH in pixels (e.g. 256 or "
                                         f"320x240), got {text!r}") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"--size must be N or WxH with positive integers, got "
                                         f"{text!r}")
    return tuple(vals)


def _positive_int(name):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got "
                                             f"{text!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got {text!r}")
        return v
    return parse


def _slices_arg(text):
    """``--slices``: ``auto`` (the plan that meets ``--tolerance``) or a positive integer."""
    if str(text).strip().lower() == "auto":
        return "auto"
    return _positive_int("--slices")(text)


def _tolerance_arg(name):
    def parse(text):
        from .validation import check_tolerance

        try:
            return check_tolerance(float(text), name)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)
                                             if "must" in str(exc) else
                                             f"{name} must be a number, got {text!r}") from None
    return parse


def _bins_1d_arg(text):
    """``--bins`` of ``vdtf batch``: ``N``, an integer in [2, 65536]."""
    from .validation import check_bins

    try:
        return check_bins(int(text), "--bins")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc) if "must" in str(exc) else
                                         f"--bins must be an integer, got {text!r}") from None


class _DeprecatedTarget(argparse.Action):
    """``--target`` (the visibility target's old spelling): works, with a note to use
    ``--visibility-target`` (``target`` is the user's opacity O in the API)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print("vdtf: note: --target is deprecated, use --visibility-target (in the API "
              "target= is the user's opacity, not a visibility share)", file=sys.stderr)
        setattr(namespace, self.dest, values)


def _plan_text(info):
    """The plan of a result's ``info`` in words (:func:`vdtf.accuracy.describe_plan`)."""
    from .accuracy import describe_plan

    return describe_plan(info)


def _plan_record(info):
    return {k: info.get(k) for k in ("slices", "integration", "substeps", "error_estimate",
                                     "tolerance")}


def _bins_arg(text):
    """``--bins``: ``N`` (a 1D histogram) or ``NVxNG`` (value × gradient-magnitude bins, 2D)."""
    parts = str(text).lower().split("x")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--bins must be N or NVxNG (e.g. 256 or 256x64), got "
                                         f"{text!r}") from None
    if len(vals) == 1:
        from .validation import check_bins

        try:
            return check_bins(vals[0], "--bins")
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    from .validation import check_bins_2d

    try:
        return check_bins_2d(tuple(vals), "--bins")
    except (TypeError, ValueError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


#: The commands that take 2D bins (``--bins NVxNG``).
BINS_2D_COMMANDS = ("render", "histogram", "optimize")


def _shape(text):
    try:
        vals = tuple(int(v) for v in str(text).split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shape must be NZ,NY,NX (3 integers), got "
                                         f"{text!r}") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"--shape must be NZ,NY,NX (3 integers), got {text!r}")
    return vals


# ----------------------------------------------------------------------------- inputs
def load_volume(spec, *, shape=None, dtype=None, spacing=None, value_range=None, scalars=None):
    """A :class:`~vdtf.Volume` from a file path or a built-in name (``"tooth"``, ``"neghip"``).

    A path that exists wins over a built-in name. Other keywords go to :func:`vdtf.read`.

    Raises
    ------
    FileNotFoundError
        If ``spec`` is neither a file nor a built-in name.
    """
    from . import datasets
    from .io import read

    path = Path(spec)
    if path.exists():
        kw = {k: v for k, v in dict(shape=shape, dtype=dtype, spacing=spacing,
                                    value_range=value_range, scalars=scalars).items()
              if v is not None}
        return read(path, **kw)
    if spec in BUILTIN:
        vol = getattr(datasets, spec)()
        if spacing is not None:
            vol.spacing = spacing
        if value_range is not None:
            vol.value_range = value_range
        return vol
    raise FileNotFoundError(f"VOLUME {spec!r} is neither an existing file nor a built-in name "
                            f"({', '.join(BUILTIN)})")


def _load_tf(path, volume):
    from .transfer import TransferFunction

    if path is None:
        return default_tf(volume)
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"--tf file {str(p)!r} does not exist")
    from .transfer2d import TransferFunction2D, types_2d

    kind = None
    if p.stat().st_size <= 16 * 2**20:  # a larger one is refused by TransferFunction.load
        try:
            kind = json.loads(p.read_text(encoding="utf-8")).get("type")
        except (ValueError, AttributeError, UnicodeDecodeError, RecursionError):
            kind = None          # TransferFunction.load reports what is wrong
    try:
        if kind in types_2d():
            return TransferFunction2D.load(p)
        return TransferFunction.load(p)
    except (ValueError, TypeError, KeyError) as exc:
        raise _Error(f"--tf {str(p)!r} is not a valid transfer function: {exc}") from None


def _check_output(path, suffixes, option="--output"):
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise _Error(f"{option} {str(p)!r} must end in {' or '.join(suffixes)}")
    if p.parent and not p.parent.exists():
        raise _Error(f"the folder of {option} {str(p)!r} does not exist")
    return p


# ----------------------------------------------------------------------------- backend
class _Backend:
    """The backend chosen by --renderer (:func:`vdtf.backend.as_backend`) and the sampling
    of the command line (:func:`_sampling`); what it can do is read from its capabilities."""

    def __init__(self, choice, quiet=False, sampling=None, image_sampling=None):
        import warnings

        from .backend import ReferenceFallbackWarning, as_backend, capabilities_of

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ReferenceFallbackWarning)
            self.renderer, self._owned = as_backend(choice, shared=False)
        if any(issubclass(w.category, ReferenceFallbackWarning) for w in caught) and not quiet:
            print("vdtf: note: OpenGL is not available here, using the numpy reference renderer "
                  "(slower; use --size/--slices to shrink the work)", file=sys.stderr)
        self.description = getattr(self.renderer, "description", type(self.renderer).__name__)
        self.capabilities = capabilities_of(self.renderer)
        self.sampling = sampling
        self.image_sampling = image_sampling if image_sampling is not None else sampling

    def _check(self, method, kind, tf, sampling):
        caps = self.capabilities
        methods = caps.histogram_methods if kind == "histogram" else caps.render_methods
        if method not in methods:
            hint = (" (the GPU passes need --renderer gpu or auto where OpenGL works)"
                    if caps.name == "reference" else "")
            article = "an image" if kind == "image" else "a histogram"
            raise _Error(f"--method {method!r} is not {article} pass of the {caps.name} "
                         f"backend ({self.description}); it has {', '.join(methods)}{hint}")
        two_d = sampling.is_2d(tf)
        if two_d and not caps.two_d:
            raise _Error(f"--bins NVxNG (a 2D histogram) needs a backend with 2D transfer "
                         f"functions; {self.description} has none")
        ints = caps.integrations_for(two_d, method)
        if sampling.integration not in ("auto",) + ints:
            raise _Error(f"--integration {sampling.integration} is not available "
                         f"{'with 2D bins (--bins NVxNG)' if two_d else f'with --method {method}'}"
                         f" on {self.description}; it has {', '.join(ints)}")

    def render(self, volume, tf, camera, method="auto", **kw):
        self._check(method, "image", tf, self.image_sampling)
        return self.renderer.render(volume, tf, camera, sampling=self.image_sampling,
                                    method=method, **kw)

    def histogram(self, volume, tf, camera, method="auto"):
        self._check(method, "histogram", tf, self.sampling)
        return self.renderer.visibility_histogram(
            volume, tf, camera, sampling=self.sampling.replace(histogram_method=method))

    def close(self):
        if self._owned and self.renderer is not None:
            self.renderer.release()
        self.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _sampling(args, goal="histogram"):
    """The :class:`vdtf.Sampling` of the command line's sampling options (for images with
    ``goal="image"``: ``--image-tolerance``)."""
    from .sampling import Sampling

    tol = getattr(args, "image_tolerance" if goal == "image" else "tolerance", None)
    try:
        return Sampling(bins=args.bins, slices=args.slices, tolerance=tol,
                        integration=getattr(args, "integration", None) or "auto")
    except (TypeError, ValueError) as exc:
        raise _Error(str(exc)) from None


def _camera(args):
    from .camera import Camera

    return Camera.orbit(args.azimuth, args.elevation, projection=args.projection, fov=args.fov,
                        size=args.size)


def _best_camera(args, be, vol, tf, cam):
    """``cam``, or with ``--best-view N`` the best of ``N`` sphere views
    (:func:`vdtf.best_views` on the command line's backend and sampling) and a line saying
    which."""
    n = getattr(args, "best_view", None)
    if not n:
        return cam, None
    from .camera import Camera
    from .views import best_views

    candidates = Camera.sphere(n, projection=args.projection, fov=args.fov, size=args.size)
    try:
        ranking = best_views(vol, tf, candidates, renderer=be.renderer, sampling=be.sampling,
                             visibility_target=getattr(args, "visibility_target", None))
    except (TypeError, ValueError) as exc:
        raise _Error(f"--best-view: {exc}") from None
    best = ranking.best
    line = (f"best view of {n} ({ranking.criterion} {ranking.scores[0]:.4g}): azimuth "
            f"{best.azimuth:.1f}, elevation {best.elevation:.1f}")
    return best, line


def _volume(args):
    return load_volume(args.volume, shape=args.shape, dtype=args.dtype, spacing=args.spacing,
                       value_range=args.value_range, scalars=args.scalars)


def _say(args, *lines):
    if not args.quiet:
        for line in lines:
            print(line)


def _bar(args, total, desc):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=args.quiet or not sys.stderr.isatty(),
                leave=False, file=sys.stderr, dynamic_ncols=True)


# ----------------------------------------------------------------------------- summaries
def _shares(vh, tf):
    """``(mean in data units, share)`` of each Gaussian (:meth:`VisibilityHistogram.component_shares`)."""
    from .transfer import GaussianMixture
    from .transfer2d import GaussianMixture2D

    if not isinstance(tf, (GaussianMixture, GaussianMixture2D)):
        return []
    lo, hi = vh.value_range
    shares = vh.component_shares(tf)
    means = tf.means[:, 0] if isinstance(tf, GaussianMixture2D) else tf.means
    return [(float(lo + (hi - lo) * m), float(s)) for m, s in zip(means, shares)]


def _share_text(vh, tf):
    parts = [f"{v:.4g}: {s:.1%}" for v, s in _shares(vh, tf)]
    return ", ".join(parts) if parts else "-"


def _save_vh_plot(path, image, vh, tf, target=None, title=None):
    from . import plot

    if np.ndim(getattr(vh, "values", None)) == 2:     # a 2D VH: image, data histogram, VH
        fig = plot.figure(figsize=(13.0, 3.8), dpi=100)
        axes = fig.subplots(1, 3, width_ratios=(1.0, 1.3, 1.3))
        plot.show_image(image, ax=axes[0], title=title)
        plot.plot_histogram_2d(vh, ax=(axes[1], axes[2]), tf=tf)
        fig.savefig(path)
        return
    fig = plot.figure(figsize=(8.5, 3.4), dpi=100)
    plot.plot_image_and_histogram(image, vh, tf, fig=fig, target=target, title=title)
    fig.savefig(path)


# ----------------------------------------------------------------------------- commands
def _cmd_render(args):
    from . import plot

    out = _check_output(args.output, (".png",))
    vol = _volume(args)
    tf = _load_tf(args.tf, vol)
    cam = _camera(args)
    with _Backend(args.renderer, args.quiet, _sampling(args),
                  _sampling(args, "image")) as be:
        t0 = time.perf_counter()
        img = be.render(vol, tf, cam, method=args.method, colormap=args.colormap)
        dt = time.perf_counter() - t0
    plot.save_png(img, out, background=args.background)
    _say(args, f"wrote {out} ({cam.size[0]}x{cam.size[1]}, {_plan_text(img.info)}, "
               f"{be.description}, {dt:.2f} s)")
    return 0


def _cmd_histogram(args):
    from . import plot

    out = _check_output(args.output, (".csv", ".json"))
    plot_path = _check_output(args.plot, (".png",), "--plot") if args.plot else None
    vol = _volume(args)
    tf = _load_tf(args.tf, vol)
    cam = _camera(args)
    with _Backend(args.renderer, args.quiet, _sampling(args),
                  _sampling(args, "image")) as be:
        t0 = time.perf_counter()
        vh = be.histogram(vol, tf, cam, method=args.method)
        dt = time.perf_counter() - t0
        img = be.render(vol, tf, cam, colormap=args.colormap) if plot_path else None
    if out.suffix.lower() == ".csv":
        vh.to_csv(out)
    else:
        out.write_text(json.dumps(vh.to_dict(), indent=1))
    lines = [f"wrote {out} ({vh.bins} bins, {_plan_text(vh.info)}, method {vh.method}, "
             f"{be.description}, {dt:.2f} s)",
             f"visible: {vh.total:.6g} pixels of {cam.size[0] * cam.size[1]} "
             f"({vh.total / (cam.size[0] * cam.size[1]):.1%} of the image)",
             f"share of the visibility per Gaussian (value: share): {_share_text(vh, tf)}"]
    if plot_path:
        _save_vh_plot(plot_path, plot.Image(img), vh, tf, title=vol.name)
        lines.append(f"wrote {plot_path}")
    _say(args, *lines)
    return 0


def _run_optimize(args, be, vol, tf, cam, desc):

    from .optimization import optimize

    from .transfer import GaussianMixture

    method = "cg" if args.method is None else args.method
    from .transfer2d import GaussianMixture2D

    target = getattr(args, "visibility_target", None)
    if target is not None:
        if not isinstance(tf, (GaussianMixture, GaussianMixture2D)):
            raise _Error("--visibility-target needs a GaussianMixture transfer function (one "
                         "share per Gaussian)")
        if len(target) != tf.n_components:
            raise _Error(f"--visibility-target needs {tf.n_components} shares, one per "
                         f"Gaussian of the transfer function, got {len(target)}")
    if args.fit != "all" and not isinstance(tf, (GaussianMixture, GaussianMixture2D)):
        raise _Error(f"--fit {args.fit} needs a GaussianMixture transfer function")
    bar = _bar(args, args.maxiter, desc)

    def callback(res):
        bar.update(1)
        bar.set_postfix(E=f"{res.fun:.5g}")

    t0 = time.perf_counter()
    try:
        res = optimize(vol, tf, cam, renderer=be.renderer, sampling=be.sampling,
                       weights=args.weights, method=method, gradient=args.gradient,
                       fit=args.fit, visibility_target=target, callback=callback,
                       options={"maxiter": args.maxiter})
    finally:
        bar.close()
    return res, time.perf_counter() - t0


def _cmd_optimize(args):
    from . import plot

    out = _check_output(args.output, (".json",))
    image_path = _check_output(args.image, (".png",), "--image") if args.image else None
    plot_path = _check_output(args.plot, (".png",), "--plot") if args.plot else None
    vol = _volume(args)
    tf = _load_tf(args.tf, vol)
    cam = _camera(args)
    with _Backend(args.renderer, args.quiet, _sampling(args),
                  _sampling(args, "image")) as be:
        cam, view_line = _best_camera(args, be, vol, tf, cam)
        vh0 = be.histogram(vol, tf, cam)
        res, dt = _run_optimize(args, be, vol, tf, cam, "optimize")
        img = None
        if image_path or plot_path:
            img = be.render(vol, res.tf, cam, colormap=args.colormap)
    res.tf.save(out)
    e0 = res.history[0]["energy"] if res.history else float("nan")
    lines = [f"wrote {out}",
             f"energy E = β1·E_S + β2·E_V + β3·E_C with β = {args.weights}: {e0:.6g} -> "
             f"{res.fun:.6g} ({res.nit} iterations, {res.method}, {dt:.2f} s; {res.message})",
             f"sampling: {_plan_text(dict(res.sampling.as_dict(), error_estimate=res.error_estimate, tolerance=None))}",
             f"share of the visibility per Gaussian before: {_share_text(vh0, tf)}",
             f"                                     after:  {_share_text(res.histogram, res.tf)}"]
    if view_line:
        lines.insert(1, view_line)
    if image_path:
        plot.save_png(img, image_path, background=args.background)
        lines.append(f"wrote {image_path}")
    if plot_path:
        _save_vh_plot(plot_path, plot.Image(img), res.histogram, res.tf, target=tf,
                      title=f"{vol.name or 'volume'}: optimized")
        lines.append(f"wrote {plot_path}")
    _say(args, *lines)
    return 0


def _cmd_demo(args):
    from . import datasets, plot

    t_start = time.perf_counter()
    outdir = Path(args.output)
    if outdir.exists() and not outdir.is_dir():
        raise _Error(f"--output {str(outdir)!r} exists and is not a folder")
    outdir.mkdir(parents=True, exist_ok=True)
    vol = datasets.tooth() if args.volume is None else _volume(args)
    tf = _load_tf(args.tf, vol)
    cam = _camera(args)
    with _Backend(args.renderer, args.quiet, _sampling(args),
                  _sampling(args, "image")) as be:
        cam, view_line = _best_camera(args, be, vol, tf, cam)
        t0 = time.perf_counter()
        raw0 = be.render(vol, tf, cam, colormap=args.colormap, shading=True)
        img0 = plot.Image(raw0, background=args.background)
        vh0 = be.histogram(vol, tf, cam)
        t_first = time.perf_counter() - t0
        res, t_opt = _run_optimize(args, be, vol, tf, cam, "optimize")
        raw1 = be.render(vol, res.tf, cam, colormap=args.colormap, shading=True)
        img1 = plot.Image(raw1, background=args.background)
        vh1 = res.histogram
    files = {}

    def name(key, filename):
        files[key] = str(outdir / filename)
        return outdir / filename

    img0.save(name("image_before", "before.png"))
    img1.save(name("image_after", "after.png"))
    tf.save(name("tf_before", "tf_before.json"))
    res.tf.save(name("tf_after", "tf_after.json"))
    vh0.to_csv(name("vh_before", "vh_before.csv"))
    vh1.to_csv(name("vh_after", "vh_after.csv"))
    label = vol.name or "volume"
    _save_vh_plot(name("plot_before", "vh_before.png"), img0, vh0, tf, title=f"{label}: "
                  "the user's transfer function")
    _save_vh_plot(name("plot_after", "vh_after.png"), img1, vh1, res.tf, target=tf,
                  title=f"{label}: optimized for visibility (dashed: the user's opacity)")
    fig = plot.figure(figsize=(8.0, 3.0))
    plot.plot_convergence(res, ax=fig.subplots(1, 2), label=res.method)
    fig.savefig(name("convergence", "convergence.png"))
    e0 = res.history[0]["energy"] if res.history else float("nan")
    summary = {
        "volume": {"name": vol.name, "shape": list(vol.shape),
                   "value_range": list(vol.value_range)},
        "camera": {"azimuth": cam.azimuth, "elevation": cam.elevation, "size": list(cam.size),
                   "projection": args.projection, "best_view_of": args.best_view},
        "renderer": be.description, "bins": args.bins, "slices": args.slices,
        "sampling": {"histogram": _plan_record(vh0.info), "image": _plan_record(raw1.info),
                     "optimize": _plan_record(dict(res.sampling.as_dict(),
                                                   error_estimate=res.error_estimate))},
        "weights": list(args.weights), "method": res.method, "fit": args.fit,
        "energy_before": e0, "energy_after": res.fun, "terms_after": res.terms,
        "iterations": res.nit, "message": res.message,
        "shares_before": _shares(vh0, tf), "shares_after": _shares(vh1, res.tf),
        "seconds": {"first_render_and_vh": t_first, "optimize": t_opt,
                    "total": time.perf_counter() - t_start},
        "files": files,
    }
    (outdir / "summary.json").write_text(json.dumps(summary, indent=1))
    _say(args,
         f"vdtf demo: {label} {vol.shape[::-1]} voxels, {cam.size[0]}x{cam.size[1]} pixels, "
         f"{args.bins} bins, {be.description}",
         f"  sampling:   VH {_plan_text(vh0.info)}; images {_plan_text(raw1.info)}",
         *([f"  {view_line}"] if view_line else []),
         f"  user's TF:  {tf}",
         f"  optimized:  {res.tf}",
         f"  energy {e0:.5g} -> {res.fun:.5g} in {res.nit} iterations ({res.method}, "
         f"fit {args.fit}, β = {tuple(args.weights)}, {t_opt:.2f} s)",
         "  share of the visibility per Gaussian (value: share)",
         f"    before: {_share_text(vh0, tf)}",
         f"    after:  {_share_text(vh1, res.tf)}",
         f"  wrote {len(files) + 1} files to {outdir}/ (before.png, after.png, vh_before.png, "
         f"vh_after.png, convergence.png, ...) in {time.perf_counter() - t_start:.1f} s")
    return 0


def _cmd_bench(args):
    from . import reference

    vol = _volume(args) if args.volume else load_volume("tooth")
    tf = _load_tf(args.tf, vol)
    cam = _camera(args)
    # methods are compared at one fixed plan ("auto" would let each pick its own)
    slices = BENCH_SLICES if args.slices == "auto" else args.slices
    kw = dict(bins=args.bins, slices=slices,
              integration="sampled" if args.integration == "auto" else args.integration)
    rows = []
    t0 = time.perf_counter()
    ref_vh = reference.visibility_histogram(vol, tf, cam, **kw)
    t_ref_vh = time.perf_counter() - t0
    samples = ref_vh.info.get("samples", 0)
    t0 = time.perf_counter()
    ref_img = reference.render(vol, tf, cam, **kw)
    t_ref_img = time.perf_counter() - t0
    rows.append(("render", "reference", t_ref_img, 0.0))
    rows.append(("histogram", "reference", t_ref_vh, 0.0))
    if args.renderer == "reference":
        description = "reference (numpy)"
    else:
        from .backend import as_backend, capabilities_of

        try:
            r, owned = as_backend("gpu")
            description = r.description
        except Exception as exc:
            if args.renderer == "gpu":
                raise
            r, owned, description = None, False, f"reference only (no GPU: {exc})"
        if r is not None:
            caps = capabilities_of(r)
            jobs = [("render", m) for m in caps.render_methods if m != "auto"
                    and kw["integration"] in caps.integrations_for(False, m)]
            jobs += [("histogram", m) for m in caps.histogram_methods if m != "auto"
                     and kw["integration"] in caps.integrations_for(False, m)]

            bar = _bar(args, len(jobs), "bench")
            try:
                for what, m in jobs:
                    call = (r.render if what == "render" else r.visibility_histogram)
                    call(vol, tf, cam, method=m, **kw)           # warm up: upload, compile
                    times = []
                    for _ in range(args.repeat):
                        t0 = time.perf_counter()
                        out = call(vol, tf, cam, method=m, **kw)
                        times.append(time.perf_counter() - t0)
                    if what == "render":
                        err = float(np.abs(out[..., 3] - ref_img[..., 3]).sum()
                                    / max(ref_img[..., 3].sum(), 1e-300))
                    else:
                        err = float(np.abs(out.values - ref_vh.values).sum()
                                    / max(ref_vh.values.sum(), 1e-300))
                    rows.append((what, m, min(times), err))
                    bar.update(1)
            finally:
                bar.close()
                if owned:
                    r.release()
    w, h = cam.size
    lines = [f"vdtf bench: {vol.name or args.volume} {vol.shape[::-1]} voxels, {w}x{h} pixels, "
             f"{slices} slices, {args.bins} bins, {samples} samples; {description}",
             f"{'what':<10} {'method':<10} {'time (ms)':>10} {'Msamples/s':>11} "
             f"{'rel. L1 vs reference':>21}",
             "-" * 66]
    for what, m, t, err in rows:
        rate = samples / t / 1e6 if t > 0 else float("inf")
        lines.append(f"{what:<10} {m:<10} {1000 * t:>10.1f} {rate:>11.1f} {err:>21.2e}")
    lines.append("(best of --repeat runs after one warm-up; the reference runs once; rel. L1 "
                 "compares alpha for images and the VH for histograms)")
    print("\n".join(lines))
    return 0


def _cmd_batch(args):
    import glob

    from . import batch
    from .camera import Camera
    from .transfer import GaussianMixture

    files = []
    for spec in args.files:
        if not Path(spec).exists() and set("*?[") & set(spec):
            found = sorted(glob.glob(spec))
            if not found:
                raise _Error(f"FILES: the pattern {spec!r} matches no file")
            files += found
        else:
            files.append(spec)
    outdir = Path(args.output)
    if outdir.exists() and not outdir.is_dir():
        raise _Error(f"--output {str(outdir)!r} exists and is not a folder")
    if args.tf is None:
        tf = GaussianMixture(GENERIC_TF["means"], GENERIC_TF["sigmas"], GENERIC_TF["amplitudes"])
    else:
        tf = _load_tf(args.tf, None)
    cams = Camera.sphere(args.views, projection=args.projection, fov=args.fov, size=args.size)
    read_options = {k: v for k, v in dict(shape=args.shape, dtype=args.dtype,
                                          spacing=args.spacing, value_range=args.value_range,
                                          scalars=args.scalars).items() if v is not None}
    target = args.visibility_target
    if target is not None:
        if not isinstance(tf, GaussianMixture):
            raise _Error("--visibility-target needs a GaussianMixture transfer function (one "
                         "share per Gaussian)")
        if len(target) != tf.n_components:
            raise _Error(f"--visibility-target needs {tf.n_components} shares, one per "
                         f"Gaussian of the transfer function, got {len(target)}")
    if args.fit != "all" and not isinstance(tf, GaussianMixture):
        raise _Error(f"--fit {args.fit} needs a GaussianMixture transfer function")
    keywords = dict(weights=args.weights, method="cg" if args.method is None else args.method,
                    gradient=args.gradient, fit=args.fit, options={"maxiter": args.maxiter},
                    sampling=_sampling(args))
    if target is not None:
        keywords["visibility_target"] = target
    client = None
    if args.scheduler is not None:
        if args.workers is not None:
            raise _Error("--workers sizes the local cluster; with --scheduler the cluster has "
                         "its own workers")
        from distributed import Client

        try:
            client = Client(args.scheduler, timeout=args.timeout)
        except (OSError, TimeoutError) as exc:
            raise _Error(f"--scheduler {args.scheduler!r}: cannot connect ({exc})") from None
    try:
        result = batch.optimize_many(files, tf, cams, client=client, output=outdir,
                                     warm_start=None if args.warm_start == "none"
                                     else args.warm_start,
                                     renderer=args.renderer, read_options=read_options,
                                     progress=not args.quiet and sys.stderr.isatty(),
                                     workers=args.workers, **keywords)
    finally:
        if client is not None:
            client.close()
    csv_path = outdir / "results.csv"
    result.to_csv(csv_path)
    errors = result.errors
    _say(args, f"vdtf batch: {len(files)} volumes x {len(cams)} views = {len(result.rows)} "
               f"tasks ({result.skipped} resumed, {len(errors)} failed) on {result.workers} "
               f"workers in {result.seconds:.1f} s",
         f"wrote {len(result.rows)} task files and {csv_path}")
    if errors:
        first = errors[0]
        raise _Error(f"{len(errors)} of {len(result.rows)} tasks failed (see {csv_path}); the "
                     f"first: {first['volume']} view {first['view']}: {first['error']}", 1)
    return 0


# ----------------------------------------------------------------------------- parser
def build_parser():
    """The :class:`argparse.ArgumentParser` of the ``vdtf`` command."""
    from . import __version__

    parser = _Parser(prog="vdtf", formatter_class=_formatter, epilog=EPILOG,
                     description=textwrap.fill(
                         "Visibility-driven transfer functions (Correa & Ma 2009): render a "
                         "volume, measure how visible each value is in the image (the visibility "
                         "histogram) and fit the opacity so that the values you care about "
                         "become visible.", 92))
    parser.add_argument("--version", action="version", version=f"vdtf {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def add_sampling(g, bins=256, two_d=True, image_tolerance=None):
        g.add_argument("--slices", type=_slices_arg, default="auto", metavar="N|auto",
                       help="view-aligned slices through the volume, or 'auto' (default): the "
                            "least work whose error is within --tolerance")
        g.add_argument("--tolerance", type=_tolerance_arg("--tolerance"), default=None,
                       metavar="TOL",
                       help=f"with --slices auto: the VH's relative L1 error (default "
                            f"{VH_TOLERANCE:g})")
        g.add_argument("--image-tolerance", type=_tolerance_arg("--image-tolerance"),
                       default=image_tolerance, metavar="TOL",
                       help=f"with --slices auto: an image's mean absolute RGBA error (default "
                            f"{image_tolerance or IMAGE_TOLERANCE:g})")
        if two_d:
            g.add_argument("--bins", type=_bins_arg, default=bins, metavar="N|NVxNG",
                           help=f"histogram bins and TF table size (default {bins}); NVxNG "
                                f"(e.g. 256x64): value × gradient-magnitude bins, a 2D "
                                f"histogram (render, histogram and optimize)")
        else:
            g.add_argument("--bins", type=_bins_1d_arg, default=bins, metavar="N",
                           help=f"histogram bins and TF table size (default {bins})")
        g.add_argument("--integration", choices=("auto",) + INTEGRATIONS, default="auto",
                       help="'sampled': point samples on the slices (the paper's); "
                            "'preintegrated': the exact integral between voxel planes of a "
                            "value linear there; 'quadratic': of a value quadratic there, "
                            "through each piece's middle; 'auto' (default): chosen with "
                            "--slices auto, else sampled")

    def add_common(p, size=(256, 256), bins=256, image_tolerance=None):
        g = p.add_argument_group("input")
        g.add_argument("--tf", metavar="TF.json",
                       help="transfer function JSON (TransferFunction.save); default: for the "
                            f"tooth bells at {DEMO_TF['means']} with peak opacities "
                            f"{DEMO_TF['amplitudes']}, otherwise at {GENERIC_TF['means']} "
                            f"(width {GENERIC_TF['sigmas'][0]}) with opacities "
                            f"{GENERIC_TF['amplitudes']}")
        g.add_argument("--shape", type=_shape, metavar="NZ,NY,NX",
                       help=".raw files: array shape, slowest axis first (the tooth is "
                            "161,94,103)")
        g.add_argument("--dtype", metavar="DTYPE",
                       help=".raw files: voxel type, e.g. uint8, int16, float32")
        g.add_argument("--spacing", type=lambda t: _floats(t, 3, "--spacing"), metavar="X,Y,Z",
                       help="voxel spacing (default: from the file, or 1,1,1)")
        g.add_argument("--value-range", type=lambda t: _floats(t, 2, "--value-range"),
                       metavar="LO,HI", help="values mapped to 0 and 1 of the TF axis (default: "
                                             "the data's min and max)")
        g.add_argument("--scalars", metavar="NAME", help="which array of a VTK file to use")
        g = p.add_argument_group("view and sampling")
        g.add_argument("--azimuth", type=float, default=30.0,
                       help="degrees about the vertical axis (default 30)")
        g.add_argument("--elevation", type=float, default=20.0,
                       help="degrees above the horizon (default 20)")
        g.add_argument("--projection", choices=("perspective", "orthographic"),
                       default="perspective", help="(default perspective)")
        g.add_argument("--fov", type=float, default=30.0,
                       help="vertical field of view in degrees, perspective (default 30)")
        g.add_argument("--size", type=_size, default=size, metavar="N|WxH",
                       help=f"image size in pixels (default {size[0]})")
        add_sampling(g, bins, image_tolerance=image_tolerance)
        g.add_argument("--renderer", choices=("auto", "gpu", "reference"), default="auto",
                       help="'gpu': OpenGL (headless EGL), 'reference': the exact numpy "
                            "renderer, 'auto': the GPU if it works, else the reference "
                            "(default)")
        g = p.add_argument_group("output")
        g.add_argument("--colormap", default=None,
                       help="matplotlib colour map of the image (default: the TF's, else "
                            "viridis)")
        g.add_argument("--background", default="black",
                       help="colour behind the image (default black)")
        g.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")

    def add_optimization(p, weights=(0.5, 0.5, 1.0), fit="all"):
        g = p.add_argument_group("optimization (paper eq. 8: E = β1·E_S + β2·E_V + β3·E_C)")
        g.add_argument("--weights", type=_weights, default=weights, metavar="B1,B2,B3",
                       help="β1 (stay close to your opacity), β2 (make important values "
                            "visible), β3 (parameter bounds); default "
                            + ",".join(f"{b:g}" for b in weights))
        g.add_argument("--method", default=None,
                       help="'cg' (conjugate gradients), 'sd' (steepest descent) or a "
                            "scipy.optimize.minimize method such as L-BFGS-B; default cg "
                            "(the paper's method, for every --fit)")
        g.add_argument("--gradient", choices=("adjoint", "fd"), default="adjoint",
                       help="exact adjoint gradient (default) or finite differences")
        g.add_argument("--maxiter", type=_positive_int("--maxiter"), default=30,
                       help="most iterations (default 30)")
        g.add_argument("--fit", choices=("all", "amplitudes", "means", "sigmas"), default=fit,
                       help="which parameters move: all (means, widths, opacities), or only "
                            f"the peak opacities, the means or the widths; default {fit}")
        g.add_argument("--visibility-target", type=_shares_arg, default=None,
                       metavar="S1,S2,...", dest="visibility_target",
                       help="the share of the image each Gaussian should get (normalized to "
                            "sum 1), e.g. 0.2,0.3,0.5; default: make the important values "
                            "visible (paper eq. 6)")
        g.add_argument("--target", type=_shares_arg, dest="visibility_target",
                       action=_DeprecatedTarget, metavar="S1,S2,...",
                       help="deprecated spelling of --visibility-target")
        g.add_argument("--best-view", type=_positive_int("--best-view"), nargs="?", const=48,
                       default=None, metavar="N", dest="best_view",
                       help="view from the best of N cameras on a sphere (default 48) instead "
                            "of --azimuth/--elevation: vdtf.best_views ranks them by the "
                            "viewpoint entropy of their visibility histogram, or by the "
                            "distance to --visibility-target")

    def add(name, help_text, description, func):
        p = sub.add_parser(name, help=help_text, description=textwrap.dedent(description),
                           formatter_class=_formatter)
        p.set_defaults(func=func)
        return p

    p = add("render", "render a volume to a PNG image",
            """\
            Render VOLUME with a transfer function and save the image as a PNG.

            example:
              vdtf render tooth --azimuth 60 --size 512 --output tooth.png""",
            _cmd_render)
    add_common(p)
    p.add_argument("volume", metavar="VOLUME", help="volume file or built-in name (tooth, neghip)")
    p.add_argument("--output", "-o", required=True, metavar="IMAGE.png")
    p.add_argument("--method", default="auto",
                   help="GPU render method: auto, compute, slices (default auto)")

    p = add("histogram", "compute the visibility histogram (CSV or JSON)",
            """\
            Compute the visibility histogram: how much of the image's opacity comes from each
            range of values (paper eq. 4). CSV columns: lo,hi,visibility,normalized (one row
            per bin, values in data units, visibility in pixels, normalized sums to 1).

            example:
              vdtf histogram tooth --output vh.csv --plot vh.png""",
            _cmd_histogram)
    add_common(p)
    p.add_argument("volume", metavar="VOLUME", help="volume file or built-in name (tooth, neghip)")
    p.add_argument("--output", "-o", required=True, metavar="VH.csv|VH.json")
    p.add_argument("--plot", metavar="VH.png", help="also save the image and the VH plot")
    p.add_argument("--method", default="auto",
                   help="GPU histogram method: auto, compute, scatter, gather (default auto)")

    p = add("optimize", "fit the transfer function for visibility (paper §4)",
            """\
            Fit the transfer function's parameters so that the values it marks as important
            become visible, while staying close to it (minimize paper eq. 8). Writes the fitted
            transfer function as JSON.

            example:
              vdtf optimize tooth --weights 0.8,0.2,1 --output tf_opt.json --image after.png""",
            _cmd_optimize)
    add_common(p)
    add_optimization(p)
    p.add_argument("volume", metavar="VOLUME", help="volume file or built-in name (tooth, neghip)")
    p.add_argument("--output", "-o", required=True, metavar="TF_OUT.json")
    p.add_argument("--image", metavar="IMAGE.png", help="also render the result")
    p.add_argument("--plot", metavar="VH.png", help="also plot the result's image and VH")

    p = add("demo", "the whole pipeline on the built-in tooth",
            """\
            Render the built-in CT tooth with three bells (the boundary shell, the dentin, the
            enamel), measure its visibility histogram, optimize the peak opacities for
            visibility and write before/after images, VH plots, a convergence plot, the
            transfer functions and a summary into the output folder.

            The demo's defaults: --fit amplitudes (the bells stay where they are),
            --weights 0.8,0.2,1 and method cg (the paper's conjugate gradients). The images
            are shaded (a headlight on the data's gradient).

            example:
              vdtf demo --output demo/ --size 192 --slices 192""",
            _cmd_demo)
    add_common(p, image_tolerance=DEMO_IMAGE_TOLERANCE)
    add_optimization(p, weights=(0.8, 0.2, 1.0), fit="amplitudes")
    p.add_argument("--output", "-o", required=True, metavar="DIR")
    p.add_argument("--volume", default=None, help="use another volume instead of the tooth")

    p = add("bench", "time the GPU renderer's methods against the reference",
            """\
            Time rendering and visibility histograms with each GPU method and with the numpy
            reference on the same input, and print a table (time, samples per second, and the
            relative L1 difference from the reference).

            example:
              vdtf bench --size 128 --slices 128 --repeat 5""",
            _cmd_bench)
    add_common(p, size=(128, 128), bins=128)
    p.add_argument("--volume", default=None, help="volume file or built-in name (default tooth)")
    p.add_argument("--repeat", type=_positive_int("--repeat"), default=3,
                   help="timed runs per method (default 3)")

    p = add("batch", "optimize many volumes x views on Dask (a laptop or a cluster)",
            """\
            Optimize the transfer function for every FILE and every view (--views cameras
            spread over a sphere about the volume) with vdtf.batch.optimize_many: on a local
            cluster of one worker process per core, or on the Dask cluster at --scheduler.
            The files are read by the workers. Each task's result is written to
            DIR/<volume>-<hash>-viewNNN.json as it finishes, and all rows to DIR/results.csv;
            running the same command again skips the finished tasks. Exit status 1 when a
            task failed (its row says why), 2 for bad options.

            example:
              vdtf batch scans/*.nrrd --tf tf.json --views 8 --output runs/
              vdtf batch steps/t*.vti --warm-start previous --scheduler tcp://head:8786 \\
                  --output runs/""",
            _cmd_batch)
    p.add_argument("files", nargs="+", metavar="FILES",
                   help="volume files vdtf.read understands (a quoted pattern such as "
                        "'scans/*.nrrd' is expanded)")
    p.add_argument("--output", "-o", required=True, metavar="DIR",
                   help="folder of the task files and results.csv (created if missing)")
    p.add_argument("--tf", metavar="TF.json",
                   help="start transfer function JSON (TransferFunction.save); default bells "
                        f"at {GENERIC_TF['means']} with opacities {GENERIC_TF['amplitudes']}")
    p.add_argument("--views", type=_positive_int("--views"), default=1,
                   help="views per volume, spread over a sphere (Camera.sphere; default 1)")
    p.add_argument("--warm-start", choices=("none", "previous"), default="none",
                   help="'previous': the files are time steps, each starts from the previous "
                        "step's result (default none)")
    g = p.add_argument_group("where it runs")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="a Dask scheduler, e.g. tcp://10.0.0.1:8786 (default: a local cluster)")
    g.add_argument("--workers", type=_positive_int("--workers"), default=None,
                   help="worker processes of the local cluster (default: one per core)")
    g.add_argument("--timeout", type=float, default=30.0,
                   help="seconds to wait for --scheduler (default 30)")
    g.add_argument("--renderer", choices=("auto", "gpu", "reference"), default="auto",
                   help="what each worker renders with: 'auto' (default) the GPU where a "
                        "worker has OpenGL, else the numpy reference; 'gpu' fails the tasks "
                        "of a worker without OpenGL rather than run 100x slower")
    g = p.add_argument_group("input")
    g.add_argument("--shape", type=_shape, metavar="NZ,NY,NX", help=".raw files: array shape")
    g.add_argument("--dtype", metavar="DTYPE", help=".raw files: voxel type, e.g. uint8")
    g.add_argument("--spacing", type=lambda t: _floats(t, 3, "--spacing"), metavar="X,Y,Z",
                   help="voxel spacing (default: from the file)")
    g.add_argument("--value-range", type=lambda t: _floats(t, 2, "--value-range"),
                   metavar="LO,HI", help="values mapped to 0 and 1 (default: each file's range)")
    g.add_argument("--scalars", metavar="NAME", help="which array of a VTK file to use")
    g = p.add_argument_group("view and sampling")
    g.add_argument("--projection", choices=("perspective", "orthographic"),
                   default="perspective", help="(default perspective)")
    g.add_argument("--fov", type=float, default=30.0,
                   help="vertical field of view in degrees, perspective (default 30)")
    g.add_argument("--size", type=_size, default=(128, 128), metavar="N|WxH",
                   help="image size in pixels (default 128)")
    add_sampling(g, two_d=False)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    add_optimization(p)
    return parser


def main(argv=None) -> int:
    """Run the ``vdtf`` command line with ``argv`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 success, 2 bad input, 1 other failure, 130 interrupted.
    """
    debug = os.environ.get("VDTF_DEBUG", "") not in ("", "0")
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:       # --help, --version
            return int(exc.code or 0)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return 2
        if isinstance(getattr(args, "bins", None), tuple) and args.command not in \
                BINS_2D_COMMANDS:
            raise _Error(f"--bins {args.bins[0]}x{args.bins[1]} (2D bins) is taken by "
                         f"{', '.join(BINS_2D_COMMANDS)} only; give one number for "
                         f"{args.command}")
        if getattr(args, "dtype", None) is not None:
            try:
                args.dtype = np.dtype(args.dtype)
            except TypeError:
                raise _Error(f"--dtype {args.dtype!r} is not a numpy dtype (e.g. uint8, int16, "
                             "float32)") from None
        if getattr(args, "background", None) is not None:
            from .validation import check_color

            args.background = check_color(args.background, "--background")
        if hasattr(args, "colormap") and args.colormap is not None:
            from .transfer import colormap_table

            colormap_table(args.colormap, 2)
        return int(args.func(args) or 0)
    except _Error as exc:
        _fail(str(exc))
        return exc.status
    except KeyboardInterrupt:
        _fail("interrupted")
        return 130
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        if debug:
            raise
        _fail(_os_message(exc))
        return 2
    except (ValueError, TypeError) as exc:
        if debug:
            raise
        _fail(str(exc))
        return 2
    except Exception as exc:  # noqa: BLE001 - the CLI reports, never dumps a traceback
        if debug:
            raise
        _fail(f"{type(exc).__name__}: {exc}")
        return 1


def _os_message(exc):
    if exc.filename and exc.strerror:
        return f"{exc.strerror}: {exc.filename}"
    return str(exc)


def _fail(message):
    message = " ".join(str(message).split())
    print(f"vdtf: error: {message}", file=sys.stderr)
