"""Principled roughness and metallic read from images (parasat.parameters)."""
import numpy as np
import pytest

from parasat.nodes import ColorOp, mapping_uv_transform, transform_uvs
from parasat.parameters import ROUGHNESS_LEVELS, parameter_terms, relative_uv_transform
from parasat.render import render
from parasat.scene import ImageTexture, load_scene, save_scene
from parasat.scenes import builtin
from parasat.texture import Texture


def _principled(roughness=0.42, metallic=0.6):
    scene = builtin("wood-cylinder", (48, 36))
    material = scene.materials[0]
    material.shading, material.roughness, material.metallic = "PRINCIPLED", roughness, metallic
    return scene, material


def _map(value, channel=None):
    ops = () if channel is None else (ColorOp("CHANNEL", values=(float(channel),)),)
    return ImageTexture(Texture(np.full((4, 4, 3), value)), color_ops=ops)


def test_constant_maps_render_exactly_as_the_constants():
    reference = render(_principled()[0], "msat").image
    scene, material = _principled(roughness=0.9, metallic=0.0)
    material.parameter_images = {"roughness": _map(0.42), "metallic": _map(0.6, channel=2)}
    assert np.array_equal(render(scene, "msat").image, reference)


def test_a_metallic_map_mixes_the_shadings_at_0_and_1():
    scene, material = _principled(metallic=0.0)
    at0 = render(scene, "msat").image.astype(np.float64)
    material.metallic = 1.0
    at1 = render(scene, "msat").image.astype(np.float64)
    rng = np.random.default_rng(1)
    values = rng.random((4, 4))
    material.metallic = 0.0
    material.parameter_images = {"metallic": ImageTexture(Texture(np.repeat(values[..., None], 3, axis=2)),
                                                          interpolation="Closest")}
    mixed = render(scene, "msat").image.astype(np.float64)
    # every pixel between its two constant shadings (an affine mix with a weight in [0, 1]), but for
    # edge pixels of several fragments, each reading its own part of the map: a different weight each
    lo, hi = np.minimum(at0, at1), np.maximum(at0, at1)
    outside = (mixed[..., :3] < lo[..., :3] - 1e-6) | (mixed[..., :3] > hi[..., :3] + 1e-6)
    assert outside.any(axis=2).sum() <= 2
    assert np.abs(mixed - at0).max() > 0.01 and np.abs(mixed - at1).max() > 0.01


def test_parameter_terms_weights_add_up_to_one_and_reproduce_the_mean():
    rng = np.random.default_rng(2)
    rough, metal = rng.random((50, 16)), rng.random((50, 16))
    terms = parameter_terms(rough, metal)
    total = np.zeros(50)
    mean_r, mean_m = np.zeros(50), np.zeros(50)
    for r, m, idx, w in terms:
        np.add.at(total, idx, w)
        np.add.at(mean_r, idx, w * r)
        np.add.at(mean_m, idx, w * m)
        assert m in (0.0, 1.0) and abs(r * ROUGHNESS_LEVELS - round(r * ROUGHNESS_LEVELS)) < 1e-12
    assert total == pytest.approx(np.ones(50))
    assert mean_r == pytest.approx(rough.mean(axis=1)) and mean_m == pytest.approx(metal.mean(axis=1))
    constant = parameter_terms(np.full((3, 4), 0.37), np.full((3, 4), 0.2))
    assert len(constant) == 1 and constant[0][:2] == (0.37, 0.2)


def test_a_map_with_its_own_mapping_reads_relative_to_the_base_images():
    base = ImageTexture(Texture(np.zeros((2, 2, 3))), uv_transform=mapping_uv_transform("POINT", scale=(2, 3, 1)))
    own = ImageTexture(Texture(np.zeros((2, 2, 3))), uv_transform=mapping_uv_transform("POINT", (0.5, 0, 0)))
    rel = relative_uv_transform(own, base)
    mesh_uv = np.array([[0.1, 0.7], [0.4, 0.2]])
    geom_uv = transform_uvs(mesh_uv, base.uv_transform)
    assert transform_uvs(geom_uv, rel) == pytest.approx(transform_uvs(mesh_uv, own.uv_transform))
    assert relative_uv_transform(ImageTexture(Texture(np.zeros((2, 2)))), None) is None


def test_scene_files_carry_parameter_images(tmp_path):
    scene, material = _principled()
    material.parameter_images = {"roughness": _map(0.3, channel=1)}
    save_scene(scene, tmp_path / "s.npz")
    loaded = load_scene(tmp_path / "s.npz")
    image = loaded.materials[0].parameter_images["roughness"]
    assert image.color_ops == (ColorOp("CHANNEL", values=(1.0,)),)
    assert np.array_equal(render(loaded, "msat").image, render(scene, "msat").image)


def test_unknown_parameter_maps_are_refused():
    from parasat.scene import Material

    with pytest.raises(ValueError, match="parameter_images may hold"):
        Material("m", parameter_images={"ior": _map(0.5)})
    with pytest.raises(ValueError, match="channel must be 0, 1 or 2"):
        ColorOp("CHANNEL", values=(3.0,))


def test_the_plan_names_the_parameter_maps():
    from parasat.plan import make_plan

    scene, material = _principled()
    material.parameter_images = {"roughness": _map(0.3, channel=1)}
    assert "maps: roughness from texture 4x4 via Separate Color" in str(make_plan(scene, "msat"))


def _normal_mapped_plane(colour, strength=1.0, sign=1.0):
    """An orthographic plane (normal +z, tangent +x) whose normal map is one colour everywhere."""
    from parasat.scene import Camera, Material, Mesh, Scene

    positions = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    uvs = (positions[triangles][:, :, :2] + 1.0) / 2.0
    tangents = np.zeros((2, 3, 4))
    tangents[..., 0], tangents[..., 3] = 1.0, sign
    mesh = Mesh("plane", positions, triangles, uvs, tangents=tangents)
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3.0], [0, 0, 0, 1.0]]),
                 type="ORTHO", ortho_scale=1.5, resolution_x=8, resolution_y=8)
    nmap = ImageTexture(Texture(np.broadcast_to(np.asarray(colour, dtype=np.float64), (4, 4, 3)).copy()))
    material = Material("m", shading="DIFFUSE", base_color=(1.0, 1.0, 1.0), normal_map=nmap, normal_strength=strength)
    from parasat.scene import Light

    sun = Light(type="SUN", power=np.pi, matrix_world=np.eye(4))  # light from +z: E = pi cos
    return Scene(camera=cam, meshes=[mesh], materials=[material], lights=[sun])


@pytest.mark.parametrize("strength,sign", [(1.0, 1.0), (0.5, 1.0), (1.0, -1.0)])
def test_a_normal_map_tilts_the_shading_normal_in_the_tangent_frame(strength, sign):
    m = np.array([0.6, 0.0, 0.8])  # tilted towards +T
    image = render(_normal_mapped_plane((m + 1) / 2, strength, sign), "msat").image
    n = np.array([0.0, 0.0, 1.0])
    tilted = n + (m - n) * strength
    tilted /= np.linalg.norm(tilted)
    # Lambert from +z with E = pi: radiance = albedo E cos / pi = cos(angle to +z)
    assert image[4, 4, 0] == pytest.approx(tilted[2], abs=1e-6)
    flat = render(_normal_mapped_plane((0.5, 0.5, 1.0)), "msat").image
    assert flat[4, 4, 0] == pytest.approx(1.0, abs=1e-6)  # the neutral colour keeps the normal


def test_scene_files_carry_normal_maps_and_tangents(tmp_path):
    scene = _normal_mapped_plane((0.8, 0.5, 0.9), strength=0.7)
    save_scene(scene, tmp_path / "n.npz")
    loaded = load_scene(tmp_path / "n.npz")
    assert loaded.materials[0].normal_strength == 0.7 and loaded.meshes[0].tangents is not None
    assert np.array_equal(render(loaded, "msat").image, render(scene, "msat").image)


def test_an_emission_map_replaces_the_emission_colour_and_travels_in_scene_files(tmp_path):
    scene, material = _principled()
    material.emission_color, material.emission_strength = np.array([0.3, 0.1, 0.6]), 2.0
    reference = render(scene, "msat").image.astype(np.float64)
    material.emission_color = np.array([0.9, 0.9, 0.0])  # the map's colour wins
    material.parameter_images = {"emission": ImageTexture(Texture(np.broadcast_to([0.3, 0.1, 0.6], (4, 4, 3)).copy()))}
    got = render(scene, "msat").image.astype(np.float64)
    assert np.abs(got - reference).max() < 1e-6
    save_scene(scene, tmp_path / "e.npz")
    loaded = load_scene(tmp_path / "e.npz")
    assert sorted(loaded.materials[0].parameter_images) == ["emission"]
    assert np.array_equal(render(loaded, "msat").image, render(scene, "msat").image)


def _bumped_plane(slope, distance=1.0, strength=1.0):
    """The normal-mapped test plane with a height ramp h = slope * u (UV per world unit: 1/2) instead."""
    scene = _normal_mapped_plane((0.5, 0.5, 1.0))
    material = scene.materials[0]
    material.normal_map = None
    u = (np.arange(64) + 0.5) / 64
    ramp = np.repeat(np.broadcast_to(slope * u, (64, 64))[..., None], 3, axis=2).copy()
    material.bump_map = ImageTexture(Texture(ramp, wrap="extend"), interpolation="Linear")
    material.bump_distance, material.bump_strength = distance, strength
    return scene


@pytest.mark.parametrize("distance,strength", [(1.0, 1.0), (-0.5, 1.0), (1.0, 0.4)])
def test_a_bump_tilts_the_normal_against_the_height_gradient(distance, strength):
    # h = 0.8 u, u = (x + 1) / 2: grad h = (0.4, 0, 0) per world unit; N' = normalize(N - d grad h)
    image = render(_bumped_plane(0.8, distance, strength), "msat").image
    n = np.array([0.0, 0.0, 1.0])
    bumped = n - distance * np.array([0.4, 0.0, 0.0])
    bumped /= np.linalg.norm(bumped)
    mixed = strength * bumped + (1 - strength) * n
    mixed /= np.linalg.norm(mixed)
    assert image[4, 4, 0] == pytest.approx(mixed[2], abs=1e-5)  # Lambert from +z, E = pi: cos


def test_scene_files_carry_bump_maps_as_version_5(tmp_path):
    import json

    scene = _bumped_plane(0.8, distance=-0.3, strength=0.6)
    save_scene(scene, tmp_path / "b.npz")
    assert json.loads(bytes(np.load(tmp_path / "b.npz")["header"]).decode())["version"] == 5
    loaded = load_scene(tmp_path / "b.npz")
    material = loaded.materials[0]
    assert material.bump_map is not None and (material.bump_distance, material.bump_strength) == (-0.3, 0.6)
    assert np.array_equal(render(loaded, "msat").image, render(scene, "msat").image)
    from parasat.plan import make_plan

    assert "bump height from" in str(make_plan(scene, "msat"))


def test_mixed_terms_of_three_parameters_reproduce_each_points_means():
    from parasat.parameters import SPECULAR_LEVELS, mixed_terms

    rng = np.random.default_rng(5)
    rough, metal, spec = rng.random((40, 16)), rng.random((40, 16)), rng.random((40, 16))
    terms = mixed_terms([(rough, ROUGHNESS_LEVELS), (metal, 1), (spec, SPECULAR_LEVELS)])
    total, means = np.zeros(40), np.zeros((3, 40))
    for values, idx, w in terms:
        np.add.at(total, idx, w)
        for k in range(3):
            np.add.at(means[k], idx, w * values[k])
        assert values[1] in (0.0, 1.0) and abs(values[2] * SPECULAR_LEVELS - round(values[2] * SPECULAR_LEVELS)) < 1e-9
    assert total == pytest.approx(np.ones(40))
    for k, column in enumerate((rough, metal, spec)):
        assert means[k] == pytest.approx(column.mean(axis=1))
    keys = [values for values, _, _ in terms]
    assert keys == sorted(keys)  # roughness first, then metallic, then the level
