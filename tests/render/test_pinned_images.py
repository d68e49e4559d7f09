"""The built-in scenes' images are pinned bit for bit (issue 11: the layout redesign changes no
behaviour).

Each case renders one of :data:`parasat.scenes.NAMES` at a small resolution with one filter
setting through :func:`parasat.render.render` and compares the SHA-256 of the float32 RGBA image
bytes (row 0 = bottom, C order) with the stored digest. The digests were recorded on commit
00546f3 (main before the layout change), on this machine's numpy; a deliberate change of a
filter's or the renderer's output must re-record them and say so in the commit.
wood-cylinder's and rock-terrain's were re-recorded for issue 12 (branch shading): DIFFUSE
surfaces are now lit by the world colour as in Cycles, with world occlusion, and rock-terrain
(not convex) gets sun shadows on itself; checker-plane (EMISSION) is unchanged.

rock-terrain's exact and quad-truth cases run at 16 x 12 (the exact integrator's cost grows
with the footprint rows, which are long there); checker-plane at 192 x 144 has magnified
foreground pixels, so it pins the bilinear split of magnified footprints.
"""
import hashlib

import numpy as np
import pytest

from parasat.render import render
from parasat.scenes import builtin

PINNED = {
    ('checker-plane', (96, 72), 'msat', ()):
        "0e8f34aec4a52c945fea996f8aecee2287d9aa4fb496e5ecf3e027355b235dca",
    ('checker-plane', (96, 72), 'msat', (('k', 0.7), ('subdivisions', (4, 2)))):
        "2f31d4c96ce8603bb9ca5b7ef087082a97b724b51ea2e62c583e4377c0fcd974",
    ('checker-plane', (96, 72), 'msat', (('tolerance', 0.02),)):
        "aba56356e3586ad098a5aa30ff5bece14ecd861e0b3be71c0d2fd9b9f76ef65b",
    ('checker-plane', (96, 72), 'sat', ()):
        "c56858241a90119b65f83b2478a7c91e955fe64c439a6895a077a48365732c30",
    ('checker-plane', (96, 72), 'exact', ()):
        "7a48dfcdecfc509dee80a2a8ee7b4cda28c8df4bff32abb66b5c677d25c6107e",
    ('checker-plane', (96, 72), 'ewa', ()):
        "67d9f6ca351b68f957b9ec6f9d69fb91257d47eab092ee3651730bb2ac040b8c",
    ('checker-plane', (96, 72), 'mipmap', ()):
        "770416a5dbbaca56326c3376438e011f0948edc82c2f4b8cdd29fd471f96191d",
    ('checker-plane', (96, 72), 'bilinear', ()):
        "03b55ffc8ba018c2f74cfaeb2b4ea699df7e24218d01e2e59042ea9e4fb28b7c",
    ('checker-plane', (96, 72), 'point', ()):
        "391576e1ccbe20019edc42a9d9018bfcc2e565b1b57f9bff84761636912480e8",
    ('checker-plane', (96, 72), 'msat', (('jacobian', 'quad'),)):
        "49fd191abae1a7dc03268b2fdd0c36ff4d7a5146bb532e5b1fefe83c687412cf",
    ('checker-plane', (96, 72), 'msat', (('jacobian', 'central'),)):
        "60b05d6eeaa4e2a54dac083046cbbe2d81118af5f3b4f30d73ccaa4d48abdd7c",
    ('wood-cylinder', (96, 72), 'msat', ()):
        "5c92635ee013790aa717faa254785af7947e997939a4e4f0fa9a3084f97194cc",
    ('wood-cylinder', (96, 72), 'msat', (('k', 0.7), ('subdivisions', (4, 2)))):
        "c489b5f3c20c342b9098f4fa2575ef3458ec7fee97e76408933e5f1907fffd48",
    ('wood-cylinder', (96, 72), 'msat', (('tolerance', 0.02),)):
        "7dc6a22c9003dfe1fff463659bc3951a6d393f1d2647fd33a14ba9baba0d51d9",
    ('wood-cylinder', (96, 72), 'sat', ()):
        "282c08ccb5afbd5449d787e3a41b37d5fdaa01eb6051e99b73f34376398b4d7c",
    ('wood-cylinder', (96, 72), 'exact', ()):
        "3d72acda6597eea93a0ef5d4a71e9937f6e45181ab16064bc9f87fc32d617eb4",
    ('wood-cylinder', (96, 72), 'ewa', ()):
        "44e31aca9428f0c60b8cc73422fa0dd355ee565069210c0ac52cc566beebdd53",
    ('wood-cylinder', (96, 72), 'mipmap', ()):
        "340a26d458d56a9a36474862fecd25649b0c7be1099287859f72f1727d617a77",
    ('wood-cylinder', (96, 72), 'bilinear', ()):
        "8fb9ac0ec463cd86a8bf70c884c5cb2556624358a0b2aa9f17dca99eae5b4a1a",
    ('wood-cylinder', (96, 72), 'point', ()):
        "1883e1fbebad9e623672f01288f4234d9a2960f4a1b28858740ec32d4a940b3e",
    ('wood-cylinder', (96, 72), 'msat', (('jacobian', 'quad'),)):
        "1d3f3b649dc7db4f9d52e544c8222d5fee3cb853650015f07a5b0a3f70411846",
    ('wood-cylinder', (96, 72), 'msat', (('jacobian', 'central'),)):
        "732c99da45c0422ab61a017fd26ac47080885c51c6f9958efa0d5665f19d652a",
    ('rock-terrain', (96, 72), 'msat', ()):
        "d40e611909fb7e5ecb4c28f18c7a2c7fce25badffeba1cd556c552b139addae4",
    ('rock-terrain', (96, 72), 'msat', (('k', 0.7), ('subdivisions', (4, 2)))):
        "2755f67464336965750cc55fb3f7d0ada548111a6fcdb83e680b470856ca90f4",
    ('rock-terrain', (96, 72), 'msat', (('tolerance', 0.02),)):
        "2087698561b0eb35c1585ceeed0b05a2a9e07aa60dbf8909ac2afffb13685470",
    ('rock-terrain', (96, 72), 'sat', ()):
        "91bcbd290a39ddc856da58a72e326bc384985da869166712e68ecbf042cc8487",
    ('rock-terrain', (96, 72), 'ewa', ()):
        "2a0adf314043f3d5cdd0d36499f1118106169e668c64e60b9aa35f999a54f1a0",
    ('rock-terrain', (96, 72), 'mipmap', ()):
        "b2fb6dc57563b1b2fdd7a7a608f6eb61f0e2c73ee352be2559d4d063df27dd4b",
    ('rock-terrain', (96, 72), 'bilinear', ()):
        "aba211fac6364076019a67b633224e46cc5333ea382bc3e807476c3f0abf2090",
    ('rock-terrain', (96, 72), 'point', ()):
        "a97e0a7380e268ca1663c0d2e1c3ce82aac5da90af39d16f5f0edfd2a6189fe0",
    ('rock-terrain', (96, 72), 'msat', (('jacobian', 'central'),)):
        "5775c1375cc446d2c6af552019e705e79d8f39c3172ef84ffe0f4e7c8c3c2722",
    ('rock-terrain', (16, 12), 'exact', ()):
        "c4824432d2eaa747d6c92bdc1389809f594bde8469d55be7ead9b71296ae922c",
    ('rock-terrain', (16, 12), 'msat', (('jacobian', 'quad'),)):
        "76cd10342d5ffdbe405234bca4452390263bca07cf945cf7d7cf18182ea715cb",
    ('checker-plane', (192, 144), 'msat', ()):
        "6024a1b6faf1aa9dc89f885b5bf3a06368f1e792764fb822631e0feb6173076d",
    ('checker-plane', (192, 144), 'msat', (('magnification', 'bilinear'),)):
        "ccde45aa2fccf548972f1c1c066d1613a68dbdff426d9b81a0c9d634549ae244",
    ('checker-plane', (192, 144), 'ewa', (('magnification', 'bilinear'),)):
        "c0267ffb3f6d3a699d994ea7f69a4d651eca414a3f6ed88438953f818ba3a19f",
}

_SCENES = {}


def _scene(name, resolution):
    key = (name, resolution)
    if key not in _SCENES:
        _SCENES[key] = builtin(name, resolution)
    return _SCENES[key]


def image_digest(image):
    """SHA-256 hex digest of an image's float32 bytes in C order."""
    return hashlib.sha256(np.ascontiguousarray(image, dtype=np.float32).tobytes()).hexdigest()


@pytest.mark.parametrize("name,resolution,method,options", sorted(PINNED, key=repr),
                         ids=lambda v: repr(v).replace(" ", ""))
def test_builtin_scene_image_is_pinned(name, resolution, method, options):
    # the per-pixel path (one coverage sample, one footprint): edge coverage and the
    # perspective split (issue 10) are off, the tolerance is msat's only when given
    result = render(_scene(name, resolution), method, **{"tolerance": None, "edges": False, "split": False,
                                                          **dict(options)})
    assert result.image.dtype == np.float32
    assert result.image.shape == (resolution[1], resolution[0], 4)
    assert image_digest(result.image) == PINNED[(name, resolution, method, options)]


def test_digest_sees_a_one_ulp_change():
    result = render(_scene("checker-plane", (96, 72)), "point", tolerance=None, edges=False, split=False)
    image = result.image.copy()
    assert image_digest(image) == PINNED[("checker-plane", (96, 72), "point", ())]
    image[36, 48, 0] = np.nextafter(image[36, 48, 0], np.float32(2.0))
    assert image_digest(image) != PINNED[("checker-plane", (96, 72), "point", ())]
