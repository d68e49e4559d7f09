"""Principled BSDF maths (parasat.brdf): Fresnel, GGX normalisation, albedo tables
against direct integration, the uniform-environment closed form, energy bounds."""
import numpy as np
import pytest

from parasat import brdf


def _sphere_grid(n_theta=900, n_phi=540):
    """Directions on the upper hemisphere and their solid angles (midpoint rule)."""
    th = (np.arange(n_theta) + 0.5) * (np.pi / 2 / n_theta)
    ph = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    t, p = np.meshgrid(th, ph, indexing="ij")
    w = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    d_omega = (np.sin(t) * (np.pi / 2 / n_theta) * (2 * np.pi / n_phi)).ravel()
    return w, d_omega


def test_fresnel_dielectric_limits_and_average():
    assert brdf.fresnel_dielectric(1.0, 1.5) == pytest.approx(0.04, abs=1e-12)
    assert brdf.fresnel_dielectric(0.0, 1.5) == pytest.approx(1.0, abs=1e-12)
    assert brdf.fresnel_dielectric(0.5, 1.0) == pytest.approx(0.0, abs=1e-12)
    # total internal reflection from the dense side
    assert brdf.fresnel_dielectric(0.3, 1 / 1.5) == 1.0
    # hemispherical average by an independent rule (trapezoid on a fine grid)
    mu = np.linspace(0, 1, 200001)
    ref = np.trapz(2 * mu * brdf.fresnel_dielectric(mu, 1.5), mu)
    assert brdf.fresnel_average(1.5) == pytest.approx(ref, abs=1e-7)
    assert 0.09 < brdf.fresnel_average(1.5) < 0.1


def test_ior_level_adjustment():
    assert brdf.adjusted_ior(1.5, 0.5) == 1.5
    eta = brdf.adjusted_ior(1.5, 1.0)
    assert brdf.f0_from_ior(eta) == pytest.approx(0.08, rel=1e-12)
    assert brdf.adjusted_ior(1.5, 0.0) == pytest.approx(1.0)


def test_f82_tint_hits_its_target_and_average():
    f0 = np.array([0.9, 0.5, 0.1])
    tint = np.array([0.5, 1.0, 0.8])
    b = brdf.f82_tint_b(f0, tint)
    c = 1 / 7
    schlick = f0 + (1 - f0) * (1 - c) ** 5
    np.testing.assert_allclose(brdf.schlick_f82(c, f0, b), tint * schlick, rtol=1e-12)
    mu = np.linspace(0, 1, 200001)[:, None]
    ref = np.trapz(2 * mu * brdf.schlick_f82(mu, f0, b), mu, axis=0)
    np.testing.assert_allclose(brdf.f82_average(f0, b), ref, atol=1e-8)


@pytest.mark.parametrize("alpha", [0.01, 0.09, 0.25, 0.64, 1.0])
def test_ggx_distribution_is_normalised(alpha):
    # int D(h) cos_h dw over the hemisphere = 1; substitute x = cos^2 theta_h
    x, w = np.polynomial.legendre.leggauss(600)
    c = 0.5 * (x + 1.0)  # cos theta_h in (0, 1)
    integral = np.sum(0.5 * w * brdf.ggx_d(alpha ** 2, c) * c) * 2 * np.pi
    assert integral == pytest.approx(1.0, abs=2e-3 if alpha < 0.05 else 1e-6)


@pytest.mark.parametrize("rough,mu", [(0.5, 0.5), (0.3, 0.9), (0.8, 0.2), (0.5, 0.05), (1.0, 0.7)])
def test_albedo_tables_match_direct_integration(rough, mu):
    """E and the Fresnel moments from the tables against integration over wo."""
    eta = 1.5
    tab = brdf.lobe_tables(rough, eta)
    wo, dw = _sphere_grid()
    wi = np.array([np.sqrt(1 - mu * mu), 0.0, mu])
    h = wo + wi
    h /= np.linalg.norm(h, axis=1)[:, None]
    lobe = brdf.ggx_reflection(rough ** 2, np.full(len(wo), mu), wo[:, 2], h[:, 2]) * dw
    c = np.clip(h @ wi, 0, 1)
    f0 = brdf.f0_from_ior(eta)
    s = (brdf.fresnel_dielectric(c, eta) - f0) / (1 - f0)
    assert tab.at("e", mu) == pytest.approx(lobe.sum(), abs=1.5e-3)
    assert tab.at("e_s", mu) == pytest.approx((lobe * s).sum(), abs=5e-4)
    assert tab.at("e_5", mu) == pytest.approx((lobe * (1 - c) ** 5).sum(), abs=5e-4)
    assert tab.at("e_6", mu) == pytest.approx((lobe * c * (1 - c) ** 6).sum(), abs=5e-4)


def test_albedo_is_at_most_one_and_smooth_surface_reflects_everything():
    for rough in (0.05, 0.3, 0.6, 1.0):
        e = brdf.lobe_tables(rough, 1.5).e
        assert np.all(e <= 1.0 + 2e-3) and np.all(e > 0.25)
    assert brdf.lobe_tables(0.02, 1.5).at("e", 0.6) == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize("metallic,tint", [(0.0, (1, 1, 1)), (1.0, (1, 1, 1)), (0.4, (0.6, 0.8, 1.0))])
def test_world_closed_form_matches_integral_of_light_eval(metallic, tint):
    """principled_world (the uniform-environment closed form) equals the integral of
    principled_light over the hemisphere (the same BSDF lit from every direction)."""
    params = brdf.PrincipledParams(metallic=metallic, roughness=0.45, ior=1.45, specular_ior_level=0.6,
                                   specular_tint=tint)
    base = np.array([[0.7, 0.4, 0.2]])
    mu = 0.6
    setup = brdf.principled_setup(params, base, np.array([mu]))
    wo, dw = _sphere_grid(700, 420)
    m = len(wo)
    n = np.tile([0.0, 0.0, 1.0], (m, 1))
    wi = np.tile([np.sqrt(1 - mu * mu), 0.0, mu], (m, 1))
    big = brdf.principled_setup(params, np.repeat(base, m, 0), np.full(m, mu))
    integral = (brdf.principled_light(big, n, wi, wo) * dw[:, None]).sum(axis=0)
    np.testing.assert_allclose(brdf.principled_world(setup)[0], integral, atol=2e-3)


def test_white_furnace_energy():
    """A white, rough dielectric under a white environment reflects at most 1 and
    close to 1 (Cycles' layering is energy-conserving up to its albedo estimate)."""
    params = brdf.PrincipledParams(roughness=0.5)
    mu = np.linspace(0.05, 1, 20)
    setup = brdf.principled_setup(params, np.ones((mu.size, 3)), mu)
    total = brdf.principled_world(setup)
    assert np.all(total <= 1.0 + 1e-3) and np.all(total > 0.97)
    # metal with f0 = 1 reflects everything (multiscatter compensation)
    setup = brdf.principled_setup(brdf.PrincipledParams(metallic=1.0, roughness=0.7), np.ones((mu.size, 3)), mu)
    np.testing.assert_allclose(brdf.principled_world(setup), 1.0, atol=3e-3)


def test_specular_off_gives_lambert():
    params = brdf.PrincipledParams(specular_ior_level=0.0)
    setup = brdf.principled_setup(params, np.array([[0.5, 0.5, 0.5]]), np.array([0.8]))
    n = np.array([[0.0, 0.0, 1.0]])
    wo = np.array([[0.6, 0.0, 0.8]])
    wi = np.array([[-0.6, 0.0, 0.8]])
    np.testing.assert_allclose(brdf.principled_light(setup, n, wi, wo), 0.5 / np.pi * 0.8, rtol=1e-12)
