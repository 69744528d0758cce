"""Batch runs over volumes × views (× time steps) on Dask, from a laptop to a cluster.

:func:`optimize_many` fits a transfer function for every pair of a volume and a view (paper
§4.2, eq. 8, one :func:`vdtf.optimize` call per pair); :func:`histograms_many` measures the
visibility histogram (paper eq. 4) of every pair. Both run on :mod:`dask.distributed`:

* ``client=None`` starts an embedded :class:`distributed.LocalCluster` of worker *processes*
  (one per core, one thread each) and closes it at the end;
* a :class:`distributed.Client` connected to any scheduler runs the same tasks on a cluster
  (it is used as it is and left open).

Each worker process holds one headless :class:`vdtf.Renderer` for its lifetime: it is created
on the process's first task, on one thread that owns the OpenGL context (every GL call of the
process runs there, so a worker with several threads still drives one context safely), and
released when the worker shuts down (:class:`RendererPlugin`). Volumes given as paths are read
*on the workers* with :func:`vdtf.read` by one load task per volume; the views of that volume are
separate tasks that depend on it, so Dask runs them where the volume already is, and the
renderer, which keeps the last uploaded volume by identity, uploads it once per worker.

Mesa's llvmpipe (the CPU OpenGL driver) starts ``LP_NUM_THREADS`` rasterizer threads per
context. The embedded cluster gives each worker process ``cores // workers`` of them; on a
cluster, :class:`RendererPlugin` sets it to the worker's ``nthreads`` (the cores Dask gives it)
before the context is made. A value already in the worker's environment is kept.

This module imports :mod:`distributed` only when a batch runs (``import vdtf.batch`` does not
import Dask).
"""

from __future__ import annotations

import csv
import glob as _glob
import hashlib
import inspect
import json
import os
import tempfile
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

__all__ = ["optimize_many", "histograms_many", "BatchResult", "RendererPlugin", "RENDERERS"]

#: Values of the ``renderer`` keyword: the GPU renderer (OpenGL through EGL, required), the GPU
#: renderer if a worker can make a context and else the float64 reference, or the reference.
RENDERERS = ("gpu", "auto", "reference")

#: Column order of :meth:`BatchResult.to_csv` (other keys follow, sorted).
_COLUMNS = ("volume", "view", "time_step", "fun", "nit", "seconds", "shares", "tf", "error")

# keywords of vdtf.optimize that a batch sets itself or that cannot travel to a worker
_OWN_KEYWORDS = ("volume", "tf0", "camera", "renderer", "callback")
def _histogram_keywords():
    """``sampling`` and the fields of :class:`vdtf.Sampling` (``method`` is the deprecated
    spelling of ``histogram_method``)."""
    from .sampling import Sampling

    return ("sampling",) + Sampling.fields()
_GLOB_CHARS = set("*?[")


# --------------------------------------------------------------------------------------------
# the worker side
# --------------------------------------------------------------------------------------------

class _ProcessRenderer:
    """One :class:`vdtf.Renderer` per process, used only from one thread that owns its context.

    ``call(fn, *args)`` runs ``fn(renderer, *args)`` on that thread and returns its result
    (re-raising its exception). The renderer is made on the first call; after a GL failure it
    is released and the next call makes a new one.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._executor = None
        self._renderer = None
        self.created = 0            # renderers made in this process
        self.context_seconds = 0.0  # time the last one took to create

    def call(self, fn, *args):
        with self._lock:
            if self._executor is None:
                self._executor = ThreadPoolExecutor(1, thread_name_prefix="vdtf-gl")
            executor = self._executor
        return executor.submit(self._run, fn, args).result()

    def _run(self, fn, args):
        created = 0.0
        if self._renderer is None:
            from .gl.renderer import Renderer

            t0 = time.perf_counter()
            self._renderer = Renderer()
            created = self.context_seconds = time.perf_counter() - t0
            self.created += 1
        try:
            return fn(self._renderer, created, *args)
        except (ValueError, TypeError):
            raise
        except Exception:
            # a GL error may leave the context in any state: start over on the next task
            self._drop()
            raise

    def _drop(self):
        r, self._renderer = self._renderer, None
        if r is not None:
            try:
                r.release()
            except Exception:  # pragma: no cover - best effort
                pass

    def release(self):
        """Release the renderer (on its own thread) and stop the thread. Idempotent."""
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is not None:
            try:   # after the task running there, if any (a worker closing mid-task)
                executor.submit(self._drop).result(timeout=60)
            except TimeoutError:  # pragma: no cover - a task stuck in the driver
                pass
            executor.shutdown(wait=False)


_PROCESS = _ProcessRenderer()


def _threads_for_llvmpipe(nthreads):
    """Set ``LP_NUM_THREADS`` (unless set) before this process makes its GL context."""
    if "LP_NUM_THREADS" not in os.environ:
        os.environ["LP_NUM_THREADS"] = str(max(1, int(nthreads)))
    return int(os.environ["LP_NUM_THREADS"]) if os.environ["LP_NUM_THREADS"].isdigit() else None


class _PluginBase:
    """Methods of :class:`RendererPlugin` (which also subclasses ``distributed.WorkerPlugin``)."""

    name = "vdtf-renderer"
    idempotent = True   # registered again by a later batch: keep the workers' renderers

    def __init__(self, lp_num_threads=None):
        if lp_num_threads is not None and (isinstance(lp_num_threads, bool)
                                           or not isinstance(lp_num_threads, int)):
            raise TypeError(f"lp_num_threads must be a positive integer or None, got "
                            f"{lp_num_threads!r}")
        if lp_num_threads is not None and lp_num_threads < 1:
            raise ValueError(f"lp_num_threads must be a positive integer or None, got "
                             f"{lp_num_threads!r}")
        self.lp_num_threads = lp_num_threads

    def setup(self, worker):
        """Fix llvmpipe's thread count before the worker's context is made."""
        n = self.lp_num_threads
        if n is None:
            n = getattr(getattr(worker, "state", None), "nthreads", None) or \
                getattr(worker, "nthreads", 1)
        _threads_for_llvmpipe(n)

    def teardown(self, worker):
        """Release the worker's renderer."""
        _PROCESS.release()


_PLUGIN = None


def _distributed():
    """:mod:`distributed`, or an ImportError that says how to install it."""
    try:
        import distributed
    except ImportError as exc:
        raise ImportError("vdtf.batch runs on Dask: install it with pip install "
                          "'vdtf[batch]' (or 'dask[distributed]')") from exc
    return distributed


def _plugin_class():
    """:class:`RendererPlugin`, a ``distributed.WorkerPlugin`` (built on first use)."""
    global _PLUGIN
    if _PLUGIN is None:
        base = _distributed().WorkerPlugin

        class RendererPlugin(_PluginBase, base):
            __doc__ = _PLUGIN_DOC

        RendererPlugin.__qualname__ = "RendererPlugin"
        globals()["RendererPlugin"] = _PLUGIN = RendererPlugin
    return _PLUGIN


def __getattr__(name):
    # RendererPlugin subclasses distributed.WorkerPlugin: it is built on first use, so that
    # ``import vdtf.batch`` does not import Dask
    if name == "RendererPlugin":
        return _plugin_class()
    raise AttributeError(f"module 'vdtf.batch' has no attribute {name!r}")


class _Failed:
    """What a load task returns when the volume cannot be read (its error travels on)."""

    def __init__(self, message):
        self.message = message


def _message(exc):
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _worker_memory_left():
    """Bytes a read may take on this Dask worker before its nanny would kill it (the worker's
    memory limit times ``distributed.worker.memory.terminate``, less what the process holds);
    None off a worker or without a limit."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None
    manager = getattr(worker, "memory_manager", None)
    limit = getattr(manager, "memory_limit", None) or getattr(worker, "memory_limit", None)
    if not limit:
        return None
    import dask
    import psutil

    fraction = dask.config.get("distributed.worker.memory.terminate", 0.95)
    fraction = 0.95 if fraction is False or fraction is None else float(fraction)
    held = psutil.Process().memory_info().rss
    return max(int(limit * fraction) - held, 0)


def _load(spec, read_options):
    """Load task: ``(volume, seconds)``, a path read here with :func:`vdtf.read` or a Volume
    passed through; :class:`_Failed` when it cannot be read.

    A file is read with ``max_bytes`` (unless ``read_options`` gives one) set to what the
    worker's memory limit leaves (:func:`_worker_memory_left`), so a file too big for the
    worker is an error row at once instead of a worker its nanny kills; a header that lies
    is refused before anything is allocated (:func:`vdtf.read`)."""
    t0 = time.perf_counter()
    chosen = None               # the max_bytes this worker's memory limit set
    try:
        if isinstance(spec, (str, os.PathLike)):
            from .io import read

            options = dict(read_options)
            if options.get("max_bytes") is None:
                left = _worker_memory_left()
                if left is not None:
                    from .headers import available_memory

                    machine = available_memory()
                    chosen = options["max_bytes"] = left if machine is None else min(left,
                                                                                     machine)
            volume = read(spec, **options)
        else:
            volume = spec
    except Exception as exc:  # noqa: BLE001 - every failure becomes an error row
        message = _message(exc)
        if chosen is not None and getattr(exc, "available", None) == chosen \
                and "max_bytes=" in message:
            message += " (what this Dask worker's memory limit leaves)"
        return _Failed(message)
    return volume, time.perf_counter() - t0


def _worker_name():
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:  # not on a Dask worker (e.g. a plain function call)
        return f"pid {os.getpid()}"


def _shares(shares, histogram, tf):
    """Visibility share of each Gaussian as a list: ``shares`` when the caller has them (an
    optimization result's), else :func:`vdtf.shares.component_shares` of the normalized VH,
    ``share_j = Σ_b VHn[b]·a_j g_j(x_b) / Σ_i a_i g_i(x_b)``; ``None`` for a transfer function
    that is not a :class:`~vdtf.GaussianMixture`."""
    from .transfer import GaussianMixture

    if shares is None:
        if histogram is None or not isinstance(tf, GaussianMixture):
            return None
        from .shares import component_shares

        shares = component_shares(histogram.normalized(), tf)
    return [float(v) for v in np.asarray(shares, dtype=np.float64).ravel()]


def _base_row(meta):
    return {"volume": meta["volume"], "volume_index": meta["volume_index"],
            "view": meta["view"], "time_step": meta["time_step"], "error": None,
            "fingerprint": meta["fingerprint"]}


def _start_tf(tf0_json, previous):
    """The start of a step: the previous step's result (or its start, if it failed)."""
    if previous is None:
        return tf0_json
    return previous.get("tf") or previous.get("tf0") or tf0_json


def _optimize_task(loaded, camera, tf0_json, previous, meta, keywords, renderer):
    """One optimization: a row dict, with ``error`` set instead of raising."""
    from .transfer import TransferFunction

    row = _base_row(meta)
    row.update(fun=None, nit=None, seconds=None, shares=None, tf=None, status=None,
               message=None, worker=_worker_name(), timings={})
    start = _start_tf(tf0_json, previous)
    row["tf0"] = start

    def run(volume, r):
        from .optimization import optimize

        return optimize(volume, TransferFunction.from_json(start), camera, renderer=r,
                        **keywords)

    done = _run_on_loaded(row, loaded, renderer, run)
    if done is None:
        return row
    res, seconds = done
    row.update(fun=float(res.fun), nit=int(res.nit), seconds=float(seconds),
               shares=_shares(getattr(res, "shares", None), res.histogram, res.tf),
               tf=res.tf.to_json(),
               status=int(res.status), message=str(res.message))
    row["timings"]["optimize"] = float(seconds)
    if res.status == 4:   # nothing visible: the camera misses the volume, or all is clear
        row["error"] = f"nothing to optimize: {res.message}"
    return row


def _run_on_loaded(row, loaded, renderer, run):
    """``run(volume, backend)`` on a loaded volume, timed; ``(result, seconds)``, or ``None``
    with ``row["error"]`` set when the load or the run failed. The load and context timings
    go into ``row["timings"]``."""
    if isinstance(loaded, _Failed):
        row["error"] = loaded.message
        return None
    volume, load_seconds = loaded
    row["timings"]["load"] = float(load_seconds)

    def timed(r, created):
        t0 = time.perf_counter()
        out = run(volume, r)
        return out, time.perf_counter() - t0, created

    try:
        out, seconds, created = _on_backend(timed, renderer)
    except Exception as exc:  # noqa: BLE001 - every failure becomes an error row
        row["error"] = _message(exc)
        return None
    row["timings"]["context"] = float(created)
    return out, seconds


def _on_backend(run, renderer):
    """``run(backend, context_seconds)`` on the reference, on this process's renderer, or on a
    backend the task makes from a class or factory (released after the task)."""
    if callable(renderer):
        from .backend import as_backend

        t0 = time.perf_counter()
        backend, owned = as_backend(renderer)
        try:
            return run(backend, time.perf_counter() - t0)
        finally:
            if owned:
                backend.release()
    if renderer == "reference" or (renderer == "auto" and not _gl_works()):
        from .reference import ReferenceRenderer

        return run(ReferenceRenderer(), 0.0)
    return _PROCESS.call(run)


def _histogram_task(loaded, camera, tf_json, meta, keywords, renderer):
    """One visibility histogram: a row dict, with ``error`` set instead of raising."""
    from .backend import visibility_histogram
    from .transfer import TransferFunction

    row = _base_row(meta)
    row.update(seconds=None, total=None, vh=None, shares=None, tf=tf_json,
               worker=_worker_name(), timings={})
    tf = TransferFunction.from_json(tf_json)
    done = _run_on_loaded(row, loaded, renderer,
                          lambda volume, r: visibility_histogram(r, volume, tf, camera,
                                                                 **keywords))
    if done is None:
        return row
    vh, seconds = done
    row.update(seconds=float(seconds), total=float(vh.total),
               vh=[float(v) for v in vh.normalized()], shares=_shares(None, vh, tf))
    row["timings"]["histogram"] = float(seconds)
    if vh.total <= 0:
        row["error"] = ("nothing is visible: the camera sees none of the volume, or every "
                        "sampled value has zero opacity")
    return row


_GL_OK = None


def _gl_works():
    """For ``renderer="auto"``: can this process make a GL context (checked once)?"""
    global _GL_OK
    if _GL_OK is None:
        from .gl import GLUnavailableError

        try:
            _PROCESS.call(lambda r, created: None)
            _GL_OK = True
        except (GLUnavailableError, ImportError):
            _GL_OK = False
    return _GL_OK


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------

class BatchResult:
    """The rows of a batch run, one per (volume, view), in input order.

    Attributes
    ----------
    rows : list of dict
        Keys ``volume`` (the path, or the Volume's name), ``volume_index``, ``view`` (index
        into the cameras), ``time_step`` (the volume's index with ``warm_start="previous"``,
        else ``None``), ``seconds`` (the optimization's or histogram's time on the worker),
        ``shares`` (visibility share of each Gaussian, see :func:`optimize_many`), ``tf``
        (JSON of the fitted transfer function; the one measured, for histograms), ``error``
        (``None``, or one line saying why the task failed), ``worker``, ``timings`` (seconds:
        ``load``, ``context`` (0 when the worker's renderer already existed), ``optimize`` or
        ``histogram``) and ``resumed`` (read back from ``output``). :func:`optimize_many` rows
        also hold ``fun``, ``nit``, ``status``, ``message`` and ``tf0`` (JSON of the start);
        :func:`histograms_many` rows ``vh`` (the normalized VH, a list) and ``total``.
    skipped : int
        Tasks not run because ``output`` already held their result (resume).
    seconds : float
        Wall time of the whole run on the client.
    workers : int
        Workers the run had at its start.
    """

    def __init__(self, rows, *, skipped=0, seconds=0.0, workers=0):
        self.rows = list(rows)
        self.skipped = int(skipped)
        self.seconds = float(seconds)
        self.workers = int(workers)

    def __len__(self):
        return len(self.rows)

    def __iter__(self):
        return iter(self.rows)

    def __repr__(self):
        return (f"BatchResult({len(self.rows)} rows, {len(self.errors)} errors, "
                f"{self.skipped} resumed, {self.seconds:.2f} s)")

    @property
    def errors(self):
        """The rows whose task failed."""
        return [r for r in self.rows if r.get("error")]

    @property
    def tfs(self):
        """The transfer function of each row (``None`` where the task failed), in row order."""
        from .transfer import TransferFunction

        return [TransferFunction.from_json(r["tf"]) if r.get("tf") and not r.get("error")
                else None for r in self.rows]

    def to_csv(self, path):
        """Write the rows as CSV: the columns of :attr:`rows`, lists and dicts as JSON text.

        Parameters
        ----------
        path : str or os.PathLike
            The CSV file (its folder must exist).
        """
        keys = [k for k in _COLUMNS if any(k in r for r in self.rows)]
        keys += sorted({k for r in self.rows for k in r} - set(keys) - {"fingerprint"})
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(keys)
            for r in self.rows:
                writer.writerow([_cell(r.get(k)) for k in keys])


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    if isinstance(value, float):
        return repr(value)
    return value


# --------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------

def _check_volumes(volumes):
    """``[(spec, label), ...]`` from paths, Volumes or a glob string."""
    from .validation import check_items, describe
    from .volume import Volume

    if isinstance(volumes, (str, os.PathLike)):
        text = os.fspath(volumes)
        if _GLOB_CHARS & set(text):
            found = sorted(_glob.glob(text))
            if not found:
                raise ValueError(f"volumes: the glob {text!r} matched no file")
            items = found
        else:
            items = [text]
    elif isinstance(volumes, Volume):
        items = [volumes]
    else:
        items = check_items(volumes, "volumes", one="path or Volume",
                            what="a sequence of paths or Volumes, or a glob string")
    out = []
    for i, v in enumerate(items):
        if isinstance(v, (str, os.PathLike)):
            out.append((os.fspath(v), os.fspath(v)))
        elif isinstance(v, Volume):
            out.append((v, v.name or f"volume[{i}]"))
        else:
            raise TypeError(f"volumes[{i}] must be a path or a vdtf.Volume, got {describe(v)}")
    return out


def _check_cameras(cameras, sets=False):
    """A list of views: Cameras, or (with ``sets``) also lists of Cameras optimized jointly
    (:func:`vdtf.validation.check_views`)."""
    from .validation import check_views

    return check_views(cameras, sets)


def _camera_dict(camera):
    if isinstance(camera, list):
        return [c.to_dict() for c in camera]
    return camera.to_dict()


def _check_tf(tf, name):
    """The JSON of ``tf``, a 1D transfer function (what travels to the workers)."""
    from .transfer import TransferFunction
    from .validation import check_instance

    return check_instance(tf, name, TransferFunction,
                          what="a vdtf.TransferFunction (e.g. GaussianMixture)").to_json()


def _check_renderer(renderer):
    """A backend name (:data:`RENDERERS`), or a backend class or factory that each task calls
    (it travels to the workers, so it must pickle). A backend object cannot travel: each
    worker makes its own."""
    if isinstance(renderer, str):
        if renderer not in RENDERERS:
            raise ValueError(f"renderer must be one of {', '.join(map(repr, RENDERERS))}, a "
                             f"backend class or a factory (each worker makes its own backend), "
                             f"got {renderer!r}")
        return renderer
    if callable(renderer) and not callable(getattr(renderer, "visibility_histogram", None)) \
            or isinstance(renderer, type):
        return renderer
    from .validation import describe

    raise TypeError(f"renderer must be one of {', '.join(map(repr, RENDERERS))}, a backend "
                    f"class or a factory returning a backend (each worker makes its own; a "
                    f"backend object cannot travel to the workers), got {describe(renderer)}")


def _check_output(output):
    from .validation import check_instance

    if check_instance(output, "output", (str, os.PathLike), what="a folder path",
                      allow_none=True) is None:
        return None
    path = Path(output)
    if path.exists() and not path.is_dir():
        raise ValueError(f"output {str(path)!r} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".vdtf-probe-")
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        raise PermissionError(f"output folder {str(path)!r} cannot be written: "
                              f"{exc.strerror or exc}") from None
    return path


def _check_positive_int(value, name):
    """``None`` or an integer >= 1 (:func:`vdtf.validation.check_int`)."""
    from .validation import check_int

    return check_int(value, name, minimum=1, allow_none=True)


def _check_keywords(keywords, allowed, function):
    from .validation import check_keywords

    check_keywords(keywords, allowed, function)


def _optimize_keywords():
    from .optimization import optimize
    from .sampling import Sampling

    params = inspect.signature(optimize).parameters
    own = [k for k, p in params.items()
           if k not in _OWN_KEYWORDS and p.kind is not inspect.Parameter.VAR_KEYWORD]
    return own + list(Sampling.fields())


def _deprecated_method(keywords, function):
    """``method=`` of a histogram run is the histogram pass: the old spelling of
    ``histogram_method`` (``method`` is the optimizer wherever both appear)."""
    if "method" in keywords:
        import warnings

        warnings.warn(f"{function}(method=...) names the histogram pass; spell it "
                      f"histogram_method=... (method is the optimizer's name in vdtf)",
                      DeprecationWarning, stacklevel=3)
        if "histogram_method" in keywords:
            raise TypeError(f"{function}() got both method= and histogram_method=; give one")
        keywords["histogram_method"] = keywords.pop("method")
    return keywords


def _jsonable(value):
    """A JSON-ready stand-in for a keyword's value (for fingerprints)."""
    from .transfer import TransferFunction

    if isinstance(value, TransferFunction):
        return json.loads(value.to_json())
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    return repr(value)


def _volume_token(spec, read_options):
    """What identifies a volume's data: the path, its size and mtime, or the Volume's bytes."""
    if isinstance(spec, str):
        try:
            st = os.stat(spec)
            stamp = [st.st_size, st.st_mtime_ns]
        except OSError:
            stamp = None
        return {"path": os.path.abspath(spec), "stat": stamp, "read": _jsonable(read_options)}
    h = hashlib.sha1(np.ascontiguousarray(spec.data).view(np.uint8).ravel())
    h.update(repr((spec.data.dtype.str, spec.shape, tuple(spec.spacing), tuple(spec.origin),
                   tuple(spec.value_range))).encode())
    return {"volume": h.hexdigest()}


def _task_file(label, token, view, time_step):
    stem = Path(str(label)).name
    for suffix in (".gz", ".nii", ".nrrd", ".nhdr", ".vti", ".vtk", ".vtr", ".mha", ".mhd",
                   ".npy", ".npz", ".raw", ".dcm"):
        if stem.lower().endswith(suffix):
            stem = stem[: -len(suffix)]
    stem = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in stem)[:60] or "volume"
    short = hashlib.sha1(json.dumps(token, sort_keys=True).encode()).hexdigest()[:8]
    step = "" if time_step is None else f"-t{time_step:05d}"
    return f"{stem}-{short}{step}-view{view:03d}.json"


def _write_atomic(path, data):
    """Write ``data`` (JSON text) to ``path`` through a temporary file and :func:`os.replace`."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise


def _read_done(path, fingerprint):
    """A finished row saved at ``path`` for the same inputs, or ``None``."""
    try:
        row = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict) or row.get("fingerprint") != fingerprint or row.get("error"):
        return None
    return row


# --------------------------------------------------------------------------------------------
# the client side
# --------------------------------------------------------------------------------------------

def _cores():
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class _Cluster:
    """The user's client, or an embedded LocalCluster of processes (closed on exit)."""

    def __init__(self, client, workers):
        Client = _distributed().Client

        if client is not None and not isinstance(client, Client):
            raise TypeError(f"client must be a distributed.Client or None, got "
                            f"{type(client).__name__}")
        self.client = client
        self.cluster = None
        self.workers = workers

    def __enter__(self):
        if self.client is None:
            import logging

            from distributed import Client, LocalCluster

            cores = _cores()
            n = self.workers or cores
            env = {}
            if "LP_NUM_THREADS" not in os.environ:
                env["LP_NUM_THREADS"] = str(max(1, cores // n))
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                        dashboard_address=":0", silence_logs=logging.ERROR,
                                        env=env)
            self.client = Client(self.cluster)
        self.client.register_plugin(_plugin_class()(), name=_PluginBase.name)
        return self.client

    def __exit__(self, *exc):
        if self.cluster is not None:
            try:
                self.client.close()
            finally:
                self.cluster.close()
                self.client = None
                self.cluster = None


def _bar(progress, total, desc):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not progress, leave=False)


def _run(kind, volumes, tf_json, cameras, *, client, output, warm_start, renderer, keywords,
         read_options, progress, workers, retries):
    t_start = time.perf_counter()
    entries = _check_volumes(volumes)
    cams = _check_cameras(cameras, sets=kind == "optimize")
    renderer = _check_renderer(renderer)
    if warm_start not in (None, "previous"):
        raise ValueError(f"warm_start must be None or 'previous', got {warm_start!r}")
    if read_options is None:
        read_options = {}
    if not isinstance(read_options, dict):
        raise TypeError(f"read_options must be a dict of vdtf.read keywords or None, got "
                        f"{type(read_options).__name__}")
    if not isinstance(progress, bool):
        raise TypeError(f"progress must be True or False, got {progress!r}")
    workers = _check_positive_int(workers, "workers")
    from .validation import check_int

    retries = check_int(retries, "retries", minimum=0)
    if client is not None and not isinstance(client, _distributed().Client):
        raise TypeError(f"client must be a distributed.Client or None, got "
                        f"{type(client).__name__}")
    if client is not None and workers is not None:
        raise ValueError(f"workers sizes the embedded cluster; with a client, size its "
                         f"cluster instead (got workers={workers!r})")
    outdir = _check_output(output)

    shared = {"kind": kind, "tf": json.loads(tf_json), "warm_start": warm_start,
              "renderer": _jsonable(renderer), "keywords": _jsonable(keywords)}
    tasks = []   # one per (volume, view), in row order
    for i, (spec, label) in enumerate(entries):
        token = _volume_token(spec, read_options)
        step = i if warm_start == "previous" else None
        for v, cam in enumerate(cams):
            fp = hashlib.sha1(json.dumps({**shared, "volume": token, "camera":
                                          _jsonable(_camera_dict(cam)), "step": step},
                                         sort_keys=True).encode()).hexdigest()
            meta = {"volume": label, "volume_index": i, "view": v, "time_step": step,
                    "fingerprint": fp}
            path = outdir / _task_file(label, token, v, step) if outdir is not None else None
            done = _read_done(path, fp) if path is not None else None
            if done is not None:
                done["resumed"] = True
            tasks.append({"meta": meta, "path": path, "row": done, "spec": spec, "camera": cam})

    skipped = sum(t["row"] is not None for t in tasks)
    todo = [t for t in tasks if t["row"] is None]
    n_workers = 0
    if todo:
        with _Cluster(client, workers) as c:
            n_workers = len(c.nthreads())
            _submit_and_collect(c, kind, todo, tasks, len(cams), tf_json, warm_start, renderer,
                                keywords, read_options, progress, retries)
    rows = [t["row"] for t in tasks]
    return BatchResult(rows, skipped=skipped, seconds=time.perf_counter() - t_start,
                       workers=n_workers)


def _submit_and_collect(client, kind, todo, tasks, n_views, tf_json, warm_start, renderer,
                        keywords, read_options, progress, retries):
    import warnings

    from distributed import as_completed

    run = uuid.uuid4().hex[:8]
    loads = {}          # volume index -> future of its load task
    pending = {}        # volume index -> its tasks not finished yet
    for t in todo:
        pending[t["meta"]["volume_index"]] = pending.get(t["meta"]["volume_index"], 0) + 1
    by_key = {}
    futures = []
    chain = {}          # view -> the previous step's future or finished row
    with warnings.catch_warnings():
        # a Volume object travels inside the task graph (so a lost worker can redo its load)
        warnings.filterwarnings("ignore", message=".*[Ll]arge.*graph.*")
        for t in tasks:
            meta = t["meta"]
            i, v = meta["volume_index"], meta["view"]
            if t["row"] is not None:
                chain[v] = t["row"]
                continue
            if i not in loads:
                loads[i] = client.submit(_load, t["spec"], read_options, key=f"vdtf-load-{run}-{i}",
                                         pure=False, retries=retries)
            key = f"vdtf-{kind}-{run}-{i}-{v}"
            if kind == "optimize":
                previous = chain.get(v) if warm_start == "previous" else None
                fut = client.submit(_optimize_task, loads[i], t["camera"], tf_json, previous,
                                    meta, keywords, renderer, key=key, pure=False,
                                    retries=retries)
                chain[v] = fut
            else:
                fut = client.submit(_histogram_task, loads[i], t["camera"], tf_json, meta,
                                    keywords, renderer, key=key, pure=False, retries=retries)
            by_key[fut.key] = t
            futures.append(fut)
    chain.clear()
    bar = _bar(progress, len(futures), f"vdtf.batch[{kind}]")
    errors = 0
    try:
        for fut in as_completed(futures):
            t = by_key[fut.key]
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - lost more workers than allowed, ...
                row = _base_row(t["meta"])
                row["error"] = _message(exc)
            row["resumed"] = False
            t["row"] = row
            if t["path"] is not None:
                _write_atomic(t["path"], json.dumps(row, indent=1))
            errors += bool(row.get("error"))
            bar.update(1)
            bar.set_postfix(errors=errors)
            i = t["meta"]["volume_index"]
            pending[i] -= 1
            if pending[i] == 0:
                loads.pop(i, None)     # the volume is no longer needed on the workers
            fut.release()
    finally:
        bar.close()
        for fut in futures:
            if fut.status == "pending":
                fut.cancel()


# --------------------------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------------------------

def optimize_many(volumes, tf0, cameras, *, client=None, output=None, warm_start=None,
                  renderer="auto", read_options=None, progress=True, workers=None, retries=1,
                  **optimize_keywords):
    """Optimize a transfer function for every volume and view on Dask (paper eq. 8 per pair).

    Parameters
    ----------
    volumes : sequence of path or Volume, or str
        Paths (read on the workers with :func:`vdtf.read`, never shipped from the client),
        :class:`~vdtf.Volume` objects (they travel inside the task graph: prefer paths for
        large data), or one glob string such as ``"scans/*.nrrd"`` (sorted).
    tf0 : TransferFunction
        The start of every optimization (of the first time step with ``warm_start``).
    cameras : Camera or sequence of Camera
        The views; every volume is optimized once per view (e.g.
        :meth:`vdtf.Camera.sphere`). An element that is itself a list of Cameras is one task
        that optimizes over those views together (:func:`vdtf.optimize` with several
        cameras: the mean visibility term).
    client : distributed.Client, optional
        Run on this client's cluster (left open). ``None``: an embedded
        :class:`distributed.LocalCluster` of ``workers`` processes with one thread each, closed
        at the end.
    output : str or os.PathLike, optional
        A folder: each task's row is written there as JSON, atomically, as soon as it finishes.
        A rerun with the same folder and inputs skips the tasks already finished there without
        error (resume); failed tasks run again.
    warm_start : {None, "previous"}
        ``"previous"``: the volumes are time steps; step ``t`` of each view starts from step
        ``t − 1``'s result (from its start if step ``t − 1`` failed), so the transfer functions
        stay coherent over time. The steps of one view then run one after the other (the views
        still run in parallel).
    renderer : {"auto", "gpu", "reference"}, backend class or factory
        ``"auto"`` (default): the GPU where a worker has OpenGL, else the float64 reference;
        ``"gpu"``: each worker's :class:`vdtf.Renderer` (a worker without OpenGL gives error
        rows); ``"reference"``: the reference everywhere. A backend class or a factory (a
        callable returning a backend, picklable) is called by each task, and the backend it
        makes is released after it.
    read_options : dict, optional
        Keywords for :func:`vdtf.read` (``shape``, ``dtype`` for ``.raw`` files, ...). On a
        worker with a memory limit, ``max_bytes`` defaults to what that limit leaves, so a file
        too big for the worker, or whose header lies, is an error row at once and no worker
        dies reading it.
    progress : bool
        Show a tqdm progress bar.
    workers : int, optional
        Worker processes of the embedded cluster (default: the cores of this machine).
    retries : int
        Times Dask reruns a task whose function raised (rows catch their own errors, so this
        matters for failures outside them). A worker that dies mid-task has its tasks rerun on
        the others regardless (up to ``distributed.scheduler.allowed-failures`` times).
    **optimize_keywords
        Passed to :func:`vdtf.optimize`: ``weights``, ``method`` (the optimizer),
        ``gradient``, ``options``, ``fit``, ``visibility_target``, ``target``, ``importance``,
        ``bounds``, ``sampling`` and the fields of :class:`vdtf.Sampling` (``bins``,
        ``slices``, ``tolerance``, ``histogram_method``, ...) — any keyword of
        :func:`vdtf.optimize` but ``renderer`` and ``callback``.

    Returns
    -------
    BatchResult
        One row per (volume, view), in input order (volume-major). ``shares[j]`` is the
        visibility share of Gaussian ``j`` in the result, ``share_j = Σ_b VHn[b]·r_j[b]`` with
        ``r_j[b] = a_j g_j(x_b)/Σ_i a_i g_i(x_b)`` at the bin centres.

    Raises
    ------
    TypeError
        For a wrong type of ``volumes``, ``tf0``, ``cameras``, ``client``, ``output``,
        ``read_options``, or an unknown keyword.
    ValueError
        For an empty ``volumes`` or ``cameras``, a glob that matches nothing, a bad
        ``warm_start``, ``renderer``, ``workers`` or ``retries``.
    PermissionError
        When ``output`` cannot be written.

    Notes
    -----
    Failures do not stop the run: an unreadable file, a camera that sees none of the volume
    (:func:`vdtf.optimize` status 4, nothing visible) or a GL error gives that row an ``error``
    and the other rows go on. Results are those of :func:`vdtf.optimize` with the same inputs:
    the renderer is deterministic, so a batch row equals a serial run.

    Examples
    --------
    >>> import vdtf, vdtf.batch
    >>> vols = [vdtf.datasets.shells(16), vdtf.datasets.shells(16, radii=(0.4, 0.7, 0.95))]
    >>> tf0 = vdtf.GaussianMixture([0.33, 0.66, 1.0], [0.05] * 3, [0.3, 0.5, 0.8])
    >>> out = vdtf.batch.optimize_many(vols, tf0, vdtf.Camera.sphere(2, size=(16, 16)),
    ...                                workers=2, bins=32, slices=16, options={"maxiter": 2},
    ...                                progress=False)   # doctest: +SKIP
    >>> len(out.rows), out.errors                        # doctest: +SKIP
    (4, [])
    """
    tf_json = _check_tf(tf0, "tf0")
    allowed = _optimize_keywords()
    if "callback" in optimize_keywords:
        raise TypeError("optimize_many() takes no callback (it would run on the workers); "
                        "watch the rows as they are written to output instead")
    _check_keywords(optimize_keywords, allowed, "optimize_many")
    return _run("optimize", volumes, tf_json, cameras, client=client, output=output,
                warm_start=warm_start, renderer=renderer, keywords=optimize_keywords,
                read_options=read_options, progress=progress, workers=workers, retries=retries)


def histograms_many(volumes, tf, cameras, *, client=None, output=None, renderer="auto",
                    read_options=None, progress=True, workers=None, retries=1, **keywords):
    """The visibility histogram (paper eq. 4) of every volume and view, on Dask.

    Parameters
    ----------
    volumes, client, output, renderer, read_options, progress, workers, retries
        As for :func:`optimize_many`.
    cameras : Camera or sequence of Camera
        The views; one histogram per volume and view.
    tf : TransferFunction
        The transfer function measured.
    **keywords
        Passed to the backend's ``visibility_histogram``: ``sampling`` and the fields of
        :class:`vdtf.Sampling` (``bins``, ``slices``, ``tolerance``, ``integration``,
        ``histogram_method``, ``region``, ...). ``method`` is the old spelling of
        ``histogram_method`` (a :class:`DeprecationWarning`).

    Returns
    -------
    BatchResult
        One row per (volume, view) with ``vh`` (the normalized VH, a list of ``bins`` floats),
        ``total`` (``Σ_b VH[b]``, pixels), ``shares`` (per Gaussian, as in
        :func:`optimize_many`), ``tf``, ``seconds`` and ``error``; a view that sees nothing
        gets an error.

    Raises
    ------
    TypeError, ValueError, PermissionError
        As for :func:`optimize_many`.
    """
    tf_json = _check_tf(tf, "tf")
    keywords = _deprecated_method(dict(keywords), "histograms_many")
    _check_keywords(keywords, _histogram_keywords(), "histograms_many")
    return _run("histogram", volumes, tf_json, cameras, client=client, output=output,
                warm_start=None, renderer=renderer, keywords=keywords,
                read_options=read_options, progress=progress, workers=workers, retries=retries)


_PLUGIN_DOC = """A :class:`distributed.WorkerPlugin` that owns each worker's :class:`vdtf.Renderer`.

``setup`` sets ``LP_NUM_THREADS`` (llvmpipe's rasterizer threads) to ``lp_num_threads`` or the
worker's ``nthreads`` unless the worker's environment already has it; the renderer itself is
made on the worker's first task; ``teardown`` releases it. :func:`optimize_many` and
:func:`histograms_many` register it on the client they use, under the name
``"vdtf-renderer"``. Accessing ``vdtf.batch.RendererPlugin`` imports Dask.

Parameters
----------
lp_num_threads : int, optional
    llvmpipe threads per worker process (default: the worker's ``nthreads``).
"""
