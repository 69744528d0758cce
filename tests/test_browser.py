"""The editor notebook in a real browser: Voilà serves it, headless Chromium drives it.

``examples/editor.ipynb`` is served by Voilà on 127.0.0.1 (a free port) and opened in Debian's
Chromium (``/usr/bin/chromium``, or ``$VDTF_CHROMIUM``) through Playwright; nothing downloads a
browser. The test moves a transfer-function slider, drags a region on the image, clears it,
presses "Optimize", then drags a region again and presses "Optimize for region", and checks that the image and the VH change, that the region's VH is shown,
that the progress bar ends full and that the browser console and the kernel report no error. The screenshots are kept under ``test-artifacts/browser/``
(printed; ignored by git). Every request for another host is answered in the browser (an empty
style sheet for Voilà's font link) and never leaves the machine.

Without Chromium, Playwright or Voilà the test skips saying what is missing; with
``VDTF_REQUIRE_GL=1`` or ``CI`` set (as ``.ci/run`` does) that is a failure instead.
"""

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "editor.ipynb"
ARTIFACTS = ROOT / "test-artifacts" / "browser"
CHROMIUM = os.environ.get("VDTF_CHROMIUM", "/usr/bin/chromium")
REQUIRED = any(os.environ.get(k, "") not in ("", "0") for k in ("VDTF_REQUIRE_GL", "CI"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"]
LOCAL = ("127.0.0.1", "localhost")


def _missing():
    """Why the browser test cannot run here, or None."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as exc:
        return f"the browser test needs playwright (pip install playwright): {exc}"
    if shutil.which("voila") is None and not (Path(sys.executable).parent / "voila").exists():
        return "the browser test needs voila (pip install voila)"
    try:
        import anywidget  # noqa: F401
    except ImportError as exc:
        return f"the browser test needs anywidget (pip install anywidget): {exc}"
    if not os.access(CHROMIUM, os.X_OK):
        return (f"no Chromium at {CHROMIUM} (apt-get install chromium, or set VDTF_CHROMIUM); "
                "Playwright's own browser builds are never downloaded")
    return None


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """Voilà serving a copy of the notebook (its files land in a temporary folder)."""
    why = _missing()
    if why:
        if REQUIRED:
            pytest.fail(f"VDTF_REQUIRE_GL/CI is set but the browser test cannot run: {why}")
        pytest.skip(why)
    work = tmp_path_factory.mktemp("voila")
    shutil.copy(NOTEBOOK, work / "editor.ipynb")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, VDTF_EDITOR_SIZE="128", VDTF_EDITOR_SLICES="64",
               VDTF_EDITOR_MAXITER="2", MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    voila = Path(sys.executable).parent / "voila"
    cmd = [str(voila) if voila.exists() else "voila", "editor.ipynb", "--no-browser",
           f"--port={port}", "--Voila.ip=127.0.0.1", "--show_tracebacks=True",
           "--VoilaConfiguration.http_keep_alive_timeout=30"]
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    log = open(ARTIFACTS / "voila.log", "w")
    proc = subprocess.Popen(cmd, cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while True:
            if proc.poll() is not None:
                pytest.fail(f"voila exited with {proc.returncode}: "
                            f"{(ARTIFACTS / 'voila.log').read_text()[-2000:]}")
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    pytest.fail("voila did not start listening within 30 s")
                time.sleep(0.2)
        yield f"http://127.0.0.1:{port}/"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


IMAGE, VH = ".vdtf-image img", "img.vdtf-vh"     # the picture and the VH plot


def _src(page, selector):
    return page.eval_on_selector(selector, "e => e.src")


def _changed(page, selector, old, timeout=20000):
    """Wait until the <img> ``selector`` shows a new picture (its blob URL changes)."""
    page.wait_for_function(
        "([sel, old]) => { const i = document.querySelector(sel);"
        " return i && i.src && i.src !== old && i.complete; }",
        arg=[selector, old], timeout=timeout)


def _drag_region(page, start, size):
    """Drag a rectangle on the image from ``start`` (fractions of its width and height) over
    ``size`` of it, and wait for the region's VH and status line; the start in pixels."""
    src_vh = _src(page, VH)
    ibox = page.locator(IMAGE).bounding_box()
    x0, y0 = ibox["x"] + start[0] * ibox["width"], ibox["y"] + start[1] * ibox["height"]
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x0 + size * ibox["width"], y0 + size * ibox["height"], steps=8)
    page.mouse.up()
    _changed(page, VH, src_vh)
    page.wait_for_function("() => document.querySelector('.vdtf-status')"
                           ".innerText.includes('region (')", timeout=20000)
    return x0, y0


def test_editor_in_a_browser(served):
    from playwright.sync_api import sync_playwright

    print(f"\nbrowser test screenshots: {ARTIFACTS}")
    console, blocked = [], []

    def route(r):
        host = urlparse(r.request.url).hostname
        if host in LOCAL or r.request.url.startswith(("data:", "blob:")):
            r.continue_()
        elif r.request.resource_type == "stylesheet":
            blocked.append(r.request.url)         # Voilà's font link: the fonts are bundled
            r.fulfill(status=200, content_type="text/css", body="")
        else:
            blocked.append(r.request.url)
            r.abort()

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 900})
            page.on("console", lambda m: console.append((m.type, m.text)))
            page.on("pageerror", lambda e: console.append(("pageerror", str(e))))
            page.route("**/*", route)
            page.goto(served, timeout=60000)
            # all cells ran: the last one shows editor.image, and the editor is live
            page.wait_for_selector(".jp-RenderedImage img", timeout=60000)
            page.wait_for_selector(IMAGE + "[src]", timeout=20000)
            page.wait_for_selector(VH + "[src]", timeout=20000)
            page.wait_for_timeout(500)
            image, vh = page.locator(".vdtf-image"), page.locator(VH)
            page.screenshot(path=ARTIFACTS / "0-loaded.png", full_page=True)
            img0, vh0 = image.screenshot(), vh.screenshot()
            src_img, src_vh = _src(page, IMAGE), _src(page, VH)

            # 1. drag the opacity slider of bell 0 to the right
            handle = page.locator(".vdtf-row-0 .vdtf-amplitude .noUi-handle").first
            box = handle.bounding_box()
            assert box is not None, "the opacity slider of bell 0 is not on the page"
            x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            page.mouse.move(x, y)
            page.mouse.down()
            page.mouse.move(x + 60, y, steps=6)
            page.mouse.up()
            _changed(page, IMAGE, src_img)
            _changed(page, VH, src_vh)
            page.wait_for_timeout(300)
            page.screenshot(path=ARTIFACTS / "1-slider.png", full_page=True)
            img1, vh1 = image.screenshot(), vh.screenshot()
            assert img1 != img0, "moving the opacity slider did not change the image"
            assert vh1 != vh0, "moving the opacity slider did not change the VH plot"

            # 2. drag a rectangle on the image: the region's VH appears in the plot
            x0, y0 = _drag_region(page, (0.25, 0.2), 0.5)
            page.wait_for_timeout(300)
            page.screenshot(path=ARTIFACTS / "2-region.png", full_page=True)
            img2, vh2 = image.screenshot(), vh.screenshot()
            assert page.locator(".vdtf-region").is_visible(), "no region frame on the image"
            assert img2 != img1, "the region frame is not drawn over the image"
            assert vh2 != vh1, "dragging a region did not change the VH plot"
            status = page.locator(".vdtf-status").inner_text()
            assert "of the visibility" in status, status

            # 3. a click without a drag clears the region
            src_vh = _src(page, VH)
            page.mouse.click(x0 + 5, y0 + 5)
            _changed(page, VH, src_vh)
            page.wait_for_function("() => !document.querySelector('.vdtf-status')"
                                   ".innerText.includes('region (')", timeout=20000)
            assert not page.locator(".vdtf-region").is_visible()
            page.screenshot(path=ARTIFACTS / "3-cleared.png", full_page=True)

            # 4. "Optimize": the progress bar fills, the image and the status follow
            src_img = _src(page, IMAGE)
            page.locator(".vdtf-optimize").click()
            _changed(page, IMAGE, src_img, timeout=40000)
            page.wait_for_function("() => document.querySelector('.vdtf-status')"
                                   ".innerText.includes('optimized (cg')", timeout=40000)
            bar = page.locator(".vdtf-progress .progress-bar")
            assert "success" in (bar.get_attribute("class") or ""), bar.get_attribute("class")
            page.screenshot(path=ARTIFACTS / "4-optimized.png", full_page=True)

            # 5. "Optimize for region": off without a region, on after a drag, and it runs
            #    the optimizer on the region's rays
            button = page.locator(".vdtf-optimize-region button, button.vdtf-optimize-region")
            assert button.first.is_disabled(), "'Optimize for region' is on without a region"
            page.locator(IMAGE).scroll_into_view_if_needed()   # clicking "Optimize" scrolled
            _drag_region(page, (0.3, 0.25), 0.3)
            page.wait_for_function("() => { const b = document.querySelector("
                                   "'.vdtf-optimize-region'); return b && !b.disabled; }",
                                   timeout=20000)
            before = page.locator(".vdtf-status").inner_text()
            button.first.click()
            page.wait_for_function("(old) => { const t = document.querySelector("
                                   "'.vdtf-status').innerText; return t !== old && "
                                   "t.includes('optimized (cg'); }", arg=before,
                                   timeout=40000)
            page.screenshot(path=ARTIFACTS / "5-region-optimized.png", full_page=True)
            # the server's log of the session, read before the browser goes: closing it while
            # the kernel still writes to its websocket makes Tornado log a WebSocketClosedError
            # of its own, which says nothing about the editor
            log = (ARTIFACTS / "voila.log").read_text()
        finally:
            browser.close()

    errors = [m for m in console if m[0] in ("error", "pageerror")]
    assert not errors, f"browser console errors: {errors}"
    assert not [u for u in blocked if "fontawesome" not in u], \
        f"the page asked for other hosts: {blocked}"
    assert "Traceback" not in log, log[-3000:]
    for name in ("0-loaded", "1-slider", "2-region", "3-cleared", "4-optimized",
                 "5-region-optimized"):
        assert (ARTIFACTS / f"{name}.png").stat().st_size > 1000
