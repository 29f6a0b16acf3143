"""COLMAP's RAD_TAN_THIN_PRISM_FISHEYE, Meta's Project Aria ``FisheyeRadTanThinPrism``
(Fisheye624): the equidistant fisheye with a radial polynomial in theta up to theta^13, then
tangential and thin prism distortion of the radially distorted plane (COLMAP's
src/colmap/sensor/models.h, projectaria_tools' FisheyeRadTanThinPrism.h).

The radial part and its inversion are ``kb4``'s polynomial ``d(theta)`` with six coefficients;
the tangential and prism part, its domain and its undistortion are ``unicam.distortion``'s.
"""

from __future__ import annotations

import torch

from .. import distortion
from ..base import CameraModel, FileForm
from ..numerics import nonzero_sqrt, tiny
from .kb4 import _poly, _sin_over_theta, _theta_over_sin, invert, limits, sphere_angle


def _radial(extra):
    return extra[:6]


def _coefficients(extra):
    p0, p1, s0, s1, s2, s3 = extra[6:]
    # COLMAP's and Aria's p0 multiplies s + 2 x^2 in x (the family's, and OpenCV's, p2) and
    # p1 the s + 2 y^2 in y (p1): dx = 2 p1 x y + p0 (s + 2 x^2), dy = 2 p0 x y + p1 (s + 2 y^2)
    return distortion.coefficients(p0, tangential=(p1, p0), prism=(s0, s1, s2, s3))


def _disc(radial, k):
    """``(theta_max, top)``: the angle where ``d(theta)`` stops growing (at most ``pi``) and
    the radius of the disc of the radially distorted plane the model covers, the smaller of
    ``d(theta_max)`` and the disc on which the tangential and prism map is one-to-one."""
    theta_max, d_max, _ = limits(radial)
    return theta_max, torch.minimum(d_max, distortion.limit(k))


class RadTanThinPrismFisheye(CameraModel):
    """COLMAP's RAD_TAN_THIN_PRISM_FISHEYE (Project Aria's FisheyeRadTanThinPrism),
    ``[fx, fy, cx, cy, k0, k1, k2, k3, k4, k5, p0, p1, s0, s1, s2, s3]``.

    The point at angle ``theta = atan2(|(x, y)|, z)`` off the axis goes to the radially
    distorted plane ``(xr, yr) = d(theta) (x, y) / |(x, y)|`` with
    ``d(theta) = theta (1 + k0 theta^2 + k1 theta^4 + ... + k5 theta^12)``, ``s = xr^2 + yr^2``,
    which is distorted by tangential and thin prism terms to
    ``mx = xr + p0 (s + 2 xr^2) + 2 p1 xr yr + s0 s + s1 s^2``,
    ``my = yr + 2 p0 xr yr + p1 (s + 2 yr^2) + s2 s + s3 s^2``; ``u = fx mx + cx``. Unlike
    ``ThinPrismFisheye`` the tangential and prism terms act on the radially distorted point,
    and ``p0`` is OpenCV's ``p2``. Parameters in COLMAP's order; Aria's files have one focal
    length (``fx = fy``). For points in front of the camera COLMAP's ``atan(r)`` is
    ``theta``; ``atan2`` keeps it defined past 90 degrees, as ``KB4``. With ``k4 = k5 = 0``
    and no tangential and prism terms it is ``KB4`` with ``k1..k4 = k0..k3``.

    Validity: ``theta`` below the first fold of ``d(theta)`` (at most ``pi``, as ``KB4``) and
    ``d(theta)`` below the radius of the disc on which the tangential and prism map is
    one-to-one (``unicam.distortion``'s eigenvalue bound). Unprojection undistorts the
    tangential and prism part on that disc (``unicam.distortion.undistort``), then inverts
    ``d(theta)`` (``KB4``'s solver); valid exactly where both converged inside the domain.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        k0: radial coefficient of theta^3 in d(theta), finite.
        k1: of theta^5, finite.
        k2: of theta^7, finite.
        k3: of theta^9, finite.
        k4: of theta^11, finite.
        k5: of theta^13, finite.
        p0: tangential coefficient (of ``s + 2 xr^2`` in x), finite.
        p1: tangential coefficient (of ``s + 2 yr^2`` in y), finite.
        s0: thin prism coefficient of ``s`` in x, finite.
        s1: thin prism coefficient of ``s^2`` in x, finite.
        s2: thin prism coefficient of ``s`` in y, finite.
        s3: thin prism coefficient of ``s^2`` in y, finite.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        Project Aria's left SLAM camera (640 x 480; projectaria_tools'
        data/gen1/mps_sample/trajectory/online_calibration.jsonl, one focal length): a point,
        and the ray of the principal point.

        >>> from unicam import RadTanThinPrismFisheye
        >>> cam = RadTanThinPrismFisheye(
        ...     241.74642944335938, 241.74642944335938, 320.6287536621094, 242.64068603515625,
        ...     -0.02694184333086, 0.103186674416065, -0.072545729577541, 0.01231786981225,
        ...     0.001513113966211, -0.000479895825264, 0.001933769090101, 0.001900697243399,
        ...     -0.003100696252658, -0.000324406602885, -0.002613446209579, 1.6337084161e-05,
        ...     size=(640, 480))
        >>> pixels, valid = cam.project(torch.tensor([0.4, -0.3, 1.0]))
        >>> pixels.round(decimals=2), valid
        (tensor([410.1100, 175.4400]), tensor(True))
        >>> cam.unproject(torch.tensor([320.6287536621094, 242.64068603515625]))
        (tensor([0., 0., 1.]), tensor(True))
    """

    name = "rad_tan_thin_prism_fisheye"
    param_names = (
        "fx", "fy", "cx", "cy", "k0", "k1", "k2", "k3", "k4", "k5",
        "p0", "p1", "s0", "s1", "s2", "s3",
    )  # fmt: skip
    # mirroring x flips mx's terms even in x: p0 (s + 2 xr^2) and the prism terms of x;
    # mirroring y likewise p1 and the prism terms of y
    odd_under_flip = {"x": ("p0", "s0", "s1"), "y": ("p1", "s2", "s3")}
    files = (
        FileForm(
            "colmap",
            ("RAD_TAN_THIN_PRISM_FISHEYE",),
            (
                "fx",
                "fy",
                "cx",
                "cy",
                "k0",
                "k1",
                "k2",
                "k3",
                "k4",
                "k5",
                "p0",
                "p1",
                "s0",
                "s1",
                "s2",
                "s3",
            ),  # fmt: skip
        ),
    )
    _iterations = 7

    @classmethod
    def _project(cls, extra, x, y, z):
        radial, k = _radial(extra), _coefficients(extra)
        theta_max, top = _disc(radial, k)
        x, y, rho, theta, nonzero = sphere_angle(x, y, z)
        poly = _poly(radial, theta * theta)
        valid = nonzero & (theta.detach() < theta_max) & ((theta * poly).detach() < top)
        factor = _theta_over_sin(theta, rho) * poly
        xr, yr = x * factor, y * factor
        # outside the disc the distortion may overflow: distort a harmless point instead
        xr, yr = torch.where(valid, xr, 0.0), torch.where(valid, yr, 0.0)
        mx, my = distortion.distort(k, xr, yr, jacobian=False)
        return mx, my, valid

    @classmethod
    def _unproject(cls, extra, mx, my):
        radial, k = _radial(extra), _coefficients(extra)
        _, top = _disc(radial, k)
        xr, yr, converged = distortion.undistort(k, mx, my, top)
        r, nonzero = nonzero_sqrt(xr * xr + yr * yr, tiny(mx.dtype))
        r = torch.where(nonzero, r, torch.zeros_like(r))
        theta, solved = invert(radial, r, cls._iterations)
        # sin(theta) / r = sinc(theta) / poly(theta) on the solution: smooth through the centre
        poly = _poly(radial, theta * theta)
        factor = _sin_over_theta(theta) / torch.where(poly > 0, poly, torch.ones_like(poly))
        return xr * factor, yr * factor, torch.cos(theta), converged & solved
