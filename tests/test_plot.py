"""vdtf.plot: the VH picture of the paper's Fig. 1, convergence plots, images and PNG files."""

import io

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.image import imread  # noqa: E402

import vdtf  # noqa: E402
from vdtf import plot  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    """Two slabs (values 0.25 and 0.75 of [0, 1]) seen face on: a small, exact VH."""
    data = np.zeros((8, 8, 8), np.float32)
    data[:, :, :4] = 0.25
    data[:, :, 4:] = 0.75
    vol = vdtf.Volume(data, value_range=(0.0, 1.0), name="slabs")
    tf = vdtf.GaussianMixture([0.25, 0.75], [0.05, 0.05], [0.3, 0.8])
    cam = vdtf.Camera.orbit(0, 0, projection="orthographic", size=(16, 16))
    vh = vdtf.reference.visibility_histogram(vol, tf, cam, bins=32, slices=16)
    img = vdtf.reference.render(vol, tf, cam, bins=32, slices=16)
    return vol, tf, cam, vh, img


@pytest.fixture
def ax():
    return Figure().add_subplot()


# ------------------------------------------------------------------------ images and PNG
def test_composite_is_premultiplied_over():
    # premultiplied (0.2, 0.1, 0, alpha 0.25) over white: rgb + (1 - a)·1
    img = np.array([[[0.2, 0.1, 0.0, 0.25]]])
    np.testing.assert_allclose(plot.composite(img, "white"), [[[0.95, 0.85, 0.75]]])
    np.testing.assert_allclose(plot.composite(img, (0, 0, 1)), [[[0.2, 0.1, 0.75]]])


def test_composite_rejects_bad_input():
    with pytest.raises(ValueError, match="image must be an"):
        plot.composite(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="background"):
        plot.composite(np.zeros((2, 2, 4)), background=(2, 0, 0))
    with pytest.raises(ValueError, match="background"):
        plot.composite(np.zeros((2, 2, 4)), background="no-such-colour")


def test_save_png_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (5, 7, 1))
    img = np.concatenate([rng.uniform(0, 1, (5, 7, 3)) * a, a], axis=2)  # premultiplied
    path = plot.save_png(img, tmp_path / "x.png", background=(0.5, 0.5, 0.5))
    back = imread(path)
    expected = np.round(np.clip(img[..., :3] + (1 - a) * 0.5, 0, 1) * 255) / 255
    assert back.shape[:2] == (5, 7)
    np.testing.assert_allclose(back[..., :3], expected, atol=1e-6)


def test_save_png_without_background_keeps_alpha(tmp_path):
    img = np.array([[[0.25, 0.0, 0.0, 0.5], [0.0, 0.0, 0.0, 0.0]]])
    back = imread(plot.save_png(img, tmp_path / "a.png", background=None))
    # un-premultiplied: colour 0.25/0.5 = 0.5, alpha 0.5 (8-bit rounding)
    np.testing.assert_allclose(back[0, 0], [128 / 255, 0, 0, 128 / 255], atol=1e-6)
    assert back[0, 1, 3] == 0


def test_image_wrapper_shows_itself(scene):
    *_, img = scene
    im = plot.Image(img, background="white")
    png = im._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    decoded = imread(io.BytesIO(png))
    np.testing.assert_allclose(decoded[..., :3], np.round(plot.composite(img, "white") * 255) / 255,
                               atol=1e-6)
    assert np.shares_memory(im, img)                   # a view, not a copy
    assert im.coverage() == pytest.approx(float(np.mean(img[..., 3] > 1 / 255)))
    # numpy results that are no longer images are plain arrays / scalars
    assert type(im.sum()) is not plot.Image
    assert type(im[..., 3] > 0) is np.ndarray
    assert im[..., 3]._repr_png_() is None
    assert isinstance(im * 0.5, plot.Image) and (im * 0.5).background == im.background


def test_image_rejects_non_images():
    with pytest.raises(ValueError, match="data must be"):
        plot.Image(np.zeros((3, 3)))


# ------------------------------------------------------------------------ VH plot (Fig. 1)
def test_plot_histogram_draws_vh_tf_and_data(scene, ax):
    vol, tf, _, vh, _ = scene
    out = plot.plot_histogram(vh, ax=ax, tf=tf)
    assert out is ax
    # the filled VH curve holds the normalized VH, bin by bin, over edges in data units
    stairs = [p for p in ax.patches if p.get_label() == "visibility"]
    assert len(stairs) == 1
    values, edges, _ = stairs[0].get_data()
    np.testing.assert_allclose(values, vh.normalized())
    np.testing.assert_allclose(edges, vh.edges)
    # the TF line on the [0, 1] twin axis is the opacity at its sample points
    oax = ax.opacity_axis
    (line,) = [ln for ln in oax.get_lines() if ln.get_label() == "opacity"]
    np.testing.assert_allclose(line.get_ydata(), tf.opacity(512))
    np.testing.assert_allclose(line.get_xdata(), (np.arange(512) + 0.5) / 512)  # range [0, 1]
    assert [float(v) for v in oax.get_ylim()] == [0.0, 1.02]
    # the data histogram is present (vh knows its volume) and log-scaled under the VH's top
    data = [p for p in ax.patches if p.get_label() == "data histogram (log)"]
    assert len(data) == 1
    dvals, _, _ = data[0].get_data()
    counts = vol.data_histogram(vh.bins)
    expected = np.log1p(counts) / np.log1p(counts.max()) * vh.normalized().max() * 1.08
    np.testing.assert_allclose(dvals, expected)
    assert ax.get_xlabel() == "value (slabs)"


def test_plot_histogram_defaults_to_vh_tf_and_draws_target(scene, ax):
    _, tf, _, vh, _ = scene
    target = vdtf.GaussianMixture([0.5], [0.2], [0.5])
    plot.plot_histogram(vh, ax=ax, data_histogram=False, target=target, normalized=False)
    labels = [ln.get_label() for ln in ax.opacity_axis.get_lines()]
    assert labels == ["user opacity O", "opacity"]      # vh.tf is used for the line
    assert not [p for p in ax.patches if "data" in p.get_label()]
    values, _, _ = [p for p in ax.patches if p.get_label() == "visibility"][0].get_data()
    np.testing.assert_allclose(values, vh.values)      # raw pixel units


def test_plot_histogram_value_axis_in_data_units(ax):
    vol = vdtf.Volume(np.linspace(100, 300, 64).reshape(4, 4, 4).astype(np.float32))
    vh = vdtf.VisibilityHistogram(np.arange(8.0), vol.value_range)
    plot.plot_histogram(vh, ax=ax, data_histogram=vol.data_histogram(16))
    assert [float(v) for v in ax.get_xlim()] == [100.0, 300.0]


def test_plot_histogram_bad_input(scene, ax):
    *_, vh, _ = scene
    with pytest.raises(TypeError, match="vh must be a vdtf.VisibilityHistogram"):
        plot.plot_histogram(np.ones(4), ax=ax)
    with pytest.raises(ValueError, match="data_histogram"):
        plot.plot_histogram(vh, ax=ax, data_histogram=[[1, 2]])
    with pytest.raises(ValueError, match="tf_samples"):
        plot.plot_histogram(vh, ax=ax, tf_samples=1)


def test_vh_plot_method_delegates(scene, ax):
    *_, vh, _ = scene
    assert vh.plot(ax=ax, data_histogram=False) is ax
    assert hasattr(ax, "opacity_axis")


def test_pyplot_figure_when_no_axes(scene):
    import matplotlib.pyplot as plt

    *_, vh, _ = scene
    ax = plot.plot_histogram(vh)
    try:
        assert ax.figure in [plt.figure(n) for n in plt.get_fignums()]
    finally:
        plt.close("all")


# ------------------------------------------------------------------------ convergence (Fig. 6)
HISTORY = [{"energy": 3.0, "time": 0.0}, {"energy": 2.0, "time": 0.5},
           {"energy": 1.5, "time": 0.7}]


class _Result:
    def __init__(self, history, method):
        self.history = history
        self.method = method


def test_plot_convergence_energy_vs_iteration_and_time():
    axes = plot.plot_convergence(_Result(HISTORY, "cg"), ax=Figure().subplots(1, 2))
    (it,) = axes[0].get_lines()
    (tm,) = axes[1].get_lines()
    np.testing.assert_allclose(it.get_xdata(), [0, 1, 2])
    np.testing.assert_allclose(tm.get_xdata(), [0.0, 0.5, 0.7])
    np.testing.assert_allclose(it.get_ydata(), [3.0, 2.0, 1.5])
    assert it.get_label() == "cg"


def test_plot_convergence_compares_runs_relative():
    runs = {"sd": HISTORY, "cg": [{"energy": 3.0, "time": 0.0}, {"energy": 1.0, "time": 0.2}]}
    (a,) = plot.plot_convergence(runs, ax=Figure().add_subplot(), x="iteration", relative=True)
    lines = {ln.get_label(): ln for ln in a.get_lines()}
    assert set(lines) == {"sd", "cg"}
    np.testing.assert_allclose(lines["sd"].get_ydata(), [2.0, 1.0, 0.5])   # E − best (1.0)
    assert a.get_yscale() == "log"


def test_plot_convergence_bad_input():
    with pytest.raises(TypeError, match="history"):
        plot.plot_convergence(object(), ax=Figure().subplots(1, 2))
    with pytest.raises(ValueError, match="needs 2 axes"):
        plot.plot_convergence(HISTORY, ax=Figure().add_subplot())
    with pytest.raises(ValueError, match="x must be"):
        plot.plot_convergence(HISTORY, x="energy")
    with pytest.raises(ValueError, match="'time'"):
        plot.plot_convergence([{"energy": 1.0}], ax=Figure().subplots(1, 2))


# ------------------------------------------------------------------------ layouts
def test_show_image_and_side_by_side(scene):
    *_, vh, img = scene
    ax = plot.show_image(img, ax=Figure().add_subplot(), background="white")
    np.testing.assert_allclose(ax.images[0].get_array(), plot.composite(img, "white"))
    fig = plot.plot_image_and_histogram(img, vh, fig=plot.figure(), title="slabs")
    assert len(fig.axes) == 3                       # image, VH, opacity twin
    np.testing.assert_allclose(fig.axes[0].images[0].get_array(), plot.composite(img))
    assert fig.axes[1].opacity_axis is fig.axes[2]
    assert plot.figure_png(fig)[:4] == b"\x89PNG"


def test_plot_panels_grid(scene):
    *_, vh, img = scene
    panels = [{"image": img, "vh": vh, "title": "a"}, {"image": img, "vh": vh, "title": "b",
                                                       "target": vdtf.Box(0.2, 0.4, 0.5)},
              {"image": img, "vh": vh}]
    fig = plot.plot_panels(panels, ncols=2, fig=plot.figure(), title="grid")
    assert len(fig.axes) == 9                        # 3 panels × (image, VH, opacity twin)
    assert [sf._suptitle.get_text() for sf in fig.subfigs[:2]] == ["a", "b"]
    assert fig.get_size_inches().tolist() == [16.0, 6.4]   # 2×2 panels of 8×3 in + title
    with pytest.raises(ValueError, match="at least one panel"):
        plot.plot_panels([], fig=plot.figure())
    with pytest.raises(ValueError, match=r"panels\[0\] must be a dict with 'image' and 'vh'"):
        plot.plot_panels([{"image": img}], fig=plot.figure())
    with pytest.raises(ValueError, match="unknown keys"):
        plot.plot_panels([{"image": img, "vh": vh, "colour": "red"}], fig=plot.figure())
