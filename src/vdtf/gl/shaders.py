"""Loading GLSL from the package's ``shaders/`` folder (installed as ``vdtf.shaders``).

Sources are read with :mod:`importlib.resources`, so they are found from a wheel and from an
editable install alike. Variants are made by ``#define`` lines injected right after the
``#version`` line, followed by ``#line 2`` so that driver messages keep the file's line numbers;
``#include "name.glsl"`` pulls in shared code (once per program).
"""

from __future__ import annotations

import re
from functools import lru_cache
from importlib import resources

__all__ = ["ShaderError", "load_source", "preprocess", "program", "compute", "shader_names"]

_INCLUDE = re.compile(r'^[ \t]*#include[ \t]+"([^"]+)"[ \t]*$', re.M)
_VERSION = re.compile(r"^[ \t]*#version[^\n]*\n", re.M)
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class ShaderError(RuntimeError):
    """A shader could not be found, preprocessed, compiled or linked; names the file."""


def shader_names():
    """The shader files that ship with vdtf."""
    root = resources.files("vdtf.shaders")
    return sorted(p.name for p in root.iterdir() if p.name.rsplit(".", 1)[-1] in
                  ("glsl", "vert", "frag", "comp", "geom"))


@lru_cache(maxsize=None)
def load_source(name: str) -> str:
    """The text of shader file ``name`` (e.g. ``"raycast.comp"``)."""
    try:
        return resources.files("vdtf.shaders").joinpath(name).read_text(encoding="utf-8")
    except (FileNotFoundError, IsADirectoryError, OSError) as exc:
        raise ShaderError(f"shader file {name!r} not found in vdtf.shaders "
                          f"(available: {', '.join(shader_names())})") from exc


def _format_define(value):
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def preprocess(name: str, defines=None) -> str:
    """Resolve includes and inject ``defines`` after the ``#version`` line of ``name``."""
    src = load_source(name)
    m = _VERSION.search(src)
    if m is None or src[:m.start()].strip():
        raise ShaderError(f"shader {name!r} must start with a #version line")
    seen = set()

    def include(match):
        inc = match.group(1)
        if inc in seen:
            return ""
        seen.add(inc)
        body = load_source(inc)
        if _VERSION.search(body):
            raise ShaderError(f"included file {inc!r} (from {name!r}) must not have #version")
        resume = match.string[:match.start()].count("\n") + 3
        return "#line 1\n" + _INCLUDE.sub(include, body) + f"\n#line {resume}\n"

    body = _INCLUDE.sub(include, src[m.end():])
    lines = []
    for key, value in (defines or {}).items():
        if not _NAME.match(str(key)):
            raise ShaderError(f"bad #define name {key!r} for shader {name!r}")
        if value is None or value is False:
            continue
        lines.append(f"#define {key} {_format_define(value)}")
    return m.group(0) + "\n".join(lines) + ("\n" if lines else "") + "#line 2\n" + body


def _compile(factory, names, defines):
    try:
        return factory()
    except Exception as exc:  # moderngl.Error carries the driver's log
        raise ShaderError(f"compiling {', '.join(names)} with defines {dict(defines or {})} "
                          f"failed:\n{exc}") from exc


def _with_shared(defines):
    """``defines`` after the shared table of :func:`vdtf.gl.bindings.shader_defines` (texture
    units, buffer bindings, workgroup size, shading weights); a clash is an error."""
    from .bindings import shader_defines

    shared = shader_defines()
    clash = sorted(set(shared) & set(defines or {}))
    if clash:
        raise ShaderError(f"defines {clash} are set by vdtf.gl.bindings and cannot be given")
    return {**shared, **(defines or {})}


def program(ctx, vertex: str, fragment: str | None = None, *, defines=None, varyings=()):
    """Compile and link a vertex (+ optional fragment) program from shader files, with the
    shared defines of :func:`vdtf.gl.bindings.shader_defines` and then ``defines``."""
    defines = _with_shared(defines)
    vs = preprocess(vertex, defines)
    fs = preprocess(fragment, defines) if fragment else None
    names = [vertex] + ([fragment] if fragment else [])
    return _compile(lambda: ctx.program(vertex_shader=vs, fragment_shader=fs,
                                        varyings=list(varyings)), names, defines)


def compute(ctx, name: str, *, defines=None):
    """Compile a compute shader from a shader file, with the shared defines of
    :func:`vdtf.gl.bindings.shader_defines` and then ``defines``."""
    defines = _with_shared(defines)
    src = preprocess(name, defines)
    return _compile(lambda: ctx.compute_shader(src), [name], defines)
