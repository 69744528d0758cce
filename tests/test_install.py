"""The shaders ship inside the package: found from a normal and from an editable install."""

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from vdtf.gl.shaders import ShaderError, load_source, preprocess, program, shader_names

ROOT = Path(__file__).resolve().parents[1]

CHECK = r"""
import sys, vdtf, vdtf.gl.shaders as s
src = s.load_source("raycast.comp")
assert src.startswith("#version"), src[:40]
print(vdtf.__file__)
print(len(s.shader_names()))
"""


def _fresh_venv_install(tmp_path, editable):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    # numpy etc. come from this environment (by path), vdtf only from the new install
    site = sysconfig.get_paths()["purelib"]
    target = tmp_path / "site"
    args = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target)]
    args += ["-e", str(ROOT)] if editable else [str(ROOT)]
    env = dict(os.environ, PIP_DISABLE_PIP_VERSION_CHECK="1")
    if editable:
        # pip cannot put an editable install in --target: use the new venv itself
        subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                        "--no-deps", "-e", str(ROOT)], check=True, env=env, cwd=tmp_path)
        path = site
    else:
        subprocess.run(args, check=True, env=env, cwd=tmp_path)
        path = os.pathsep.join([str(target), site])
    out = subprocess.run([str(py), "-I", "-c", f"import sys; sys.path.append({site!r}); "
                          + CHECK] if editable else
                         [str(py), "-c", CHECK], check=True, capture_output=True, text=True,
                         cwd=tmp_path, env=dict(env, PYTHONPATH=path) if not editable else env)
    return out.stdout.split()


@pytest.mark.slow
def test_wheel_install_finds_shaders(tmp_path):
    file, count = _fresh_venv_install(tmp_path, editable=False)
    assert str(tmp_path / "site") in file  # the installed copy, not the source tree
    assert int(count) == len(shader_names())


@pytest.mark.slow
def test_editable_install_finds_shaders(tmp_path):
    file, count = _fresh_venv_install(tmp_path, editable=True)
    assert str(ROOT / "src") in file
    assert int(count) == len(shader_names())


def test_loader_injects_defines_after_version():
    src = preprocess("raycast.comp", {"BINS": 64, "HISTOGRAM": 1, "OFF": False})
    lines = src.splitlines()
    assert lines[0].startswith("#version 430")
    assert lines[1] == "#define BINS 64" and lines[2] == "#define HISTOGRAM 1"
    assert "#define OFF" not in src
    assert lines[3] == "#line 2"
    assert "Ray make_ray" in src and '#include' not in src


def test_loader_errors_name_the_file():
    with pytest.raises(ShaderError, match="no_such.frag"):
        load_source("no_such.frag")
    with pytest.raises(ShaderError, match="bad name"):
        preprocess("raycast.comp", {"bad name": 1})
    with pytest.raises(ShaderError, match="common.glsl.*#version"):
        preprocess("common.glsl")


def test_every_shader_compiles_on_this_driver(gl_context):
    from vdtf.gl.shaders import compute

    for kind in (0, 1, 2):
        base = dict(DATA_KIND=kind, INTERP_LINEAR=1, HAS_NONFINITE=int(kind == 0), SHADING=0,
                    HW_FILTER=0)
        for extra in ({"HISTOGRAM": 1, "SHARED_HIST": 1}, {"COLOR": 1}, {"BARE": 1},
                      {"WEIGHTS": 1, "HISTOGRAM": 1}, {"ADJOINT": 1, "SHARED_GRAD": 1},
                      {"ADJOINT": 1}):
            compute(gl_context, "raycast.comp", defines=dict(base, BINS=32, **extra)).release()
        compute(gl_context, "raycast.comp",
                defines=dict(base, BINS=32, COLOR=1, SHADING=1)).release()
        for extra in ({}, {"COLOR": 1}, {"SAMPLES": 1}, {"COLOR": 1, "SHADING": 1}):
            program(gl_context, "slice.vert", "slice.frag", defines=dict(base, **extra)).release()
    program(gl_context, "scatter.vert", "scatter.frag").release()
    program(gl_context, "quad.vert", "gather.frag", defines={"TILE": 16}).release()
    program(gl_context, "quad.vert", "reduce.frag", defines={"FACTOR": 16}).release()
    assert gl_context.error == "GL_NO_ERROR"


def test_compile_error_names_the_file(gl_context):
    with pytest.raises(ShaderError, match="raycast.comp"):
        from vdtf.gl.shaders import compute
        compute(gl_context, "raycast.comp", defines={"DATA_KIND": 0, "INTERP_LINEAR": 1,
                                                      "HAS_NONFINITE": 0, "HISTOGRAM": 1,
                                                      "SHADING": 0, "HW_FILTER": 0,
                                                      "SHARED_HIST": 1})  # BINS missing
