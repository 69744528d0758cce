"""Rules the shader sources keep (no GL needed)."""

import re

import pytest

from vdtf.gl.shaders import load_source, preprocess, shader_names

INCLUDERS = [n for n in shader_names() if '#include "common.glsl"' in load_source(n)]


def test_the_passes_that_sample_include_common():
    # the image, histogram and adjoint passes share one sampling code (docs/design.md §2)
    assert set(INCLUDERS) == {"raycast.comp", "slice.frag"}


@pytest.mark.parametrize("name", INCLUDERS)
def test_main_loads_the_uniform_copies_first(name):
    # the per-sample code reads the c_* copies of common.glsl; a main() that did not make them
    # first would sample with zeros for the volume's size, value range and bins
    body = load_source(name).split("void main() {", 1)[1]
    first = next(line.strip() for line in body.splitlines() if line.strip())
    assert first == "load_uniforms();"


# what the sampling, classification and walk code reads at every sample: each must be copied
PER_SAMPLE = {"u_dims", "u_range", "u_span", "u_bins", "u_ds", "u_min_transmittance",
              "u_slices", "u_brick_dims", "u_gbins", "u_vg_offset", "u_filter_scale",
              "u_substeps", "u_fixed_scale"}


@pytest.mark.parametrize("name", INCLUDERS)
def test_per_sample_code_reads_copies_not_uniforms(name):
    # outside load_uniforms() and the declarations, a copied uniform is read only through its
    # copy (llvmpipe gathers a uniform read inside a loop, once per invocation)
    src = preprocess(name, {"HISTOGRAM": 1, "COLOR": 1, "SKIP": 1, "BRICK": 8, "PREINT": 1,
                            "TF2D": 1, "TF2D_PACKED": 1, "HW_FILTER": 1})
    body = re.search(r"void load_uniforms\(\) \{(.*?)\n\}", src, flags=re.S).group(1)
    copies = dict(re.findall(r"\b(c_\w+) = (u_\w+) \+", body))
    assert all(c == "c_" + u[2:] for c, u in copies.items()), copies
    assert PER_SAMPLE <= set(copies.values()), PER_SAMPLE - set(copies.values())
    src = src.replace(body, "")
    code = "\n".join(line.split("//", 1)[0] for line in src.splitlines()
                     if not line.lstrip().startswith(("uniform ", "layout")))
    for u in copies.values():
        assert not re.search(rf"\b{u}\b", code), f"{name} reads {u} directly"
