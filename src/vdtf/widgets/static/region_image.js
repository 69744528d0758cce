// The browser side of vdtf.widgets.RegionImage (an anywidget ES module): a PNG on which a
// mouse drag sets the widget's `region` trait, [x0, y0, x1, y1] in image pixels, or [] for a
// click without a drag. Loaded by vdtf.widgets through importlib.resources.
function render({ model, el }) {
  const box = document.createElement("div");
  box.className = "vdtf-region-image";
  box.style.cssText = "position:relative;display:inline-block;line-height:0;cursor:crosshair;" +
    "user-select:none;touch-action:none;background:" + model.get("background") + ";";
  const img = document.createElement("img");
  img.draggable = false;
  img.alt = "rendered image";
  img.style.cssText = "display:block;";
  const frame = document.createElement("div");
  frame.className = "vdtf-region";
  frame.style.cssText = "position:absolute;border:1.5px dashed #fff;pointer-events:none;" +
    "box-shadow:0 0 0 1px rgba(0,0,0,0.7);display:none;";
  box.append(img, frame);
  el.append(box);
  let url = null;
  const size = () => {
    img.style.width = model.get("width") + "px";
    img.style.height = model.get("height") + "px";
  };
  const setImage = () => {
    const v = model.get("value");
    if (url) URL.revokeObjectURL(url);
    url = v && v.byteLength ? URL.createObjectURL(new Blob([v], { type: "image/png" })) : null;
    if (url) img.src = url; else img.removeAttribute("src");
  };
  // image pixels per CSS pixel
  const scale = () => [model.get("image_width") / img.clientWidth,
                       model.get("image_height") / img.clientHeight];
  const show = (r) => {
    if (!r || r.length !== 4) { frame.style.display = "none"; return; }
    const [sx, sy] = scale();
    frame.style.display = "block";
    frame.style.left = (r[0] / sx) + "px";
    frame.style.top = (r[1] / sy) + "px";
    frame.style.width = ((r[2] - r[0]) / sx) + "px";
    frame.style.height = ((r[3] - r[1]) / sy) + "px";
  };
  const at = (e) => {
    const b = img.getBoundingClientRect();
    const [sx, sy] = scale();
    return [Math.min(Math.max((e.clientX - b.left) * sx, 0), model.get("image_width")),
            Math.min(Math.max((e.clientY - b.top) * sy, 0), model.get("image_height"))];
  };
  const span = (a, b) => {
    const W = model.get("image_width"), H = model.get("image_height");
    const x0 = Math.floor(Math.min(a[0], b[0])), y0 = Math.floor(Math.min(a[1], b[1]));
    const x1 = Math.min(W, Math.max(x0 + 1, Math.ceil(Math.max(a[0], b[0]))));
    const y1 = Math.min(H, Math.max(y0 + 1, Math.ceil(Math.max(a[1], b[1]))));
    return [Math.min(x0, W - 1), Math.min(y0, H - 1), x1, y1];
  };
  let start = null;
  box.addEventListener("pointerdown", (e) => {
    if (e.button !== 0) return;
    e.preventDefault();
    start = at(e);
    box.setPointerCapture(e.pointerId);
  });
  box.addEventListener("pointermove", (e) => {
    if (start) show(span(start, at(e)));
  });
  const finish = (e) => {
    if (!start) return;
    const end = at(e), [sx, sy] = scale();
    const moved = Math.abs(end[0] - start[0]) / sx > 3 || Math.abs(end[1] - start[1]) / sy > 3;
    const r = moved ? span(start, end) : [];
    start = null;
    show(r);
    model.set("region", r);
    model.save_changes();
  };
  box.addEventListener("pointerup", finish);
  box.addEventListener("pointercancel", () => { start = null; show(model.get("region")); });
  model.on("change:value", setImage);
  model.on("change:width change:height", () => { size(); show(model.get("region")); });
  model.on("change:region", () => show(model.get("region")));
  img.addEventListener("load", () => show(model.get("region")));
  size();
  setImage();
  return () => { if (url) URL.revokeObjectURL(url); };
}
export default { render };
