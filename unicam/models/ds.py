"""The Double Sphere camera model (DS, Usenko et al. 2018)."""

from __future__ import annotations

import torch

from ..base import Bound, CameraModel, FileForm, SpecialCase
from ..numerics import nonzero_sqrt, sum_of_squares, tiny
from .ucm import unified_mz, unified_project


class DS(CameraModel):
    """The Double Sphere model, parameters ``[fx, fy, cx, cy, xi, alpha]``.

    The point is projected onto a unit sphere, shifted by ``xi`` along z onto a second sphere
    and then projected by UCM: ``k = xi |P| + z``, ``d2 = |(x, y, k)|``,
    ``u = fx x / (alpha d2 + (1 - alpha) k) + cx``. The mask is the exact domain
    ``k > -w1 d2``, wider than the ``z > -w2 |P|`` test Basalt and Kalibr use (for xi = 0.9,
    alpha = 0.7 it reaches 169.8 degrees, not 145.8). ``xi = 0`` is exactly UCM.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        xi: in [-1, 1].
        alpha: in [0, 1].
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        >>> from unicam import DS
        >>> cam = DS(349.76, 348.72, 365.89, 249.33, xi=-0.241, alpha=0.567, size=(752, 480))
        >>> rays, valid = cam.unproject(torch.tensor([[0.0, 249.33]]))
        >>> valid, round(torch.rad2deg(torch.acos(rays[0, 2])).item(), 1)  # degrees off axis
        (tensor([True]), 45.4)
    """

    name = "ds"
    param_names = ("fx", "fy", "cx", "cy", "xi", "alpha")
    far_rays_converge = True
    bounds = {"xi": Bound(-1.0, 1.0), "alpha": Bound(0.0, 1.0)}
    files = (
        FileForm("basalt", ("ds",)),
        FileForm("kalibr", ("ds", "none"), ("xi", "alpha", "fx", "fy", "cx", "cy")),
    )
    # DS(xi = 0) is UCM; DS(alpha = 0) alone is Mei's model, not the pinhole
    special_cases = (
        SpecialCase("ucm", {"xi": 0.0}),
        SpecialCase("pinhole", {"xi": 0.0, "alpha": 0.0}),
    )

    @classmethod
    def _project(cls, extra, x, y, z):
        xi, alpha = extra
        eps = tiny(x.dtype)
        rho2 = sum_of_squares(x, y)
        d1, nonzero1 = nonzero_sqrt(rho2 + z * z, eps)
        k = (xi * d1).add_(z)
        d2, nonzero2 = nonzero_sqrt(rho2 + k * k, eps)
        return unified_project(alpha, x, y, k, d2, nonzero1 & nonzero2)

    @classmethod
    def _unproject(cls, extra, mx, my):
        xi, alpha = extra
        r2 = mx * mx + my * my
        mz, valid = unified_mz(alpha, r2)
        # The ray meets the unit sphere, centred xi behind the UCM centre, at s (x, y, z):
        # s is the positive root of s^2 |m|^2 - 2 xi mz s - (1 - xi^2) = 0. For |xi| = 1 the
        # centre lies on the sphere and s can be 0; those pixels see no point.
        root_arg = mz * mz + (1 - xi * xi) * r2
        positive = root_arg > 0
        root = torch.where(positive, torch.sqrt(torch.where(positive, root_arg, 1.0)), 0.0)
        inverse = (mz * mz + r2).reciprocal_()
        s = torch.addcmul(root, mz, xi).mul_(inverse)
        valid = valid & (s > 0)
        # z = s mz - xi multiplied out (the same number in exact arithmetic, and in float32 as
        # close to the float64 ray): xi then reaches z through each point's r2. As a plain
        # subtraction, xi's gradient is a lone sum of the output gradients, and inductor gave
        # it and the sums for cx and cy passes over the points of their own: a compiled
        # backward of four loops, one this way (docs/benchmarks.md, stop 33)
        return s * mx, s * my, torch.addcmul(mz * root, xi, r2, value=-1).mul_(inverse), valid
