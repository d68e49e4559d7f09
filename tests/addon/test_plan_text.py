"""The printed plan names what the scene calls for, in plain words (the 'not simulated' list
filtered by what the scene has; the shadows and alpha lines), and the add-on warns about the
render effects the plan no longer lists (motion blur, depth of field)."""
import pytest

import bpy
from addon_helpers import make_plane, textured_scene


def plan_of(context):
    from addon import extract
    from parasat.plan import make_plan

    ex = extract.build_scene(context, context.scene.parasat)
    return make_plan(ex.scene, "point"), ex


def not_simulated_line(text):
    (line,) = [l for l in text.splitlines() if l.strip().startswith("not simulated:")]
    return line


def principled_ground_and_box(context):
    """A textured Principled plane lit by a sun, with a Principled cube standing on it (it can
    shadow the plane): occluders rendered."""
    plane = textured_scene(resolution=(32, 24))
    mat = bpy.data.materials.new("p")
    mat.use_nodes = True
    plane.data.materials[0] = mat
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.0, 0.0, 0.25))
    bpy.context.active_object.data.materials.append(mat)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    context.scene.collection.objects.link(sun)
    context.view_layer.objects.active = plane
    context.scene.parasat.occluders = "render"
    return plane


def test_emission_plane_plan_lists_nothing_it_does_not_have(clean):
    textured_scene(resolution=(32, 24))
    plan, _ = plan_of(clean)
    text = str(plan)
    line = not_simulated_line(text)
    for absent in ("indirect light", "Principled", "shadows", "(angle, radius)", "motion blur", "normal and bump",
                   "terminator", "transparency shows", "Cubic", "interpenetrating"):
        assert absent not in line, absent
    assert "node-based materials beyond one image texture" in line  # the plane has a material
    assert "world textures" in line  # the world colour shows around the plane
    assert "  alpha        every visible material is opaque" in text.splitlines()
    assert "  lighting     off" in text.splitlines() and "shadows " not in text
    # the data keeps the whole list (API): the text is the selection
    from parasat.plan import NOT_SIMULATED

    assert set(NOT_SIMULATED) <= set(plan.not_simulated) and len(plan.not_simulated_here()) < len(NOT_SIMULATED)


def test_lit_principled_scene_lists_lighting_caveats_and_plain_shadow_line(clean):
    principled_ground_and_box(clean)
    plan, _ = plan_of(clean)
    text = str(plan)
    line = not_simulated_line(text)
    for present in ("indirect light", "Principled BSDF coat", "spot lights (angle, radius)", "bump maps",
                    "surfaces interpenetrating"):
        assert present in line, present
    assert "transparency shows" not in line and "shadows of transparent surfaces" not in line  # all opaque
    (shadows,) = [l for l in text.splitlines() if l.startswith("  shadows ")]
    assert plan.shadows["mode"] == "traced"
    assert shadows.startswith("  shadows      cast: the surfaces can shadow each other, so shadow rays are traced")
    assert "not convex" not in shadows and "in front of and" not in shadows and "world light:" in shadows


def test_alpha_line_names_holdout_and_transparent_film(clean):
    principled_ground_and_box(clean)
    clean.scene.parasat.occluders = "holdout"
    clean.scene.render.film_transparent = True
    plan, _ = plan_of(clean)
    (alpha,) = [l for l in str(plan).splitlines() if l.startswith("  alpha ")]
    assert alpha == ("  alpha        every visible material is opaque; holdout meshes leave alpha 0 where they "
                     "are nearest; transparent film: alpha 0 where no surface is")


def test_transparent_material_lists_the_transparency_caveats(clean):
    principled_ground_and_box(clean)
    bsdf = next(n for n in bpy.data.materials["p"].node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Alpha"].default_value = 0.5
    plan, _ = plan_of(clean)
    text = str(plan)
    line = not_simulated_line(text)
    assert plan.alpha and "transparency shows the world colour" in line
    assert "shadows of transparent surfaces are opaque" in line
    assert "materials with alpha below 1 are blended over the world colour" in text


def test_motion_blur_and_depth_of_field_are_warned_by_the_add_on(clean):
    textured_scene(resolution=(16, 12))
    _, ex = plan_of(clean)
    assert not [w for w in ex.warnings if "motion blur" in w or "depth of field" in w]
    clean.scene.render.use_motion_blur = True
    clean.scene.camera.data.dof.use_dof = True
    _, ex = plan_of(clean)
    assert "motion blur is on in the render settings: parasat renders the frame without it" in ex.warnings
    assert "camera 'Camera': depth of field is on: parasat renders everything in focus" in ex.warnings
