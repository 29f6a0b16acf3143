"""Mei's unified model: the unified projection (Geyer's xi form) followed by radial-tangential
distortion on its normalised plane. Kalibr's omni-radtan, camodocal's MEI, OpenCV's omnidir.

Its two parts are the other models' own: the unified projection of ``ucm`` and the distortion
(with its domain and its one solver) of ``radtan``.
"""

from __future__ import annotations

import math

import torch

from ..base import Bound, CameraModel, FileForm, SpecialCase
from ..numerics import epsilon, nonzero_sqrt, sum_of_squares, tiny
from .radtan import _distort, _radius_cap, limits, undistort
from .ucm import unified_mz


def _unified_radius(xi):
    """The radius (detached) of the unified projection's image on Mei's plane:
    ``1 / sqrt(xi^2 - 1)`` for ``xi > 1``, the whole plane (inf) for ``xi <= 1``."""
    xi = xi.detach()
    wide = xi > 1
    safe = torch.where(wide, (xi - 1) * (xi + 1), 1.0)
    return torch.where(wide, torch.rsqrt(safe), math.inf)


class Mei(CameraModel):
    """Mei's unified model with radial-tangential distortion, ``[fx, fy, cx, cy, xi, k1, k2,
    p1, p2]``.

    The point ``P`` (``d = |P|``) is projected by the unified model in Geyer's ``xi`` form onto
    the plane ``(x', y') = (x, y) / (z + xi d)``, which the radial-tangential distortion of
    ``RadTan`` (``k1, k2, p1, p2``) moves to ``(mx, my)``; ``u = fx mx + cx``. So ``fx, fy`` are
    Mei's ``gamma``, and this is OpenCV's ``cv2.omnidir`` with ``D = [k1, k2, p1, p2]`` (no
    skew), Kalibr's ``omni-radtan`` and camodocal's ``MEI``. Without distortion it is UCM with
    ``alpha = xi / (1 + xi)`` and ``f = gamma / (1 + xi)``; with ``xi = 0`` it is ``RadTan``.

    Validity: the unified projection's exact domain ``z > -min(xi, 1 / xi) d`` (UCM's, with
    ``alpha = xi / (1 + xi)``) and ``sqrt(x'^2 + y'^2) < r_max``, the disk on which the
    distortion is one-to-one (``RadTan``'s criterion: the smallest eigenvalue of its symmetric
    Jacobian stays positive, up to the first fold of the radial profile). For ``xi > 1`` the
    unified projection's image is itself the disk ``x'^2 + y'^2 < 1 / (xi^2 - 1)``: unprojection
    solves the distortion (``RadTan``'s solver) on the smaller of the two disks and is valid
    where it converged there. Both masks are exact: a point or pixel is valid exactly where
    the round trip holds.

    Args:
        fx: Mei's gamma_x, in pixels, > 0.
        fy: Mei's gamma_y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        xi: the unified model's mirror parameter, >= 0.
        k1: radial coefficient of r^2, finite.
        k2: radial coefficient of r^4, finite.
        p1: tangential coefficient, finite.
        p2: tangential coefficient, finite.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        VINS-Fusion's RealSense T265 camchain (Kalibr omni-radtan, ``[xi, fu, fv, pu, pv]`` and
        ``[k1, k2, r1, r2]``): a point in front, one 90 degrees off axis (as
        ``cv2.omnidir.projectPoints`` gives them), and the ray of a pixel on the left edge.

        >>> from unicam import Mei
        >>> cam = Mei(840.354, 841.740, 426.059, 400.005, 2.0011, 0.26252, -0.85423, 0.0050124,
        ...           0.00039633, size=(848, 800))
        >>> pixels, valid = cam.project(torch.tensor([[0.4, -0.3, 1.0], [1.0, 0.0, 0.0]]))
        >>> pixels.round(decimals=2), valid
        (tensor([[530.4100, 321.7200],
                [851.4100, 401.0600]]), tensor([True, True]))
        >>> rays, valid = cam.unproject(torch.tensor([0.0, 400.0]))
        >>> valid.item(), round(torch.rad2deg(torch.acos(rays[2])).item(), 1)
        (True, 90.4)
    """

    name = "mei"
    param_names = ("fx", "fy", "cx", "cy", "xi", "k1", "k2", "p1", "p2")
    bounds = {"xi": Bound(0.0, math.inf)}
    # as RadTan: mirroring x maps the model onto itself with p2 -> -p2; mirroring y, p1 -> -p1
    odd_under_flip = {"x": ("p2",), "y": ("p1",)}
    files = (
        # Kalibr's omni intrinsics are Mei's [xi, gamma_x, gamma_y, cx, cy]
        FileForm(
            "kalibr",
            ("omni", "radtan"),
            ("xi", "fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2"),
        ),
        # camodocal's MEI: mirror_parameters xi, distortion k1 k2 p1 p2, projection gamma1
        # gamma2 u0 v0
        FileForm("camodocal", ("MEI",), ("xi", "k1", "k2", "p1", "p2", "fx", "fy", "cx", "cy")),
    )
    special_cases = (SpecialCase("radtan", {"xi": 0.0}),)

    @classmethod
    def _project(cls, extra, x, y, z):
        xi, *k = extra
        d, nonzero = nonzero_sqrt(sum_of_squares(x, y, z), tiny(x.dtype))
        # UCM's domain (alpha = xi / (1 + xi)) multiplied by 1 + xi:
        # max(xi, 1) z + min(xi, 1) d > 0, with UCM's relative margin of an epsilon of d,
        # which for xi <= 1 keeps the denominator z + xi d itself away from zero
        zd, dd, xid = z.detach(), d.detach(), xi.detach()
        left = xid.clamp(min=1) * zd + xid.clamp(max=1) * dd
        valid = nonzero & (left > epsilon(x.dtype) * (1 + xid) * dd)
        # (x, y) / (z + xi d): at xi = 0 RadTan's x / z to the bit
        denominator = torch.where(valid, z + xi * d, 1.0)
        xp, yp = x / denominator, y / denominator
        r_max, _ = limits(k)
        limit = torch.minimum(r_max, torch.full_like(r_max, _radius_cap(x.dtype)))
        xpd, ypd = xp.detach(), yp.detach()
        inside = xpd * xpd + ypd * ypd < limit * limit
        valid = valid & inside
        # outside the disk the polynomial may overflow: distort a harmless point instead
        xp, yp = torch.where(inside, xp, 0.0), torch.where(inside, yp, 0.0)
        mx, my = _distort(k, xp, yp, jacobian=False)
        return mx, my, valid

    @classmethod
    def _unproject(cls, extra, mx, my):
        xi, *k = extra
        xp, yp, converged = undistort(k, mx, my, _unified_radius(xi))
        # back to UCM's plane, (1 + xi) (x', y'), and UCM's unprojection there
        alpha = xi / (1 + xi)
        xa, ya = xp * (1 + xi), yp * (1 + xi)
        mz, inside = unified_mz(alpha, xa * xa + ya * ya)
        inverse = torch.rsqrt(xa * xa + ya * ya + mz * mz)
        return xa * inverse, ya * inverse, mz * inverse, converged & inside
