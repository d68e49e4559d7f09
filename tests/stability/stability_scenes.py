"""Scene builders for the stability suite's full renders (parasat.render.render).

The expected images are derived independently of the renderer: orthographic cameras
give every pixel the same, exactly known, affine screen-to-UV map, so the expected
pixel is ``parasat.filter_footprints`` on the analytically known footprint.

Blender's orthographic camera with sensor fit AUTO and square pixels: the larger
image dimension spans ``ortho_scale`` world units; pixel (i, j) has its centre at
camera-space x = ((i + 0.5) / W - 1/2) * ortho_scale * W / D, y = ((j + 0.5) / H - 1/2)
* ortho_scale * H / D, with D = max(W, H); the camera looks down its local -Z.
"""
from __future__ import annotations

import numpy as np

import parasat
from parasat.scene import Camera, ImageTexture, Material, Mesh, Scene

#: The renderer's default per-entry footprint clamp (UV per pixel), documented in
#: parasat.raster: each Jacobian column is scaled down, keeping its direction, until no
#: entry exceeds it.
RENDER_MAX_FOOTPRINT = 64.0


def ortho_camera(res_x, res_y, ortho_scale, clip_start=0.01, clip_end=1e6, matrix=None):
    return Camera(matrix_world=np.eye(4) if matrix is None else matrix, type="ORTHO", ortho_scale=ortho_scale,
                  clip_start=clip_start, clip_end=clip_end, resolution_x=res_x, resolution_y=res_y)


def persp_camera(res_x, res_y, matrix, lens=35.0, clip_start=0.1, clip_end=1e4):
    return Camera(matrix_world=matrix, type="PERSP", lens=lens, sensor_width=36.0, sensor_fit="AUTO",
                  clip_start=clip_start, clip_end=clip_end, resolution_x=res_x, resolution_y=res_y)


def ortho_pixel_centres(cam):
    """Camera-space (x, y) of every pixel centre, arrays (H, W), row 0 at the bottom."""
    w, h = cam.resolution_x, cam.resolution_y
    d = max(w, h)
    i = np.arange(w) + 0.5
    j = np.arange(h) + 0.5
    x = (i / w - 0.5) * cam.ortho_scale * w / d
    y = (j / h - 0.5) * cam.ortho_scale * h / d
    return np.meshgrid(x, y)  # (H, W) each


def quad(name, corners, uvs, material=0):
    """Two triangles (0, 1, 2), (0, 2, 3) over four corners with per-corner UVs."""
    corners = np.asarray(corners, dtype=np.float64)
    uvs = np.asarray(uvs, dtype=np.float64)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    return Mesh(name=name, positions=corners, triangles=tris, uvs=uvs[tris], material_index=[material, material])


def textured(tex, name="tex"):
    return Material(name=name, image=ImageTexture(texture=tex, interpolation="Closest"), shading="EMISSION")


def render(scene, method="msat", **kw):
    from parasat.render import render as _render
    return _render(scene, method=method, **kw)


def clamp_columns(jac, limit=RENDER_MAX_FOOTPRINT):
    """The renderer's documented clamp: scale each Jacobian column (keeping its
    direction) until neither entry exceeds ``limit`` UV per pixel."""
    jac = np.array(jac, dtype=np.float64)
    for col in range(2):
        m = np.abs(jac[..., :, col]).max(axis=-1)
        s = np.where(m > limit, limit / np.where(m > 0, m, 1.0), 1.0)
        jac[..., :, col] *= s[..., None]
    return jac


def tilted_plane_scene(theta_deg, phi, tex, res=(32, 24), ortho_scale=1.0, uv_scale=1.0, depth=None):
    """An orthographic view of a plane at theta_deg between the view axis and its normal.

    The plane passes through (0, 0, -D) and is spanned by e1 = (1, 0, 0) and
    e2 = (0, cos theta, -sin theta); the pixel centre (x, y) sees the plane point
    a = x, b = y / cos theta. The texture coordinates are uv = uv_scale R(phi) (a, b) +
    (0.3, 0.1), so every pixel has the same Jacobian
    J = uv_scale R(phi) diag(1, 1 / cos theta) * pixel size (world units per pixel).
    Returns (scene, uv (H, W, 2), J (2, 2)).
    """
    th = np.deg2rad(theta_deg)
    ct, st = np.cos(th), np.sin(th)
    cam = ortho_camera(res[0], res[1], ortho_scale)
    x, y = ortho_pixel_centres(cam)
    half_w = 0.5 * ortho_scale * res[0] / max(res)
    half_h = 0.5 * ortho_scale * res[1] / max(res)
    a_max = 1.5 * half_w
    b_max = 1.5 * half_h / ct
    d = depth if depth is not None else 2.0 * b_max * st + 10.0
    cam.clip_end = 4.0 * d + 10.0
    rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    off = np.array([0.3, 0.1])
    ab = np.array([[-a_max, -b_max], [a_max, -b_max], [a_max, b_max], [-a_max, b_max]])
    corners = np.array([[a, b * ct, -d - b * st] for a, b in ab])
    uvs = uv_scale * ab @ rot.T + off
    scene = Scene(camera=cam, meshes=[quad("plane", corners, uvs)], materials=[textured(tex)],
                  world_color=np.array([0.25, 0.5, 0.75]))
    uv = uv_scale * np.stack([x, y / ct], axis=-1) @ rot.T + off
    pixel = ortho_scale / max(res)
    jac = uv_scale * rot @ np.diag([1.0, 1.0 / ct]) * pixel
    return scene, uv, jac


def expected_image(tex, uv, jac, method, clamp=True):
    """RGB the renderer must produce for an EMISSION plane with constant footprint J."""
    h, w = uv.shape[:2]
    j = clamp_columns(jac) if clamp else jac
    vals = parasat.filter_footprints(tex, uv.reshape(-1, 2), np.broadcast_to(j, (h * w, 2, 2)), method=method)
    return vals.reshape(h, w, -1)
