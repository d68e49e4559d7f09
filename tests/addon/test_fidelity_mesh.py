"""Smooth shading read in Blender 4.2+ (pip bpy 4.5): Shade Smooth, sharp edges by angle (what Shade
Auto Smooth / Smooth by Angle set), custom split normals; world-space transform of the normals."""
import math

import numpy as np

import bpy
from addon_helpers import emission_material, make_camera


def sphere_scene():
    bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6, radius=1.0)
    sphere = bpy.context.active_object
    sphere.data.materials.append(emission_material("m", None))
    make_camera()
    bpy.context.view_layer.objects.active = sphere
    return sphere


def normals_of(context):
    from addon import extract

    mesh = extract.build_scene(context, context.scene.parasat).scene.meshes[0]
    if mesh.normals is None:
        return mesh, None
    return mesh, mesh.normals / np.linalg.norm(mesh.normals, axis=2, keepdims=True)


def test_flat_smooth_sharp_and_custom_normals(clean):
    sphere = sphere_scene()
    assert normals_of(clean)[1] is None  # flat: no per-corner normals, flat shading
    bpy.ops.object.shade_smooth()
    mesh, n = normals_of(clean)
    vn = np.array([v.normal[:] for v in sphere.data.vertices])
    np.testing.assert_allclose(n, vn[mesh.triangles], atol=1e-6)
    # every edge sharper than 1 degree: faceted again, through the corner normals
    sphere.data.set_sharp_from_angle(angle=math.radians(1))
    mesh, n = normals_of(clean)
    if n is None:  # Blender 4.1+ reports the face domain: flat shading, nothing to interpolate
        assert sphere.data.normals_domain == "FACE"
        n = None
    tri = mesh.positions[mesh.triangles]
    geo = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    geo /= np.linalg.norm(geo, axis=1, keepdims=True)
    if n is not None:
        np.testing.assert_allclose(n, np.repeat(geo[:, None, :], 3, axis=1), atol=1e-5)
    # custom split normals
    sphere.data.normals_split_custom_set([(0.0, 0.0, 1.0)] * len(sphere.data.loops))
    _, n = normals_of(clean)
    np.testing.assert_allclose(n, np.broadcast_to([0.0, 0.0, 1.0], n.shape), atol=1e-3)


def test_normals_follow_non_uniform_scale_and_mirroring(clean):
    sphere = sphere_scene()
    bpy.ops.object.shade_smooth()
    sphere.scale = (2.0, 1.0, -0.5)  # non-uniform and mirrored
    clean.view_layer.update()
    mesh, n = normals_of(clean)
    # an ellipsoid's outward normal at p is proportional to p / scale^2 (inverse transpose)
    p = mesh.positions[mesh.triangles] / np.array([2.0, 1.0, -0.5]) ** 2
    expected = p / np.linalg.norm(p, axis=2, keepdims=True)
    assert np.mean(np.sum(n * expected, axis=2)) > 0.97
