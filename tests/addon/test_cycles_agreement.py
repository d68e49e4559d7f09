"""parasat against Cycles on the same small scene (pip bpy 4.5, in-process).

Cycles is set up to compute exactly what parasat models: an Emission surface whose
colour is an Image Texture with Closest interpolation, a box pixel filter of width 1
(each pixel = the average of the piecewise-constant texture over the pixel square),
no denoising, no adaptive sampling, fixed seed, 'Standard' view transform; the result
is written as a 32-bit float EXR and read back linear. Film transparent gives the
coverage: only pixels Cycles sees fully covered by the plane are compared (parasat
does not anti-alias silhouettes).

Measured (48 x 36 pixels, 8192 samples, 2-core CPU, about 4 s for the file;
`pytest -s tests/addon/test_cycles_agreement.py` prints the figures):

* orthographic view (the screen-to-texture map is affine, so the pixel parallelogram
  is the exact preimage): ``exact`` mean |error| 1.9e-4, max 1.5e-3 (Monte Carlo noise:
  the mean was 3.4e-4 at 4096 samples and 1.2e-4 at 16384); ``msat`` mean 8.0e-4,
  max 3.9e-3.
* perspective view (lens shift 0.07, pixel aspect 1.3, 96 x 72 at 50 %): ``exact``
  mean 1.2e-3, max 6.2e-3; ``msat`` mean 1.4e-3, max 8.4e-3. This residual hardly
  shrinks with more samples: under perspective the screen-space box filter weights the
  texture by the Jacobian determinant, which varies across the pixel, and neither the
  parallelogram nor the exact preimage quad average models that weight. Conventions do
  show: in a probe on this kind of scene, offsetting the UVs by 0.05 texel raised the
  mean to 5.8e-3, shifting the image by 0.1 pixel to 1.7e-2, flipping rows to 0.15.
* for scale, perspective view: plain ``sat`` mean 1.9e-2, ``point`` 0.195.

Tolerances below are the measured values with margin for Monte Carlo noise.
"""

import numpy as np
import pytest

import bpy
from addon_helpers import (emission_material, make_camera, make_image, make_plane, node_material, random_texture,
                           render_cycles_exr)

SAMPLES = 8192
RESOLUTION = (48, 36)

#: (method, mean tolerance, max tolerance) per view.
TOLERANCES = {
    "ortho": {"exact": (5e-4, 4e-3), "msat": (1.5e-3, 8e-3)},
    "persp": {"exact": (2.5e-3, 1.5e-2), "msat": (3e-3, 1.5e-2)},
}
#: Filters that must be visibly worse (mean error above this), proving the test can fail.
WORSE = {"persp": {"point": 0.1, "sat": 0.01}}


def build(view):
    scene = bpy.context.scene
    if view == "persp":  # 96 x 72 at 50 %, lens shift, non-square pixels
        scene.render.resolution_x, scene.render.resolution_y = 2 * RESOLUTION[0], 2 * RESOLUTION[1]
        scene.render.resolution_percentage = 50
        scene.render.pixel_aspect_x = 1.3
    else:
        scene.render.resolution_x, scene.render.resolution_y = RESOLUTION
        scene.render.resolution_percentage = 100
    img = make_image("tex", random_texture(16, 16, seed=3, levels=255))  # 8-bit sRGB: decoding is tested too
    plane = make_plane(uv_scale=3.0, uv_offset=(0.1, 0.2))
    plane.data.materials.append(emission_material("m", img, interpolation="Closest", extension="REPEAT"))
    cam = make_camera()
    if view == "ortho":
        cam.data.type = "ORTHO"
        cam.data.ortho_scale = 2.2
    else:
        cam.data.shift_x = 0.07
    bpy.context.view_layer.objects.active = plane


@pytest.fixture(scope="module", params=["ortho", "persp"])
def renders(request, addon_module, tmp_path_factory):
    from addon import extract
    from parasat.render import render

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    build(request.param)
    cycles = render_cycles_exr(tmp_path_factory.mktemp("cycles") / "cycles.exr", SAMPLES)
    scene = extract.build_scene(bpy.context, bpy.context.scene.parasat).scene
    ours = {m: render(scene, m).image.astype(np.float64) for m in ("exact", "msat")}
    # the filters alone (one footprint per pixel): the comparison of aliasing filters
    ours.update({m: render(scene, m, split=False, edges=False).image.astype(np.float64) for m in ("sat", "point")})
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    return request.param, cycles, ours


def test_same_coverage(renders):
    view, cycles, ours = renders
    assert cycles.shape == ours["exact"].shape == (RESOLUTION[1], RESOLUTION[0], 4)
    full = cycles[..., 3] >= 1.0 - 1e-7
    empty = cycles[..., 3] <= 1e-7
    assert full.sum() > 300 and empty.sum() > 100
    ours_alpha = ours["exact"][..., 3]
    # exact coverage: fragments add up to the pixel to float32 rounding
    # (Cycles misses slivers below about 1/8192 of a pixel: its "empty" may hold a few 1e-4)
    assert np.all(np.abs(ours_alpha[full] - 1.0) < 1e-6) and np.all(ours_alpha[empty] < 2e-3)


@pytest.mark.parametrize("method", ["exact", "msat"])
def test_agrees_with_cycles(renders, method):
    view, cycles, ours = renders
    full = cycles[..., 3] >= 1.0 - 1e-7
    err = np.abs(ours[method][..., :3] - cycles[..., :3])[full]
    mean_tol, max_tol = TOLERANCES[view][method]
    print(f"\n{view} {method}: mean |error| {err.mean():.2e}, max {err.max():.2e} over {full.sum()} pixels")
    assert err.mean() < mean_tol and err.max() < max_tol


def test_aliasing_filters_are_measurably_worse(renders):
    view, cycles, ours = renders
    full = cycles[..., 3] >= 1.0 - 1e-7
    for method, floor in WORSE.get(view, {}).items():
        err = np.abs(ours[method][..., :3] - cycles[..., :3])[full].mean()
        print(f"\n{view} {method}: mean |error| {err:.2e}")
        assert err > floor


#: Lit (DIFFUSE) view: Diffuse BSDF (roughness 0) under a sun and a point light, 4096 samples,
#: max_bounces 0 (direct light only; the plane cannot light itself). Measured: ``exact`` mean
#: |error| 6.0e-4, max 7.7e-3 (0.2 % of the mean pixel value 0.37); the sum over the covered
#: pixels agrees to 0.04 %. (Shading is evaluated at the pixel centre: a spot light's sharp
#: cone edge would differ at the edge pixels; supersampled, a spot's blend region agreed to 1e-4.)
DIFFUSE_SAMPLES = 4096
DIFFUSE_TOLERANCE = (1.5e-3, 1.5e-2)


@pytest.fixture(scope="module")
def diffuse_renders(addon_module, tmp_path_factory):
    from addon import extract
    from parasat.render import render

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = RESOLUTION
    img = make_image("tex", random_texture(8, 8, seed=5, levels=255))
    plane = make_plane(uv_scale=0.7)
    mat, nt, out = node_material("diffuse")
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Roughness"].default_value = 0.0
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.interpolation = "Closest"
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Color"])
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    plane.data.materials.append(mat)
    make_camera()
    for kind, energy, location, color in (("SUN", 2.0, (0.0, 0.0, 5.0), (1.0, 0.9, 0.8)),
                                          ("POINT", 150.0, (0.3, -0.5, 2.0), (0.6, 0.8, 1.0))):
        data = bpy.data.lights.new(kind, kind)
        data.energy = energy
        data.color = color
        if kind == "SUN":
            data.angle = 0.0
        else:
            data.shadow_soft_size = 0.0
        ob = bpy.data.objects.new(kind, data)
        ob.location = location
        ob.rotation_euler = (0.4, 0.2, 0.0)
        scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = plane
    scene.cycles.samples = DIFFUSE_SAMPLES
    core_scene = extract.build_scene(bpy.context, scene.parasat).scene
    assert [m.shading for m in core_scene.materials] == ["DIFFUSE"] and len(core_scene.lights) == 2
    cycles = render_cycles_exr(tmp_path_factory.mktemp("cycles") / "diffuse.exr", DIFFUSE_SAMPLES)
    ours = render(core_scene, "exact").image.astype(np.float64)
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    return cycles, ours


def test_diffuse_lighting_agrees_with_cycles(diffuse_renders):
    cycles, ours = diffuse_renders
    full = cycles[..., 3] >= 1.0 - 1e-7
    assert full.sum() > 300
    err = np.abs(ours[..., :3] - cycles[..., :3])[full]
    total = ours[..., :3][full].sum() / cycles[..., :3][full].sum()
    print(f"\ndiffuse exact: mean |error| {err.mean():.2e}, max {err.max():.2e}, "
          f"mean pixel {cycles[..., :3][full].mean():.3f}, total ratio {total:.5f}")
    assert err.mean() < DIFFUSE_TOLERANCE[0] and err.max() < DIFFUSE_TOLERANCE[1]
    assert abs(total - 1.0) < 5e-3
