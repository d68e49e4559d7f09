"""The screen-space truth: what a box pixel filter of width 1 converges to.

The target of a pixel P is ``(1/|P|) * integral over P of L(x, y)``, L being what the
camera ray through (x, y) sees (Cycles: Film > Pixel Filter Box 1 px, converged). The
bench builds it by supersampling with *exact* per-sub-pixel texture filtering:

* each pixel is split into F x F sub-pixels; every sub-pixel is rendered with the
  ``exact`` filter (the exact average of the piecewise-constant texture over the
  sub-pixel's centred, analytically linearised footprint: its texture error is second
  order in the sub-pixel size) and its coverage, occlusion and shading are taken at the
  sub-pixel centre; the F x F values are box-averaged (float64);
* the base level renders the whole frame at ``base`` and compares it with the level
  below (``base / 2``, or the 1-sample render the caller already has). Every pixel where
  the two differ by more than ``threshold`` (any channel), grown by one pixel, is
  refined: the blocks of ``block`` x ``block`` pixels holding such pixels are rendered
  again at ``refine`` and ``refine / 2`` sub-pixels per side (through a camera whose
  pixel grid is exactly that block's sub-grid: :func:`window_camera`). Blocks around
  partially covered pixels (silhouettes against the world, where coverage counted at
  sub-pixel centres converges only as 1/F) go to ``edge_refine`` and ``edge_refine / 2``;
* the residual is stated, not assumed: per pixel, the difference between the finest
  level used there and the level below it (:attr:`ScreenTruth.next_level`). Texture
  and perspective errors converge as 1/F^2 and coverage of an edge as about 1/F, so the
  difference between two levels bounds the finer level's error in either case (for 1/F
  convergence the error of level F is about the difference; for 1/F^2 about a third).

Nothing here is exact in the closed-form sense: a pixel's coverage is counted at F x F
sub-pixel centres. Where a surface covers the whole pixel and the camera is
orthographic the base level is exact (the map is affine, the exact filter integrates
it), elsewhere the figures are converged to the stated residual.

The footprint clamp of the renderer (:data:`parasat.raster.MAX_FOOTPRINT_UV`, 64 texture
periods per pixel) applies per sub-pixel, so sub-pixels reach 64 x F periods per pixel
before it acts.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..camera import camera_to_pixel_affine, sensor_fit_resolved
from ..render import render
from ..scene import Camera, Scene

#: Sub-pixels per side of the base level, of the refined blocks and of the blocks around
#: partially covered pixels (full bench).
DEFAULT_BASE, DEFAULT_REFINE, DEFAULT_EDGE_REFINE = 2, 4, 16
#: A pixel is refined when its base level and the level below differ by more than this (any channel).
DEFAULT_THRESHOLD = 1e-3
#: The render options of every sub-pixel render: one coverage sample and one footprint per
#: sub-pixel (no exact edge fragments, no perspective split), so the truth is counted at
#: sub-pixel centres as described above and stays independent of the renderer's own edge
#: and split paths that the bench measures against it.
SUBPIXEL_RENDER = {"edges": False, "split": False}
#: Side of the refined blocks and of the edge blocks, in pixels.
DEFAULT_BLOCK, DEFAULT_EDGE_BLOCK = 16, 8


@dataclass
class ScreenTruth:
    """A screen-space truth image and its stated residual.

    Attributes
    ----------
    image : ndarray float64 (H, W, 4)
        Linear RGBA, row 0 = bottom, RGB premultiplied by alpha (transparent film):
        the box average of what the camera sees, alpha = covered fraction.
    next_level : ndarray float64 (H, W, 4)
        The same pixels at the next coarser level (F / 2 sub-pixels per side where the
        truth used F): ``image - next_level`` is the per-pixel residual estimate.
    factor : ndarray int64 (H, W), sub-pixels per side used at each pixel.
    seconds : float, wall time of all renders.
    info : dict, JSON-ready: ``base``, ``refine``, ``threshold``, ``block``,
        ``refined_pixels``, ``refined_blocks``, ``subpixels`` (sub-pixel samples
        rendered in total).
    """

    image: np.ndarray
    next_level: np.ndarray
    factor: np.ndarray
    seconds: float
    info: dict = field(default_factory=dict)


def window_camera(cam: Camera, x0: int, y0: int, x1: int, y1: int, factor: int) -> Camera:
    """A camera whose image is the pixel window ``[x0, x1) x [y0, y1)`` of *cam*'s, at
    *factor* x the resolution.

    Pixel (i, j) of the new camera covers ``[x0 + i / factor, x0 + (i + 1) / factor) x
    [y0 + j / factor, ...)`` of *cam*'s pixel grid (row 0 at the bottom in both). The
    new camera has a HORIZONTAL sensor fit, the same lens, pixel aspect, clip range and
    transform, and sensor width and shift chosen so that its camera-to-pixel map equals
    *cam*'s map scaled by *factor* and shifted by the window origin (checked against
    :func:`parasat.camera.camera_to_pixel_affine` to 1e-9 of a pixel).

    Parameters
    ----------
    cam : Camera
    x0, y0, x1, y1 : int, window in *cam*'s pixels (``x0 < x1``, ``y0 < y1``, inside the image).
    factor : int >= 1, sub-pixels per pixel side.

    Returns
    -------
    Camera

    Raises
    ------
    ValueError
        On an empty or out-of-frame window, or if the constructed camera does not
        reproduce the map (a camera model this function does not handle).
    """
    w, h = int(cam.resolution_x), int(cam.resolution_y)
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h) or int(factor) != factor or factor < 1:
        raise ValueError(f"window [{x0}, {x1}) x [{y0}, {y1}) at factor {factor} is not inside the "
                         f"{w} x {h} image (or factor is not an integer >= 1)")
    f = int(factor)
    sx, ox, sy, oy = camera_to_pixel_affine(cam)
    nw, nh = (x1 - x0) * f, (y1 - y0) * f
    ycor = cam.pixel_aspect_y / cam.pixel_aspect_x
    # HORIZONTAL fit: sx' = nw * lens / sensor' (perspective) or nw / ortho_scale' (orthographic);
    # ox' = nw / 2 - shift_x' * nw; oy' = nh / 2 - shift_y' * nw / ycor
    shift_x = (nw / 2.0 - f * (ox - x0)) / nw
    shift_y = (nh / 2.0 - f * (oy - y0)) * ycor / nw
    kw = dict(resolution_x=nw, resolution_y=nh, sensor_fit="HORIZONTAL", shift_x=shift_x, shift_y=shift_y)
    if cam.type == "ORTHO":
        kw["ortho_scale"] = nw / (f * sx)
    else:
        kw["sensor_width"] = nw * cam.lens / (f * sx)
    out = dataclasses.replace(cam, **kw)
    got = np.array(camera_to_pixel_affine(out))
    want = np.array([f * sx, f * (ox - x0), f * sy, f * (oy - y0)])
    if sensor_fit_resolved(out) != "HORIZONTAL" or not np.allclose(got, want, rtol=1e-9, atol=1e-9 * max(nw, nh)):
        raise ValueError(f"window camera does not reproduce the pixel map ({got} != {want})")
    return out


def _render_box(scene: Scene, factor: int, window=None) -> np.ndarray:
    """``exact`` render (:data:`SUBPIXEL_RENDER`: one sample per sub-pixel) at *factor*
    sub-pixels per side (of *window* ``(x0, y0, x1, y1)`` or the whole frame), box-averaged
    to pixels, float64 RGBA."""
    cam = scene.camera
    if window is None:
        window = (0, 0, int(cam.resolution_x), int(cam.resolution_y))
    x0, y0, x1, y1 = window
    sub = dataclasses.replace(scene, camera=window_camera(cam, x0, y0, x1, y1, factor))
    img = render(sub, "exact", magnification="filter", **SUBPIXEL_RENDER).image
    f = int(factor)
    return img.reshape(y1 - y0, f, x1 - x0, f, 4).mean(axis=(1, 3), dtype=np.float64)


def coverage_boundary(alpha: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Pixels a silhouette against the world may cross: partially covered (``eps < alpha <
    1 - eps``) or with a 4-neighbour of different coverage (an edge that passes between the
    sub-pixel centres leaves no partial value, only a step between neighbours)."""
    a = np.asarray(alpha, dtype=np.float64)
    out = (a > eps) & (a < 1.0 - eps)
    dy = np.abs(np.diff(a, axis=0)) > eps
    dx = np.abs(np.diff(a, axis=1)) > eps
    out[1:] |= dy
    out[:-1] |= dy
    out[:, 1:] |= dx
    out[:, :-1] |= dx
    return out


def _grow(mask: np.ndarray) -> np.ndarray:
    """*mask* dilated by one pixel (3 x 3)."""
    m = mask.copy()
    m[1:] |= mask[:-1]
    m[:-1] |= mask[1:]
    n = m.copy()
    n[:, 1:] |= m[:, :-1]
    n[:, :-1] |= m[:, 1:]
    return n


@dataclass(frozen=True)
class TruthLevels:
    """The supersampling levels and refinement of :func:`screen_truth`.

    Attributes
    ----------
    base : int >= 2, even; sub-pixels per side of the whole-frame level.
    refine : int >= base, even; sub-pixels per side in the refined blocks (``refine ==
        base`` switches this refinement off).
    edge_refine : int >= base, even; sub-pixels per side in blocks around silhouettes
        against the world (:func:`coverage_boundary` of the base level or the level below,
        grown by one pixel), where coverage converges only as 1/F.
    threshold : float, refine where the base level and the one below differ by more.
    block, edge_block : int, side of the refined blocks in pixels.
    """

    base: int = DEFAULT_BASE
    refine: int = DEFAULT_REFINE
    edge_refine: int = DEFAULT_EDGE_REFINE
    threshold: float = DEFAULT_THRESHOLD
    block: int = DEFAULT_BLOCK
    edge_block: int = DEFAULT_EDGE_BLOCK


def screen_truth(scene: Scene, levels: Optional[TruthLevels] = None, *, one_sample: Optional[np.ndarray] = None,
                 progress: Optional[Callable[[str], None]] = None) -> ScreenTruth:
    """The screen-space truth of *scene* (see the module docstring).

    Parameters
    ----------
    scene : Scene
        Rendered as given (the bench passes a transparent film, so alpha = coverage).
        Its textures' tables are built once and reused by every level.
    levels : TruthLevels or None
        Sub-pixel levels, refinement threshold and block sizes (None: the defaults).
    one_sample : ndarray (H, W, 4) or None
        The 1-sample ``exact`` render (``magnification="filter"``) when ``base == 2``
        and the caller has it; rendered here otherwise.
    progress : callable(str) or None, told after each level.

    Returns
    -------
    ScreenTruth

    Raises
    ------
    ValueError
        On bad levels.
    """
    levels = levels or TruthLevels()
    _check_levels(levels)
    base, refine, edge_refine = levels.base, levels.refine, levels.edge_refine
    threshold, block, edge_block = levels.threshold, levels.block, levels.edge_block
    t0 = time.perf_counter()
    cam = scene.camera
    w, h = int(cam.resolution_x), int(cam.resolution_y)
    top = _render_box(scene, base)
    if base == 2 and one_sample is not None:
        below = np.asarray(one_sample, dtype=np.float64)
    else:
        below = _render_box(scene, base // 2)
    subpixels = w * h * (base * base + (base // 2) ** 2)
    if progress is not None:
        progress(f"truth {base}x{base}")
    factor = np.full((h, w), base, dtype=np.int64)
    image, next_level = top.copy(), below.copy()
    flagged = _grow(np.abs(top - below).max(axis=2) > threshold)
    edges = _grow(coverage_boundary(top[..., 3]) | coverage_boundary(below[..., 3]))
    counts = {}
    for level, region, side in ((refine, flagged, block), (edge_refine, edges, edge_block)):
        n = 0
        if level > base:
            n, more = _refine_blocks(scene, level, region, side, (image, next_level, factor))
            subpixels += more
            if progress is not None:
                progress(f"truth {level}x{level} in {n} blocks")
        counts[level] = n
    info = {"base": int(base), "refine": int(refine), "edge_refine": int(edge_refine), "threshold": float(threshold),
            "block": int(block), "edge_block": int(edge_block), "flagged_pixels": int(flagged.sum()),
            "edge_pixels": int(edges.sum()),
            "pixels_by_factor": {str(int(f)): int((factor == f).sum()) for f in np.unique(factor)},
            "subpixels": int(subpixels)}
    return ScreenTruth(image=image, next_level=next_level, factor=factor, seconds=time.perf_counter() - t0, info=info)


def _check_levels(levels: TruthLevels) -> None:
    """ValueError unless the levels are even, base >= 2, refinements >= base, blocks >= 1."""
    base, refine, edge_refine = levels.base, levels.refine, levels.edge_refine
    block, edge_block = levels.block, levels.edge_block
    if (base < 2 or base % 2 or refine < base or refine % 2 or edge_refine < base or edge_refine % 2
            or block < 1 or edge_block < 1):
        raise ValueError(f"screen_truth needs even base >= 2, even refine and edge_refine >= base and blocks >= 1 "
                         f"(got base={base}, refine={refine}, edge_refine={edge_refine}, block={block}, "
                         f"edge_block={edge_block})")


def _refine_blocks(scene: Scene, level: int, region, side: int, planes) -> tuple:
    """Re-render at *level* x *level* (and half that) every *side*-pixel block that holds
    a pixel of *region* and a pixel below *level*, into ``planes = (image, next_level,
    factor)`` in place; returns ``(blocks rendered, sub-pixels rendered)``."""
    image, next_level, factor = planes
    h, w = factor.shape
    n = subpixels = 0
    for by in range(0, h, side):
        for bx in range(0, w, side):
            y1, x1 = min(h, by + side), min(w, bx + side)
            if not region[by:y1, bx:x1].any() or (factor[by:y1, bx:x1] >= level).all():
                continue
            win = (bx, by, x1, y1)
            image[by:y1, bx:x1] = _render_box(scene, level, win)
            next_level[by:y1, bx:x1] = _render_box(scene, level // 2, win)
            factor[by:y1, bx:x1] = level
            n += 1
            subpixels += (y1 - by) * (x1 - bx) * (level * level + (level // 2) ** 2)
    return n, subpixels


def over_world(image: np.ndarray, world_color) -> np.ndarray:
    """What the viewer sees: premultiplied RGBA (H, W, 4) composited over the opaque
    *world_color* (3,), as RGB (H, W, 3): ``rgb + world * (1 - alpha)``."""
    img = np.asarray(image, dtype=np.float64)
    return img[..., :3] + np.asarray(world_color, dtype=np.float64)[None, None, :] * (1.0 - img[..., 3:4])


def seen_mask(truth_alpha: np.ndarray) -> np.ndarray:
    """The pixels where the scene's surfaces are seen: truth coverage > 0, grown by one
    pixel (so a renderer's misplaced edge pixels count too)."""
    return _grow(np.asarray(truth_alpha) > 0)


def edge_mask(truth_alpha: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Partially covered pixels (silhouettes against the world): ``eps < alpha < 1 - eps``."""
    a = np.asarray(truth_alpha)
    return (a > eps) & (a < 1.0 - eps)
