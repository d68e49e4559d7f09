"""Drive the real Blender 3.4 UI with simulated events (run by tests/gui/test_gui.py).

Run as ``blender --factory-startup --enable-event-simulate -P gui_driver.py -- ZIP OUT_JSON``
under a display server (Xvfb). Steps, each on a timer tick so Blender's event loop runs
between them:

1. install the add-on zip through the Preferences operators (Install..., then enable);
2. build a small textured scene; the Properties editor shows the Render tab, maximised;
3. find the *Render Active Mesh* button by hovering and pressing Ctrl+C (Blender copies
   an operator button's Python command), then click it and wait for the render;
4. click it again without moving the pointer (the button must be usable at once), on a
   large slow scene, and press Esc while it renders;
5. click it a third time on a small scene and wait; close the render window, set Render In to
   Image Editor and click a fourth time;
6. run the Full Plan button's operator from the Properties editor;
7. click Render Animation on 60 frames: it asks; Return confirms, Esc stops it;
8. copy the Info editor's reports and write what was seen to OUT_JSON.

The driver asserts nothing: the pytest side checks OUT_JSON. Any exception is written
there as ``error``; Blender quits in every case. With ``PARASAT_GUI_SHOT=FILE.png`` in
the environment it also saves a screenshot of the main window at the end.
"""
import json
import os
import sys
import time
import traceback

import bpy

ARGS = sys.argv[sys.argv.index("--") + 1:]
ZIP, OUT = ARGS[0], ARGS[1]
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "addon"))  # tests/addon: addon_helpers

RESULT = {}
bpy.context.preferences.view.show_splash = False  # a splash screen would take the first clicks


def wm():
    return bpy.context.window_manager


def main_window():
    return wm().windows[0]


def area_of(window, kind):
    areas = [a for a in window.screen.areas if a.type == kind]
    return max(areas, key=lambda a: a.width * a.height) if areas else None


def region_of(area, kind="WINDOW"):
    return [r for r in area.regions if r.type == kind][0]


def override(window, area):
    return bpy.context.temp_override(window=window, area=area, region=region_of(area))


def operators_module():
    return sys.modules["parasat_addon.operators"]


def record_modal_starts() -> list:
    """The class names of the operators that begin a modal run from now on, in order
    (``operators.begin_modal`` wrapped: the invoke path calls it by its module name)."""
    module = operators_module()
    starts = []
    original = module.begin_modal

    def recording(operator, context):
        starts.append(type(operator).__name__)
        return original(operator, context)

    module.begin_modal = recording
    return starts


def wait_until(what, condition, timeout, step=0.1):
    """Generator: yield *step* until condition() (or *timeout* seconds: then raise, naming *what*)."""
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > timeout:
            raise TimeoutError(f"waited {timeout} s for {what}")
        yield step


def click(window, x, y):
    window.event_simulate(type="LEFTMOUSE", value="PRESS", x=x, y=y)
    window.event_simulate(type="LEFTMOUSE", value="RELEASE", x=x, y=y)


def find_button(window, region, command):
    """Generator: hover each row of *region* from the bottom up, press Ctrl+C, and stop
    where the clipboard holds *command*; the position is put in RESULT['button']."""
    x = region.x + region.width // 2
    for y in range(region.y + 8, region.y + region.height - 8, 8):
        window.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
        yield 0.1
        wm().clipboard = ""
        window.event_simulate(type="C", value="PRESS", x=x, y=y, ctrl=True)
        window.event_simulate(type="C", value="RELEASE", x=x, y=y, ctrl=True)
        yield 0.15
        copied = wm().clipboard.strip()
        if copied.startswith("bpy.ops."):  # the buttons passed on the way, by operator
            RESULT.setdefault("buttons", {}).setdefault(copied.split("(")[0], [x, y])
        if copied.startswith(command):
            RESULT["button"] = [x, y]
            return
    raise LookupError(f"no button running {command} in the Properties editor")


def image_state(name="parasat_render"):
    """Size, ownership, a digest of the pixels and simple statistics of the render image."""
    import hashlib

    import numpy as np

    img = bpy.data.images.get(name)
    if img is None:
        return None
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, 4)
    return {"size": [w, h], "owned": bool(img.get("parasat_owned")), "digest": hashlib.sha1(px.tobytes()).hexdigest(),
            "covered": float((px[..., 3] > 0).mean()), "rgb_ptp": float(np.ptp(px[..., :3]))}


def shown_images():
    """(window index, area type, image name) of every Image Editor in every window."""
    out = []
    for i, window in enumerate(wm().windows):
        for area in window.screen.areas:
            if area.type == "IMAGE_EDITOR":
                image = area.spaces.active.image
                out.append([i, image.name if image is not None else None])
    return out


def reports_text():
    """Every report of the session, as the Info editor lists them (select all, copy)."""
    window = main_window()
    area = area_of(window, "DOPESHEET_EDITOR") or area_of(window, "TIMELINE") or window.screen.areas[-1]
    area.type = "INFO"
    with override(window, area):
        bpy.ops.info.select_all(action="SELECT")
        bpy.ops.info.report_copy()
    return wm().clipboard


def scene_at(resolution, method):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.parasat.method = method


def steps():
    # 1. install and enable through the Preferences operators (Install... from disk, tick the box)
    window = main_window()
    with bpy.context.temp_override(window=window):
        bpy.ops.preferences.addon_install(filepath=ZIP, overwrite=True)
        bpy.ops.preferences.addon_enable(module="parasat_addon")
    RESULT["enabled"] = "parasat_addon" in bpy.context.preferences.addons
    yield 0.2
    # 2. the scene: the default cube is left as it is (occluders off), a textured plane is rendered
    from addon_helpers import textured_scene

    textured_scene(resolution=(64, 48))
    scene_at((64, 48), "msat")
    props = area_of(window, "PROPERTIES")
    props.spaces.active.context = "RENDER"
    yield 0.5
    window = main_window()
    props = area_of(window, "PROPERTIES")
    region = region_of(props)
    for _ in range(60):  # scroll to the bottom of the Render tab, where the add-on's panel is
        window.event_simulate(type="WHEELDOWNMOUSE", value="PRESS", x=region.x + region.width // 2,
                              y=region.y + region.height // 2)
    yield 0.5
    yield from find_button(window, region, "bpy.ops.parasat.render(")
    x, y = RESULT["button"]
    op = operators_module().PARASAT_OT_render
    modal_starts = record_modal_starts()
    # 3. first render, by a click (a 64 x 48 render can finish between two polls of
    # op._running, so the modal start is recorded where the operator begins it)
    click(window, x, y)
    yield from wait_until("the first click to start a render", lambda: "PARASAT_OT_render" in modal_starts, 20)
    RESULT["running_seen"] = True
    yield from wait_until("the first render to finish", lambda: not op._running and image_state() is not None,
                          120)
    yield 0.5
    RESULT["first"] = {"image": image_state(), "shown": shown_images(), "windows": len(wm().windows),
                       "summary": bpy.context.scene.parasat.last_summary,
                       "plan_text": bpy.context.scene.parasat.last_plan_text}
    # 4. a second click at the same place, pointer not moved, on a slow scene; Esc while it renders
    window = main_window()
    scene_at((1600, 1200), "exact")
    click(window, x, y)
    yield from wait_until("the second click (pointer not moved) to start a render", lambda: op._running, 20)
    yield 0.2
    window.event_simulate(type="ESC", value="PRESS", x=x, y=y)
    window.event_simulate(type="ESC", value="RELEASE", x=x, y=y)
    yield from wait_until("the cancelled render to stop", lambda: not op._running, 120)
    yield 0.5
    RESULT["second"] = {"image": image_state()}
    # 5. a third click, pointer still not moved: the button is usable again after the cancel
    scene_at((40, 30), "point")
    click(window, x, y)
    yield from wait_until("the third click to render at 40 x 30",
                          lambda: image_state() is not None and image_state()["size"] == [40, 30]
                          and not op._running, 60)
    RESULT["third"] = {"image": image_state(), "shown": shown_images(), "windows": len(wm().windows)}
    # 5b. Render In = Image Editor, and no Image Editor open: the largest area shows the result
    with bpy.context.temp_override(window=wm().windows[1]):
        bpy.ops.wm.window_close()
    bpy.context.preferences.view.render_display_type = "AREA"
    yield 0.5
    scene_at((48, 36), "point")
    click(main_window(), x, y)
    yield from wait_until("the fourth click to render at 48 x 36",
                          lambda: image_state() is not None and image_state()["size"] == [48, 36]
                          and not op._running, 60)
    yield 0.3
    RESULT["fourth"] = {"shown": shown_images(), "windows": len(wm().windows),
                        "areas": sorted(a.type for a in main_window().screen.areas)}
    # 6. the Full Plan button's operator, invoked from the Properties editor as a click does
    window = main_window()
    with override(window, area_of(window, "PROPERTIES")):
        bpy.ops.parasat.show_plan("INVOKE_DEFAULT")
    yield 0.5
    RESULT["texts_shown"] = [area.spaces.active.text.name for w in wm().windows for area in w.screen.areas
                             if area.type == "TEXT_EDITOR" and area.spaces.active.text is not None]
    if os.environ.get("PARASAT_GUI_SHOT"):
        with override(main_window(), area_of(main_window(), "PROPERTIES")):
            bpy.ops.screen.screenshot(filepath=os.environ["PARASAT_GUI_SHOT"])
    # 7. Render Animation of more than 50 frames asks first: nothing runs until Return confirms; then Esc
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 60
    scene_at((320, 240), "msat")
    scene.parasat.animation_path = os.path.join(os.path.dirname(OUT), "anim", "f_####.exr")
    ax, ay = RESULT["buttons"]["bpy.ops.parasat.render_animation"]
    window = main_window()
    anim = operators_module().PARASAT_OT_render_animation
    window.event_simulate(type="MOUSEMOVE", value="NOTHING", x=ax, y=ay)
    yield 0.3
    click(window, ax, ay)
    yield 1.0
    RESULT["animation_before_confirm"] = anim._running
    window.event_simulate(type="RET", value="PRESS", x=ax, y=ay)
    window.event_simulate(type="RET", value="RELEASE", x=ax, y=ay)
    yield from wait_until("the confirmed animation to start", lambda: anim._running, 20)
    anim_dir = os.path.join(os.path.dirname(OUT), "anim")
    # Esc once the first frame is on disk (a fixed wait lost the race on a loaded machine)
    first_frame = os.path.join(anim_dir, "f_0001.exr")
    yield from wait_until("the first frame to be written", lambda: os.path.isfile(first_frame), 60)
    window.event_simulate(type="ESC", value="PRESS", x=ax, y=ay)
    window.event_simulate(type="ESC", value="RELEASE", x=ax, y=ay)
    yield from wait_until("the cancelled animation to stop", lambda: not anim._running, 120)
    RESULT["animation_files"] = sorted(os.listdir(anim_dir)) if os.path.isdir(anim_dir) else []
    RESULT["reports"] = reports_text()


_STEPS = steps()


def tick():
    try:
        return next(_STEPS)
    except StopIteration:
        pass
    except Exception:
        RESULT["error"] = traceback.format_exc()
    with open(OUT, "w") as fh:
        json.dump(RESULT, fh, indent=1)
    bpy.ops.wm.quit_blender()
    return None


bpy.app.timers.register(tick, first_interval=1.0)
