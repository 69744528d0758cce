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
        if "renderer" in names or "gl_context" in names or "_gl_session_context" in names:
            item.add_marker(pytest.mark.gl)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if REQUIRE_GL and report.skipped and item.get_closest_marker("gl") is not None:
        report.outcome = "failed"
        report.longrepr = (f"GL test {item.nodeid} was skipped but VDTF_REQUIRE_GL is set: "
                           f"{report.longrepr}")


@pytest.fixture(scope="session")
def _gl_session_context():
    from vdtf.gl import GLUnavailableError, create_context

    try:
        ctx = create_context()
    except GLUnavailableError as exc:
        if REQUIRE_GL:
            pytest.fail(f"VDTF_REQUIRE_GL is set but no OpenGL context can be created: {exc}")
        pytest.skip(f"no OpenGL context: {exc}")
    yield ctx
    ctx.release()


@pytest.fixture
def gl_context(_gl_session_context):
    """The session's moderngl context, made current for the test, ``ctx.error`` checked."""
    ctx = _gl_session_context
    ctx.__enter__()  # make it current (other tests may have made their own contexts current)
    assert ctx.error == "GL_NO_ERROR", "a GL error was pending before the test"
    yield ctx
    ctx.__enter__()
    err = ctx.error
    assert err == "GL_NO_ERROR", f"the test left GL error {err}"


@pytest.fixture(scope="session")
def _session_renderer(_gl_session_context):
    r = vdtf.Renderer(context=_gl_session_context)
    yield r
    r.release()


@pytest.fixture
def renderer(_session_renderer):
    """The session's renderer, with ``ctx.error`` checked around the test."""
    ctx = _session_renderer.ctx
    ctx.__enter__()
    assert ctx.error == "GL_NO_ERROR", "a GL error was pending before the test"
    yield _session_renderer
    ctx.__enter__()
    err = ctx.error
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
