"""OpenCV's full camera model: rational radial, tangential and thin prism distortion of the
pinhole plane (``CALIB_RATIONAL_MODEL | CALIB_THIN_PRISM_MODEL``, no tilt); COLMAP's
FULL_OPENCV is its first eight coefficients.

The distortion, its domain and its undistortion are ``unicam.distortion``'s.
"""

from __future__ import annotations

import torch

from .. import distortion
from ..base import CameraModel, FileForm, SpecialCase
from ..numerics import epsilon, tiny


def _coefficients(extra):
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = extra
    return distortion.coefficients(
        k1, numerator=(k1, k2, k3), denominator=(k4, k5, k6), tangential=(p1, p2),
        prism=(s1, s2, s3, s4),
    )  # fmt: skip


class OpenCV(CameraModel):
    """OpenCV's full distortion model on a pinhole, ``[fx, fy, cx, cy, k1, k2, p1, p2, k3, k4,
    k5, k6, s1, s2, s3, s4]``: the order of OpenCV's distortion vector.

    The pinhole point ``(x', y') = (x, y) / z``, ``s = x'^2 + y'^2``, is distorted to
    ``mx = x' R + 2 p1 x' y' + p2 (s + 2 x'^2) + s1 s + s2 s^2``,
    ``my = y' R + p1 (s + 2 y'^2) + 2 p2 x' y' + s3 s + s4 s^2`` with the rational radial
    factor ``R = (1 + k1 s + k2 s^2 + k3 s^3) / (1 + k4 s + k5 s^2 + k6 s^3)``, and
    ``u = fx mx + cx``. This is ``cv2.projectPoints`` with the 12-coefficient distortion
    vector, ROS's ``rational_polynomial`` (the first 8) and COLMAP's ``FULL_OPENCV`` (the
    first 8). With ``k3 .. s4 = 0`` it is exactly ``RadTan``.

    Validity: ``z`` above a relative epsilon of ``|P|`` (as for ``Pinhole``) and
    ``sqrt(s) < r_max``, the disc on which the distortion is one-to-one: the first radius where
    a lower bound of the smallest eigenvalue of its Jacobian's symmetric part reaches zero, or
    where the denominator of ``R`` does (``unicam.distortion`` derives the bound; it is
    RadTan's criterion for RadTan's coefficients and the radial profile's first fold without
    tangential and prism terms). Unprojection inverts the distortion on that disc
    (``unicam.distortion.undistort``) and is valid exactly where it converged inside it.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        k1: numerator coefficient of s, finite.
        k2: numerator coefficient of s^2, finite.
        p1: tangential coefficient, finite.
        p2: tangential coefficient, finite.
        k3: numerator coefficient of s^3, finite.
        k4: denominator coefficient of s, finite.
        k5: denominator coefficient of s^2, finite.
        k6: denominator coefficient of s^3, finite.
        s1: thin prism coefficient of s in x, finite.
        s2: thin prism coefficient of s^2 in x, finite.
        s3: thin prism coefficient of s in y, finite.
        s4: thin prism coefficient of s^2 in y, finite.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        A rational calibration from ROS's camera_calibration_parsers tests (``calib8.ini``),
        as ``cv2.projectPoints`` gives it, and the ray of the principal point.

        >>> from unicam import OpenCV
        >>> cam = OpenCV(369.344588, 367.15433, 320.739078, 203.59245, 0.189544, -0.018229,
        ...              -0.00063, 5.4e-05, -0.000212, 0.543582, -0.027892, 0.0,
        ...              0.0, 0.0, 0.0, 0.0, size=(640, 480))
        >>> pixels, valid = cam.project(torch.tensor([0.4, -0.3, 1.0]))
        >>> pixels.round(decimals=2), valid
        (tensor([457.0900, 101.8800]), tensor(True))
        >>> cam.unproject(torch.tensor([320.739078, 203.59245]))
        (tensor([0., 0., 1.]), tensor(True))
    """

    name = "opencv"
    param_names = (
        "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
        "s1", "s2", "s3", "s4",
    )  # fmt: skip
    # mirroring x (x' -> -x') maps the model onto itself with p2, s1, s2 -> -p2, -s1, -s2;
    # mirroring y, p1, s3, s4
    odd_under_flip = {"x": ("p2", "s1", "s2"), "y": ("p1", "s3", "s4")}
    # COLMAP's FULL_OPENCV, ROS's rational_polynomial, and the five-coefficient plumb_bob /
    # PinHole / OPENCV forms whose k3 is not 0 (RadTan holds those with k3 = 0; it is tried first)
    files = (
        FileForm(
            "colmap",
            ("FULL_OPENCV",),
            ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
            fixed={"s1": 0.0, "s2": 0.0, "s3": 0.0, "s4": 0.0},
        ),
        FileForm(
            "ros",
            ("rational_polynomial",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
            fixed={"s1": 0.0, "s2": 0.0, "s3": 0.0, "s4": 0.0},
        ),
        FileForm(
            "ros",
            ("plumb_bob",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed={n: 0.0 for n in ("k4", "k5", "k6", "s1", "s2", "s3", "s4")},
        ),
        FileForm(
            "orbslam3",
            ("PinHole",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed={n: 0.0 for n in ("k4", "k5", "k6", "s1", "s2", "s3", "s4")},
        ),
        FileForm(
            "nerfstudio",
            ("OPENCV",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed={n: 0.0 for n in ("k4", "k5", "k6", "s1", "s2", "s3", "s4")},
        ),
    )
    special_cases = (
        SpecialCase(
            "radtan",
            {
                "k3": 0.0, "k4": 0.0, "k5": 0.0, "k6": 0.0,
                "s1": 0.0, "s2": 0.0, "s3": 0.0, "s4": 0.0,
            },
        ),
    )  # fmt: skip

    @classmethod
    def _project(cls, extra, x, y, z):
        k = _coefficients(extra)
        r_max = distortion.limit(k)
        xd, yd, zd = x.detach(), y.detach(), z.detach()
        d2 = xd * xd + yd * yd + zd * zd
        forward = (d2 > tiny(x.dtype)) & (zd > 0) & (zd * zd > epsilon(x.dtype) ** 2 * d2)
        z_safe = torch.where(forward, z, 1.0)
        xp, yp = x / z_safe, y / z_safe
        xpd, ypd = xp.detach(), yp.detach()
        inside = xpd * xpd + ypd * ypd < r_max * r_max
        valid = forward & inside
        # outside the disc the polynomials may overflow: distort a harmless point instead
        xp, yp = torch.where(inside, xp, 0.0), torch.where(inside, yp, 0.0)
        mx, my = distortion.distort(k, xp, yp, jacobian=False)
        return mx, my, valid

    @classmethod
    def _unproject(cls, extra, mx, my):
        k = _coefficients(extra)
        x, y, converged = distortion.undistort(k, mx, my, distortion.limit(k))
        inverse_norm = torch.rsqrt(x * x + y * y + 1)
        return x * inverse_norm, y * inverse_norm, inverse_norm, converged
