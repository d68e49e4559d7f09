"""Principled BSDF maths: GGX microfacet reflection with Fresnel, Lambert diffuse, energy
compensation and the closed form for a uniform environment, vectorised in numpy (float64).

The model follows what Cycles 4.x evaluates for a Principled BSDF without coat, sheen,
subsurface or transmission (read from Cycles' ``svm/closure.h`` and
``closure/bsdf_microfacet.h``; formulas re-derived here, tables computed here):

* alpha = roughness^2; GGX normal distribution ``D``; Smith height-correlated masking
  and shadowing ``G2 = 1 / (1 + Lambda(wi) + Lambda(wo))``.
* Specular lobe (dielectric, weight ``1 - metallic``): the real unpolarised dielectric
  Fresnel of the *adjusted* IOR ``eta`` (the IOR whose normal-incidence reflectance is
  ``F0(ior) * 2 * specular_ior_level``), remapped onto ``[f0 * specular_tint, 1]``.
* Metallic lobe (weight ``metallic``): Schlick Fresnel from ``f0 = base colour`` with the
  F82 tint term (``F(1/7) = specular_tint * Schlick(1/7)``).
* Both lobes are GGX "multiscatter": the single-scattering lobe is multiplied by
  ``1 + Fms (1 - E) / E`` (E: directional albedo of the lobe with F = 1, Fms the
  multiple-bounce Fresnel from the hemispherical average of F and E).
* Diffuse (Lambert, weight ``(1 - metallic)``) under the specular layer: multiplied by
  ``1 - max_rgb(albedo of the specular layer seen from the viewer)``.

Conventions: ``wi`` is the unit direction from the surface point towards the viewer,
``wo`` towards the light, ``n`` the unit shading normal facing the viewer. "Eval"
functions return BSDF x cos(n, wo) (sr^-1), so reflected radiance from a light of
irradiance ``E_perp`` (W/m^2 measured perpendicular to the light direction) is
``eval * E_perp``.

The directional albedo tables (E(mu) and the Fresnel moments) are computed per
(roughness, eta) on a grid of ``mu = cos(n, wi)`` by deterministic quadrature over
the GGX distribution of normals (Gauss-Legendre in the CDF variable, uniform in
azimuth) and interpolated linearly in mu; :func:`lobe_tables` caches them.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: Number of mu samples of the albedo tables (mu in [MU_MIN, 1]).
TABLE_MU = 64
MU_MIN = 1e-3
#: Quadrature nodes (CDF variable of the GGX distribution, azimuth over [0, pi]).
QUAD_U = 96
QUAD_PHI = 96


@lru_cache(maxsize=8)
def _leggauss(n: int):
    """Gauss-Legendre nodes and weights on [-1, 1] (cached: numpy solves an eigenproblem)."""
    return np.polynomial.legendre.leggauss(n)


# ----------------------------------------------------------------- Fresnel
def fresnel_dielectric(cos_i, eta):
    """Unpolarised Fresnel reflectance of a smooth dielectric interface.

    Parameters
    ----------
    cos_i : array_like, cosine of the angle of incidence in [0, 1].
    eta : float or array_like, relative IOR (inside / outside), > 0.

    Returns
    -------
    ndarray, reflectance in [0, 1] (1 on total internal reflection).
    """
    c = np.abs(np.asarray(cos_i, dtype=np.float64))
    eta = np.asarray(eta, dtype=np.float64)
    g2 = eta * eta - 1.0 + c * c
    tir = g2 <= 0.0
    g = np.sqrt(np.where(tir, 1.0, g2))
    a = (g - c) / (g + c)
    b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
    f = 0.5 * a * a * (1.0 + b * b)
    return np.where(tir, 1.0, f)


def f0_from_ior(ior):
    """Normal-incidence reflectance ((ior - 1) / (ior + 1))^2."""
    ior = np.asarray(ior, dtype=np.float64)
    return ((ior - 1.0) / (ior + 1.0)) ** 2


def ior_from_f0(f0):
    """The IOR >= 1 whose normal-incidence reflectance is *f0* (f0 in [0, 1))."""
    s = np.sqrt(np.clip(np.asarray(f0, dtype=np.float64), 0.0, 1.0 - 1e-12))
    return (1.0 + s) / (1.0 - s)


def adjusted_ior(ior: float, specular_ior_level: float) -> float:
    """Blender 4.x "Specular IOR Level": the IOR with reflectance F0(ior) * 2 * level
    (level 0.5 leaves the IOR unchanged, 0 gives no specular reflection)."""
    if specular_ior_level == 0.5:
        return float(ior)
    eta = float(ior_from_f0(f0_from_ior(ior) * 2.0 * specular_ior_level))
    return 1.0 / eta if ior < 1.0 else eta


@lru_cache(maxsize=256)
def fresnel_average(eta: float, n: int = 256) -> float:
    """Hemispherical average 2 * int_0^1 F(mu) mu dmu of :func:`fresnel_dielectric`."""
    x, w = _leggauss(n)
    mu = 0.5 * (x + 1.0)
    return float(np.sum(w * 0.5 * 2.0 * mu * fresnel_dielectric(mu, float(eta))))


def schlick_f82(cos_i, f0, b):
    """F82-tint Fresnel: Schlick ``f0 + (1 - f0)(1 - c)^5`` minus ``b c (1 - c)^6``.

    ``cos_i`` (n,) or (n, 1), ``f0`` and ``b`` broadcast against it (RGB last)."""
    c = np.clip(np.asarray(cos_i, dtype=np.float64), 0.0, 1.0)
    m = 1.0 - c
    return f0 + (1.0 - f0) * m ** 5 - b * c * m ** 6


def f82_tint_b(f0, tint):
    """The F82 coefficient b for which the Fresnel at cos = 1/7 is ``tint`` times Schlick's.

    Derived from :func:`schlick_f82`: ``b = Schlick(1/7) (1 - tint) / (1/7 (6/7)^6)``.
    """
    c = 1.0 / 7.0
    schlick = f0 + (1.0 - f0) * (1.0 - c) ** 5
    return schlick * (1.0 - np.asarray(tint, dtype=np.float64)) / (c * (1.0 - c) ** 6)


def f82_average(f0, b):
    """Hemispherical average 2 int F mu dmu of :func:`schlick_f82` (closed form:
    2 int mu (1-mu)^5 = 1/21, 2 int mu^2 (1-mu)^6 = 1/126)."""
    return f0 + (1.0 - f0) / 21.0 - b / 126.0


# ----------------------------------------------------------------- GGX
def ggx_d(alpha2, cos_h):
    """GGX (Trowbridge-Reitz) normal distribution D(h), sr^-1; ``int D cos_h dw = 1``."""
    c2 = np.clip(np.asarray(cos_h, dtype=np.float64) ** 2, 0.0, 1.0)
    return alpha2 / (np.pi * ((1.0 - c2) + alpha2 * c2) ** 2)


def ggx_lambda(alpha2, cos_v):
    """Smith Lambda of GGX for a direction at cosine *cos_v* to the normal."""
    c2 = np.maximum(np.asarray(cos_v, dtype=np.float64) ** 2, 1e-300)
    t2 = np.maximum(1.0 / c2 - 1.0, 0.0)
    return 0.5 * (np.sqrt(1.0 + alpha2 * t2) - 1.0)


def ggx_reflection(alpha, cos_ni, cos_no, cos_nh):
    """Single-scattering GGX reflection with F = 1, times cos(n, wo):
    ``D G2 / (4 cos_ni)``; 0 where either direction is below the normal's horizon."""
    alpha2 = alpha * alpha
    ok = (cos_ni > 0) & (cos_no > 0)
    ci = np.where(ok, cos_ni, 1.0)
    co = np.where(ok, cos_no, 1.0)
    g2 = 1.0 / (1.0 + ggx_lambda(alpha2, ci) + ggx_lambda(alpha2, co))
    return np.where(ok, ggx_d(alpha2, cos_nh) * g2 / (4.0 * ci), 0.0)


# ----------------------------------------------------------------- tables
@dataclass(frozen=True)
class LobeTables:
    """Directional moments of the GGX lobe of one (roughness, eta), on a mu grid.

    Each table is ``int f_ss(wi, wo) X cos(n, wo) dwo`` over the upper hemisphere for
    ``mu = cos(n, wi)`` in :attr:`mu`, with f_ss the single-scattering lobe (F = 1)
    and X: ``e`` 1; ``e_s`` the dielectric remap factor s(cos_hi) =
    (F(cos_hi, eta) - F0) / (1 - F0); ``e_5`` (1 - cos_hi)^5; ``e_6``
    cos_hi (1 - cos_hi)^6. ``e_avg`` = 2 int e(mu) mu dmu.
    """

    roughness: float
    eta: float
    mu: np.ndarray
    e: np.ndarray
    e_s: np.ndarray
    e_5: np.ndarray
    e_6: np.ndarray
    e_avg: float

    def at(self, name: str, mu):
        """Table *name* interpolated linearly at *mu* (clamped to the grid)."""
        return np.interp(np.clip(mu, self.mu[0], 1.0), self.mu, getattr(self, name))


def _quadrature_nodes(alpha: float):
    xu, wu = _leggauss(QUAD_U)
    u = 0.5 * (xu + 1.0)
    wu = 0.5 * wu
    phi = (np.arange(QUAD_PHI) + 0.5) * (np.pi / QUAD_PHI)
    wphi = np.full(QUAD_PHI, 1.0 / QUAD_PHI)  # mean over [0, pi] = mean over [0, 2 pi] by symmetry
    tan2 = alpha * alpha * u / (1.0 - u)
    cos_h = 1.0 / np.sqrt(1.0 + tan2)
    sin_h = np.sqrt(np.maximum(1.0 - cos_h * cos_h, 0.0))
    hx = sin_h[:, None] * np.cos(phi)[None, :]
    hy = sin_h[:, None] * np.sin(phi)[None, :]
    hz = np.broadcast_to(cos_h[:, None], hx.shape)
    w = wu[:, None] * wphi[None, :]
    return hx.ravel(), hy.ravel(), np.ascontiguousarray(hz).ravel(), w.ravel()


@lru_cache(maxsize=64)
def lobe_tables(roughness: float, eta: float) -> LobeTables:
    """The :class:`LobeTables` of GGX with ``alpha = roughness^2`` and dielectric *eta*.

    Half vectors are drawn from D(h) cos_h (tan^2 theta_h = alpha^2 u / (1 - u)), so
    ``int f_ss X cos_o dwo = E_h[G2 (wi.h) / (mu cos_h) X]``. Quadrature error is below
    1e-3 of E for roughness >= 0.05 (tested against direct integration over wo).
    Roughness below 1e-3 is treated as 1e-3 (a mirror has E = 1 and the moments of F
    at cos_hi = mu).
    """
    rough = float(min(max(roughness, 1e-3), 1.0))
    alpha = rough * rough
    alpha2 = alpha * alpha
    hx, _hy, hz, w = _quadrature_nodes(alpha)
    mu = np.concatenate([[MU_MIN], np.linspace(0.0, 1.0, TABLE_MU)[1:]])
    f0 = float(f0_from_ior(eta))
    out = {k: np.empty(mu.size) for k in ("e", "e_s", "e_5", "e_6")}
    for k, m in enumerate(mu):
        sx = np.sqrt(max(1.0 - m * m, 0.0))
        c = sx * hx + m * hz  # wi . h with wi = (sx, 0, m)
        co = 2.0 * c * hz - m  # cos(n, wo), wo = 2 c h - wi
        ok = (c > 0) & (co > 0)
        g2 = 1.0 / (1.0 + ggx_lambda(alpha2, m) + ggx_lambda(alpha2, np.where(ok, co, 1.0)))
        base = np.where(ok, w * g2 * c / (m * hz), 0.0)
        cc = np.clip(c, 0.0, 1.0)
        s = (fresnel_dielectric(cc, eta) - f0) / (1.0 - f0) if f0 < 1.0 else np.ones_like(cc)
        out["e"][k] = base.sum()
        out["e_s"][k] = (base * np.clip(s, 0.0, 1.0)).sum()
        out["e_5"][k] = (base * (1.0 - cc) ** 5).sum()
        out["e_6"][k] = (base * cc * (1.0 - cc) ** 6).sum()
    e_avg = float(2.0 * np.trapz(out["e"] * mu, mu))
    for v in out.values():
        v.setflags(write=False)
    return LobeTables(roughness=rough, eta=float(eta), mu=mu, e_avg=e_avg, **out)


# ----------------------------------------------------------------- Principled
@dataclass(frozen=True)
class PrincipledParams:
    """Constant Principled BSDF inputs of one material (the base colour is per pixel).

    metallic, roughness, specular_ior_level in [0, 1]; ior > 0 (Blender clamps the
    socket to [1, 1000] for reflection); specular_tint RGB; multiscatter: Cycles'
    "Multiscatter GGX" energy compensation (False: single-scattering "GGX", whose
    layering albedo is then the Fresnel estimate alone, as Cycles computes it).
    """

    metallic: float = 0.0
    roughness: float = 0.5
    ior: float = 1.5
    specular_ior_level: float = 0.5
    specular_tint: tuple = (1.0, 1.0, 1.0)
    multiscatter: bool = True


def _energy_gain(e, e_avg, fss):
    """Multiscatter gain 1 + Fms (1 - E) / E with Fms = Fss E_avg / (1 - Fss (1 - E_avg))."""
    fms = fss * e_avg / (1.0 - fss * (1.0 - e_avg))
    return 1.0 + fms * (1.0 - e) / np.maximum(e, 1e-6)


@dataclass
class PrincipledSetup:
    """Per-pixel closure weights of a Principled BSDF for one view direction.

    Attributes (n pixels)
    ---------------------
    diffuse : (n, 3) Lambert albedo (base colour x layer weights).
    spec_gain, metal_gain : (n, 3) multiscatter gains of the two GGX lobes.
    spec_f0 : (3,) dielectric f0 x tint; metal_f0, metal_b : (n, 3) F82 parameters.
    metallic : float; alpha : float; eta : float; tables : LobeTables; mu : (n,).
    """

    diffuse: np.ndarray
    spec_gain: np.ndarray
    metal_gain: np.ndarray
    spec_f0: np.ndarray
    metal_f0: np.ndarray
    metal_b: np.ndarray
    metallic: float
    alpha: float
    eta: float
    f0_real: float
    tables: LobeTables
    mu: np.ndarray
    has_specular: bool


def principled_setup(params: PrincipledParams, base_color, mu) -> PrincipledSetup:
    """Closure weights for base colours (n, 3) seen at ``mu = cos(n, wi)`` (n,)."""
    base = np.clip(np.asarray(base_color, dtype=np.float64), 0.0, None)
    clamped = np.minimum(base, 1.0)
    mu = np.asarray(mu, dtype=np.float64)
    metallic = float(np.clip(params.metallic, 0.0, 1.0))
    rough = float(np.clip(params.roughness, 0.0, 1.0))
    tint = np.clip(np.asarray(params.specular_tint, dtype=np.float64).reshape(3), 0.0, None)
    eta = adjusted_ior(max(float(params.ior), 1e-6), max(float(params.specular_ior_level), 0.0))
    f0_real = float(f0_from_ior(eta))
    tab = lobe_tables(rough, max(eta, 1.0 + 1e-9) if eta != 1.0 else 1.0 + 1e-9)
    e = tab.at("e", mu)[:, None]
    has_spec = eta != 1.0
    # dielectric layer
    spec_f0 = np.clip(f0_real * tint, 0.0, 1.0)
    s_ss = float(np.clip((fresnel_average(eta) - f0_real) / (1.0 - f0_real), 0.0, 1.0)) if has_spec else 0.0
    fss = spec_f0 + (1.0 - spec_f0) * s_ss
    ms = bool(params.multiscatter)
    spec_gain = np.broadcast_to(_energy_gain(e, tab.e_avg, fss[None, :]) if ms else 1.0, (mu.size, 3)).copy()
    if has_spec:
        s_view = (tab.at("e_s", mu) / np.maximum(tab.at("e", mu), 1e-12))[:, None]
        refl = spec_f0[None, :] + (1.0 - spec_f0[None, :]) * s_view
        # multiscatter: E (1 + Fms (1-E)/E) x Fresnel estimate; single scattering: the estimate alone
        layer_albedo = e * spec_gain * refl if ms else refl
        under = np.clip(1.0 - layer_albedo.max(axis=1), 0.0, 1.0)
    else:
        under = np.ones(mu.size)
        spec_gain[:] = 0.0
    diffuse = base * ((1.0 - metallic) * under)[:, None]
    # metallic lobe (F82 tint)
    f82 = np.minimum(tint, 1.0)
    metal_b = f82_tint_b(clamped, f82) if not np.all(f82 == 1.0) else np.zeros_like(clamped)
    metal_gain = _energy_gain(e, tab.e_avg, f82_average(clamped, metal_b)) if ms else np.ones_like(clamped)
    return PrincipledSetup(diffuse=diffuse, spec_gain=spec_gain, metal_gain=metal_gain, spec_f0=spec_f0,
                           metal_f0=clamped, metal_b=metal_b, metallic=metallic, alpha=rough * rough, eta=eta,
                           f0_real=f0_real, tables=tab, mu=mu, has_specular=has_spec)


def principled_light(setup: PrincipledSetup, n, wi, wo, ng=None, diffuse: bool = True, glossy: bool = True):
    """BSDF x cos(n, wo) (sr^-1, (m, 3)) of the Principled closure for unit directions
    to the viewer *wi* and to the light *wo* at unit normals *n* (all (m, 3)).

    Diffuse: ``diffuse / pi * max(n.wo, 0)`` (left out when *diffuse* is False: the
    glossy lobes alone). Glossy lobes (left out when *glossy* is False): zero unless
    ``n.wi > 0``, ``n.wo > 0`` and (when the geometric normal *ng* is given) ``ng.wo > 0``,
    as Cycles' microfacet evaluation requires.
    """
    cos_no = (n * wo).sum(axis=1)
    out = setup.diffuse / np.pi * np.maximum(cos_no, 0.0)[:, None]
    if not diffuse:
        out = np.zeros_like(out)
    if (setup.metallic == 0.0 and not setup.has_specular) or not glossy:
        return out
    cos_ni = (n * wi).sum(axis=1)
    h = wi + wo
    hl = np.linalg.norm(h, axis=1)
    h = h / np.where(hl > 0, hl, 1.0)[:, None]
    cos_nh = (n * h).sum(axis=1)
    cos_hi = np.clip((h * wi).sum(axis=1), 0.0, 1.0)
    lobe = ggx_reflection(setup.alpha, cos_ni, cos_no, cos_nh)
    if ng is not None:
        lobe = np.where((ng * wo).sum(axis=1) > 0, lobe, 0.0)
    lobe = lobe[:, None]
    if setup.has_specular and setup.metallic < 1.0:
        f_real = fresnel_dielectric(cos_hi, setup.eta)
        s = np.clip((f_real - setup.f0_real) / (1.0 - setup.f0_real), 0.0, 1.0)[:, None]
        f = setup.spec_f0[None, :] + (1.0 - setup.spec_f0[None, :]) * s
        out = out + (1.0 - setup.metallic) * setup.spec_gain * f * lobe
    if setup.metallic > 0.0:
        f = schlick_f82(cos_hi[:, None], setup.metal_f0, setup.metal_b)
        out = out + setup.metallic * setup.metal_gain * f * lobe
    return out


def principled_world(setup: PrincipledSetup, diffuse_visibility=None, glossy_visibility=None, *,
                     diffuse: bool = True, glossy: bool = True):
    """Reflected radiance per unit world radiance ((n, 3)) under a uniform environment.

    Diffuse: ``diffuse x visibility`` (cosine-weighted visible fraction; 1 unoccluded).
    Glossy: ``gain x int F f_ss cos dwo`` from the tables (the exact integral for an
    unoccluded uniform environment), times *glossy_visibility* when given. *diffuse*,
    *glossy*: False leaves that part out (the world's ray visibility).
    """
    mu = setup.mu
    vd = 1.0 if diffuse_visibility is None else np.asarray(diffuse_visibility)[:, None]
    out = setup.diffuse * vd if diffuse else np.zeros((np.size(mu), 3))
    valid = (mu > 0)[:, None]
    if (setup.metallic == 0.0 and not setup.has_specular) or not glossy:
        return out
    tab = setup.tables
    e = tab.at("e", mu)[:, None]
    glossy = np.zeros_like(out)
    if setup.has_specular and setup.metallic < 1.0:
        es = tab.at("e_s", mu)[:, None]
        glossy += (1.0 - setup.metallic) * setup.spec_gain * (setup.spec_f0 * (e - es) + es)
    if setup.metallic > 0.0:
        e5 = tab.at("e_5", mu)[:, None]
        e6 = tab.at("e_6", mu)[:, None]
        f0, b = setup.metal_f0, setup.metal_b
        glossy += setup.metallic * setup.metal_gain * (f0 * e + (1.0 - f0) * e5 - b * e6)
    vg = 1.0 if glossy_visibility is None else np.asarray(glossy_visibility)[:, None]
    return out + np.where(valid, glossy * vg, 0.0)
