"""Run by tests/render/test_forked.py in a fresh interpreter (no bpy, no threads, so
render() may fork): renders with processes=1 and 2 and prints what the test checks,
as JSON on the last line of stdout."""
import json
import os
import sys
import warnings

import numpy as np

import parasat.render as R
from parasat.scenes import builtin

RES, TILE = (192, 144), 32  # 6 x 5 tiles


def stats_of(result):
    return {k: v for k, v in result.stats.items() if k not in ("seconds_by_stage", "world_rays", "tables_built",
                                                                "tables_existing")}


def compare(name, **kw):
    fresh = builtin(name, RES)
    marks = []
    # two processes first: the world-visibility cache (shared by scenes of the same
    # meshes) is empty, so the workers trace the world rays and send the cache back
    two = R.render(fresh, "msat", tile_size=TILE, processes=2, progress=marks.append, **kw)
    again = R.render(fresh, "msat", tile_size=TILE, processes=2, **kw)
    one = R.render(builtin(name, RES), "msat", tile_size=TILE, processes=1, **kw)
    s1, s2 = stats_of(one), stats_of(two)
    return {"identical": bool(np.array_equal(one.image, two.image)), "again_identical":
            bool(np.array_equal(one.image, again.image)), "processes": [one.processes, two.processes],
            "stats_differ": sorted(k for k in set(s1) | set(s2) if s1.get(k) != s2.get(k)),
            "edge_pixels": int(two.stats.get("edge_pixels", 0)), "pixels_split": int(two.stats["pixels_split"]),
            "tables": [sorted(one.stats["tables_built"]), sorted(two.stats["tables_built"]),
                       again.stats["tables_built"], sorted(again.stats["tables_existing"])],
            "stages": [sorted(one.stats["seconds_by_stage"]), sorted(two.stats["seconds_by_stage"])],
            "progress": marks, "world_rays": [two.stats["world_rays"], again.stats["world_rays"]]}


def _render_with(scene, index, action):
    """Render *scene* on 2 processes with ``action()`` run in the worker that renders
    tile *index*; return the error raised here as [type name, message], or None."""
    orig = R._render_tile

    def tile_fn(setup, tile, *args):
        if tile.index == index:
            action()
        return orig(setup, tile, *args)

    R._render_tile = tile_fn
    try:
        R.render(scene, "msat", tile_size=TILE, processes=2)
        return None
    except Exception as exc:  # noqa: BLE001 - reported to the test
        return [type(exc).__name__, str(exc)]
    finally:
        R._render_tile = orig


def _fail():
    raise R.SceneError("tile 5 cannot be rendered")


def worker_failures():
    scene = builtin("checker-plane", RES)
    out = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _render_with(scene, 3, lambda: warnings.warn("tile 3 says hello", RuntimeWarning))
    out["warnings"] = [str(w.message) for w in caught if "tile 3" in str(w.message)]
    out["error"] = _render_with(scene, 5, _fail)
    out["died"] = _render_with(scene, 4, lambda: os._exit(3))  # as a worker killed mid-tile
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3

    try:
        R.render(scene, "msat", tile_size=TILE, processes=2, should_cancel=cancel)
        out["cancelled"] = None
    except R.RenderCancelled as exc:
        out["cancelled"] = str(exc)
    return out


if __name__ == "__main__":
    report = {"wood": compare("wood-cylinder"), "checker": compare("checker-plane", tolerance=0.03),
              "failures": worker_failures()}
    sys.stdout.write(json.dumps(report) + "\n")
