"""The built-in scenes' images match stored references within the pinned tolerances.

The references hold across machines (CPU families round float64 differently): every pixel
within 1e-5 of the value range, at most 3 pixels per image beyond it. The cases, the
bounds and why they are what they are: ``pinned_images.py`` (``make pin`` re-records).
"""
import numpy as np
import pytest

from pinned_images import (CASES, MAX_FLIPPED_PIXELS, ROUNDING_TOLERANCE, case_id, compare, load_references,
                           render_case)
from parasat.scenes import builtin
from parasat.texture import Texture


@pytest.fixture(scope="module")
def references():
    return load_references()


def test_every_case_has_a_reference_and_no_reference_is_stale(references):
    assert sorted(references) == sorted(case_id(case) for case in CASES)
    assert all(image.dtype == np.float32 for image in references.values())


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_builtin_scene_image_matches_its_reference(case, references):
    image = render_case(case)
    assert image.dtype == np.float32
    assert image.shape == (case[1][1], case[1][0], 4)
    result = compare(image, references[case_id(case)])
    assert result.passed, f"{case_id(case)}: {result.describe()}"


def test_comparison_fails_when_a_filter_option_changes(references):
    # msat's J (the Sub where S/T > k) 8 -> 7: the staircases change in most pixels
    case = ("checker-plane", (96, 72), "msat", (("subdivisions", (16, 7)),))
    result = compare(render_case(case), references["checker-plane-96x72-msat"])
    assert not result.passed
    assert len(result.flipped) > 100


def test_comparison_fails_when_one_texel_changes(references):
    case = ("checker-plane", (96, 72), "exact", ())
    scene = builtin("checker-plane", (96, 72))
    texture = scene.materials[0].image.texture
    texels = texture.pixels.copy()
    texels[3, 5] += 0.01  # one texel of the 16 x 16 tile, repeated over the plane
    scene.materials[0].image.texture = Texture(texels, wrap=texture.wrap, name=texture.name)
    result = compare(render_case(case, scene), references[case_id(case)])
    assert not result.passed


def test_comparison_allows_a_few_flipped_pixels_and_no_more():
    reference = np.random.default_rng(0).random((12, 16, 4)).astype(np.float32)
    image = reference.copy()
    image[0, 0, 0] += 0.5 * ROUNDING_TOLERANCE  # rounding: inside the bound everywhere
    assert compare(image, reference).passed and not compare(image, reference).flipped
    for k in range(MAX_FLIPPED_PIXELS):
        image[1 + k, 2, 1] += 0.02
    within = compare(image, reference)
    assert within.passed and len(within.flipped) == MAX_FLIPPED_PIXELS
    assert within.flipped[0][:2] in [(1 + k, 2) for k in range(MAX_FLIPPED_PIXELS)]
    image[9, 9, 3] += 3 * ROUNDING_TOLERANCE
    beyond = compare(image, reference)
    assert not beyond.passed and "(9, 9)" in beyond.describe()


def test_comparison_counts_a_nan_against_a_number_and_a_shape_change():
    reference = np.zeros((4, 4, 4), np.float32)
    image = reference.copy()
    image[:2, :2, 0] = np.nan
    assert len(compare(image, reference).flipped) == 4 and not compare(image, reference).passed
    assert not compare(reference[:, :3], reference).passed
