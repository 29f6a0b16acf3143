"""The cylindrical projection: straight vertical lines stay straight over a full turn."""

from __future__ import annotations

import math

import torch

from ..base import CameraModel
from ..numerics import epsilon, nonzero_sqrt, safe_divide, tiny


class Cylindrical(CameraModel):
    """Projection onto a vertical cylinder, parameters ``[fx, fy, cx, cy]``.

    ``u = fx lon + cx`` with ``lon = atan2(x, z)`` in ``[-pi, pi]``, ``v = fy y / sqrt(x^2 + z^2)
    + cy``. The ray of a pixel is ``(sin lon, my, cos lon) / sqrt(1 + my^2)``, the convention of
    OpenCV's ``omnidir.RECTIFY_CYLINDRICAL``. Points straight above or below the camera have no
    projection.

    Args:
        fx: pixels per radian of longitude, > 0.
        fy: pixels per unit of height on the unit cylinder, > 0.
        cx: the column of longitude 0.
        cy: the row at the height of the optical axis.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        >>> from unicam import Cylindrical
        >>> cylinder = Cylindrical(100., 100., 320., 240.)
        >>> pixels, valid = cylinder.project(torch.tensor([[1., 1., 0.], [0., 1., 0.]]))
        >>> pixels[0].round(decimals=2), valid
        (tensor([477.0800, 340.0000]), tensor([ True, False]))
    """

    name = "cylindrical"
    param_names = ("fx", "fy", "cx", "cy")

    @classmethod
    def _project(cls, extra, x, y, z):
        eps = tiny(x.dtype)
        d, nonzero = nonzero_sqrt(x * x + y * y + z * z, eps)
        horizontal, off_axis = nonzero_sqrt(x * x + z * z, eps)
        valid = nonzero & off_axis & (horizontal > epsilon(x.dtype) * d)
        lon = torch.atan2(
            torch.where(valid, x, torch.zeros_like(x)), torch.where(valid, z, torch.ones_like(z))
        )
        return lon, safe_divide(y, horizontal, valid), valid

    @classmethod
    def _unproject(cls, extra, mx, my):
        valid = mx.abs() <= math.pi
        norm = torch.hypot(torch.ones_like(my), my)  # no overflow of my^2 for huge rows
        return torch.sin(mx) / norm, my / norm, torch.cos(mx) / norm, valid
