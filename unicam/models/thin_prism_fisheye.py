"""COLMAP's THIN_PRISM_FISHEYE: the equidistant fisheye plane, then radial, tangential and thin
prism distortion of it (src/colmap/sensor/models.h).

The distortion, its domain and its undistortion are ``unicam.distortion``'s.
"""

from __future__ import annotations

import math

import torch

from .. import distortion
from ..base import CameraModel, FileForm, SpecialCase
from ..numerics import nonzero_sqrt, tiny
from .kb4 import _sin_over_theta, _theta_over_sin, sphere_angle


def _coefficients(extra):
    k1, k2, p1, p2, k3, k4, sx1, sy1 = extra
    zero = torch.zeros_like(k1)
    return distortion.coefficients(
        k1, numerator=(k1, k2, k3, k4), tangential=(p1, p2), prism=(sx1, zero, sy1, zero)
    )


def _disc(k):
    """The disc on the fisheye plane: the distortion's, at most ``theta = pi``."""
    r_max = distortion.limit(k)
    return torch.minimum(r_max, torch.full_like(r_max, math.pi))


class ThinPrismFisheye(CameraModel):
    """COLMAP's thin prism fisheye, ``[fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1]``.

    The point at angle ``theta = atan2(|(x, y)|, z)`` off the axis goes to the equidistant
    fisheye plane ``(x', y') = theta (x, y) / |(x, y)|``, ``s = theta^2``, which is distorted
    to ``mx = x' R + 2 p1 x' y' + p2 (s + 2 x'^2) + sx1 s``,
    ``my = y' R + p1 (s + 2 y'^2) + 2 p2 x' y' + sy1 s`` with
    ``R = 1 + k1 s + k2 s^2 + k3 s^3 + k4 s^4``; ``u = fx mx + cx``. This is COLMAP's
    THIN_PRISM_FISHEYE (parameters in its order) for points in front of the camera, where
    COLMAP's ``atan(r)`` equals ``theta``; ``atan2`` keeps it defined past 90 degrees, as
    ``KB4``. Without tangential and prism terms it is exactly ``KB4``.

    Validity: ``theta`` below the radius of the disc on which the distortion is one-to-one
    (``unicam.distortion``'s eigenvalue bound of its Jacobian's symmetric part; for KB4's
    coefficients the first fold of ``d(theta)``), and below ``pi``. Unprojection inverts the
    distortion on that disc (``unicam.distortion.undistort``) and is valid exactly where it
    converged inside it.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        k1: radial coefficient of theta^2, finite.
        k2: radial coefficient of theta^4, finite.
        p1: tangential coefficient, finite.
        p2: tangential coefficient, finite.
        k3: radial coefficient of theta^6, finite.
        k4: radial coefficient of theta^8, finite.
        sx1: thin prism coefficient in x, finite.
        sy1: thin prism coefficient in y, finite.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        COLMAP's THIN_PRISM_FISHEYE oracle camera (TUM-VI's KB4 with small tangential and
        prism terms): a point, and the ray of the principal point.

        >>> from unicam import ThinPrismFisheye
        >>> cam = ThinPrismFisheye(190.978, 190.973, 254.932, 256.897, 0.0034824, 0.00071503,
        ...                        1e-4, -2e-4, -0.0020532, 0.00020294, 3e-4, -1e-4)
        >>> pixels, valid = cam.project(torch.tensor([0.4, -0.3, 1.0]))
        >>> pixels.round(decimals=2), valid
        (tensor([325.8100, 203.7400]), tensor(True))
        >>> cam.unproject(torch.tensor([254.932, 256.897]))
        (tensor([0., 0., 1.]), tensor(True))
    """

    name = "thin_prism_fisheye"
    param_names = (
        "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "sx1", "sy1",
    )  # fmt: skip
    # as OpenCV's: mirroring x flips p2 and the prism term of x, mirroring y p1 and sy1
    odd_under_flip = {"x": ("p2", "sx1"), "y": ("p1", "sy1")}
    files = (
        FileForm(
            "colmap",
            ("THIN_PRISM_FISHEYE",),
            ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "sx1", "sy1"),
        ),
    )
    special_cases = (SpecialCase("kb4", {"p1": 0.0, "p2": 0.0, "sx1": 0.0, "sy1": 0.0}),)

    @classmethod
    def _project(cls, extra, x, y, z):
        k = _coefficients(extra)
        disc = _disc(k)
        x, y, rho, theta, nonzero = sphere_angle(x, y, z)
        valid = nonzero & (theta.detach() < disc)
        factor = _theta_over_sin(theta, rho)
        xp, yp = x * factor, y * factor
        # outside the disc the polynomial may overflow: distort a harmless point instead
        xp, yp = torch.where(valid, xp, 0.0), torch.where(valid, yp, 0.0)
        mx, my = distortion.distort(k, xp, yp, jacobian=False)
        return mx, my, valid

    @classmethod
    def _unproject(cls, extra, mx, my):
        k = _coefficients(extra)
        xp, yp, converged = distortion.undistort(k, mx, my, _disc(k))
        theta, _ = nonzero_sqrt(xp * xp + yp * yp, tiny(mx.dtype))
        theta = torch.where(xp * xp + yp * yp > tiny(mx.dtype), theta, 0.0)
        factor = _sin_over_theta(theta)
        return xp * factor, yp * factor, torch.cos(theta), converged
