"""The FOV model of Devernay and Faugeras (2001): Kalibr's pinhole-fov, COLMAP's FOV, PTAM's
and SVO's ATAN camera."""

from __future__ import annotations

import math

import torch

from ..base import Bound, CameraModel, FileForm, SpecialCase
from ..numerics import in_front, safe_reciprocal
from .kb4 import _sin_over_theta


def _tan_ratio(w):
    """``2 tan(w / 2) / w``, by its series near 0 (1 at the pinhole limit w = 0)."""
    small = w < 1e-3
    w2 = w * w
    series = 1 + w2 / 12 + w2 * w2 / 120
    safe = torch.where(small, 1.0, w)
    return torch.where(small, series, 2 * torch.tan(0.5 * safe) / safe)


def _atan_ratio(q):
    """``atan(q) / q`` for ``q >= 0``, by its series near 0."""
    small = q < 1e-3
    q2 = q * q
    series = 1 - q2 / 3 + q2 * q2 / 5
    safe = torch.where(small, 1.0, q)
    return torch.where(small, series, torch.atan(safe) / safe)


class FOV(CameraModel):
    """The FOV (field of view) model, parameters ``[fx, fy, cx, cy, w]``.

    The pinhole radius ``r_u = |(x, y)| / z`` maps to ``r_d = atan(2 r_u tan(w / 2)) / w``
    along the same direction, ``(mx, my) = (x, y) / z * r_d / r_u`` and ``u = fx mx + cx``
    (Devernay and Faugeras 2001). This is Kalibr's ``pinhole-fov`` (``distortion_coeffs:
    [w]``), COLMAP's ``FOV`` and the ATAN camera of PTAM and SVO. ``w = 0`` is the pinhole,
    exactly, values and gradients included: the quotients are evaluated by their series near
    ``w = 0`` and ``r_u = 0``, where COLMAP's own small-``w`` branch is off by up to 0.02 px.

    Validity: ``z`` above a relative epsilon of ``|P|``, as for ``Pinhole`` (the model is
    defined on the pinhole plane; ``r_d`` grows with the angle off axis, up to ``pi / (2 w)``
    at 90 degrees). Unprojection ``r_u = tan(w r_d) / (2 tan(w / 2))`` is valid for
    ``w r_d < pi / 2`` where its ray is in that domain: the image of the domain, in closed
    form (for ``w`` below about ``1e-7`` the epsilon cuts first); at ``w = 0``, as the
    pinhole, everywhere.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        w: the field-of-view parameter, in [0, 3].
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        SVO's ATAN camera (``rpg_svo svo_ros/param/camera_atan.yaml``), as COLMAP projects it,
        and the ray of the top-left pixel.

        >>> from unicam import FOV
        >>> cam = FOV(383.013152, 382.39248, 344.7056, 244.32688, 0.932, size=(752, 480))
        >>> pixels, valid = cam.project(torch.tensor([0.4, -0.3, 1.0]))
        >>> pixels.round(decimals=2), valid
        (tensor([497.9100, 129.6100]), tensor(True))
        >>> rays, valid = cam.unproject(torch.tensor([0.0, 0.0]))
        >>> rays, valid
        (tensor([-0.6974, -0.4951,  0.5182]), tensor(True))
    """

    name = "fov"
    param_names = ("fx", "fy", "cx", "cy", "w")
    # past w = 3 (172 degrees) tan(w / 2) runs off to infinity at pi
    bounds = {"w": Bound(0.0, 3.0)}
    files = (
        FileForm("kalibr", ("pinhole", "fov"), ("fx", "fy", "cx", "cy"), ("w",)),
        FileForm("colmap", ("FOV",), ("fx", "fy", "cx", "cy", "w")),
        # Basalt's FovCamera: the same atan(2 r tan(w / 2)) / w
        FileForm("basalt", ("fov",)),
    )
    special_cases = (SpecialCase("pinhole", {"w": 0.0}),)

    @classmethod
    def _project(cls, extra, x, y, z):
        (w,) = extra
        # the pinhole's, to the bit (w = 0 is the pinhole)
        forward = in_front(x, y, z)
        inverse = safe_reciprocal(z, forward)
        xp, yp = x * inverse, y * inverse
        r2 = xp * xp + yp * yp
        r_u = torch.sqrt(torch.where(r2 > 0, r2, 1.0))
        r_u = torch.where(r2 > 0, r_u, 0.0)
        ratio = _tan_ratio(w)
        # r_d / r_u = (2 tan(w / 2) / w) atan(q) / q with q = 2 tan(w / 2) r_u
        factor = ratio * _atan_ratio(w * ratio * r_u)
        return xp * factor, yp * factor, forward

    @classmethod
    def _unproject(cls, extra, mx, my):
        (w,) = extra
        # |m| scaled by its largest component (m itself may be far past where m^2 overflows)
        largest = torch.maximum(mx.abs(), my.abs()).detach()
        nonzero = largest > 0
        scale = torch.where(nonzero, largest, 1.0)
        sx, sy = mx / scale, my / scale
        r_d = scale * torch.sqrt(torch.where(nonzero, sx * sx + sy * sy, 1.0))
        finite = r_d.detach() < math.inf
        r_d = torch.where(nonzero & finite, r_d, 0.0)
        phi = w * r_d  # the angle off axis
        # (no pulling in of far pixels: for w > 0 the domain ends at any radius, pi / (2 w))
        valid = finite & (phi.detach() < math.pi / 2)
        phi = torch.where(valid, phi, 0.0)
        # (x, y) / z = m tan(phi) / (2 tan(w / 2) r_d): the ray (m sinc(phi) w / (2 tan(w / 2)),
        # cos(phi)), normalised
        factor = _sin_over_theta(phi) / _tan_ratio(w)
        rx, ry, rz = mx * factor, my * factor, torch.cos(phi)
        # normalised after scaling by the largest component: m may be far past where its
        # square overflows
        largest = torch.maximum(torch.maximum(rx.abs(), ry.abs()), rz.abs()).detach()
        largest = torch.where(largest > 0, largest, 1.0)
        rx, ry, rz = rx / largest, ry / largest, rz / largest
        # and, for w > 0, where the ray is in the projection's domain (in front by a relative
        # epsilon, which for tiny w cuts before w r_d = pi / 2); w = 0 is the pinhole's,
        # valid everywhere
        valid = valid & (in_front(rx, ry, rz) | (w.detach() == 0))
        inverse = torch.rsqrt(rx * rx + ry * ry + rz * rz)
        return rx * inverse, ry * inverse, rz * inverse, valid
