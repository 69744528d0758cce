"""The renderer's GL resource caches: programs, tables, buffers, render targets, vertex arrays.

Programs are compiled once per set of defines (the compute shader's shared arrays are sized by
``BINS`` at compile time), tables (one bin per texel) and targets once per size; at most
:data:`MAX_CACHED` of each are kept, the least recently used released first, so a long session
with many ``bins`` or image sizes does not pile them up. Buffers are one per role, grown as
needed.
"""

from __future__ import annotations

import numpy as np

from .shaders import compute as compile_compute
from .shaders import program as compile_program

__all__ = ["Resources", "MAX_CACHED"]

#: Programs, tables and targets kept per renderer (least recently used go).
MAX_CACHED = 24

_NEAREST = 0x2600  # GL_NEAREST


class Resources:
    """The caches of one renderer on one context.

    Parameters
    ----------
    ctx : moderngl.Context
    default_fbo : moderngl.Framebuffer
        Bound before anything is released, so that no released framebuffer stays bound.

    Attributes
    ----------
    programs, tables, buffers, targets, vaos : dict
        The caches (key -> GL object or tuple of objects).
    """

    def __init__(self, ctx, default_fbo):
        self.ctx = ctx
        self.default_fbo = default_fbo
        self.programs = {}
        self.tables = {}
        self.buffers = {}
        self.targets = {}
        self.vaos = {}
        self.poly_vbo = None

    # ------------------------------------------------------------------ caches
    def program(self, vertex, fragment=None, **defines):
        """The program of shader files ``vertex`` (a ``.comp`` file: a compute shader) and
        ``fragment`` compiled with ``defines``."""
        key = (vertex, fragment, tuple(sorted(defines.items())))
        prog = self.programs.pop(key, None)
        if prog is None:
            if vertex.endswith(".comp"):
                prog = compile_compute(self.ctx, vertex, defines=defines)
            else:
                prog = compile_program(self.ctx, vertex, fragment, defines=defines)
        self.programs[key] = prog
        self.evict(self.programs)
        return prog

    def evict(self, cache):
        """Release the least recently used entries of ``cache`` beyond :data:`MAX_CACHED`; a
        program's vertex arrays go with it."""
        if len(cache) <= MAX_CACHED:
            return
        self.default_fbo.use()  # never leave a framebuffer about to be released bound
        while len(cache) > MAX_CACHED:
            old = cache.pop(next(iter(cache)))
            for obj in old if isinstance(old, tuple) else (old,):
                if obj is None:
                    continue
                ident = id(obj)
                for vkey in [k for k in self.vaos
                             if k == ident or (isinstance(k, tuple) and k[-1] == ident)]:
                    self.vaos.pop(vkey).release()
                obj.release()

    def table(self, name, values, components=1, write=True):
        """A ``(N x 1)`` float32 texture holding ``values`` ``(N,)`` or ``(N, components)``.
        ``write=False``: the texture as it is, where it exists (a later brick of a bricked
        pass, whose first brick wrote the same values)."""
        values = np.ascontiguousarray(values, dtype=np.float32)
        n = values.shape[0]
        key = (name, n, components)
        tex = self.tables.pop(key, None)
        if tex is not None and not write:
            self.tables[key] = tex
            return tex
        if tex is None:
            tex = self.ctx.texture((n, 1), components, dtype="f4")
            tex.filter = (_NEAREST, _NEAREST)
        self.tables[key] = tex
        self.evict(self.tables)
        tex.write(values.tobytes())
        return tex

    def mask(self, mask, write=True):
        """A ``(W x H)`` R8UI texture of a boolean ``(H, W)`` mask given in GL row order
        (``write`` as :meth:`table`)."""
        h, w = mask.shape
        key = ("mask", w, h)
        tex = self.tables.pop(key, None)
        if tex is not None and not write:
            self.tables[key] = tex
            return tex
        if tex is None:
            tex = self.ctx.texture((w, h), 1, dtype="u1")
            tex.filter = (_NEAREST, _NEAREST)
        self.tables[key] = tex
        self.evict(self.tables)
        tex.write(np.ascontiguousarray(mask, dtype=np.uint8).tobytes(), alignment=1)
        return tex

    def buffer(self, name, nbytes):
        """The storage buffer of role ``name``, at least ``nbytes`` long."""
        buf = self.buffers.get(name)
        if buf is None or buf.size < nbytes:
            if buf is not None:
                buf.release()
            buf = self.ctx.buffer(reserve=max(int(nbytes), 16))
            self.buffers[name] = buf
        return buf

    def target(self, key, size, components, dtype="f4"):
        """A float texture of ``size`` with its framebuffer, ``(texture, framebuffer)``."""
        tgt = self.targets.pop(key, None)
        if tgt is None or tgt[0].size != size:
            if tgt is not None:
                for o in tgt:
                    o.release()
            tex = self.ctx.texture(size, components, dtype=dtype)
            tex.filter = (_NEAREST, _NEAREST)
            fbo = self.ctx.framebuffer(color_attachments=[tex])
            tgt = (tex, fbo)
        self.targets[key] = tgt
        self.evict(self.targets)
        return tgt

    def pingpong(self, size, color, samples):
        """The slice pass's two accumulators with their framebuffers.

        Returns ``(t0, t1, extra0, extra1, fb0, fb1, sfb)``: ``t0``/``t1`` hold
        ``(tau, tau_err)``; with ``color`` ``extra0``/``extra1`` hold ``(rgb, alpha)`` (one per
        side, attachment 1); with ``samples`` both are the one per-slice sample texture
        ``(bin, visibility)`` and ``sfb`` its own framebuffer (for clearing).
        """
        key = ("pingpong", size, color, samples)
        objs = self.targets.pop(key, None)
        if objs is None:
            ctx = self.ctx
            t0, t1 = (ctx.texture(size, 2, dtype="f4") for _ in range(2))
            made = [t0, t1]
            e0 = e1 = sfb = None
            if color:
                e0, e1 = (ctx.texture(size, 4, dtype="f4") for _ in range(2))
                made += [e0, e1]
            elif samples:
                e0 = e1 = ctx.texture(size, 2, dtype="f4")
                made.append(e0)
            for t in made:
                t.filter = (_NEAREST, _NEAREST)
            fb0 = ctx.framebuffer(color_attachments=[t0] + ([e0] if e0 is not None else []))
            fb1 = ctx.framebuffer(color_attachments=[t1] + ([e1] if e1 is not None else []))
            if samples and not color:
                sfb = ctx.framebuffer(color_attachments=[e0])
            objs = (t0, t1, e0, e1 if e1 is not e0 else None, fb0, fb1, sfb)
        self.targets[key] = objs
        self.evict(self.targets)
        t0, t1, e0, e1, fb0, fb1, sfb = objs
        return t0, t1, e0, (e1 if e1 is not None else e0), fb0, fb1, sfb

    def fullscreen_vao(self, prog):
        """A vertex array without attributes for ``prog`` (vertices from ``gl_VertexID``)."""
        vao = self.vaos.get(("quad", id(prog)))
        if vao is None:
            vao = self.ctx.vertex_array(prog, [])
            self.vaos[("quad", id(prog))] = vao
        return vao

    def polygon_vao(self, prog):
        """``(vbo, vao)``: a small vertex buffer of 2-D positions (``in_pos``) for ``prog``."""
        if self.poly_vbo is None:
            self.poly_vbo = self.ctx.buffer(reserve=8 * 64)
        vao = self.vaos.get(id(prog))
        if vao is None:
            vao = self.ctx.vertex_array(prog, [(self.poly_vbo, "2f", "in_pos")])
            self.vaos[id(prog)] = vao
        return self.poly_vbo, vao

    def memory_report(self):
        """One row ``{"what", "bytes"}`` per buffer, table and render target held."""
        rows = []
        for name, buf in self.buffers.items():
            rows.append({"what": f"buffer {name}", "bytes": int(buf.size)})
        for name, tex in self.tables.items():
            rows.append({"what": f"table {name}", "bytes": _nbytes(tex)})
        for key, t in self.targets.items():
            for obj in (t if isinstance(t, tuple) else (t,)):
                if obj is not None and hasattr(obj, "width") and hasattr(obj, "components"):
                    rows.append({"what": f"target {key}", "bytes": _nbytes(obj)})
        return rows

    # ------------------------------------------------------------------ lifetime
    def objects(self):
        """Every GL object held, vertex arrays before what they use."""
        objs = list(self.vaos.values())
        objs += [self.poly_vbo] if self.poly_vbo is not None else []
        objs += list(self.tables.values()) + list(self.buffers.values())
        for t in self.targets.values():
            objs += [o for o in (t if isinstance(t, tuple) else (t,)) if o is not None]
        objs += list(self.programs.values())
        return objs

    def release(self, alive=True):
        """Release everything (only when ``alive``: the context is current and working) and
        empty the caches."""
        if alive:
            seen = set()
            for obj in self.objects():
                if id(obj) in seen:
                    continue
                seen.add(id(obj))
                try:
                    obj.release()
                except Exception:  # pragma: no cover - best effort at teardown
                    pass
        self.forget()

    def forget(self):
        """Empty the caches without releasing (their context is gone)."""
        self.programs.clear()
        self.tables.clear()
        self.buffers.clear()
        self.targets.clear()
        self.vaos.clear()
        self.poly_vbo = None


def _nbytes(tex):
    """Bytes of a 2-D texture (4 bytes a component unless its dtype says less)."""
    per = {"f1": 1, "u1": 1, "i1": 1, "f2": 2, "u2": 2, "i2": 2}.get(getattr(tex, "dtype", ""), 4)
    return int(tex.width * tex.height * tex.components * per)
