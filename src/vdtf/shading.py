"""The headlight shading model both backends share (``render(..., shading=True)``): the weights
the GPU shaders receive (:mod:`vdtf.gl.bindings`) and the float64 factor of the reference.

numpy only; it imports nothing of vdtf."""

from __future__ import annotations

import numpy as np

__all__ = ["AMBIENT", "DIFFUSE", "gradient_field", "shading_factor"]

#: Headlight shading: ambient and diffuse weights (``render(..., shading=True)``).
AMBIENT = 0.3
DIFFUSE = 0.7


def gradient_field(volume, dtype=np.float64):
    """Gradient of the normalized value field at the voxels, ``(nz, ny, nx, 3)`` as (x, y, z).

    Central differences in world units (one-sided at the faces, ``numpy.gradient``). Used only
    for shading; NaN voxels give NaN gradients nearby (those samples are left unshaded).
    """
    v = np.asarray(volume.normalize(volume.data), dtype=dtype)
    sx, sy, sz = (float(x) for x in volume.spacing)
    gz, gy, gx = np.gradient(v, sz, sy, sx)
    return np.stack([gx, gy, gz], axis=-1).astype(dtype, copy=False)


def shading_factor(gradient, light):
    """Headlight shading ``AMBIENT + DIFFUSE·|n·l|`` (two-sided Lambert), 1 where ``|∇v| = 0``.

    ``gradient`` and ``light`` are ``(M, 3)``; ``light`` is the unit direction to the eye.
    """
    norm = np.linalg.norm(gradient, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(np.einsum("ij,ij->i", gradient, light)) / norm
    f = AMBIENT + DIFFUSE * cos
    return np.where(np.isfinite(f) & (norm > 1e-12), f, 1.0)
