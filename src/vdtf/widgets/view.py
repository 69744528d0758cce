"""The editors' widgets: sliders, images, buttons and layout (the view of :mod:`vdtf.widgets`).

:class:`TransferFunctionEditor` and :class:`TransferFunction2DEditor` build the ipywidgets,
turn their events into calls of an :class:`~vdtf.widgets.model.EditorModel` (or
:class:`~vdtf.widgets.model.Editor2DModel`), which holds the state and computes, and draw what
it computed: the image, the VH plot (:class:`_HistogramView`) and the status line. Import them
from :mod:`vdtf.widgets`.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from .. import plot as _plot
from ..camera import Camera
from ..sampling import INTEGRATIONS
from ..transfer import GaussianMixture
from .model import _NAMES, PARAMS, Editor2DModel, EditorModel
from .region import STAGE_COLOR, RegionImage

__all__ = ["TransferFunctionEditor", "TransferFunction2DEditor", "MEAN_RANGE",
           "AMPLITUDE_RANGE", "WIDTH_LOG_RANGE", "REGION_COLOR", "STAGE_COLOR"]

#: Slider ranges: (min, max, step) of the mean and amplitude; widths are on a log slider.
MEAN_RANGE = (-0.2, 1.2, 0.002)
AMPLITUDE_RANGE = (0.0, 1.0, 0.001)
WIDTH_LOG_RANGE = (-4.0, 0.0, 0.01)        # σ from 1e-4 to 1 (normalized units)

#: The region's VH line in the plot.
REGION_COLOR = "#111111"


def _ipywidgets():
    try:
        import ipywidgets
    except ImportError as exc:  # pragma: no cover - ipywidgets is a test dependency
        raise ImportError("vdtf.widgets needs ipywidgets: pip install 'vdtf[widgets]' "
                          f"(or pip install ipywidgets) ({exc})") from exc
    return ipywidgets


def _walk(widget):
    """All widgets below and including ``widget`` (children first)."""
    out = []
    for child in getattr(widget, "children", ()) or ():
        out += _walk(child)
    out.append(widget)
    return out


def _forward(name, doc, *, settable=True):
    """A property of an editor that is the attribute ``name`` of its :attr:`model`."""
    def get(self):
        return getattr(self.model, name)

    def set_(self, value):
        setattr(self.model, name, value)

    return property(get, set_ if settable else None, doc=doc)


class _Lifetime:
    """Display and lifetime shared by the editors: ``widget`` is the top-level box, and
    :meth:`close` closes the widgets and the model (which releases a renderer it created)."""

    volume = _forward("volume", "The volume (:attr:`model`'s).")
    size = _forward("size", "The image size ``(width, height)`` in pixels.")
    colormap = _forward("colormap", "The colour map of the image (``None``: the TF's, or each "
                                    "bell in its own colour).")
    background = _forward("background", "The colour behind the image (RGB floats).")
    backend = _forward("backend", "The backend object (:class:`vdtf.Renderer` or "
                                  ":class:`vdtf.ReferenceRenderer`, the same as "
                                  ":attr:`renderer`); ``.description`` says which.",
                       settable=False)
    backend_description = _forward("backend_description", "``\"gpu: <GL renderer "
                                   "string>\"`` or ``\"reference (numpy)\"``: the backend's "
                                   "description (kept after :meth:`close`).", settable=False)
    bins = _forward("bins", "Histogram bins of every pass.")
    slices = _forward("slices", "View-aligned slices of every pass.")
    vh = _forward("vh", "The current visibility histogram.")
    image = _forward("image", "The current image (a :class:`vdtf.plot.Image`, premultiplied "
                              "RGBA).")
    shares = _forward("shares", "Each bell's current share of the visibility "
                                "(:meth:`VisibilityHistogram.component_shares`).")
    last_result = _forward("last_result", "What the last \"Optimize\" (or \"explore\") "
                                          "produced, or ``None``.")

    def _repr_mimebundle_(self, **kwargs):
        return self.widget._repr_mimebundle_(**kwargs)

    def close(self):
        """Close the widgets and release a renderer the editor created. Idempotent."""
        if self._closed:
            return
        self._closed = True
        for child in _walk(self.widget):
            child.close()
        self.model.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _HistogramView:
    """The editor's VH plot: drawn once, then only its curves are redrawn (Agg blitting).

    The visibility is scaled to its peak (``plot_histogram(normalized="peak")``) so the axes,
    ticks, legend and the data histogram do not change while dragging; they are rendered once
    into a background that each update restores before drawing the VH and the TF lines.
    """

    def __init__(self, figsize=(5.2, 3.2), dpi=80):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.figure = Figure(figsize=figsize, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self._key = None
        self._background = None
        self._counts = {}

    def _rebuild(self, vh, tf, target, key):
        fig = self.figure
        fig.clear()
        ax = fig.add_subplot()
        fig.subplots_adjust(left=0.12, right=0.88, bottom=0.16, top=0.86)
        vol = vh.volume
        counts = None
        if vol is not None:
            ck = (id(vol), vh.bins)
            if ck not in self._counts:
                self._counts = {ck: vol.data_histogram(vh.bins)}
            counts = self._counts[ck]
        _plot.plot_histogram(vh, ax=ax, tf=tf, target=target, normalized="peak",
                             data_histogram=counts if counts is not None else False)
        oax = ax.opacity_axis
        self._vis = [p for p in ax.patches if p.get_label() == "visibility"][0]
        self._edge = [p for p in ax.patches if p.get_label() == "_visibility_edge"][0]
        lines = {ln.get_label(): ln for ln in oax.get_lines()}
        self._tf_line = lines.get("opacity")
        self._target_line = lines.get("user opacity O")
        self._region_line = ax.stairs(np.zeros(vh.bins), vh.edges, color=REGION_COLOR,
                                      linewidth=1.3, zorder=4, label="_region")
        self._region_text = ax.text(0.01, 0.97, "", transform=ax.transAxes, ha="left", va="top",
                                    fontsize="x-small", color=REGION_COLOR)
        self._dynamic = [(ax, self._vis), (ax, self._edge)]
        self._dynamic += [(oax, ln) for ln in (self._target_line, self._tf_line) if ln is not None]
        self._dynamic += [(ax, self._region_line), (ax, self._region_text)]
        for _, artist in self._dynamic:
            artist.set_animated(True)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(fig.bbox)
        self._key = key

    def draw(self, vh, tf, target=None, region=None) -> bytes:
        """PNG of the VH under ``tf`` (and the dashed ``target``; ``region``: the VH of a screen
        region, a black line scaled to its own peak)."""
        key = (vh.bins, vh.value_range, id(vh.volume), target is not None)
        if key != self._key:
            self._rebuild(vh, tf, target, key)
            self._draw_region(vh, region)
        else:
            peak = float(vh.values.max())
            vis = vh.values / peak if peak > 0 else np.zeros_like(vh.values)
            self._vis.set_data(values=vis)
            self._edge.set_data(values=vis)
            n = self._tf_line.get_xdata().size
            self._tf_line.set_ydata(tf.opacity(n))
            if target is not None and self._target_line is not None:
                self._target_line.set_ydata(target.opacity(n))
            self._draw_region(vh, region)
        self.canvas.restore_region(self._background)
        for axes, artist in self._dynamic:
            axes.draw_artist(artist)
        w, h = self.canvas.get_width_height()
        rgba = np.asarray(self.canvas.buffer_rgba()).reshape(h, w, 4)
        return _plot.encode_png(rgba[..., :3], compress_level=1)

    def _draw_region(self, vh, region):
        show = region is not None
        self._region_line.set_visible(show)
        self._region_text.set_visible(show)
        if not show:
            return
        peak = float(region.values.max())
        self._region_line.set_data(values=region.values / peak if peak > 0
                                   else np.zeros_like(region.values))
        share = region.total / vh.total if vh.total > 0 else 0.0
        self._region_text.set_text(f"region (black, own peak): {share:.1%} of the visibility")


class TransferFunctionEditor(_Lifetime):
    """Edit a Gaussian-mixture opacity in Jupyter and see its image and visibility at once.

    Parameters
    ----------
    volume : Volume
    camera : Camera, optional
        The starting view; default ``Camera.orbit(30, 20)``. The orbit sliders start from its
        azimuth and elevation (an orbit camera) and replace it by an orbit camera with the same
        projection, field of view and distance when moved.
    tf : GaussianMixture, optional
        The starting transfer function; default :func:`vdtf.presets.default_tf` for the volume.
        It is also the user's target opacity ``O`` (paper eq. 5) until the sliders move.
    renderer : None, "auto", "gpu", "reference" or Renderer, optional
        ``None``/``"auto"``: the GPU renderer if OpenGL works here, else the numpy reference
        (see :func:`open_renderer`). A renderer created here is released by :meth:`close`.
    sampling : Sampling, optional
        Every field the passes take (:class:`vdtf.Sampling`); ``bins``, ``slices``,
        ``integration`` and ``tolerance`` below replace its fields (the editor's controls
        change those), and the region is the editor's own (``region=``).
    bins : int, optional
        Histogram bins (and TF table size; default 128).
    slices : int or "auto", optional
        View-aligned slices; ``"auto"`` (default): the plan that meets ``tolerance``, chosen
        when the view, the sampling or the bells change and kept while a slider moves
        (:meth:`vdtf.widgets.model.EditorModel.refine` chooses again).
    tolerance : float, optional
        Of ``"auto"``: the VH's relative L1 error (default 2e-3) and the image's mean
        absolute error (default 1e-3) when not given.
    size : (int, int), optional
        Image size ``(width, height)`` in pixels; replaces the camera's.
    colormap : str or array_like, optional
        Colour map of the image; default ``tf.colormap``, else each bell in its own categorical
        colour (:meth:`vdtf.GaussianMixture.color_table`).
    background : colour, optional
        Behind the image (default black).
    weights : sequence of 3 float, optional
        Starting ``(β1, β2, β3)`` of the optimizer's sliders.
    region : (x0, y0, x1, y1), bool array (H, W) or None, optional
        A screen region whose VH is drawn over the whole image's (see :attr:`region`).
    shading : bool, optional
        Start with the headlight shading of ``render(..., shading=True)`` on (the "shade"
        box; about 3× the render time on llvmpipe, so off by default).
    integration : {"auto", "sampled", "preintegrated", "quadratic"}, optional
        How the image, the VH and the optimizer integrate along the rays (the
        ``integration`` keyword of :meth:`vdtf.Renderer.render`; the "integration" menu).
        ``"preintegrated"`` and ``"quadratic"`` take no rings from narrow bells at few
        slices; ``"auto"`` (default) lets ``slices="auto"`` choose.

    Attributes
    ----------
    widget : ipywidgets.Widget
        The editor's root widget (displaying the editor displays it).
    model : EditorModel
        The state and what is computed from it (:mod:`vdtf.widgets.model`); the widgets
        only call it and draw its results.
    sliders : list of dict
        Per Gaussian ``{"mean", "width", "amplitude"}`` sliders (width = σ, a log slider) and
        ``"remove"`` (a button).
    explore_buttons : list of dict
        Per Gaussian ``{"mean": (minus, plus), "width": ..., "amplitude": ...}``.
    azimuth, elevation : ipywidgets.FloatSlider
        The orbit controls (degrees).
    shade : ipywidgets.Checkbox
        Headlight shading of the image (the VH does not depend on it).
    integration : ipywidgets.Dropdown
        ``"sampled"`` (point samples on the slices, the paper's), ``"preintegrated"`` or
        ``"quadratic"`` (exact between voxel planes for a value linear or quadratic there);
        every pass and the optimizer use it.
    betas : tuple of 3 ipywidgets.FloatSlider
        β1, β2, β3 of paper eq. 8.
    method, fit : ipywidgets.Dropdown
        Optimizer method (``"cg"``, the default, ``"sd"``, ``"L-BFGS-B"``) and what to fit
        (``"all"``, ``"amplitudes"``: only the peak opacities move, ``"means"``, ``"sigmas"``).
    target_sliders : list of ipywidgets.FloatSlider
        Per Gaussian the share of the visibility it should get (the optimizer's
        ``visibility_target``, normalized to sum 1); they start at the shares of the first
        view. Moving one ticks :attr:`use_targets`.
    use_targets : ipywidgets.Checkbox
        Whether "Optimize" aims at the target shares (``visibility_target=``) instead of the
        visibility of the user's opacity ``O`` (the importance of paper eq. 6).
    shares : numpy.ndarray
        Each Gaussian's current share of the visibility (:meth:`VisibilityHistogram.
        component_shares`), shown next to its target slider.
    maxiter : ipywidgets.BoundedIntText
        Most iterations of one "Optimize".
    add_button, optimize_button, reset_button : ipywidgets.Button
    optimize_region_button : ipywidgets.Button
        "Optimize for region": enabled while a region is set (after a drag); runs
        :meth:`optimize_region`.
    progress : ipywidgets.IntProgress
        Iterations of the running optimization.
    image_widget : RegionImage or ipywidgets.Image
        The picture (PNG); with ``anywidget`` installed a :class:`RegionImage`, on which a
        mouse drag sets :attr:`region`.
    vh_widget : ipywidgets.Image
        The VH plot (PNG): the whole image's VH, the TF, and the region's VH as a black line.
    status : ipywidgets.HTML
        What happened last (latency, energies, messages).
    vh : VisibilityHistogram
        The current visibility histogram.
    region_vh : VisibilityHistogram or None
        The VH of :attr:`region` (``visibility_histogram(..., region=...)``), or ``None``.
        With a region, :attr:`vh` is measured as the sum of the region's VH and the VH of the
        rest of the image: the VHs of a partition of the image add up to the whole image's
        (to rounding; paper eq. 4 sums over pixels), so a region costs no extra pass.
    image : vdtf.plot.Image
        The current image (premultiplied RGBA).
    last_latency : float
        Seconds taken by the last redraw (render + VH + plot + PNG encoding).
    timings : dict
        The parts of the last redraw: ``render``, ``histogram``, ``region`` (0 without a
        region), ``plot`` (seconds).
    last_result : OptimizeResult or ExploreResult or None
        What the last "Optimize" or "explore" produced.

    Notes
    -----
    The optimizer's target opacity ``O`` is :attr:`target`: the TF as the user last set it by
    hand. "Optimize" starts from the current TF, fits it with :func:`vdtf.optimize` (method,
    what to fit, iterations and β from the controls; the importance is ``O``, or, with
    :attr:`use_targets`, the target shares) and shows the result; the VH plot then draws ``O``
    dashed. "explore −/+" moves one parameter down/up until the energy
    (same β and ``O``) stops falling (paper §4.3). "reset" returns to ``O``.

    Examples
    --------
    >>> import vdtf
    >>> from vdtf.widgets import TransferFunctionEditor
    >>> vol = vdtf.datasets.box((12, 12, 12), value=1.0, margin=2)
    >>> ed = TransferFunctionEditor(vol, tf=vdtf.GaussianMixture([0.9], [0.1], [0.3]),
    ...                             renderer="reference", size=(24, 24), bins=32, slices=24)
    >>> before = ed.vh.total
    >>> ed.sliders[0]["amplitude"].value = 0.9
    >>> bool(ed.vh.total > before)
    True
    >>> ed.close()
    """

    def __init__(self, volume, camera=None, tf=None, renderer=None, *, bins=None, slices=None,
                 size=(256, 256), colormap=None, background=_plot.DEFAULT_BACKGROUND,
                 weights=(0.5, 0.5, 1.0), region=None, shading=False,
                 integration=None, tolerance=None, sampling=None):
        w = _ipywidgets()
        self.model = EditorModel(volume, camera, tf, renderer, bins=bins, slices=slices,
                                 size=size, colormap=colormap, background=background,
                                 weights=weights, region=region, shading=shading,
                                 integration=integration, tolerance=tolerance,
                                 sampling=sampling)
        m = self.model
        self._holding = 0     # >0 inside hold(): redraw once at the end
        self._syncing = 0     # >0 while the sliders follow the TF: ignore their events
        self.last_latency = float("nan")
        self.timings = {}
        self._closed = False

        # --- view, figure -----------------------------------------------------------------
        az = m.camera.azimuth if m.camera.azimuth is not None else 30.0
        el = m.camera.elevation if m.camera.elevation is not None else 20.0
        self.azimuth = w.FloatSlider(value=az, min=-180.0, max=180.0, step=1.0,
                                     description="azimuth", continuous_update=True)
        self.elevation = w.FloatSlider(value=el, min=-89.0, max=89.0, step=1.0,
                                       description="elevation", continuous_update=True)
        for s in (self.azimuth, self.elevation):
            s.observe(self._on_view, names="value")
        self.shade = w.Checkbox(value=m.shading, description="shade",
                                indent=False, tooltip="headlight shading (slower; the VH does "
                                                      "not change)")
        self.shade.add_class("vdtf-shade")
        self.shade.observe(self._on_shade, names="value")
        self.integration = w.Dropdown(options=["auto"] + list(INTEGRATIONS), value=m.integration,
                                      description="integration")
        self.integration.add_class("vdtf-integration")
        self.integration.observe(self._on_integration, names="value")
        W, H = self.size
        stage = "#%02x%02x%02x" % tuple(int(round(255 * c)) for c in
                                        np.clip(self.background, 0.0, 1.0))
        if RegionImage is not None:
            self.image_widget = RegionImage(width=W, height=H, image_width=W, image_height=H,
                                            background=stage)
            self.image_widget.observe(self._on_drag, names="region")
        else:  # pragma: no cover - anywidget is installed with vdtf[widgets]
            self.image_widget = w.Image(format="png", width=W, height=H)
        self._vh_plot = _HistogramView()
        vw, vh_ = self._vh_plot.canvas.get_width_height()
        self.vh_widget = w.Image(format="png", width=vw, height=vh_,
                                 layout=w.Layout(width=f"{vw}px", height=f"{vh_}px"))
        self.status = w.HTML(value="", layout=w.Layout(max_width=f"{vw}px"))
        self.image_widget.add_class("vdtf-image")
        self.vh_widget.add_class("vdtf-vh")
        self.status.add_class("vdtf-status")

        # --- Gaussians ----------------------------------------------------------------------
        self.sliders = []
        self.explore_buttons = []
        self._rows = w.VBox()
        self.add_button = w.Button(description="add Gaussian", icon="plus",
                                   tooltip="add a bell at the middle of the value range")
        self.add_button.on_click(lambda _b: self.add_component())
        self.reset_button = w.Button(description="reset", icon="undo",
                                     tooltip="back to the target opacity O (your last manual "
                                             "setting)")
        self.reset_button.on_click(lambda _b: self.reset())

        # --- optimizer ----------------------------------------------------------------------
        names = ("β1 (user)", "β2 (visib.)", "β3 (bounds)")
        self.betas = tuple(w.FloatSlider(value=b, min=0.0, max=max(1.0, b), step=0.01,
                                         description=n, continuous_update=False)
                           for b, n in zip(m.weights, names))
        for s in self.betas:
            s.observe(self._on_beta, names="value")
        self._on_beta(None)                # the weights are what the sliders show
        self.method = w.Dropdown(options=["cg", "sd", "L-BFGS-B"], value="cg",
                                 description="method")
        self.fit = w.Dropdown(options=[("all parameters", "all"),
                                       ("opacities only", "amplitudes"),
                                       ("means only", "means"), ("widths only", "sigmas")],
                              value="all", description="fit")
        self.use_targets = w.Checkbox(value=False, description="aim at the target shares",
                                      indent=False)
        self.use_targets.add_class("vdtf-use-targets")
        self.target_sliders = []
        self._share_labels = []
        self._target_rows = w.VBox()
        self.maxiter = w.BoundedIntText(value=20, min=1, max=500, description="iterations")
        self.optimize_button = w.Button(description="Optimize", button_style="primary",
                                        icon="magic", tooltip="fit the TF so that the important "
                                                              "values become visible (paper §4)")
        self.optimize_button.on_click(lambda _b: self._from_button(self.optimize))
        self.optimize_region_button = w.Button(
            description="Optimize for region", icon="crop", disabled=True,
            tooltip="fit the TF for the dragged region: its visibility and shares only")
        self.optimize_region_button.on_click(lambda _b: self._from_button(self.optimize_region))
        self.optimize_region_button.add_class("vdtf-optimize-region")
        self.progress = w.IntProgress(value=0, min=0, max=20, description="progress")
        self.progress.add_class("vdtf-progress")
        self.optimize_button.add_class("vdtf-optimize")

        self._rebuild_rows()
        view_box = w.VBox([self.image_widget, self.azimuth, self.elevation,
                           w.HBox([self.shade, self.integration])])
        vh_box = w.VBox([self.vh_widget, self.status])
        targets_box = w.VBox([w.HTML("<b>Visibility targets</b>: the share of the image each "
                                     "bell should get (now: its share in the current image)"),
                              self._target_rows, self.use_targets])
        opt_box = w.VBox([w.HTML("<b>Optimize</b> (E = β1·E_S + β2·E_V + β3·E_C, paper eq. 8)"),
                          w.HBox(list(self.betas[:2])), w.HBox([self.betas[2], self.method]),
                          w.HBox([self.fit, self.maxiter]),
                          w.HBox([self.optimize_button, self.optimize_region_button]),
                          self.progress])
        tf_box = w.VBox([w.HTML("<b>Gaussians</b> (mean, width σ, peak opacity; −/+ explore "
                                "one parameter, paper §4.3)"), self._rows,
                         w.HBox([self.add_button, self.reset_button])])
        self.widget = w.VBox([w.HBox([view_box, vh_box]), tf_box, targets_box, opt_box])
        self._show_region()
        self.update()

    # ------------------------------------------------------------------ properties
    region_vh = _forward("region_vh", "The VH of :attr:`region`, or ``None`` without one.")

    @property
    def tf(self) -> GaussianMixture:
        """The current transfer function (settable: the sliders follow, ``O`` too)."""
        return self.model.tf

    @tf.setter
    def tf(self, tf):
        if not isinstance(tf, GaussianMixture):
            raise TypeError(f"tf must be a vdtf.GaussianMixture, got {type(tf).__name__}")
        self._set_tf(tf, target=True)

    @property
    def target(self) -> GaussianMixture:
        """The user's opacity ``O`` (paper eq. 5): the TF as last set by hand."""
        return self.model.target

    @target.setter
    def target(self, tf):
        self.model.target = tf
        self.update()

    @property
    def region(self):
        """The screen region whose VH is drawn over the whole image's, or ``None``.

        A pixel rectangle ``(x0, y0, x1, y1)`` (columns ``x0 <= x < x1``, rows
        ``y0 <= y < y1``, row 0 at the top, inside the image, not empty), as a mouse drag on
        the image sets it, or a boolean ``(H, W)`` mask. Setting it draws the region's VH
        (:attr:`region_vh`); ``None`` removes it.
        """
        return self.model.region

    @region.setter
    def region(self, region):
        self.model.region = region
        self._show_region()
        self.update_region()

    @property
    def camera(self) -> Camera:
        """The current camera."""
        return self.model.camera

    @property
    def weights(self) -> tuple:
        """``(β1, β2, β3)`` from the sliders."""
        return self.model.weights

    @property
    def renderer(self):
        """The backend in use (:class:`vdtf.Renderer` or :class:`vdtf.ReferenceRenderer`);
        ``None`` after :meth:`close`."""
        return self.model.renderer

    # ------------------------------------------------------------------ building
    @contextlib.contextmanager
    def hold(self):
        """Change several widgets without a redraw per change (one :meth:`update` at the end)."""
        self._holding += 1
        try:
            yield self
        finally:
            self._holding -= 1
        if self._holding == 0:
            self.update()

    def _slider_values(self, i):
        tf = self.model.tf
        return float(tf.means[i]), float(tf.sigmas[i]), float(tf.amplitudes[i])

    def _rebuild_rows(self):
        w = _ipywidgets()
        old = list(self._rows.children)
        for row in self.sliders:
            for key in PARAMS:
                row[key].unobserve_all()
        self.sliders, self.explore_buttons, rows = [], [], []
        narrow = w.Layout(width="2.2em", padding="0")
        k = self.model.tf.n_components
        for i in range(k):
            mu, sigma, amp = self._slider_values(i)
            mean = w.FloatSlider(value=mu, min=MEAN_RANGE[0], max=MEAN_RANGE[1],
                                 step=MEAN_RANGE[2], description="mean", readout_format=".3f",
                                 continuous_update=True)
            width = w.FloatLogSlider(value=sigma, base=10, min=WIDTH_LOG_RANGE[0],
                                     max=WIDTH_LOG_RANGE[1], step=WIDTH_LOG_RANGE[2],
                                     description="width σ", readout_format=".4f",
                                     continuous_update=True)
            amplitude = w.FloatSlider(value=amp, min=AMPLITUDE_RANGE[0], max=AMPLITUDE_RANGE[1],
                                      step=AMPLITUDE_RANGE[2], description="opacity",
                                      readout_format=".3f", continuous_update=True)
            remove = w.Button(description="", icon="trash", tooltip=f"remove Gaussian {i}",
                              layout=w.Layout(width="3em"), disabled=k == 1)
            row = {"mean": mean, "width": width, "amplitude": amplitude, "remove": remove}
            for key in PARAMS:
                row[key].add_class(f"vdtf-{key}")
            buttons = {}
            cells = [w.HTML(self._swatch(i), layout=w.Layout(width="2.6em"))]
            for key in PARAMS:
                row[key].observe(self._on_slider(i, key), names="value")
                minus = w.Button(description="−", tooltip=f"explore {_NAMES[key]}[{i}] downwards",
                                 layout=narrow)
                plus = w.Button(description="+", tooltip=f"explore {_NAMES[key]}[{i}] upwards",
                                layout=narrow)
                minus.on_click(self._on_explore(i, key, -1))
                plus.on_click(self._on_explore(i, key, +1))
                buttons[key] = (minus, plus)
                cells += [row[key], minus, plus]
            remove.on_click(self._on_remove(i))
            cells.append(remove)
            self.sliders.append(row)
            self.explore_buttons.append(buttons)
            rows.append(w.HBox(cells))
            rows[-1].add_class(f"vdtf-row-{i}")
        self._rows.children = rows
        for box in old:
            for child in _walk(box):
                child.close()
        self._rebuild_targets()

    def _rebuild_targets(self):
        """One target slider (and the current share) per Gaussian; they start at the shares
        (equal shares until the first redraw, which sets them)."""
        w = _ipywidgets()
        old = list(self._target_rows.children)
        for s in self.target_sliders:
            s.unobserve_all()
        k = self.model.tf.n_components
        shares = self.model.shares
        start = shares if shares.sum() > 0 else np.full(k, 1.0 / k)
        self.target_sliders, self._share_labels, rows = [], [], []
        for i in range(k):
            slider = w.FloatSlider(value=round(float(start[i]), 2), min=0.0, max=1.0, step=0.01,
                                   description="target", readout_format=".2f",
                                   continuous_update=False)
            slider.add_class("vdtf-target")
            slider.observe(self._on_target, names="value")
            label = w.HTML(value="", layout=w.Layout(width="9em"))
            self.target_sliders.append(slider)
            self._share_labels.append(label)
            rows.append(w.HBox([w.HTML(self._swatch(i), layout=w.Layout(width="2.6em")),
                                slider, label]))
        self._target_rows.children = rows
        for box in old:
            for child in _walk(box):
                child.close()
        self._show_shares()

    def _on_target(self, change):
        if not self._syncing:
            self.use_targets.value = True

    @property
    def visibility_target(self):
        """The target shares from the sliders, normalized to sum 1 (``None`` if all are 0)."""
        t = np.array([s.value for s in self.target_sliders], dtype=np.float64)
        return t / t.sum() if t.sum() > 0 else None

    def _show_shares(self):
        shares = self.model.shares
        for i, label in enumerate(self._share_labels):
            now = shares[i] if i < len(shares) else float("nan")
            label.value = f"<small>now {now:.1%}</small>"

    def _swatch(self, i):
        """Row ``i``'s label: the bell's number on its colour in the image."""
        tf = self.model.tf
        colours = tf.component_colors() if self.colormap is None and \
            tf.colormap is None else None
        if colours is None:
            return f"<b>{i}</b>"
        r, g, b = (int(round(255 * c)) for c in colours[i])
        return (f"<span title='the colour of bell {i} in the image' style='display:inline-block;"
                f"min-width:1.6em;text-align:center;border-radius:3px;color:#fff;"
                f"background:rgb({r},{g},{b});font-weight:bold'>{i}</span>")

    def _sync_sliders(self):
        """Move the sliders to the current TF without triggering redraws."""
        if len(self.sliders) != self.model.tf.n_components:
            self._rebuild_rows()
            return
        self._syncing += 1
        try:
            for i, row in enumerate(self.sliders):
                for key, v in zip(PARAMS, self._slider_values(i)):
                    row[key].value = v
        finally:
            self._syncing -= 1

    def _set_tf(self, tf, *, target):
        self.model.set_tf(tf, target=target)
        self._sync_sliders()
        self.update()

    # ------------------------------------------------------------------ events
    def _on_slider(self, i, key):
        def handler(change):
            if self._syncing:
                return
            try:
                # a manual change is the user's new design O
                self.model.set_parameter(i, key, float(change["new"]))
            except ValueError as exc:
                self._message(f"not applied: {exc}", error=True)
                return
            self.update()
        return handler

    def _on_remove(self, i):
        return lambda _b: self.remove_component(i)

    def _on_explore(self, i, key, direction):
        return lambda _b: self._from_button(self.explore, f"{_NAMES[key]}[{i}]", direction)

    def _from_button(self, action, *args):
        """Run ``action`` for a button: a refusal is already in the status line, and a click
        has no caller to raise to."""
        try:
            return action(*args)
        except (ValueError, TypeError, RuntimeError):
            return None

    def _on_shade(self, change):
        self.model.shading = bool(change["new"])
        self.update()

    def _on_integration(self, change):
        self.model.integration = change["new"]
        self.update()

    def _on_beta(self, change):
        self.model.weights = tuple(float(s.value) for s in self.betas)

    def _on_drag(self, change):
        if self._syncing:
            return
        r = change["new"]
        try:
            self.model.region = tuple(r) if r else None
        except (TypeError, ValueError) as exc:
            self._message(f"region not applied: {exc}", error=True)
            return
        finally:
            self._sync_region_button()
        try:
            self.update_region()
        except (TypeError, ValueError, RuntimeError) as exc:
            # a browser event has no caller to raise to: say it where the user looks
            self._message(f"region VH failed: {exc}", error=True)

    def _sync_region_button(self):
        """"Optimize for region" is there once a region is."""
        self.optimize_region_button.disabled = self.model.region is None

    def _show_region(self):
        """Move the drawn frame to :attr:`region` (without the event that a drag sends)."""
        self._sync_region_button()
        if RegionImage is None or not isinstance(self.image_widget, RegionImage):
            return
        r = self.model.region
        self._syncing += 1
        try:
            self.image_widget.region = list(r) if isinstance(r, tuple) else []
        finally:
            self._syncing -= 1

    def _on_view(self, change):
        if self._syncing:
            return
        self._orbit(self.azimuth.value, self.elevation.value)

    def _orbit(self, azimuth, elevation):
        """Orbit the camera and redraw; the orbit sliders stand (what moving them runs)."""
        self.model.set_view(azimuth, elevation)
        self.update()

    # ------------------------------------------------------------------ actions
    def set_view(self, azimuth, elevation):
        """Orbit the camera to ``azimuth``/``elevation`` (degrees) and redraw.

        The orbit sliders move there too (without a redraw of their own).

        Parameters
        ----------
        azimuth, elevation : float
            Degrees, as :meth:`vdtf.Camera.orbit` takes them; the camera keeps its
            projection, field of view, distance and size.
        """
        self._syncing += 1
        try:
            self.azimuth.value, self.elevation.value = float(azimuth), float(elevation)
        finally:
            self._syncing -= 1
        self._orbit(azimuth, elevation)

    def add_component(self, mean=0.5, sigma=0.05, amplitude=0.2):
        """Append a Gaussian (a new slider row) and redraw."""
        self._set_tf(self.model.tf.add_component(mean, sigma, amplitude), target=True)

    def remove_component(self, i):
        """Remove Gaussian ``i`` (not the last one left) and redraw."""
        tf = self.model.tf
        if tf.n_components == 1:
            self._message("a mixture needs at least one Gaussian; add another one first",
                          error=True)
            return
        self._set_tf(tf.remove_component(i), target=True)

    def reset(self):
        """Go back to the target opacity ``O``."""
        self._set_tf(self.model.target, target=False)

    def optimize(self, **kwargs):
        """Run :func:`vdtf.optimize` from the current TF (paper §4.2).

        β, method (``"cg"`` by default), what to fit (``fit=``) and iterations come from the
        controls; with :attr:`use_targets` ticked the target sliders are the
        ``visibility_target`` (the shares each bell should get), else the visibility of the
        user's opacity ``O`` is the aim. ``kwargs`` go to :func:`vdtf.optimize` (e.g.
        ``bounds=``, ``importance=``, ``visibility_target=``). The progress bar follows the
        iterations (the optimizer's callback moves it). Returns the
        :class:`~vdtf.optimization.OptimizeResult` (also :attr:`last_result`).
        """
        method = self.method.value
        kwargs.setdefault("fit", self.fit.value)
        if self.use_targets.value and "importance" not in kwargs:
            target = self.visibility_target
            if target is None:
                self._message("every target share is 0: raise one, or untick the targets",
                              error=True)
                raise ValueError("visibility targets must not all be 0")
            kwargs.setdefault("visibility_target", target)
        maxiter = int(self.maxiter.value)
        self.progress.max = maxiter
        self.progress.value = 0
        self.progress.bar_style = "info"
        self.optimize_button.disabled = True
        self.optimize_region_button.disabled = True

        def callback(res):
            self.progress.value = min(int(res.nit), maxiter)
            self._message(f"iteration {res.nit}: E = {res.fun:.5g}")

        opts = dict(kwargs.pop("options", None) or {})
        opts.setdefault("maxiter", maxiter)
        try:
            res = self.model.optimize(method=method, callback=callback, options=opts, **kwargs)
        except (ValueError, TypeError, RuntimeError) as exc:
            self.progress.bar_style = "danger"
            self._message(f"optimize failed: {exc}", error=True)
            raise
        finally:
            self.optimize_button.disabled = False
            self._sync_region_button()
        self.progress.value = maxiter
        self.progress.bar_style = "success"
        e0 = res.history[0]["energy"] if res.history else float("nan")
        self._sync_sliders()
        self.update()
        aim = ""
        if kwargs.get("visibility_target") is not None and res.shares is not None:
            aim = " shares " + ", ".join(f"{v:.0%}" for v in res.shares) + ";"
        fit = kwargs["fit"] if isinstance(kwargs["fit"], str) else "mask"
        if kwargs.get("region") is not None:
            fit += ", for the region"
        self._message(f"optimized ({res.method}, fit {fit}): E {e0:.5g} → "
                      f"{res.fun:.5g} in {res.nit} iterations;{aim} {res.message}",
                      keep_latency=True)
        return res

    def optimize_region(self, **kwargs):
        """Run :meth:`optimize` for the dragged region (the button "Optimize for region"):
        the visibility, the shares and the target shares are those of :attr:`region`'s rays.

        Raises
        ------
        ValueError
            Without a region (the status line says so too).
        """
        if self.model.region is None:
            self._message("drag a region on the image first: there is none to optimize for",
                          error=True)
            raise ValueError("no region to optimize for: drag a rectangle on the image first")
        return self.optimize(region=self.model.region, **kwargs)

    def explore(self, parameter, direction=+1, **kwargs):
        """Run :func:`vdtf.explore` on one parameter (name like ``"amplitude[1]"`` or index).

        The energy is the optimizer's (β from the sliders; the target shares with
        :attr:`use_targets`).

        Returns the :class:`~vdtf.optimization.ExploreResult` (also :attr:`last_result`).
        """
        if self.use_targets.value and "importance" not in kwargs \
                and self.visibility_target is not None:
            kwargs.setdefault("visibility_target", self.visibility_target)
        try:
            res = self.model.explore(parameter, direction, **kwargs)
        except (ValueError, TypeError) as exc:
            self._message(f"explore failed: {exc}", error=True)
            raise
        self._sync_sliders()
        self.update()
        sign = "+" if direction > 0 else "−"
        self._message(f"explored {res.name} {sign}: {res.start:.4g} → {res.value:.4g}, "
                      f"E = {res.fun:.5g}. {res.message}", keep_latency=True)
        return res

    # ------------------------------------------------------------------ drawing
    def _message(self, text, *, error=False, keep_latency=False):
        import html

        colour = "#b00020" if error else "#333"
        lat = ""
        if keep_latency and np.isfinite(self.last_latency):
            lat = (f"<br><small>redraw {1000 * self.last_latency:.0f} ms · "
                   f"{self.backend_description}</small>")
        self.status.value = (f"<div style='line-height:1.3'><span style='color:{colour}'>"
                             f"{html.escape(text)}</span>{lat}</div>")

    def update(self):
        """Render the image and the VH for the current TF and view, and redraw both.

        Sets :attr:`image`, :attr:`vh`, :attr:`last_latency` and :attr:`timings`.
        """
        if self._holding or self._closed:
            return
        t0 = time.perf_counter()
        m = self.model
        first = m.shares.sum() == 0 and not self.use_targets.value
        parts = m.compute()
        if first:                      # the targets start at the first view's shares
            self._syncing += 1
            try:
                for s, v in zip(self.target_sliders, m.shares):
                    s.value = round(float(v), 2)
            finally:
                self._syncing -= 1
        self._show_shares()
        self.image_widget.value = m.image.to_png(compress_level=1)
        self._draw_vh()
        self._finish(t0, parts)

    def update_region(self):
        """Recompute and draw only the region's VH (the image and the whole VH stand).

        What a drag on the image runs; :attr:`last_latency` and :attr:`timings` then hold
        this redraw (``render`` and ``histogram`` 0).
        """
        if self._holding or self._closed:
            return
        if self.model.vh is None:
            self.update()
            return
        t0 = time.perf_counter()
        parts = self.model.compute_region()
        self._draw_vh()
        self._finish(t0, parts)

    def _finish(self, t0, parts):
        """:attr:`last_latency` and :attr:`timings` of a redraw that began at ``t0``, the
        model's ``parts`` of it and the rest, the drawing ("plot"); the status line."""
        self.last_latency = time.perf_counter() - t0
        self.timings = dict(parts, plot=max(0.0, self.last_latency - sum(parts.values())))
        self._status()

    def _draw_vh(self):
        m = self.model
        target = None if m.target == m.tf else m.target
        self.vh_widget.value = self._vh_plot.draw(m.vh, m.tf, target, m.region_vh)

    def _status(self):
        t = self.timings
        m = self.model
        vh = m.vh
        parts = f"render {1000 * t['render']:.0f}, VH {1000 * t['histogram']:.0f}"
        region = ""
        if m.region_vh is not None:
            parts += f", region VH {1000 * t['region']:.0f}"
            r = m.region
            where = f"({r[0]}, {r[1]})–({r[2]}, {r[3]})" if isinstance(r, tuple) else "mask"
            share = m.region_vh.total / vh.total if vh.total > 0 else 0.0
            region = f" · region {where}: {share:.1%} of the visibility"
        self.status.value = (f"<div style='line-height:1.3'><small>redraw "
                             f"{1000 * self.last_latency:.0f} ms ({parts}, plot "
                             f"{1000 * t['plot']:.0f}) · {_plan_text(m)} · "
                             f"{self.backend_description} · visible "
                             f"{vh.total / max(1, np.prod(self.size)):.1%} of the image{region}"
                             f"</small></div>")

    # ------------------------------------------------------------------ display
    def __repr__(self):
        return (f"TransferFunctionEditor({self.model.tf!r}, camera=azimuth "
                f"{self.azimuth.value:g}, elevation {self.elevation.value:g}, "
                f"backend={self.backend_description!r})")


def _plan_text(model):
    """The VH's plan in a few words: slices, integration and the error estimate."""
    from ..accuracy import describe_plan

    return describe_plan(getattr(model.vh, "info", None) or {})


class TransferFunction2DEditor(_Lifetime):
    """Edit a :class:`~vdtf.GaussianMixture2D` with live 2D visibility feedback (TVCG 2011).

    The rendered image and the 2D visibility histogram (under the transfer function's contours,
    :func:`vdtf.plot.plot_histogram_2d`) sit next to one row of five sliders per bell: its
    centre on the value and the gradient axes, its widths (log sliders) and its peak. Every
    change renders the image and the 2D VH again; "Optimize" runs :func:`vdtf.optimize` over
    the 2D bins, towards the visibility targets if "aim at the targets" is on.

    Parameters
    ----------
    volume : Volume
    camera : Camera, optional
    tf : GaussianMixture2D, optional
        Default: the 1D default transfer function (:func:`vdtf.presets.default_tf`) made 2D
        (:meth:`~vdtf.GaussianMixture2D.from_mixture`, wide on the gradient axis).
    renderer : None, "auto", "gpu", "reference" or a backend
    bins : (int, int)
        ``(Nv, Ng)``.
    slices : int or "auto"
    sampling : Sampling, optional
        As :class:`TransferFunctionEditor`'s.
    size : (int, int)
    colormap : optional
    background : colour
    weights : 3 floats
        The optimizer's ``(β1, β2, β3)``.

    Attributes
    ----------
    tf, vh, image, sliders, target_sliders, widget
    model : Editor2DModel
        The state and what is computed from it (:mod:`vdtf.widgets.model`).

    Examples
    --------
    >>> import vdtf
    >>> from vdtf.widgets import TransferFunction2DEditor
    >>> vol = vdtf.datasets.box((8, 8, 8), value=1.0)
    >>> tf = vdtf.GaussianMixture2D([[0.9, 0.5]], [[0.1, 0.4]], [0.5])
    >>> with TransferFunction2DEditor(vol, tf=tf, renderer="reference", bins=(16, 8),
    ...                               slices=8, size=(16, 16)) as ed:
    ...     ed.sliders[0]["amplitude"].value = 0.2
    ...     float(ed.tf.amplitudes[0]), ed.vh.values.shape
    (0.2, (16, 8))
    """

    def __init__(self, volume, camera=None, tf=None, renderer=None, *, bins=None,
                 slices=None, size=(256, 256), colormap=None,
                 background=_plot.DEFAULT_BACKGROUND, weights=(0.5, 0.5, 1.0), tolerance=None,
                 sampling=None):
        w = _ipywidgets()
        self.model = Editor2DModel(volume, camera, tf, renderer, bins=bins, slices=slices,
                                   size=size, colormap=colormap, background=background,
                                   weights=weights, tolerance=tolerance, sampling=sampling)
        self._syncing = 0
        self._closed = False
        W, H = self.size
        self.image_widget = w.Image(format="png", width=W, height=H)
        self.vh_widget = w.Image(format="png")
        self.status = w.HTML(value="")
        self.use_targets = w.Checkbox(value=False, description="aim at the target shares",
                                      indent=False)
        self.maxiter = w.BoundedIntText(value=20, min=1, max=500, description="iterations")
        self.optimize_button = w.Button(description="Optimize", button_style="primary")
        self.optimize_button.on_click(lambda _b: self.optimize())
        self.sliders, self.target_sliders = [], []
        self._rows = w.VBox()
        self._rebuild_rows()
        self.widget = w.VBox([w.HBox([self.image_widget, w.VBox([self.vh_widget,
                                                                 self.status])]),
                              w.HTML("<b>2D bells</b> (value centre, gradient centre, widths "
                                     "σ as log10, peak opacity; the last slider of a row is "
                                     "its visibility target)"), self._rows,
                              w.HBox([self.use_targets, self.maxiter, self.optimize_button])])
        self.update()

    weights = _forward("weights", "The optimizer's ``(β1, β2, β3)``.")

    @property
    def camera(self) -> Camera:
        """The current camera."""
        return self.model.camera

    @property
    def renderer(self):
        """The backend in use; ``None`` after :meth:`close`."""
        return self.model.renderer

    # ------------------------------------------------------------------ the transfer function
    @property
    def tf(self):
        """The current :class:`~vdtf.GaussianMixture2D`; setting it moves the sliders."""
        return self.model.tf

    @tf.setter
    def tf(self, tf):
        rebuild = getattr(tf, "n_components", None) != self.model.tf.n_components
        self.model.set_tf(tf, target=False)
        if rebuild:
            self._rebuild_rows()
        else:
            self._sync_sliders()
        self.update()

    def _values(self, i):
        tf = self.model.tf
        m, s, a = tf.means[i], tf.sigmas[i], tf.amplitudes[i]
        return {"mean_value": float(m[0]), "mean_gradient": float(m[1]),
                "width_value": float(np.log10(s[0])), "width_gradient": float(np.log10(s[1])),
                "amplitude": float(a)}

    def _rebuild_rows(self):
        w = _ipywidgets()
        for row in self.sliders:
            for s in row.values():
                s.close()
        for s in self.target_sliders:
            s.close()
        self.sliders, self.target_sliders, rows = [], [], []
        k = self.model.tf.n_components
        for i in range(k):
            v = self._values(i)
            row = {
                "mean_value": w.FloatSlider(value=v["mean_value"], min=-0.2, max=1.2,
                                            step=0.002, description=f"{i}: value"),
                "mean_gradient": w.FloatSlider(value=v["mean_gradient"], min=-0.2, max=1.2,
                                               step=0.002, description="gradient"),
                "width_value": w.FloatSlider(value=v["width_value"], min=-4.0, max=1.0,
                                             step=0.01, description="log σ value"),
                "width_gradient": w.FloatSlider(value=v["width_gradient"], min=-4.0, max=1.0,
                                                step=0.01, description="log σ grad."),
                "amplitude": w.FloatSlider(value=v["amplitude"], min=0.0, max=1.0, step=0.001,
                                           description="peak"),
            }
            for key, s in row.items():
                s.observe(self._on_slider(i, key), names="value")
            target = w.FloatSlider(value=round(1.0 / k, 2), min=0.0, max=1.0, step=0.01,
                                   description="target")
            self.sliders.append(row)
            self.target_sliders.append(target)
            rows.append(w.HBox(list(row.values()) + [target]))
        self._rows.children = rows

    def _sync_sliders(self):
        self._syncing += 1
        try:
            for i, row in enumerate(self.sliders):
                for key, value in self._values(i).items():
                    row[key].value = value
        finally:
            self._syncing -= 1

    def _on_slider(self, i, key):
        def handler(change):
            if self._syncing:
                return
            value = float(change["new"])
            # the widths' sliders are log10 σ
            self.model.set_parameter(i, key, 10.0 ** value if key.startswith("width")
                                     else value)
            self.update()
        return handler

    @property
    def visibility_target(self):
        """The target shares of the bells (normalized), from the target sliders."""
        t = np.array([s.value for s in self.target_sliders], dtype=np.float64)
        return t / t.sum() if t.sum() > 0 else None

    # ------------------------------------------------------------------ feedback
    def update(self):
        """Render the image and the 2D VH for the current transfer function, and redraw."""
        if self._closed:
            return
        t0 = time.perf_counter()
        m = self.model
        m.compute()
        self.image_widget.value = m.image.to_png(compress_level=1)
        fig = _plot.figure(figsize=(4.6, 3.2), dpi=80)
        _plot.plot_histogram_2d(m.vh, ax=fig.add_subplot(), tf=m.tf, data_histogram=False)
        self.vh_widget.value = _plot.figure_png(fig)
        self.last_latency = time.perf_counter() - t0
        shares = ", ".join(f"{i}: {s:.0%}" for i, s in enumerate(m.shares))
        self.status.value = (f"visible {m.vh.total:.4g} px; shares {shares}; "
                             f"{self.last_latency * 1e3:.0f} ms ({self.backend_description})")

    def optimize(self, **kwargs):
        """Run :func:`vdtf.optimize` over the 2D bins from the current transfer function (the
        current one is the target ``O``); keywords go to it. Returns the result."""
        kw = {"options": {"maxiter": int(self.maxiter.value)}}
        if self.use_targets.value and "visibility_target" not in kwargs:
            kw["visibility_target"] = self.visibility_target
        kw.update(kwargs)
        res = self.model.optimize(**kw)
        self._sync_sliders()
        self.update()
        return res

    def __repr__(self):
        return (f"TransferFunction2DEditor({self.model.tf!r}, "
                f"backend={self.backend_description!r})")
