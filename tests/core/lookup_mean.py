"""The footprint mean of a material's lookup from k x k magnified parts: the reference the
Linear-interpolation tests compare the texel step with (any test may import it)::

    from lookup_mean import magnified_mean
"""
import numpy as np

from parasat import texel


def magnified_mean(material, uv, jac, k=32):
    """The mean (n, 3) of ``surface_rgba(material, ..., magnification="bilinear")`` over k x k
    parts of each footprint (centres *uv* (n, 2), UV per pixel *jac* (n, 2, 2)), each part
    magnified so that it reads Cycles' Linear lookup (decode(bilinear(bytes)) for 8-bit sRGB
    images, the bilinear interpolation for float ones)."""
    off = (np.arange(k) + 0.5) / k - 0.5
    ox, oy = (v.ravel() for v in np.meshgrid(off, off))
    pts = (uv[:, None, :] + jac[:, None, :, 0] * ox[None, :, None] + jac[:, None, :, 1] * oy[None, :, None])
    tiny = np.repeat(jac / k, k * k, axis=0)
    return texel.surface_rgba(material, pts.reshape(-1, 2), tiny, magnification="bilinear")[:, :3].reshape(
        uv.shape[0], k * k, 3).mean(axis=1)
