"""Issue 27, causes M, N and O: what a scene file (or a texture) holds is typed and
ranged strictly.

M: ``"holdout": "false"`` (or ``[true, false]``, ``0.5``) and ``"film_transparent":
"no"`` were coerced with ``bool()``: the mesh became a holdout, the film transparent.
N: UDIM tile ``"999"`` was accepted (the tiles were set after the 1001-2000 check).
O: texel alpha -1 and 2 gave RGB out of range (-0.999 to 1.96) in the output.
Now each is refused: ``parasat render`` exits 2 with one line naming the field, and
writes nothing.
"""
import json

import numpy as np
import pytest

from parasat.imageio import write_exr
from parasat.scene import ImageTexture, Mesh, Scene
from parasat.texture import Texture

from hostile_helpers import assert_clean_error, child_processes, run_cli, save_scene


def rewrite_header(path, edit):
    """Change the JSON header of the scene file *path* in place with ``edit(header)``."""
    with np.load(path) as data:
        arrays = dict(data)
    header = json.loads(bytes(arrays["header"]).decode("utf-8"))
    edit(header)
    arrays["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def render_file(capsys, path, out):
    """``parasat render PATH -q --out OUT`` in-process; checks it left no child process."""
    before = child_processes()
    result = run_cli(capsys, "render", path, "-q", "--out", out)
    assert child_processes() == before
    return result


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def edit(header):
        node = header
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return edit


@pytest.mark.parametrize("edit, needle", [
    (_set("meshes", 0, "holdout", "false"), "mesh 0 holdout must be true or false, got 'false'"),
    (_set("meshes", 0, "holdout", [True, False]), "mesh 0 holdout must be true or false, got [True, False]"),
    (_set("meshes", 0, "holdout", 0.5), "mesh 0 holdout must be true or false, got 0.5"),
    (_set("meshes", 0, "holdout", 1), "mesh 0 holdout must be true or false, got 1"),
    (_set("meshes", 0, "visible_camera", "false"), "mesh 0 visible_camera must be true or false, got 'false'"),
    (_set("meshes", 0, "visible_shadow", 0), "mesh 0 visible_shadow must be true or false, got 0"),
    (_set("film_transparent", "no"), "film_transparent must be true or false, got 'no'"),
    (_set("materials", 0, "glossy_multiscatter", "yes"), "material 0 glossy_multiscatter must be true or false"),
    (_set("materials", 0, "shading", "emission"), "material 0 shading must be one of EMISSION, DIFFUSE, PRINCIPLED"),
    (_set("materials", 0, "texture_alpha", True), "material 0 texture_alpha must be one of TRANSPARENCY"),
    (_set("materials", 0, "image", "interpolation", "Cubic"), "interpolation must be one of Closest, Linear"),
    (_set("materials", 0, "image", "alpha_mode", "straight"), "alpha_mode must be one of STRAIGHT, PREMULTIPLIED"),
    (_set("camera", "type", ["PERSP"]), "camera type must be one of PERSP, ORTHO"),
    (_set("camera", "sensor_fit", "auto"), "camera sensor_fit must be one of AUTO, HORIZONTAL, VERTICAL"),
])
def test_scene_file_flags_and_enumerations_are_typed_strictly(tmp_path, capsys, edit, needle):
    path = save_scene(tmp_path, lambda s: None)
    rewrite_header(path, edit)
    code, _, err = render_file(capsys, path, tmp_path / "o.exr")
    assert_clean_error(code, err, f"cannot read scene {path}", needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.npz"]


def test_json_booleans_still_load(tmp_path, capsys):
    """The strict check accepts what save_scene writes: true/false (holdout, film)."""
    path = save_scene(tmp_path, lambda s: setattr(s, "film_transparent", True))
    rewrite_header(path, _set("meshes", 0, "holdout", False))
    assert Scene.load(path).film_transparent is True
    code, _, err = render_file(capsys, path, tmp_path / "o.exr")
    assert code == 0, err


def test_the_mesh_api_refuses_a_string_holdout():
    with pytest.raises(ValueError, match="holdout must be True or False, got 'false'"):
        Mesh("m", np.zeros((3, 3)), [[0, 1, 2]], np.zeros((1, 3, 2)), holdout="false")
    assert Mesh("m", np.zeros((3, 3)), [[0, 1, 2]], np.zeros((1, 3, 2)), holdout=np.bool_(True)).holdout is True


def _udim(scene):
    """Make the checker a UDIM image of tiles 1001 and 1002."""
    image = next(m.image for m in scene.materials if m.image is not None)
    image.udim_tiles = {1001: ImageTexture(image.texture), 1002: ImageTexture(image.texture)}


@pytest.mark.parametrize("number", ["999", "2001", "1001.5", "abc", "-1001"])
def test_udim_tile_numbers_in_a_scene_file_are_checked(tmp_path, capsys, number):
    path = save_scene(tmp_path, _udim)

    def edit(header):
        tiles = header["materials"][0]["image"]["udim_tiles"]
        tiles[number] = tiles.pop("1002")
    rewrite_header(path, edit)
    code, _, err = render_file(capsys, path, tmp_path / "o.exr")
    assert_clean_error(code, err, f"UDIM tile numbers must be integers 1001..2000, got {number!r}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.npz"]


def test_udim_tiles_are_checked_whenever_they_are_set():
    tex = Texture(np.ones((2, 2, 3)))
    image = ImageTexture(tex)
    for bad in ({999: ImageTexture(tex)}, {"1001": ImageTexture(tex)}, {True: ImageTexture(tex)}, {}):
        with pytest.raises(ValueError, match="udim_tiles must be a non-empty dict|UDIM tile numbers must be integers"):
            image.udim_tiles = bad
    with pytest.raises(ValueError, match="got 999"):
        ImageTexture(tex, udim_tiles={999: ImageTexture(tex)})
    image.udim_tiles = {np.int64(1001): ImageTexture(tex), 1011: ImageTexture(tex)}
    assert sorted(image.udim_tiles) == [1001, 1011]
    image.udim_tiles = None


def _alpha_texture(low, high):
    """An 8 x 8 float RGBA texture, grey, whose alpha runs from *low* to *high*."""
    px = np.full((8, 8, 4), 0.5)
    px[:, :, 3] = np.linspace(low, high, 64).reshape(8, 8)
    return px


def _put_alpha_texture(low, high, use="TRANSPARENCY"):
    def edit(scene):
        mat = next(m for m in scene.materials if m.image is not None)
        mat.image = ImageTexture(Texture(_alpha_texture(low, high), wrap="repeat", name="alpha"))
        mat.texture_alpha = use
    return edit


@pytest.mark.parametrize("use", ["TRANSPARENCY", "ASSOCIATED"])
def test_texel_alpha_outside_0_1_is_refused_where_it_is_used(tmp_path, capsys, use):
    path = save_scene(tmp_path, _put_alpha_texture(-1.0, 2.0, use))
    code, _, err = render_file(capsys, path, tmp_path / "o.exr")
    assert_clean_error(code, err, "texture 'alpha'", f"(texture_alpha {use})", "have alpha outside [0, 1]",
                       "from -1 to 2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.npz"]


def test_alpha_is_free_where_the_material_ignores_it(tmp_path, capsys):
    """texture_alpha STRAIGHT: the fourth channel is not an opacity, any value renders."""
    path = save_scene(tmp_path, _put_alpha_texture(-1.0, 2.0, "STRAIGHT"))
    code, _, err = render_file(capsys, path, tmp_path / "o.exr")
    assert code == 0, err


def test_texture_file_with_alpha_outside_0_1_is_refused(tmp_path, capsys):
    """The same texels as an EXR ``--texture``: refused by ``parasat render`` and by
    ``render-batch`` before any task (its --texture is checked once, on the client)."""
    tex = tmp_path / "alpha.exr"
    write_exr(tex, _alpha_texture(-1.0, 2.0))
    code, _, err = run_cli(capsys, "render", "--scene", "checker-plane", "--res", 64, 48, "-q", "--texture", tex,
                           "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "have alpha outside [0, 1]")
    scene = save_scene(tmp_path, lambda s: None)
    code, _, err = run_cli(capsys, "render-batch", scene, "--out-dir", tmp_path / "out", "-q", "--texture", tex)
    assert_clean_error(code, err, "have alpha outside [0, 1]")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["alpha.exr", "scene.npz"]
