"""The docs stay true: the API page is generated from the docstrings, links point to files."""

import re
import subprocess
import sys
from pathlib import Path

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
