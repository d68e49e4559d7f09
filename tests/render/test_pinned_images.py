"""The built-in scenes' images are pinned bit for bit (issue 11: the layout redesign changes no
behaviour).

Each case renders one of :data:`parasat.scenes.NAMES` at a small resolution with one filter
setting through :func:`parasat.render.render` and compares the SHA-256 of the float32 RGBA image
bytes (row 0 = bottom, C order) with the stored digest. The digests were recorded on commit
00546f3 (main before the layout change), on this machine's numpy; a deliberate change of a
filter's or the renderer's output must re-record them and say so in the commit.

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
        "f63e90e89d37ac3e329287f406471f2df05716c9dd753ccda7a2dfb19770061f",
    ('wood-cylinder', (96, 72), 'msat', (('k', 0.7), ('subdivisions', (4, 2)))):
        "c3f331d1771cdab1423d921e66e933c316521fa750a9b6a0391dafe77373f550",
    ('wood-cylinder', (96, 72), 'msat', (('tolerance', 0.02),)):
        "bef0a3ce0fc255870b945390260614f6b7d9d7246523e1f2fe787b3f97483579",
    ('wood-cylinder', (96, 72), 'sat', ()):
        "e99cfc6fa386394c8461b5fe58ef51450956ca107116fb9b4cdd93645124680f",
    ('wood-cylinder', (96, 72), 'exact', ()):
        "460e6ce9e5e7cf1669b3937a3b07e645ab8d38e9afc4c99605aa3086fac70ba3",
    ('wood-cylinder', (96, 72), 'ewa', ()):
        "5aa7a66da91391d97edad8731012fd3a70c310ce1efa049b5bc0fa390610a048",
    ('wood-cylinder', (96, 72), 'mipmap', ()):
        "6a768fd3e294c64762eb384288184ab1d2fffbd28fc97f44b002a9317671e52d",
    ('wood-cylinder', (96, 72), 'bilinear', ()):
        "941fc5726c675b636293fe8bca217f5a664c4a53fd1e912ff20407bb2277a0f0",
    ('wood-cylinder', (96, 72), 'point', ()):
        "1cfc8b01b38dd5d3183bcc97d5b6b2b76549cfdcb6fe9f1824be0793f1135d39",
    ('wood-cylinder', (96, 72), 'msat', (('jacobian', 'quad'),)):
        "5cbde40ecea9f93af2eb29d82965102b0f9992d17a9af1b11436bd5696a8c85d",
    ('wood-cylinder', (96, 72), 'msat', (('jacobian', 'central'),)):
        "ee8e495951daf3bae6677aeb00b2725097e7b268981f4f390d08f94fb0ef51f4",
    ('rock-terrain', (96, 72), 'msat', ()):
        "7bd6efc821b00968f1af6178bbf544c2b52a94391d744df20085f12a31230467",
    ('rock-terrain', (96, 72), 'msat', (('k', 0.7), ('subdivisions', (4, 2)))):
        "848b2dddc0025cff2e4cba9cdbcab5950609c411d9c45005714ce05e38dd6889",
    ('rock-terrain', (96, 72), 'msat', (('tolerance', 0.02),)):
        "902259570f8951e33c8172c65391269d3d560a2da12c2df1bf22b65c3d605d47",
    ('rock-terrain', (96, 72), 'sat', ()):
        "8bc5e8996f28520bb26a6707d03b1b56bdeb4543310d2b4f76c7136da6cc633b",
    ('rock-terrain', (96, 72), 'ewa', ()):
        "dd24119a135e9706a8e35151aed8b25ba9fda597d48ff7d0b9d4dca83896a33a",
    ('rock-terrain', (96, 72), 'mipmap', ()):
        "cafa32b16efef203ee5b64ec44cdc4d4602dbbf2c505fd452b5f1a2672754390",
    ('rock-terrain', (96, 72), 'bilinear', ()):
        "19dbbb25c38b586e4bca9ecb532f87c3c66249b96e046a95af863b25d55e2530",
    ('rock-terrain', (96, 72), 'point', ()):
        "f02c3760f3d52157cb2690d26a239571e2972c6bd92c6125bde299d1f358d5f8",
    ('rock-terrain', (96, 72), 'msat', (('jacobian', 'central'),)):
        "10148f222bfa8202f0712e9cb17a24022478e584ac04d64cb0d76b7610a83509",
    ('rock-terrain', (16, 12), 'exact', ()):
        "9857356181b4395dd2e39ad946bb51b0305dc68ea077ef5bd6f25a0ad0fcb466",
    ('rock-terrain', (16, 12), 'msat', (('jacobian', 'quad'),)):
        "bbb7d67e08c99cde91036fb5aaa4cb225dec1640a604ec21d7462beef4a1e8a3",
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
