"""The reference beyond memory (vdtf.reference.voxels): a volume over the budget is read brick
by brick, and every result is bit-identical to the array's (a voxel has the same value in
whatever brick it is read from, and the sweeps do not change)."""

import numpy as np
import pytest

import vdtf
from vdtf import Camera, GaussianMixture, Volume
from vdtf.reference import ReferenceRenderer
from vdtf.reference.voxels import BrickedVoxels, memory_budget, voxel_reader
from vdtf.transfer2d import GaussianMixture2D

TF = GaussianMixture([0.3, 0.6, 0.8], [0.05, 0.08, 0.1], [0.5, 0.8, 0.9])
IMP = np.linspace(0.0, 1.0, 32)
CAM = Camera.orbit(30, 20, size=(20, 16))


def _volume():
    rng = np.random.default_rng(0)
    z, y, x = np.mgrid[0:22, 0:18, 0:26]
    d = (np.sin(x / 5.0) + np.cos(y / 7.0) + np.sin(z / 4.0)) * 0.3 + 0.5
    d = (d + rng.normal(0, 0.02, d.shape)).astype(np.float32)
    d[5, 5, 5], d[12, 12, 12], d[20, 3, 20] = np.nan, np.inf, -np.inf
    return Volume(d, spacing=(1.0, 1.2, 0.9), value_range=(0.0, 1.0))


@pytest.fixture(scope="module")
def pair():
    return ReferenceRenderer(), ReferenceRenderer(memory_budget=20_000)


@pytest.mark.parametrize("integration", ["sampled", "preintegrated", "quadratic"])
def test_bricks_are_bit_identical(pair, integration):
    whole, bricked = pair
    vol = _volume()
    kw = dict(bins=32, slices=32, integration=integration)
    vh = bricked.visibility_histogram(vol, TF, CAM, **kw)
    assert vh.info["bricks"] == 3 * 3 * 4  # 8-voxel bricks of 26 x 18 x 22 voxels
    np.testing.assert_array_equal(vh.values, whole.visibility_histogram(vol, TF, CAM, **kw).values)
    np.testing.assert_array_equal(bricked.visibility_gradient(vol, TF, CAM, IMP, **kw).grad_opacity,
                                  whole.visibility_gradient(vol, TF, CAM, IMP, **kw).grad_opacity)
    np.testing.assert_array_equal(bricked.render(vol, TF, CAM, shading=True, **kw),
                                  whole.render(vol, TF, CAM, shading=True, **kw))


def test_bricks_2d_and_nearest(pair):
    whole, bricked = pair
    vol = _volume()
    tf2 = GaussianMixture2D([[0.4, 0.3], [0.7, 0.6]], [[0.1, 0.2], [0.1, 0.3]], [0.6, 0.9])
    for interpolation in ("linear", "nearest"):
        kw = dict(bins=(16, 8), slices=24, interpolation=interpolation)
        np.testing.assert_array_equal(bricked.visibility_histogram(vol, tf2, CAM, **kw).values,
                                      whole.visibility_histogram(vol, tf2, CAM, **kw).values)
        imp = np.random.default_rng(2).random((16, 8))
        np.testing.assert_array_equal(
            bricked.visibility_gradient(vol, tf2, CAM, imp, **kw).grad_opacity,
            whole.visibility_gradient(vol, tf2, CAM, imp, **kw).grad_opacity)


def test_bricked_voxels_read_each_brick_within_the_budget():
    vol = _volume()
    src = BrickedVoxels(vol, budget=8 * 8 * 8 * 4 * 3, edge=8)   # three value bricks at most
    flat = np.arange(vol.data.size)
    np.testing.assert_array_equal(src.take(flat), vol.data.reshape(-1))
    assert src.reads == src.bricks == 36 and src._held <= src.budget
    # the shading gradient and the normalized gradient magnitude, brick by brick
    from vdtf.shading import gradient_field

    np.testing.assert_array_equal(src.take(flat, "gradient"),
                                  gradient_field(vol).reshape(-1, 3))
    np.testing.assert_array_equal(src.take(flat, "gradmag"),
                                  vol.normalize_gradient().reshape(-1))


def test_within_the_budget_the_array_is_read():
    # at the volume's own size the array is read directly; a byte less and it goes to bricks,
    # whose values are the array's
    from vdtf.reference.voxels import source

    vol = _volume()
    flat = np.arange(0, vol.data.size, 7)
    with memory_budget(vol.nbytes):
        assert source(vol) is None
        direct = voxel_reader(vol)(flat)
    with memory_budget(vol.nbytes - 1):
        assert isinstance(source(vol), BrickedVoxels)
        np.testing.assert_array_equal(voxel_reader(vol)(flat), direct)
    with pytest.raises(TypeError, match="memory_budget"):
        ReferenceRenderer(memory_budget="lots")
