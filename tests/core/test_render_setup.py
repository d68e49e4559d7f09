"""The plan only decides; the render's setup stage prepares (parasat.render_setup), and
interior pixels and edge fragments are coloured by one path (parasat.shading)."""
import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from parasat import features, fragments, lighting, shading, shadows, texel
from parasat.plan import make_plan
from parasat.render import render
from parasat.render_setup import prepare_render
from parasat.scene import Light, Material, Mesh, Scene
from parasat.scenes import builtin
from parasat.texture import Texture


def test_plan_module_imports_nothing_that_traces_rays_or_resolves_coverage():
    code = ("import sys, parasat.plan; "
            "print(sorted(m for m in ('parasat.lighting', 'parasat.raytrace', 'parasat.coverage', "
            "'parasat.fragments', 'parasat.render_setup') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_make_plan_prepares_no_edges_and_no_occlusion(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the plan did pixel work")

    monkeypatch.setattr(fragments, "prepare_edges", refuse)
    monkeypatch.setattr(lighting, "make_occlusion", refuse)
    monkeypatch.setattr("parasat.raytrace.occluded", refuse)
    plan = make_plan(builtin("wood-cylinder", (48, 36)), "msat")
    assert plan.coverage["edges"] and "edges" in plan.stages
    assert plan.lighting is False or plan.shadows["mode"] in ("flat", "convex", "traced")


def test_the_plan_is_frozen():
    plan = make_plan(builtin("checker-plane", (16, 12)), "msat")
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.method = "sat"


def test_setup_prepares_edges_and_extends_the_plans_geometry():
    scene = builtin("wood-cylinder", (48, 36))
    plan = make_plan(scene, "msat")
    setup = prepare_render(scene, plan)
    assert setup.edges is not None and setup.edge_context is not None
    n = plan.geometry.triangle_count
    np.testing.assert_array_equal(setup.geometry.screen[:n], plan.geometry.screen)
    assert setup.geometry.triangle_count >= n
    assert setup.holdout.shape == (setup.geometry.triangle_count,)
    off = prepare_render(scene, make_plan(scene, "msat", edges=False))
    assert off.edges is None and off.geometry is off.plan.geometry


def _lit_scene(meshes):
    cam = builtin("wood-cylinder", (24, 18)).camera  # looks at the origin
    mats = [Material(name="grey", shading="DIFFUSE", base_color=(0.5, 0.5, 0.5, 1.0))]
    light = Light(type="SUN", power=2.0)
    return Scene(camera=cam, meshes=meshes, materials=mats, lights=[light], world_color=np.zeros(3), name="lit")


def _cube(name, centre, size=0.5):
    c = np.asarray(centre, dtype=np.float64)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    pos = c + size * corners
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))], dtype=np.int64)
    return Mesh(name, pos, tris, np.zeros((tris.shape[0], 3, 2)))


def test_shadow_decision_is_exact_and_traces_no_ray(monkeypatch):
    monkeypatch.setattr("parasat.raytrace.occluded", lambda *a, **k: (_ for _ in ()).throw(AssertionError))
    one = shadows.decide_shadows(_lit_scene([_cube("a", (0, 0, 0))]), world_lit=False)
    assert one.mode == "convex" and one.closed and one.world == "off"
    two = shadows.decide_shadows(_lit_scene([_cube("a", (0, 0, 0)), _cube("b", (0.9, 0, 0), size=0.3)]), world_lit=True)
    assert two.mode == "traced" and two.not_simulated  # world occlusion is sampled: named
    flat = builtin("checker-plane", (8, 6))
    assert shadows.decide_shadows(flat, world_lit=True).mode == "flat"


def test_occlusion_follows_the_plans_decision():
    scene = _lit_scene([_cube("a", (0, 0, 0)), _cube("b", (0.9, 0, 0), size=0.3)])
    plan = make_plan(scene, "msat")
    setup = prepare_render(scene, plan)
    assert setup.occlusion is not None and setup.occlusion.mode == plan.shadows["mode"] == "traced"
    assert setup.occlusion.built_bvh is None  # built on the first ray, not by the setup


def test_edge_reasons_come_from_the_feature_kinds():
    bit = {name: k for k, name in enumerate(features.KINDS)}
    world = 1 << features.WORLD_SEEN_BIT
    masks = np.array([1 << bit["silhouette"] | world, 1 << bit["silhouette"], 1 << bit["seam"] | 1 << bit["fold"]],
                     dtype=np.uint8)
    counts = features.count_edge_reasons(masks)
    assert set(counts) == set(features.EDGE_REASONS)
    assert counts["silhouette"] == 1 and counts["occlusion"] == 1 and counts["seam"] == 1 and counts["fold"] == 1
    assert counts["material"] == 0


def test_filtered_rgba_keeps_texture_opacity_only_for_transparency():
    tex = Texture(np.array([[[0.2, 0.4, 0.6, 0.5]]]), name="t")
    values = np.array([[0.1, 0.2, 0.3, 0.5]])
    np.testing.assert_allclose(texel.filtered_rgba(values, tex, "TRANSPARENCY"), [[0.1, 0.2, 0.3, 0.5]])
    np.testing.assert_allclose(texel.filtered_rgba(values, tex, "ASSOCIATED"), [[0.1, 0.2, 0.3, 1.0]])


def test_colour_samples_composites_base_colour_over_the_world():
    scene = builtin("checker-plane", (16, 12))
    scene.materials.append(Material(name="half", shading="EMISSION", base_color=(0.8, 0.2, 0.4, 1.0), alpha=0.5,
                                    emission_strength=2.0))
    scene.world_color = np.array([0.1, 0.2, 0.3])
    plan = make_plan(scene, "msat")
    setup = prepare_render(scene, replace_alpha(plan))
    tri = np.array([0, 0])
    s = shading.ShadingSamples(triangle=tri, x=np.array([8.5, 8.5]), y=np.array([6.5, 6.5]),
                               material=np.array([1, 1]), rgba=np.zeros((2, 4)), textured=np.zeros(2, dtype=bool))
    out = shading.colour_samples(setup, s)
    want_rgb = 0.5 * 2.0 * np.array([0.8, 0.2, 0.4]) + 0.5 * np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(out[:, :3], np.tile(want_rgb, (2, 1)), atol=1e-12)
    np.testing.assert_allclose(out[:, 3], 1.0)


def replace_alpha(plan):
    """The plan with alpha on (so the material's alpha is used)."""
    return dataclasses.replace(plan, alpha=True)


def test_edge_pixels_are_coloured_by_the_interior_path(monkeypatch):
    # every edge fragment's colour goes through shading.colour_samples, as interior pixels do
    scene = builtin("wood-cylinder", (32, 24))
    seen = []
    original = shading.colour_samples

    def spy(setup, samples, tally=None, pixel_shadow_edges=True):
        seen.append((samples.triangle.size, pixel_shadow_edges))
        return original(setup, samples, tally, pixel_shadow_edges)

    monkeypatch.setattr("parasat.render.colour_samples", spy)
    res = render(scene, "msat", processes=1)
    assert res.stats["edge_pixels"] > 0
    assert any(not whole for _, whole in seen) and any(whole for _, whole in seen)
    edge_units = sum(n for n, whole in seen if not whole)
    assert edge_units == res.stats["edge_fragments_shaded"]
