"""Principled BSDF shading, world light and shadows against Cycles (pip bpy 4.5, in-process).

Cycles is set up to compute what parasat simulates: box pixel filter of width 1, no
denoising, no adaptive sampling, and **max_bounces 0**, which leaves direct light only:
the sun (and, with max_bounces 0, the world too: Cycles treats the background as a light,
so a convex sphere under a grey world gets exactly the direct world light parasat adds;
no light bounces between surfaces). Film transparent gives coverage; only interior pixels
(all 8 neighbours fully covered) are compared, since parasat does not anti-alias edges.

The parasat scene comes from the add-on's extraction (:func:`addon.extract.build_scene`:
camera, sun, world, the Principled parameters). The mesh's per-corner normals are read in
the test when the extraction gives none (reading Shade Smooth is issue 12's item 4, tested
with the other fidelity cases).

Measured on this machine (48 x 36 px, `pytest -s` prints them): sphere, parasat mean |error|
9.8e-4 against Cycles at 1024 spp, where Cycles at 16 spp is off by 5.0e-3 (DIFFUSE shading
instead, i.e. no specular lobe: 1.8e-2; no world light: 0.16); cube on a ground plane (one
mesh) shadowing the ground: parasat 2.1e-3, Cycles 16 spp 3.1e-3, parasat without shadows
2.6e-2. The residual is at geometry edges inside the coverage (the cube's silhouette over
the ground: one coverage sample per pixel).
"""
import math

import numpy as np
import pytest

import bpy
from addon_helpers import add_sphere_or_block, make_camera, make_image, random_texture, render_cycles_exr

RESOLUTION = (48, 36)
REFERENCE_SPP = 1024
NOISY_SPP = 16


def _scene(shape, world, sun_rotation=(50, 0, 30)):
    """Mesh *shape* ("sphere" or "torus"), Shade Smooth, a random photo-like texture on
    the default Principled BSDF's Base Color, a 3 W/m^2 sun, a uniform *world* grey."""
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = RESOLUTION
    scene.render.resolution_percentage = 100
    if shape == "torus":
        bpy.ops.mesh.primitive_torus_add(major_radius=1.0, minor_radius=0.4, major_segments=24, minor_segments=12,
                                         rotation=(math.radians(60), 0, 0))
        bpy.ops.object.shade_smooth()
    else:  # Blender's default 32 x 16 UV sphere, or a cube standing on a ground plane joined into one mesh
        add_sphere_or_block(shape)
    ob = bpy.context.active_object
    img = make_image("photo", random_texture(8, 16, seed=5), float_buffer=True, colorspace="Linear Rec.709")
    mat = bpy.data.materials.new("principled")
    mat.use_nodes = True
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.interpolation = "Closest"
    mat.node_tree.links.new(tex.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    ob.data.materials.append(mat)
    make_camera(location=(0.0, -4.2, 1.2), rotation=(math.radians(76), 0, 0), lens=50)
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = tuple(math.radians(a) for a in sun_rotation)
    scene.collection.objects.link(sun)
    w = bpy.data.worlds.new("world")
    w.use_nodes = True
    w.node_tree.nodes["Background"].inputs["Color"].default_value = (world, world, world, 1.0)
    scene.world = w
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    return ob


def _cycles(tmp_path, samples):
    return render_cycles_exr(tmp_path / f"cycles{samples}.exr", samples)


def _parasat_scene(ob):
    from addon.extract import build_scene
    from parasat.scene import Mesh

    ext = build_scene(bpy.context, bpy.context.scene.parasat, ob)
    core = ext.scene
    mesh = core.meshes[0]
    if mesh.normals is None:  # Shade Smooth as Blender stores it (corner normals, world space)
        dg = bpy.context.evaluated_depsgraph_get()
        me = ob.evaluated_get(dg).to_mesh()
        me.calc_loop_triangles()
        loops = np.empty(len(me.loop_triangles) * 3, np.int64)
        me.loop_triangles.foreach_get("loops", loops)
        cn = np.empty(len(me.loops) * 3)
        me.corner_normals.foreach_get("vector", cn)
        m = np.array(ob.matrix_world)[:3, :3]
        normals = (cn.reshape(-1, 3) @ np.linalg.inv(m)).reshape(-1, 3)[loops].reshape(-1, 3, 3)
        ob.evaluated_get(dg).to_mesh_clear()
        core.meshes[0] = Mesh(mesh.name, mesh.positions, mesh.triangles, mesh.uvs, mesh.material_index,
                              normals=normals)
    return core, ext


def _interior(ref):
    cov = ref[..., 3] > 0.999
    inner = cov.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inner &= np.roll(np.roll(cov, dy, 0), dx, 1)
    return inner


def _err(img, ref, inner):
    return float(np.abs(img[..., :3][inner] - ref[..., :3][inner]).mean())


def test_principled_sphere_smooth_sun_grey_world_matches_cycles(clean, tmp_path):
    """Issue 12's row: UV sphere, photo on the default Principled BSDF, Shade Smooth, a sun,
    grey world."""
    from parasat.render import render

    ob = _scene("sphere", world=0.3)
    core, ext = _parasat_scene(ob)
    mat = core.materials[0]
    assert mat.shading == "PRINCIPLED" and mat.roughness == pytest.approx(0.5) and mat.ior == pytest.approx(1.5)
    assert core.world_color == pytest.approx([0.3] * 3, abs=1e-6)
    ref = _cycles(tmp_path, REFERENCE_SPP)
    noisy = _cycles(tmp_path, NOISY_SPP)
    inner = _interior(ref)
    assert inner.sum() > 500
    res = render(core, "msat")
    plan = res.plan
    assert plan.shadows["mode"] == "convex" and plan.shadows["closed"]
    # a convex mesh casts no shadow: no world rays, and shadow rays only where Cycles' terminator
    # offset lifts a ray into the light on the inner side of a smooth triangle's plane (pixels
    # and the silhouette's fragments, each shaded at one point)
    shaded = res.stats["pixels_lit"] + res.stats["edge_fragments_shaded"]
    assert res.stats["world_rays"] == 0 and res.stats["shadow_rays"] < 0.1 * shaded
    e_parasat = _err(res.image, ref, inner)
    e_cycles16 = _err(noisy, ref, inner)
    # the same scene without the specular lobe (DIFFUSE) and without world light: visibly worse
    core.materials[0].shading = "DIFFUSE"
    e_diffuse = _err(render(core, "msat").image, ref, inner)
    core.materials[0].shading = "PRINCIPLED"
    core.world_color = np.zeros(3)
    e_no_world = _err(render(core, "msat").image, ref, inner)
    print(f"\nsphere: parasat {e_parasat:.2e}, Cycles {NOISY_SPP} spp {e_cycles16:.2e}, "
          f"DIFFUSE {e_diffuse:.2e}, no world light {e_no_world:.2e}; {res.seconds:.2f} s")
    assert e_parasat < e_cycles16
    assert e_diffuse > 2 * e_cycles16 and e_no_world > 10 * e_cycles16


def test_mesh_shadowing_itself_matches_cycles(clean, tmp_path):
    """A cube standing on a ground plane, joined into one mesh, casts a long shadow on the
    ground under a low sun; black world (direct sun only)."""
    from parasat.render import render

    ob = _scene("block", world=0.0, sun_rotation=(55, 0, 120))
    cam = bpy.context.scene.camera
    cam.location = (0.0, -4.0, 3.0)
    cam.rotation_euler = (math.radians(52), 0, 0)
    core, _ = _parasat_scene(ob)
    ref = _cycles(tmp_path, REFERENCE_SPP)
    noisy = _cycles(tmp_path, NOISY_SPP)
    inner = _interior(ref)
    res = render(core, "msat")
    assert res.plan.shadows["mode"] == "traced"
    assert res.stats["shadow_rays"] >= res.stats["pixels_lit"] and res.stats["world_rays"] == 0  # black world
    e_parasat = _err(res.image, ref, inner)
    e_cycles16 = _err(noisy, ref, inner)
    with pytest.MonkeyPatch.context() as mp:  # the same render without shadows (no occlusion prepared)
        mp.setattr("parasat.render_setup.make_occlusion", lambda scene, decision: None)
        e_unshadowed = _err(render(core, "msat").image, ref, inner)
    print(f"\nblock: parasat {e_parasat:.2e}, Cycles {NOISY_SPP} spp {e_cycles16:.2e}, without shadows "
          f"{e_unshadowed:.2e}; {res.seconds:.2f} s, {res.stats['shadow_rays']} shadow rays")
    assert e_parasat < e_cycles16
    assert e_unshadowed > 5 * e_cycles16


def test_principled_parameters_are_read_and_unsimulated_inputs_warned(clean):
    from addon.extract import build_scene

    ob = _scene("sphere", world=0.1)
    bsdf = ob.active_material.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Metallic"].default_value = 0.25
    bsdf.inputs["Roughness"].default_value = 0.3
    bsdf.inputs["IOR"].default_value = 1.45
    bsdf.inputs["Specular IOR Level"].default_value = 0.7
    bsdf.inputs["Specular Tint"].default_value = (1.0, 0.5, 0.25, 1.0)
    bsdf.inputs["Emission Color"].default_value = (1.0, 0.5, 0.0, 1.0)
    bsdf.inputs["Emission Strength"].default_value = 2.0
    bsdf.inputs["Coat Weight"].default_value = 0.5
    ext = build_scene(bpy.context, bpy.context.scene.parasat, ob)
    m = ext.scene.materials[0]
    assert m.shading == "PRINCIPLED"
    assert (m.metallic, m.roughness, m.ior, m.specular_ior_level) == pytest.approx((0.25, 0.3, 1.45, 0.7))
    np.testing.assert_allclose(m.specular_tint, [1.0, 0.5, 0.25])
    np.testing.assert_allclose(m.emission_color, [1.0, 0.5, 0.0])
    assert m.emission_strength == pytest.approx(2.0) and m.glossy_multiscatter
    assert any("Coat Weight" in w and "not simulated" in w for w in ext.warnings)
    # single-scattering GGX is read; a linked roughness is warned about
    bsdf.distribution = "GGX"
    noise = ob.active_material.node_tree.nodes.new("ShaderNodeTexNoise")
    ob.active_material.node_tree.links.new(noise.outputs["Fac"], bsdf.inputs["Roughness"])
    ext = build_scene(bpy.context, bpy.context.scene.parasat, ob)
    assert not ext.scene.materials[0].glossy_multiscatter
    assert any("Roughness comes from a 'Noise Texture' node" in w for w in ext.warnings)
