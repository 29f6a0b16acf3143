"""The pinhole camera: ``u = fx x / z + cx``."""

from __future__ import annotations

import torch

from ..base import CameraModel, FileForm
from ..numerics import epsilon, far_squared, plane_quotients


class Pinhole(CameraModel):
    """The pinhole (perspective) camera, parameters ``[fx, fy, cx, cy]``.

    Projection ``u = fx x / z + cx``, ``v = fy y / z + cy``, valid for points in front of the
    camera (``z`` above a relative epsilon of ``|x|`` and ``|y|``, so the result stays
    bounded: ``|x / z| < 1 / eps``).
    Unprojection ``(mx, my, 1) / |(mx, my, 1)|`` is valid everywhere.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels (the centre of the top-left pixel is (0, 0)).
        cy: principal point y in pixels.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (default: promoted from tensor arguments, else torch's
            default dtype).
        device: of the parameter tensor (default: that of tensor arguments, else the CPU).

    Example:
        >>> from unicam import Pinhole
        >>> cam = Pinhole(458.654, 457.296, 367.215, 248.375, size=(752, 480))
        >>> pixels, valid = cam.project(torch.tensor([[0.1, -0.2, 1.0], [0.0, 0.0, -1.0]]))
        >>> pixels[0], valid
        (tensor([413.0804, 156.9158]), tensor([ True, False]))
    """

    name = "pinhole"
    param_names = ("fx", "fy", "cx", "cy")
    far_rays_converge = True
    whole_range = True
    files = (
        FileForm("basalt", ("pinhole",)),
        FileForm("kalibr", ("pinhole", "none"), ("fx", "fy", "cx", "cy")),
        FileForm("colmap", ("PINHOLE",), ("fx", "fy", "cx", "cy")),
        FileForm("colmap", ("SIMPLE_PINHOLE",), ("f", "cx", "cy")),
        # the formats whose pinhole carries distortion terms: Pinhole where they are zero
        FileForm(
            "camodocal",
            ("PINHOLE",),
            ("k1", "k2", "p1", "p2", "fx", "fy", "cx", "cy"),
            fixed=dict.fromkeys(("k1", "k2", "p1", "p2"), 0.0),
        ),
        FileForm(
            "orbslam3",
            ("PinHole",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed=dict.fromkeys(("k1", "k2", "p1", "p2", "k3"), 0.0),
        ),
        FileForm("orbslam3", ("Rectified",), ("fx", "fy", "cx", "cy")),
        FileForm(
            "ros",
            ("plumb_bob",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed=dict.fromkeys(("k1", "k2", "p1", "p2", "k3"), 0.0),
        ),
        FileForm("nerfstudio", ("PINHOLE",), ("fx", "fy", "cx", "cy")),
        FileForm(
            "nerfstudio",
            ("OPENCV",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed=dict.fromkeys(("k1", "k2", "p1", "p2", "k3"), 0.0),
        ),
    )

    @classmethod
    def _project(cls, extra, x, y, z):
        # z > eps max(|x|, |y|): compared without squares, so that no point overflows or
        # underflows it and none needs rescaling first (whole_range); it implies z > 0
        largest = torch.maximum(x.detach().abs(), y.detach().abs())
        boundary = largest * epsilon(z.dtype)
        valid = z.detach() > boundary
        if not torch.compiler.is_compiling():
            # eager, each operation is a pass over memory, and the select takes the fewest:
            # outside the domain a denominator above |x| and |y| keeps the pixel finite
            return (*plane_quotients(x, y, torch.where(valid, z, largest.add_(1))), valid)
        # Compiled, the denominator is clamped at a floor just above the boundary instead: a
        # select that feeds a division becomes a branch around it, which mispredicts where
        # valid and invalid points alternate, and under backward the select's saved buffers
        # cost more than the clamp's recomputation (docs/benchmarks.md, stops 30 and 31)
        return (*plane_quotients(x, y, z, boundary), valid)

    @classmethod
    def _unproject(cls, extra, mx, my):
        r2 = mx * mx + my * my
        inverse = torch.rsqrt(r2 + 1)
        # valid everywhere; "invalid" past the far radius tells the driver to pull the pixel in
        return mx * inverse, my * inverse, inverse, r2 < far_squared(mx.dtype)
