"""Small scenes whose images change inside pixels: shared by the core edge tests and
the Cycles agreement tests (tests/addon/test_edges_cycles.py)."""
import numpy as np

from parasat.scene import Camera, ImageTexture, Material, Mesh, Scene
from parasat.texture import Texture

RES = (40, 30)


def look_at(eye, target, up=(0.0, 0.0, 1.0)):
    """Camera-to-world matrix looking from *eye* at *target* (camera -Z forward, +Y up)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = r, u, -f, eye
    return m


def texture(seed=3, n=8):
    """A random n x n RGB texture, linear values in [0.1, 0.9]."""
    rng = np.random.default_rng(seed)
    return Texture(0.1 + 0.8 * rng.random((n, n, 3)), wrap="repeat", name=f"rand{seed}")


def textured(name, seed):
    return Material(name=name, image=ImageTexture(texture(seed), interpolation="Closest"), shading="EMISSION")


def quad(x0, x1, y0, y1, z=0.0, uv_scale=2.0, uv_offset=(0.0, 0.0)):
    """Positions (4, 3), triangles (2, 3) and per-corner UVs (2, 3, 2) of an axis-aligned quad at height z."""
    pos = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float64)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    uv = (pos[:, :2] - [x0, y0]) / max(x1 - x0, y1 - y0) * uv_scale + uv_offset
    return pos, tris, uv[tris]


def camera(resolution=RES, eye=(0.3, -2.6, 2.2), target=(0.0, 0.1, 0.0), lens=40.0, ortho=False):
    cam = Camera(matrix_world=look_at(eye, target), type="ORTHO" if ortho else "PERSP", lens=lens,
                 clip_start=0.05, clip_end=100.0, resolution_x=resolution[0], resolution_y=resolution[1])
    if ortho:
        cam.ortho_scale = 3.0
    return cam


def silhouette_scene(resolution=RES):
    """A textured quad inside the frame, seen in perspective against a black world."""
    pos, tris, uv = quad(-0.83, 0.91, -0.71, 0.77)
    mesh = Mesh("quad", pos, tris, uv)
    return Scene(camera=camera(resolution), meshes=[mesh], materials=[textured("tex", 3)],
                 world_color=np.zeros(3), film_transparent=True, name="silhouette")


def self_occlusion_scene(resolution=RES):
    """One mesh: a small quad raised above a big one, hiding part of it (and the world around)."""
    p0, t0, u0 = quad(-1.6, 1.6, -1.2, 1.7, z=0.0, uv_scale=3.0)
    p1, t1, u1 = quad(-0.37, 0.55, -0.43, 0.51, z=0.45, uv_scale=1.0, uv_offset=(0.31, 0.17))
    mesh = Mesh("two_layers", np.concatenate([p0, p1]), np.concatenate([t0, t1 + 4]), np.concatenate([u0, u1]))
    return Scene(camera=camera(resolution), meshes=[mesh], materials=[textured("tex", 5)],
                 world_color=np.zeros(3), film_transparent=True, name="self-occlusion")


def material_border_scene(resolution=RES):
    """A big quad filling the frame, split along a slanted line into a textured and a plain material."""
    x0, x1, y0, y1 = -3.0, 3.0, -2.5, 3.5
    # the border runs from (-0.4, -2.5) to (0.35, 3.5): four triangles, two per side
    a, b = (-0.4, y0), (0.35, y1)
    pos = np.array([[x0, y0, 0], [a[0], y0, 0], [b[0], y1, 0], [x0, y1, 0], [x1, y0, 0], [x1, y1, 0]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    uv = (pos[:, :2] - [x0, y0]) / 6.0 * 4.0
    mesh = Mesh("split", pos, tris, uv[tris], material_index=np.array([0, 0, 1, 1]))
    plain = Material(name="plain", base_color=np.array([0.9, 0.35, 0.1, 1.0]), shading="EMISSION")
    cam = camera(resolution, eye=(0.1, -2.2, 2.6), target=(0.0, 0.3, 0.0))
    return Scene(camera=cam, meshes=[mesh], materials=[textured("tex", 7), plain], world_color=np.zeros(3),
                 film_transparent=True, name="material-border")


def edge_mask(scene):
    """Pixels crossed by the scene's feature edges (what the Cycles tests compare): (H, W) bool."""
    from parasat import features

    cam = scene.camera
    seg = features.feature_segments(scene)
    cross = features.mark_pixels(seg, cam.resolution_x, cam.resolution_y)
    return features.pixel_reasons(cross, cam.resolution_x, cam.resolution_y) > 0
