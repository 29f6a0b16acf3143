"""The image plane: image sizes, the image's extent, and how resizing, cropping and flipping an
image change a camera's parameters.

The transforms act on the linear part ``u = fx * mx + cx`` only (and on the parameters that
change sign under a mirror), so they are the same for every model, and they take a parameter
tensor ``(*B, P)`` in the order of a model's ``param_names``: ``unicam.functional`` users call
them on their own tensors, and ``CameraModel.scale``, ``resize``, ``crop`` and ``flip`` are
these with the checks of a camera's size around them. Gradients flow through.

Example:
    >>> import torch
    >>> from unicam.imageplane import scaled_params
    >>> scaled_params(torch.tensor([500.0, 500.0, 319.5, 239.5]), 0.5, 0.5)
    tensor([250.0000, 250.0000, 159.5000, 119.5000])
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor

if TYPE_CHECKING:
    from .base import CameraModel

__all__ = [
    "as_size",
    "cropped_params",
    "field_of_view",
    "flipped_params",
    "inside_image",
    "scaled_params",
]


def as_size(size: Any, argument: str = "size") -> tuple[int, int] | None:
    """``size`` as ``(width, height)`` of positive ints (None stays None), or a ``ValueError``
    naming ``argument``.

    Example:
        >>> as_size([640, 480.0])
        (640, 480)
    """
    if size is None:
        return None
    try:
        width, height = size
    except (TypeError, ValueError):
        raise ValueError(f"{argument} must be (width, height), got {size!r}") from None
    for value in (width, height):
        if isinstance(value, bool) or int(value) != value or value <= 0:
            raise ValueError(
                f"{argument} must be two positive integers (width, height), got {size!r}"
            )
    return int(width), int(height)


def inside_image(u: Tensor, v: Tensor, size: tuple[int, int], margin: float = 0.0) -> Tensor:
    """Whether each pixel ``(u, v)`` (planes of one shape, or broadcastable) lies in
    ``[-0.5 + margin, W - 0.5 - margin] x [-0.5 + margin, H - 0.5 - margin]``, the image's
    extent under the pixel-centre convention; ``CameraModel.in_image`` on separate planes.

    Example:
        >>> inside_image(torch.tensor([-0.5, 639.6]), torch.tensor([0.0, 0.0]), (640, 480))
        tensor([ True, False])
    """
    width, height = size
    low = -0.5 + margin
    return (u >= low) & (u <= width - 0.5 - margin) & (v >= low) & (v <= height - 0.5 - margin)


def scaled_params(params: Tensor, sx: float, sy: float) -> Tensor:
    """``(*B, P)`` parameters of the image resized by ``(sx, sy)``: ``f' = s f`` and
    ``c' = s (c + 0.5) - 0.5`` (the pixel-centre convention); the other parameters unchanged.

    Example:
        >>> scaled_params(torch.tensor([300.0, 300.0, 319.5, 239.5, 0.6]), 2.0, 2.0)
        tensor([600.0000, 600.0000, 639.5000, 479.5000,   0.6000])
    """
    factors = params.new_tensor([sx, sy, sx, sy])
    offsets = params.new_tensor([0.0, 0.0, 0.5 * (sx - 1), 0.5 * (sy - 1)])
    linear = params[..., :4] * factors + offsets
    return torch.cat((linear, params[..., 4:]), -1)


def cropped_params(params: Tensor, x0: float, y0: float) -> Tensor:
    """``(*B, P)`` parameters of the image cropped at the top-left pixel ``(x0, y0)``:
    ``c' = c - (x0, y0)``.

    Example:
        >>> cropped_params(torch.tensor([500.0, 500.0, 319.5, 239.5]), 64, 48)
        tensor([500.0000, 500.0000, 255.5000, 191.5000])
    """
    shift = params.new_tensor([0.0, 0.0, float(x0), float(y0)])
    return torch.cat((params[..., :4] - shift, params[..., 4:]), -1)


def flipped_params(params: Tensor, extent: int, axis: str = "x", odd: Sequence[int] = ()) -> Tensor:
    """``(*B, P)`` parameters of the mirrored image: ``cx' = W - 1 - cx`` for ``axis="x"``
    (``extent`` is the width W; ``cy' = H - 1 - cy`` for ``"y"``, ``extent`` the height), and
    the parameters at the indices ``odd`` (a model's ``odd_under_flip[axis]``) negated.

    Example:
        >>> flipped_params(torch.tensor([500.0, 500.0, 300.0, 240.0]), 640)
        tensor([500., 500., 339., 240.])
    """
    if axis not in ("x", "y"):
        raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
    index = 2 if axis == "x" else 3
    negated = {index, *odd}
    count = params.shape[-1]
    signs = params.new_tensor([-1.0 if i in negated else 1.0 for i in range(count)])
    offset = params.new_tensor([extent - 1.0 if i == index else 0.0 for i in range(count)])
    return params * signs + offset


def field_of_view(camera: CameraModel, size: tuple[int, int], samples: int = 2001) -> Tensor:
    """``(*B, 3)`` field of view in degrees of ``camera`` on an image of ``size``: horizontal,
    vertical and diagonal, in float64 (``CameraModel.fov``, which documents it, returns it in
    the camera's dtype).

    Example:
        >>> from unicam import Pinhole
        >>> field_of_view(Pinhole(320.0, 320.0, 319.5, 239.5), (640, 480))[0].round()
        tensor(90., dtype=torch.float64)
    """
    width, height = size
    camera = camera.detach().to(torch.float64)
    device = camera.device
    lines = [
        ((-0.5, (height - 1) / 2), (width - 0.5, (height - 1) / 2)),
        (((width - 1) / 2, -0.5), ((width - 1) / 2, height - 0.5)),
        ((-0.5, -0.5), (width - 0.5, height - 0.5)),
    ]
    t = torch.linspace(0.0, 1.0, samples, dtype=torch.float64, device=device)
    t = t.expand(*camera.batch_shape, samples)
    result = []
    for (u0, v0), (u1, v1) in lines:

        def unproject(t, u0=u0, v0=v0, u1=u1, v1=v1):
            pixels = torch.stack((u0 + (u1 - u0) * t, v0 + (v1 - v0) * t), -1)
            return camera.unproject(pixels)

        rays, valid = unproject(t)
        index = torch.arange(samples, device=device).expand(valid.shape)
        first = torch.where(valid, index, samples).amin(-1, keepdim=True).clamp(max=samples - 1)
        last = torch.where(valid, index, -1).amax(-1, keepdim=True).clamp(min=0)
        # Where the valid region ends inside the image (a fisheye circle), bisect between
        # the outermost valid sample and its invalid neighbour: the angle changes fastest
        # right at that edge, so the sample grid alone would fall short.
        ends = []
        for inner, step in ((first, -1), (last, 1)):
            outer = (inner + step).clamp(0, samples - 1)
            good, bad = t.gather(-1, inner), t.gather(-1, outer)
            for _ in range(48):
                middle = 0.5 * (good + bad)
                ok = unproject(middle)[1]
                good, bad = torch.where(ok, middle, good), torch.where(ok, bad, middle)
            ray = unproject(good)[0]
            ends.append(torch.atan2(ray[..., :2].norm(dim=-1), ray[..., 2]))
        spread = ends[0] + ends[1]
        spread = torch.where(valid.any(-1, keepdim=True), spread, torch.zeros_like(spread))
        result.append(spread[..., 0])
    return torch.rad2deg(torch.stack(result, -1))
