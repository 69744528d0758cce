"""The docs stay true: the API page is generated from the docstrings, links point to files,
and the Python examples on every page run."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_api_page_is_current():
    # docs/api.md is written by docs/make_api.py; --check fails when it is stale
    out = subprocess.run([sys.executable, str(ROOT / "docs" / "make_api.py"), "--check"],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr


def test_relative_links_in_docs_and_readme_exist():
    missing = []
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = re.sub(r"`[^`]*`", "", md.read_text(encoding="utf-8"))  # not inside code
        for target in re.findall(r"\]\(([^)#:\s]+)\)", text):
            if not (md.parent / target).exists():
                missing.append(f"{md.name}: {target}")
    assert not missing, missing


def _python_blocks(md):
    return re.findall(r"```python\n(.*?)```", md.read_text(encoding="utf-8"), re.S)


DOCS_WITH_CODE = [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
                  if _python_blocks(p)]


@pytest.mark.gl
@pytest.mark.parametrize("md", DOCS_WITH_CODE, ids=lambda p: p.name)
def test_python_examples_in_the_docs_run(md, tmp_path, gl_context):
    # a page's blocks run in order, as a reader would paste them
    code = "import matplotlib\nmatplotlib.use('Agg')\n" + "\n".join(_python_blocks(md))
    if "load_shared" in code:
        import vdtf

        try:
            vdtf.datasets.shared_data_root()
        except FileNotFoundError as exc:
            pytest.skip(f"{md.name}'s examples read the shared data, which is absent: {exc}")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
