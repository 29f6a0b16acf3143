"""The Extended Unified Camera Model (EUCM, Khomutenko et al. 2016)."""

from __future__ import annotations

import math

import torch

from ..base import Bound, CameraModel, FileForm, SpecialCase
from ..numerics import nonzero_sqrt, sum_of_squares, tiny
from .ucm import unified_mz, unified_project


class EUCM(CameraModel):
    """The Extended Unified Camera Model, parameters ``[fx, fy, cx, cy, alpha, beta]``.

    UCM with the norm ``d = sqrt(beta (x^2 + y^2) + z^2)``: the point is projected onto an
    ellipsoid instead of a sphere. ``beta = 1`` is exactly UCM. Unprojection is valid inside
    ``r^2 < 1 / ((2 alpha - 1) beta)`` (everywhere for alpha <= 0.5).

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        alpha: in [0, 1].
        beta: > 0.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        >>> from unicam import EUCM
        >>> cam = EUCM(460.76, 459.41, 365.89, 249.33, alpha=0.59, beta=1.13, size=(752, 480))
        >>> pixels, valid = cam.project(torch.tensor([1.0, 0.0, 0.0]))  # 90 degrees off axis
        >>> valid.item(), round(pixels[0].item(), 1)
        (True, 1100.5)
    """

    name = "eucm"
    param_names = ("fx", "fy", "cx", "cy", "alpha", "beta")
    far_rays_converge = True
    bounds = {"alpha": Bound(0.0, 1.0), "beta": Bound(0.0, math.inf, low_open=True)}
    files = (
        FileForm("basalt", ("eucm",)),
        FileForm("kalibr", ("eucm", "none"), ("alpha", "beta", "fx", "fy", "cx", "cy")),
        FileForm("colmap", ("EUCM",), ("fx", "fy", "cx", "cy", "alpha", "beta")),
    )
    special_cases = (
        SpecialCase("ucm", {"beta": 1.0}),
        # with alpha = 0 the norm d drops out: the pinhole, whatever beta
        SpecialCase("pinhole", {"alpha": 0.0, "beta": 1.0}, free=("beta",)),
    )

    @classmethod
    def _project(cls, extra, x, y, z):
        alpha, beta = extra
        d, nonzero = nonzero_sqrt((beta * sum_of_squares(x, y)).add_(z * z), tiny(x.dtype))
        return unified_project(alpha, x, y, z, d, nonzero)

    @classmethod
    def _unproject(cls, extra, mx, my):
        alpha, beta = extra
        r2 = mx * mx + my * my
        mz, valid = unified_mz(alpha, beta * r2)
        inverse = torch.rsqrt(r2 + mz * mz)
        return mx * inverse, my * inverse, mz * inverse, valid
