"""Image terms in the energy and vdtf.fit_images: a transfer function fitted to pictures."""

import numpy as np
import pytest

import vdtf
from vdtf import Camera, GaussianMixture
from vdtf.energy import ImageTerm, Objective

VOL = vdtf.datasets.shells(16, smooth=1.5)
CAMS = [Camera.orbit(30, 20, size=(12, 10)), Camera.orbit(120, -10, size=(12, 10))]
TRUE = GaussianMixture([0.3, 0.7], [0.08, 0.1], [0.6, 0.8], colormap="viridis")
START = GaussianMixture([0.36, 0.64], [0.07, 0.12], [0.3, 0.9], colormap="viridis")
KW = dict(bins=32, slices=24)
WHITE = (1.0, 1.0, 1.0)


def pictures(tf=TRUE, cams=CAMS, **kw):
    r = vdtf.ReferenceRenderer()
    return [np.asarray(r.render(VOL, tf, c, background=WHITE, **KW, **kw)) for c in cams]


@pytest.mark.parametrize("loss", ["l2", "l1"])
def test_image_term_gradient_is_the_central_difference(loss):
    # the energy with an image term beside E_S, E_V, E_C: adjoint against central differences
    term = ImageTerm(pictures(), loss=loss, background=WHITE, smoothness=0.1,
                     colormap="viridis")
    with Objective(VOL, START, CAMS, renderer="reference", image_target=term, context=None,
                   **KW) as obj:
        e = obj()
        f = obj(gradient="fd")
    assert set(e.terms) == {"S", "V", "C", "I"} and e.terms["I"] > 0
    assert e.total == pytest.approx(sum(e.weighted_terms.values()))
    assert np.abs(e.grad - f.grad).max() <= 1e-6 * np.abs(f.grad).max()


def test_the_image_term_is_zero_at_the_pictures_transfer_function():
    # the start's renders are far from the pictures; the truth's are the pictures
    with Objective(VOL, START, CAMS, renderer="reference", weights=(0, 0, 0), context=None,
                   image_target=ImageTerm(pictures(), background=WHITE), **KW) as obj:
        assert obj().terms["I"] > 1e-3
    both = ImageTerm(pictures(), background=WHITE)
    with Objective(VOL, TRUE, CAMS, renderer="reference", image_target=both,
                   weights=(0, 0, 0), context=None, **KW) as obj:
        assert obj().terms["I"] == pytest.approx(0.0, abs=1e-20)


@pytest.mark.parametrize("images, match", [
    (np.zeros((10, 12, 2)), r"\(H, W\) = \(10, 12\)"),
    (np.zeros((9, 12, 4)), "view 0's size"),
    ([np.zeros((10, 12, 4))] * 3, "3 images for 2 views"),
    (np.full((10, 12, 4), np.nan), "finite"),
])
def test_bad_pictures_are_refused(images, match):
    with pytest.raises(ValueError, match=match):
        Objective(VOL, START, CAMS, renderer="reference", image_target=images, **KW)


def test_a_loss_that_returns_no_scalar_is_refused():
    term = ImageTerm(pictures(), loss=lambda img, pic: (np.ones(3), img - pic))
    with Objective(VOL, START, CAMS, renderer="reference", image_target=term, **KW) as obj:
        with pytest.raises(TypeError, match="scalar"):
            obj()
    with pytest.raises(ValueError, match="loss"):
        ImageTerm(pictures(), loss="l3")


def test_fit_images_reproduces_a_held_out_view():
    # the pictures of two views give a transfer function whose render of a third view is
    # close to the truth's: its RMSE falls to at most 10 % of the start's
    held = Camera.orbit(75, 35, size=(12, 10))
    r = vdtf.ReferenceRenderer()
    truth = np.asarray(r.render(VOL, TRUE, held, background=WHITE, **KW))

    def rmse(tf):
        img = np.asarray(r.render(VOL, tf, held, background=WHITE, **KW))
        return float(np.sqrt(np.mean((img - truth)[..., :3] ** 2)))

    res = vdtf.fit_images(VOL, START, CAMS, [p[..., :3] for p in pictures()], background=WHITE,
                          renderer="reference", options={"maxiter": 40}, **KW)
    assert res.success or res.status in (1, 2)
    assert rmse(res.tf) <= 0.1 * rmse(START)
    assert res.history[-1]["energy"] < res.history[0]["energy"]
    assert len(res.images) == 2 and len(res.image_loss) == 2 and res.backend


def test_fit_images_with_free_colours_learns_the_colour_table():
    # pictures in a colour map the start does not have: fixed colours cannot match them, free
    # ones can
    cmap = np.array([[1.0, 0.2, 0.1], [0.1, 0.3, 1.0]])
    pics = pictures(colormap=cmap)
    start = GaussianMixture(TRUE.means, TRUE.sigmas, TRUE.amplitudes, colormap="gray")
    fixed = vdtf.fit_images(VOL, start, CAMS, pics, background=WHITE, renderer="reference",
                            options={"maxiter": 6}, **KW)
    free = vdtf.fit_images(VOL, start, CAMS, pics, background=WHITE, renderer="reference",
                           colormap="free", options={"maxiter": 6}, rounds=2, **KW)
    assert free.colormap.shape == (32, 3)
    assert free.fun < 0.5 * fixed.fun


def test_pictures_from_files(tmp_path):
    import matplotlib.image

    pic = np.clip(pictures()[0][..., :3], 0, 1)
    path = tmp_path / "view0.png"
    matplotlib.image.imsave(path, pic)
    got = vdtf.fitting.load_picture(path)
    assert got.shape[:2] == (10, 12) and np.abs(got[..., :3] - pic).max() <= 1 / 255
    with pytest.raises(ValueError, match="cannot read the picture"):
        vdtf.fitting.load_picture(tmp_path / "missing.png")


@pytest.mark.gl
def test_fit_images_on_the_gpu(gl_context):
    with vdtf.Renderer(context=gl_context) as r:
        res = vdtf.fit_images(VOL, START, CAMS, pictures(), background=WHITE, renderer=r,
                              options={"maxiter": 20}, **KW)
    assert res.backend.startswith("gpu")
    assert res.fun < 0.05 * res.history[0]["energy"]
