"""The image's adjoint (render_gradient): the vector-Jacobian product of ⟨G, image⟩ checked
against central differences of the float64 reference, and the GPU against the reference."""

import numpy as np
import pytest

import vdtf
from vdtf import Camera, GaussianMixture
from vdtf.reference import ReferenceRenderer
from vdtf.transfer2d import GaussianMixture2D

TF = GaussianMixture([0.3, 0.7], [0.08, 0.1], [0.6, 0.8])
TF2 = GaussianMixture2D([[0.4, 0.3], [0.7, 0.6]], [[0.1, 0.2], [0.1, 0.3]], [0.6, 0.9])
CAM = Camera.orbit(30, 20, size=(12, 10))
BG = (0.2, 0.3, 0.4)
RNG = np.random.default_rng(0)
G = RNG.normal(size=(10, 12, 4))
CMAP = RNG.random((6, 3))


@pytest.fixture(scope="module")
def vol():
    return vdtf.datasets.shells(16, smooth=1.5)


def _loss(r, vol, tf, cmap, kw, g=G):
    img = r.render(vol, tf, CAM, colormap=cmap, background=BG, min_transmittance=0.0, **kw)
    return float((g * np.asarray(img)[..., :g.shape[2]]).sum())


CASES = [(TF, dict(bins=32, slices=24), False), (TF, dict(bins=32, slices=24), True),
         (TF, dict(bins=32, slices=24, integration="quadratic"), True),
         (TF2, dict(bins=(16, 8), slices=24), True)]


@pytest.mark.parametrize("tf, kw, shading", CASES)
def test_reference_vjp_is_the_central_difference(vol, tf, kw, shading):
    r = ReferenceRenderer()
    kw = dict(kw, shading=shading)
    g = r.render_gradient(vol, tf, CAM, G, colormap=CMAP, background=BG, min_transmittance=0.0,
                          **kw)
    assert np.isclose(g.value, _loss(r, vol, tf, CMAP, kw))
    fd = np.empty_like(tf.params)
    for i in range(fd.size):
        h = 1e-6 * max(1.0, abs(tf.params[i]))
        up, dn = tf.params.copy(), tf.params.copy()
        up[i] += h
        dn[i] -= h
        fd[i] = (_loss(r, vol, tf.with_params(up), CMAP, kw)
                 - _loss(r, vol, tf.with_params(dn), CMAP, kw)) / (2 * h)
    assert np.abs(g.params - fd).max() <= 1e-5 * np.abs(fd).max()
    fc = np.empty_like(CMAP)
    for i, c in np.ndindex(*CMAP.shape):
        up, dn = CMAP.copy(), CMAP.copy()
        up[i, c] += 1e-6
        dn[i, c] -= 1e-6
        fc[i, c] = (_loss(r, vol, tf, up, kw) - _loss(r, vol, tf, dn, kw)) / 2e-6
    assert np.abs(g.colormap - fc).max() <= 1e-5 * np.abs(fc).max()


def test_colour_only_cotangent_and_a_table(vol):
    r = ReferenceRenderer()
    kw = dict(bins=32, slices=24)
    g3 = r.render_gradient(vol, TF, CAM, G[..., :3], **kw)
    # an RGB cotangent is the RGBA one with G_alpha = 0
    g4 = r.render_gradient(vol, TF, CAM, np.concatenate([G[..., :3], np.zeros((10, 12, 1))], 2),
                           **kw)
    np.testing.assert_allclose(g3.opacity, g4.opacity, rtol=1e-12, atol=1e-15)
    # a table has no parameters: the gradient is the table's, A = opacity(bins)
    table = TF.opacity(32)
    gt = r.render_gradient(vol, table, CAM, G, colormap="viridis", **kw)
    assert gt.params is None and gt.colormap is None
    gf = r.render_gradient(vol, TF, CAM, G, colormap="viridis", **kw)
    np.testing.assert_allclose(gt.opacity, gf.opacity, rtol=1e-12)
    np.testing.assert_allclose(gf.params, gf.opacity @ TF.jacobian(32), rtol=1e-12)


@pytest.mark.parametrize("bad, exc, match", [
    (np.ones((10, 12, 2)), ValueError, r"\(H, W, 4\) = \(10, 12, 4\)"),
    (np.ones((12, 10, 4)), ValueError, "shape"),
    (np.full((10, 12, 4), np.nan), ValueError, "finite"),
    ("grey", TypeError, "cotangent"),
])
def test_bad_cotangents(vol, bad, exc, match):
    with pytest.raises(exc, match=match):
        ReferenceRenderer().render_gradient(vol, TF, CAM, bad, bins=16, slices=8)


@pytest.mark.gl
@pytest.mark.parametrize("tf, kw, shading", CASES)
def test_gpu_vjp_matches_the_reference(gl_context, vol, tf, kw, shading):
    kw = dict(kw, shading=shading, colormap=CMAP, background=BG)
    want = ReferenceRenderer().render_gradient(vol, tf, CAM, G, **kw)
    with vdtf.Renderer(context=gl_context) as r:
        assert r.capabilities.image_gradient
        got = r.render_gradient(vol, tf, CAM, G, **kw)
    # a budget just under what one texture needs (the data, shading's gradient, the 2D texture)
    need = vol.nbytes + vol.data.size * (12 * shading + 8 * (tf is TF2))
    with vdtf.Renderer(context=gl_context, memory_budget=int(0.9 * need)) as r:
        bricked = r.render_gradient(vol, tf, CAM, G, **kw)
    assert bricked.info["bricks"] > 1
    assert np.abs(got.image - want.image).max() <= 1e-5
    for name in ("params", "colormap", "opacity", "colors"):
        a, b = getattr(got, name), getattr(want, name)
        assert np.abs(a - b).max() <= 1e-3 * np.abs(b).max(), name
        c = getattr(bricked, name)
        assert np.abs(c - a).max() <= 1e-5 * np.abs(a).max(), name
