"""Shared fixtures.

GL tests use the ``renderer`` fixture (a session-wide :class:`vdtf.Renderer` on a headless EGL
context, Mesa llvmpipe in CI) and are marked ``gl`` automatically. ``ctx.error`` is checked
before and after each of them. With ``VDTF_REQUIRE_GL=1`` (set by ``.ci/run``) a GL test that
would be skipped fails instead, so CI cannot pass without running them.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

import vdtf

settings.register_profile("vdtf", deadline=None, max_examples=25, derandomize=True)
settings.load_profile("vdtf")

REQUIRE_GL = os.environ.get("VDTF_REQUIRE_GL", "") not in ("", "0")
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def pytest_sessionstart(session):
    """With VDTF_REQUIRE_GL set, stop at once (failing) if no OpenGL context can be made."""
    if not REQUIRE_GL:
        return
    from vdtf.gl import GLUnavailableError, create_context

    try:
        ctx = create_context()
    except GLUnavailableError as exc:
        pytest.exit(f"VDTF_REQUIRE_GL is set but no OpenGL context can be created: {exc}",
                    returncode=3)
    print(f"OpenGL: {ctx.info['GL_RENDERER']} | {ctx.info['GL_VERSION']}")
    ctx.release()


def pytest_collection_modifyitems(config, items):
    for item in items:
        names = getattr(item, "fixturenames", ())
        if "renderer" in names or "gl_context" in names or "_gl_session" in names:
            item.add_marker(pytest.mark.gl)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if REQUIRE_GL and report.skipped and item.get_closest_marker("gl") is not None \
            and "no OpenGL context" in str(report.longrepr):
        report.outcome = "failed"
        report.longrepr = (f"GL test {item.nodeid} was skipped but VDTF_REQUIRE_GL is set: "
                           f"{report.longrepr}")


class _GLSession:
    """One context and renderer for the whole run, rebuilt if another EGL user in the process
    (VTK's off-screen plotter in the interop tests) has broken them."""

    def __init__(self):
        self.ctx = None
        self.renderer = None
        self.handle = None

    def get(self):
        from vdtf.gl import GLUnavailableError, create_context
        from vdtf.gl.context import current_egl_context

        if self.ctx is not None:
            self.ctx.__enter__()
            if self.handle is None or current_egl_context() == self.handle:
                try:
                    self.probe.read()  # the EGL display may be gone although we are current
                    # errors raised on our context by code outside the GL tests (VTK drawing
                    # while it was current); every GL test's own errors are checked at teardown
                    self.ctx.error
                    return self
                except Exception:
                    pass
        if self.renderer is not None:
            old, self.renderer = self.renderer, None
            try:
                old.release()  # its context may be broken: then release() leaves what it cannot
            except Exception:
                pass
        try:
            self.ctx = create_context()
        except GLUnavailableError as exc:
            if REQUIRE_GL:
                pytest.fail(f"VDTF_REQUIRE_GL is set but no OpenGL context can be created: {exc}")
            pytest.skip(f"no OpenGL context: {exc}")
        self.ctx.__enter__()
        self.handle = current_egl_context() or None
        self.renderer = vdtf.Renderer(context=self.ctx)
        self.probe = self.ctx.buffer(reserve=4)
        if self.handle is not None and current_egl_context() != self.handle:
            pytest.fail("a new OpenGL context could not be made current")
        self.ctx.error  # a context made while VTK's is alive may start with a stale error flag
        return self


@pytest.fixture(scope="session")
def _gl_session():
    session = _GLSession()
    yield session
    if session.renderer is not None:
        session.renderer.release()


def _checked(ctx):
    assert ctx.error == "GL_NO_ERROR", "a GL error was pending before the test"


@pytest.fixture
def gl_context(_gl_session):
    """The session's moderngl context, made current for the test, ``ctx.error`` checked."""
    ctx = _gl_session.get().ctx
    _checked(ctx)
    yield ctx
    ctx.__enter__()
    err = ctx.error
    assert err == "GL_NO_ERROR", f"the test left GL error {err}"


@pytest.fixture
def renderer(_gl_session):
    """The session's renderer, with ``ctx.error`` checked around the test."""
    session = _gl_session.get()
    _checked(session.ctx)
    yield session.renderer
    session.ctx.__enter__()
    err = session.ctx.error
    assert err == "GL_NO_ERROR", f"the test left GL error {err}"


@pytest.fixture
def shared_data():
    """Path of ../shared/data beside the repository (skips when absent)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is not present")
    return SHARED_DATA


def rel_l1(a, b):
    """Relative L1 distance of two histograms (b is the reference)."""
    a = np.asarray(getattr(a, "values", a), dtype=np.float64)
    b = np.asarray(getattr(b, "values", b), dtype=np.float64)
    return float(np.abs(a - b).sum() / max(np.abs(b).sum(), 1e-300))
