"""Bricked passes (vdtf.gl.bricked): a volume over the memory budget runs brick by brick and
gives what it gives in one texture, to float32 rounding (the samples, their order and their
arithmetic are the same; only the float atomics of the gradient add in another order)."""

import numpy as np
import pytest

import vdtf
from vdtf import Camera, GaussianMixture, Volume
from vdtf import reference as ref
from vdtf.gl.bricked import BrickedTextures, brick_edge, brick_layout
from vdtf.transfer2d import GaussianMixture2D

pytestmark = pytest.mark.gl

TF = GaussianMixture([0.3, 0.6, 0.8], [0.05, 0.08, 0.1], [0.5, 0.8, 0.9])
IMP = np.linspace(0.0, 1.0, 32)


def _field(dtype=np.uint8, shape=(30, 26, 34), seed=0):
    rng = np.random.default_rng(seed)
    z, y, x = np.mgrid[0:shape[0], 0:shape[1], 0:shape[2]]
    d = (np.sin(x / 5.0) + np.cos(y / 7.0) + np.sin(z / 4.0)) * 40 + 128
    d = np.clip(d + rng.normal(0, 3, shape), 0, 255)
    return Volume(d.astype(dtype), spacing=(1.0, 1.2, 0.9))


def _rel(got, want):
    return np.abs(got - want).sum() / max(np.abs(want).sum(), 1e-300)


CAMERAS = {
    "perspective": Camera.orbit(30, 20, size=(36, 30)),
    "orthographic": Camera.orbit(200, -35, size=(36, 30), projection="orthographic"),
}


@pytest.fixture
def pair(gl_context):
    """A renderer with room for the whole volume and one whose budget forces bricks."""
    with vdtf.Renderer(context=gl_context) as whole, \
            vdtf.Renderer(context=gl_context, memory_budget=24_000) as bricked:
        yield whole, bricked


@pytest.mark.parametrize("view", sorted(CAMERAS))
@pytest.mark.parametrize("integration", ["sampled", "preintegrated", "quadratic"])
def test_bricks_equal_one_texture(pair, view, integration):
    whole, bricked = pair
    vol, cam = _field(), CAMERAS[view]
    kw = dict(bins=32, slices=64, integration=integration)
    vh = bricked.visibility_histogram(vol, TF, cam, **kw)
    assert vh.info["bricks"] > 8
    assert _rel(vh.values, whole.visibility_histogram(vol, TF, cam, **kw).values) <= 1e-5
    # the image: the same samples composited in the same order, bit for bit
    np.testing.assert_array_equal(bricked.render(vol, TF, cam, **kw),
                                  whole.render(vol, TF, cam, **kw))
    np.testing.assert_array_equal(bricked.transmittance(vol, TF, cam, **kw),
                                  whole.transmittance(vol, TF, cam, **kw))
    g = bricked.visibility_gradient(vol, TF, cam, IMP, **kw)
    want = whole.visibility_gradient(vol, TF, cam, IMP, **kw)
    assert g.info.get("visible", True)
    assert _rel(g.grad_opacity, want.grad_opacity) <= 1e-5
    assert abs(g.value - want.value) <= 1e-6 * abs(want.value)


@pytest.mark.parametrize("dtype", [np.uint16, np.float32, np.float64])
def test_bricks_nearest_shading_region_and_data_types(pair, dtype):
    whole, bricked = pair
    vol = _field(dtype)
    if dtype == np.float32:  # NaN is empty space, ±inf the ends of the range
        data = vol.data.copy()
        data[5, 5, 5], data[12, 12, 12], data[20, 3, 30] = np.nan, np.inf, -np.inf
        vol = Volume(data, spacing=vol.spacing, value_range=vol.value_range)
    cam = CAMERAS["perspective"]
    for interpolation in ("linear", "nearest"):
        kw = dict(bins=32, slices=48, interpolation=interpolation)
        a = bricked.render(vol, TF, cam, shading=True, **kw)
        b = whole.render(vol, TF, cam, shading=True, **kw)
        # shading: the gradient is the brick's central differences, the same to float32
        assert np.abs(a - b).max() <= 1e-6
        box = dict(kw, region=(4, 3, 30, 25), skip_threshold=1e-5)
        assert _rel(bricked.visibility_histogram(vol, TF, cam, **box).values,
                    whole.visibility_histogram(vol, TF, cam, **box).values) <= 1e-5


def test_bricks_2d_transfer_function(pair):
    whole, bricked = pair
    vol, cam = _field(), CAMERAS["perspective"]
    tf2 = GaussianMixture2D([[0.4, 0.3], [0.7, 0.6]], [[0.1, 0.2], [0.1, 0.3]], [0.6, 0.9])
    kw = dict(bins=(16, 8), slices=48)
    vh = bricked.visibility_histogram(vol, tf2, cam, **kw)
    assert vh.info["bricks"] > 8
    assert _rel(vh.values, whole.visibility_histogram(vol, tf2, cam, **kw).values) <= 1e-5
    np.testing.assert_array_equal(bricked.render(vol, tf2, cam, **kw),
                                  whole.render(vol, tf2, cam, **kw))
    imp = np.random.default_rng(1).random((16, 8))
    assert _rel(bricked.visibility_gradient(vol, tf2, cam, imp, **kw).grad_opacity,
                whole.visibility_gradient(vol, tf2, cam, imp, **kw).grad_opacity) <= 1e-5


def test_bricks_with_the_camera_inside_the_volume(pair):
    whole, bricked = pair
    vol = _field()
    cam = Camera(eye=vol.center, target=vol.center + np.array([1.0, 0.3, 0.2]),
                 up=(0, 0, 1), size=(36, 30), projection="perspective", fov=70)
    for integration in ("sampled", "quadratic"):
        kw = dict(bins=32, slices=64, integration=integration)
        assert _rel(bricked.visibility_histogram(vol, TF, cam, **kw).values,
                    whole.visibility_histogram(vol, TF, cam, **kw).values) <= 1e-5
        assert _rel(bricked.visibility_gradient(vol, TF, cam, IMP, **kw).grad_opacity,
                    whole.visibility_gradient(vol, TF, cam, IMP, **kw).grad_opacity) <= 1e-5


def test_bricks_match_the_reference(pair):
    _, bricked = pair
    vol, cam = _field(np.float32), CAMERAS["orthographic"]
    kw = dict(bins=32, slices=64)
    want = ref.visibility_histogram(vol, TF, cam, **kw)
    assert _rel(bricked.visibility_histogram(vol, TF, cam, **kw).values, want.values) <= 1e-5


def test_brick_order_is_front_to_back_for_every_ray():
    # along any ray the bricks visited come in increasing order positions (module docstring)
    dims = (37, 29, 41)
    lay = brick_layout(dims, 8)
    vol = Volume(np.zeros(dims[::-1], np.uint8), spacing=(1.0, 0.7, 1.3), origin=(2, -1, 0))
    rng = np.random.default_rng(3)
    cams = [Camera.orbit(a, e, size=(8, 8), projection=p)
            for a, e, p in [(30, 20, "perspective"), (210, -50, "orthographic"),
                            (95, 85, "perspective"), (0, 0, "orthographic")]]
    cams.append(Camera(eye=vol.center + 3.0, target=vol.center - 10.0, up=(0, 0, 1),
                       size=(8, 8), projection="perspective", fov=60))   # inside
    for cam in cams:
        cam = cam.resolve(vol)
        rank = {b.index: i for i, b in enumerate(lay.order(cam, vol))}
        for _ in range(200):
            target = vol.origin + rng.random(3) * vol.extent
            start = cam.eye if cam.projection == "perspective" else \
                target - 200.0 * np.asarray(cam.forward)
            d = target - start
            t = np.linspace(0.0, 2.0, 4000)[:, None]
            c = (start + t * d - vol.origin) / vol.spacing  # voxel coordinates
            inside = np.all((c >= 0) & (c <= np.asarray(dims) - 1), axis=1)
            key = np.clip(np.floor(c[inside]), 0, np.asarray(dims) - 2).astype(int) // 8
            ranks = [rank[tuple(k)] for k in key]
            assert ranks == sorted(ranks)


def test_brick_layout_owns_every_key_once():
    dims = (20, 17, 9)
    lay = brick_layout(dims, 8)
    for interpolation, keys in (("linear", np.array(dims) - 1), ("nearest", np.array(dims))):
        count = np.zeros(keys[::-1], int)
        for b in lay.bricks:
            lo, hi = b.owned(dims, interpolation)
            count[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]] += 1
            # the texture holds every corner of every owned cell, with the ghost voxels
            assert all(s <= max(lo_ - 1, 0) for s, lo_ in zip(b.start, lo))
            assert all(e >= min(h + 1, n) for e, h, n in zip(b.stop, hi, dims))
        assert count.min() == count.max() == 1


def test_budget_smaller_than_one_brick_is_refused(gl_context):
    vol = _field()
    with pytest.raises(ValueError, match=r"smaller than one brick.*memory_budget"):
        brick_edge(vol, 1000)
    with vdtf.Renderer(context=gl_context, memory_budget=1000) as r:
        with pytest.raises(ValueError, match="1,000 bytes.*one brick"):
            r.visibility_histogram(vol, TF, CAMERAS["perspective"], bins=16, slices=8)


def test_slice_passes_need_one_texture(pair):
    _, bricked = pair
    vol, cam = _field(), CAMERAS["perspective"]
    with pytest.raises(ValueError, match="histogram_method='scatter' needs the volume in one "
                                         "texture.*bricks"):
        bricked.visibility_histogram(vol, TF, cam, bins=16, slices=8, histogram_method="scatter")
    with pytest.raises(ValueError, match="method='slices'"):
        bricked.render(vol, TF, cam, bins=16, slices=8, method="slices")
    assert bricked.visibility_histogram(vol, TF, cam, bins=16, slices=8).method == "compute"


def test_memory_report_lists_the_resident_bricks(pair):
    _, bricked = pair
    vol = _field()
    bricked.visibility_histogram(vol, TF, CAMERAS["perspective"], bins=16, slices=8)
    rows = bricked.memory_report()
    held = [r for r in rows if r["what"].startswith("brick")]
    assert held and sum(r["bytes"] for r in held) <= 24_000
    assert isinstance(bricked.textures, BrickedTextures)


def test_a_refused_layout_falls_back(gl_context, monkeypatch):
    # the driver refuses the pair texture: the gather layout goes up instead; refusing every
    # texture of the whole volume leads to bricks, which give the same VH
    from vdtf.gl import textures as gltex

    vol, cam = _field(), CAMERAS["perspective"]
    with vdtf.Renderer(context=gl_context) as r:
        want = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
    real = gltex.VolumeTextures._texture

    def refuse_pairs(self, size, components, data, dtype, what, array=False, **kw):
        if "pair" in what:
            raise MemoryError("refused")
        return real(self, size, components, data, dtype, what, array, **kw)

    monkeypatch.setattr(gltex.VolumeTextures, "_texture", refuse_pairs)
    with vdtf.Renderer(context=gl_context, data_layout="pair") as r:
        got = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
        assert r.textures.texels == "gather" and got.info["bricks"] == 1
    assert _rel(got.values, want.values) <= 1e-6

    def refuse_large(self, size, components, data, dtype, what, array=False, **kw):
        if int(np.prod(size)) >= int(np.prod(vol.dims)):
            raise MemoryError("refused")
        return real(self, size, components, data, dtype, what, array, **kw)

    monkeypatch.setattr(gltex.VolumeTextures, "_texture", refuse_large)
    with vdtf.Renderer(context=gl_context) as r:
        got = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
        assert got.info["bricks"] > 1
    assert _rel(got.values, want.values) <= 1e-5
