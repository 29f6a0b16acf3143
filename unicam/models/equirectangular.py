"""The equirectangular (longitude-latitude) projection: a destination for rectifying lenses
past 180 degrees, and the usual format of 360-degree images."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch

from ..base import CameraModel
from ..numerics import nonzero_sqrt, tiny


class Equirectangular(CameraModel):
    """Longitude-latitude projection, parameters ``[fx, fy, cx, cy]``.

    ``u = fx lon + cx``, ``v = fy lat + cy`` with ``lon = atan2(x, z)`` in ``[-pi, pi]`` and
    ``lat = atan2(y, sqrt(x^2 + z^2))`` in ``[-pi/2, pi/2]`` (y points down, as in every camera
    frame here). The ray of a pixel is ``(sin lon cos lat, sin lat, cos lon cos lat)``. Every
    point but the origin projects; pixels outside the longitude and latitude ranges are invalid.
    ``Equirectangular.full(size)`` spans the whole sphere.

    Args:
        fx: pixels per radian of longitude, > 0.
        fy: pixels per radian of latitude, > 0.
        cx: the column of longitude 0.
        cy: the row of latitude 0.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        >>> from unicam import Equirectangular
        >>> pano = Equirectangular.full((512, 256))
        >>> pixels, valid = pano.project(torch.tensor([[0., 0., 1.], [0., 0., -1.], [1., 0., 0.]]))
        >>> pixels
        tensor([[255.5000, 127.5000],
                [511.5000, 127.5000],
                [383.5000, 127.5000]])
    """

    name = "equirectangular"
    param_names = ("fx", "fy", "cx", "cy")

    @classmethod
    def full(cls, size: Sequence[int], **kwargs: Any) -> Equirectangular:
        """The projection whose ``(width, height)`` image covers the whole sphere exactly:
        column u has longitude ``-pi + (u + 0.5) 2 pi / W``, row v latitude
        ``-pi/2 + (v + 0.5) pi / H``.

        Example:
            >>> Equirectangular.full((512, 256))
            Equirectangular(fx=81.4873, fy=81.4873, cx=255.5, cy=127.5, size=(512, 256))
        """
        width, height = size
        return cls(
            width / (2 * math.pi), height / math.pi, width / 2 - 0.5, height / 2 - 0.5,
            size=size, **kwargs,
        )  # fmt: skip

    @classmethod
    def _project(cls, extra, x, y, z):
        eps = tiny(x.dtype)
        horizontal2 = x * x + z * z
        squared = horizontal2 + y * y
        _, nonzero = nonzero_sqrt(squared, eps)
        # overflowed (a point near the float maximum): invalid, so the driver rescales it
        nonzero &= squared < math.inf
        # At the poles longitude is undefined: take 0, on inputs that keep atan2's gradient finite.
        off_pole = horizontal2 > eps
        horizontal, _ = nonzero_sqrt(horizontal2, eps)
        horizontal = torch.where(off_pole, horizontal, torch.zeros_like(horizontal))
        lon = torch.atan2(
            torch.where(off_pole, x, torch.zeros_like(x)),
            torch.where(off_pole, z, torch.ones_like(z)),
        )
        lat = torch.atan2(torch.where(nonzero, y, torch.ones_like(y)), horizontal)
        return lon, lat, nonzero

    @classmethod
    def _unproject(cls, extra, mx, my):
        valid = (mx.abs() <= math.pi) & (my.abs() <= math.pi / 2)
        cos_lat = torch.cos(my)
        return torch.sin(mx) * cos_lat, torch.sin(my), torch.cos(mx) * cos_lat, valid
