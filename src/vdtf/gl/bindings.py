"""The one table of texture units and shader-storage bindings, and the constants that Python and
GLSL share.

Python binds textures and buffers to these numbers; the shaders receive the same numbers as
``#define`` lines (:func:`shader_defines`, injected by :mod:`vdtf.gl.shaders` into every
program), so ``layout(binding = UNIT_VOLUME)`` and ``texture.use(TEXTURE_UNITS["volume"])``
cannot drift apart. The same goes for the compute workgroup edge and the shading weights.
"""

from __future__ import annotations

from types import MappingProxyType

from ..shading import AMBIENT, DIFFUSE

__all__ = ["TEXTURE_UNITS", "STORAGE_BINDINGS", "LOCAL_SIZE", "shader_defines"]

#: Texture unit of each sampler (GLSL: ``UNIT_<NAME>``).
TEXTURE_UNITS = MappingProxyType({
    "volume": 0,     # the data (sampler3D / usampler3D / isampler3D)
    "ext": 1,        # (bins x 1) extinction per opacity unit
    "colors": 2,     # (bins x 1) RGBA colour table
    "weights": 3,    # (bins x 1) adjoint weights w[b]
    "dtau": 4,       # (bins x 1) dtau/dA per opacity unit
    "prev": 5,       # the slice pass's previous (tau, tau_err) (ping-pong)
    "prev_color": 11,  # the slice pass's previous (rgb, alpha) (ping-pong, colour passes)
    "samples": 6,    # one slice's (bin, visibility) per pixel, for scatter and gather
    "gradient": 7,   # RGB32F gradient of the normalized values (shading)
    "filtered": 8,   # normalized copy of the data for the texture unit's filter
    "region": 9,     # R8UI pixel mask of a region VH
    "input": 10,     # the reduction's input level
    "bricks": 12,    # R8UI per-brick flags of empty-space skipping (1: sample it)
    "gradmag": 14,   # value and gradient magnitude, RG16UI or RG32F (2D transfer functions)
    "integral_hi": 13,  # (bins x 1) R32F: the pre-integrated transmittance's table, high parts
    "integral_lo": 15,  # (bins x 1) R32F: its low parts (see compute_pass.integral_tables)
})

#: Shader-storage buffer binding of each buffer (GLSL: ``BINDING_<NAME>``).
STORAGE_BINDINGS = MappingProxyType({
    "hist": 0,       # 96-bit fixed-point histogram words
    "image": 1,      # RGBA per pixel (colour passes)
    "trans": 1,      # (T, alpha) per pixel (the bare pass; never with "image")
    "sums": 2,       # (sum of e, last k) per pixel (forward -> adjoint)
    "grad": 3,       # per-workgroup float gradient copies
    "carry": 4,      # per-pixel state carried from brick to brick (bricked passes)
    "cotangent": 5,  # per-pixel (G_rgb, g_a) of the image's adjoint
    "gcol": 6,       # per-workgroup float copies of the colour gradient (3 a bin)
})

#: Edge of the compute workgroup: LOCAL_SIZE x LOCAL_SIZE invocations (GLSL: ``LOCAL_SIZE``).
LOCAL_SIZE = 8


def shader_defines():
    """The ``#define`` values every vdtf program is compiled with.

    Returns
    -------
    dict
        ``UNIT_<NAME>`` and ``BINDING_<NAME>`` from :data:`TEXTURE_UNITS` and
        :data:`STORAGE_BINDINGS`, ``LOCAL_SIZE``, and the headlight weights ``AMBIENT`` and
        ``DIFFUSE`` of :func:`vdtf.reference.shading_factor`.
    """
    out = {f"UNIT_{k.upper()}": v for k, v in TEXTURE_UNITS.items()}
    out.update({f"BINDING_{k.upper()}": v for k, v in STORAGE_BINDINGS.items()})
    out.update(LOCAL_SIZE=LOCAL_SIZE, AMBIENT=float(AMBIENT), DIFFUSE=float(DIFFUSE))
    return out
