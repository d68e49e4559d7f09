"""World visibility on a screen lattice where a mesh is denser than the pixels (parasat.world_nodes)."""
import numpy as np
import pytest

from parasat import lighting, world_nodes
from parasat.plan import make_plan
from parasat.raster import Tile, rasterize_tile
from parasat.render_setup import prepare_render
from parasat.scenes.knot import knot_scene
from parasat.shading import view_facing

TEXELS = np.full((4, 4, 3), 0.5)


def _setup(along, around, resolution):
    scene = knot_scene("knot", along, around, TEXELS, resolution)
    plan = make_plan(scene, "msat")
    return scene, plan, prepare_render(scene, plan)


@pytest.fixture(scope="module")
def dense():
    return _setup(1024, 32, (128, 96))


def _pixel_surface(setup):
    """SurfacePoints at every covered pixel centre (the shading's view-facing points)."""
    geom = setup.plan.geometry
    tri_map, _ = rasterize_tile(geom, Tile(0, 0, geom.width, 0, geom.height), np.arange(geom.triangle_count))
    jj, ii = np.nonzero(tri_map >= 0)
    tri = tri_map[jj, ii]
    pw, nrm, geo, wi = view_facing(geom, tri, ii + 0.5, jj + 0.5, setup.camera_to_world)
    gid = setup.occlusion.offsets[geom.mesh[tri]] + geom.source[tri]
    return lighting.SurfacePoints(pw, gid, nrm, geo, wi, screen_xy=np.stack([ii + 0.5, jj + 0.5], axis=1))


def test_only_a_mesh_denser_than_its_pixels_on_a_large_enough_frame_gets_a_lattice(dense):
    nodes = dense[2].world_nodes
    assert nodes is not None and 2 <= nodes.spacing <= world_nodes.MAX_NODE_SPACING
    assert nodes.tri_map.shape == (96, 128)
    assert _setup(96, 8, (128, 96))[2].world_nodes is None  # fewer vertices than pixels: per vertex
    assert _setup(1024, 32, (32, 24))[2].world_nodes is None  # a 1-pixel lattice: per vertex


def test_lattice_agrees_with_the_vertices_at_a_fraction_of_the_rays(dense):
    setup = dense[2]
    occ, surface = setup.occlusion, _pixel_surface(setup)
    before = occ.stats["world_rays"]
    per_vertex = occ.world_visibility(surface.points, surface.gid, surface.ng_view, surface.n_shading)
    vertex_rays = occ.stats["world_rays"] - before
    nodes = world_nodes.WorldNodes(setup.world_nodes.geometry, setup.world_nodes.tri_map, setup.world_nodes.gid,
                                   setup.scene.camera, setup.camera_to_world, setup.world_nodes.spacing)
    before = occ.stats["world_rays"]
    lattice = nodes.visibility(occ, surface)
    node_rays = occ.stats["world_rays"] - before
    assert np.isfinite(lattice).all() and (lattice >= 0).all() and (lattice <= 1).all()
    assert node_rays < vertex_rays / 3
    assert np.abs(lattice - per_vertex).mean() < 0.02
    assert lattice.min() < 0.8  # the knot shadows its own world light: not a trivial all-visible case


def test_values_do_not_depend_on_the_order_points_are_asked_in(dense):
    setup = dense[2]
    surface = _pixel_surface(setup)
    n = surface.points.shape[0]
    made = []
    for order in (np.arange(n), np.arange(n)[::-1]):
        nodes = world_nodes.WorldNodes(setup.world_nodes.geometry, setup.world_nodes.tri_map, setup.world_nodes.gid,
                                       setup.scene.camera, setup.camera_to_world, setup.world_nodes.spacing)
        out = np.empty(n)
        for part in np.array_split(order, 3):  # three "tiles", in this order
            out[part] = nodes.visibility(setup.occlusion, _rows(surface, part))
        made.append(out)
    np.testing.assert_array_equal(made[0], made[1])


def _rows(surface, rows):
    return lighting.SurfacePoints(surface.points[rows], surface.gid[rows], surface.n_shading[rows],
                                  surface.ng_view[rows], surface.wi[rows], screen_xy=surface.screen_xy[rows])


def test_a_point_no_node_lies_near_is_sampled_itself(dense):
    setup = dense[2]
    surface = _pixel_surface(setup)
    far = np.array([0.5, 0.5])  # a screen corner the knot does not cover: no node there
    assert setup.world_nodes.tri_map[0, 0] < 0
    one = lighting.SurfacePoints(surface.points[:1], surface.gid[:1], surface.n_shading[:1], surface.ng_view[:1],
                                 surface.wi[:1], screen_xy=far[None])
    got = setup.world_nodes.visibility(setup.occlusion, one)
    own = setup.occlusion.sampled_visibility(surface.points[:1], surface.n_shading[:1], skip=surface.gid[:1])
    np.testing.assert_array_equal(got, own)
