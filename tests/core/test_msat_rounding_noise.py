"""msat's result does not depend on the sign of a Jacobian entry that is rounding noise.

msat picks its staircase legs and the same-sign rectangles by the signs of ``px py`` and
``qx qy``; where one changes sign the result jumps by up to the staircase's error. The
checker plane seen without yaw has dv/dx = 0 exactly on one CPU and +-1e-16 of the
footprint on another: entries at most ``ROUNDING_NOISE_RATIO`` of the footprint are 0.
"""
import numpy as np
import pytest

from parasat.filters import msat
from parasat.texture import Texture
from parasat.scenes import checker_texture


def _checker():
    return Texture(checker_texture(2, 8), wrap="repeat")


@pytest.mark.parametrize("noise", [1e-14, -1e-14, 2e-10, -2e-10])
def test_a_rounding_noise_entry_gives_the_result_of_an_exact_zero(noise):
    center = np.array([[2.0763846313866, 14.565712439192]])
    jac = np.array([[[5.4941147332673, 46.124384657009], [0.0, 209.62011598822]]])
    noisy = jac.copy()
    noisy[0, 1, 0] = noise
    exact_zero = msat.filter_texels(_checker(), center, jac)
    assert msat.filter_texels(_checker(), center, noisy)[0, 0] == pytest.approx(exact_zero[0, 0], abs=1e-12)


def test_an_entry_above_the_noise_ratio_is_kept():
    jac = np.array([[[5.0, 40.0], [1e-6, 200.0]], [[1.0, 0.0], [0.0, 1e-13]]])
    snapped = msat.snap_rounding_noise(jac)
    assert snapped[0, 1, 0] == 1e-6
    assert snapped[1, 1, 1] == 0.0 and snapped[1, 0, 0] == 1.0
    assert jac[1, 1, 1] == 1e-13  # the input is not modified
    assert np.array_equal(msat.snap_rounding_noise(np.zeros((1, 2, 2))), np.zeros((1, 2, 2)))


def test_a_nudge_below_the_noise_ratio_leaves_every_result_unchanged():
    rng = np.random.default_rng(3)
    jac = rng.normal(0, 30, (200, 2, 2))
    jac[:, 1, 0] = 0.0
    center = rng.uniform(0, 16, (200, 2))
    nudged = jac.copy()
    nudged[:, 1, 0] = 1e-13 * np.abs(jac).max(axis=(1, 2))
    a = msat.filter_texels(_checker(), center, jac)
    b = msat.filter_texels(_checker(), center, nudged)
    assert np.array_equal(a, b)
