"""Geometry that several parts of unicam share, written once: rotations, pixel grids and the
normalisation of pixel coordinates for ``torch.nn.functional.grid_sample``.

Example:
    >>> import torch
    >>> from unicam.geometry import pixel_grid, so3_exp, so3_log
    >>> pixel_grid(2, 3)[1, 2]  # (u, v) of the pixel in row 1, column 2
    tensor([2., 1.])
    >>> omega = torch.tensor([0.1, -0.2, 0.3])
    >>> torch.allclose(so3_log(so3_exp(omega)), omega)
    True
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

__all__ = ["OUTSIDE", "pixel_grid", "pixel_planes", "so3_exp", "so3_log", "to_grid"]

OUTSIDE = -8.0
"""Where ``to_grid`` points pixels that see nothing, in grid_sample's normalised units:
outside ``[-1, 1]`` by more than the reach of every interpolation kernel (bicubic reads two
pixels beyond its position) for any image width, so ``padding_mode="zeros"`` reads 0 there and
``"border"`` the border, and no gradient reaches anything through them."""


def so3_exp(omega: Tensor) -> Tensor:
    """Rotation matrices ``(*B, 3, 3)`` from axis-angle vectors ``(*B, 3)`` (Rodrigues),
    with a finite value and gradient at zero.

    Example:
        >>> so3_exp(torch.tensor([0.0, 0.0, math.pi / 2])).round(decimals=6)
        tensor([[ 0., -1.,  0.],
                [ 1.,  0.,  0.],
                [ 0.,  0.,  1.]])
    """
    theta2 = (omega * omega).sum(-1, keepdim=True)[..., None]
    small = theta2 < 1e-12
    safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = torch.sqrt(safe)
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / safe)
    x, y, z = omega.unbind(-1)
    zero = torch.zeros_like(x)
    W = torch.stack((zero, -z, y, z, zero, -x, -y, x, zero), -1).reshape(*omega.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device)
    return eye + a * W + b * (W @ W)


def so3_log(R: Tensor) -> Tensor:
    """Axis-angle vectors ``(*B, 3)`` of rotation matrices ``(*B, 3, 3)``: the inverse of
    ``so3_exp`` for angles in ``[0, pi]``, finite at the identity and at half turns.

    Near a half turn ``R - R^T`` vanishes and the axis comes from the symmetric part instead,
    signed by ``R - R^T`` (at exactly pi either sign is the same rotation).

    Example:
        >>> R = so3_exp(torch.tensor([0.0, 0.0, math.pi / 2], dtype=torch.float64))
        >>> so3_log(R)
        tensor([0.0000, 0.0000, 1.5708], dtype=torch.float64)
    """
    if not isinstance(R, Tensor) or R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"R must have shape (*B, 3, 3), got {tuple(getattr(R, 'shape', ()))}")
    trace = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos = ((trace - 1) / 2).clamp(-1.0, 1.0)
    skew = torch.stack(
        (R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]), -1
    )
    sin = 0.5 * torch.linalg.vector_norm(skew, dim=-1)
    theta = torch.atan2(sin, cos)
    # theta / (2 sin theta) with its series near 0 (where both vanish)
    small = theta < 1e-4
    safe_sin = torch.where(small, torch.ones_like(sin), sin)
    factor = torch.where(small, 0.5 + theta * theta / 12, theta / (2 * safe_sin))
    regular = skew * factor[..., None]
    # Past 3 pi / 4 the skew part, of size sin(theta), loses digits: the axis comes from the
    # symmetric part instead, (R + R^T) / 2 - cos I = (1 - cos) a a^T (its largest column),
    # signed by the skew part.
    symmetric = 0.5 * (R + R.transpose(-1, -2)) - cos[..., None, None] * torch.eye(
        3, dtype=R.dtype, device=R.device
    )
    column = torch.linalg.vector_norm(symmetric, dim=-2).argmax(-1)
    axis = symmetric.gather(-1, column[..., None, None].expand(*column.shape, 3, 1))[..., 0]
    norm = torch.linalg.vector_norm(axis, dim=-1, keepdim=True)
    axis = axis / torch.where(norm > 0, norm, torch.ones_like(norm))
    sign = torch.where((axis * skew).sum(-1) < 0, -1.0, 1.0).to(R.dtype)
    near_pi = theta > 0.75 * math.pi
    return torch.where(near_pi[..., None], axis * (sign * theta)[..., None], regular)


def pixel_planes(
    height: int, width: int, dtype=None, device=None, *, flat: bool = False
) -> tuple[Tensor, Tensor]:
    """The ``u`` and ``v`` coordinates of every pixel centre as two ``(H, W)`` planes
    (expanded views, no copy), or with ``flat`` two ``(H W,)`` vectors from one flat index
    (under ``torch.compile`` that keeps a whole image in one fused loop).

    Example:
        >>> u, v = pixel_planes(2, 3)
        >>> u
        tensor([[0., 1., 2.],
                [0., 1., 2.]])
        >>> pixel_planes(2, 3, flat=True)[1]
        tensor([0., 0., 0., 1., 1., 1.])
    """
    dtype = dtype or torch.get_default_dtype()
    if flat:
        index = torch.arange(width * height, device=device)
        return (index % width).to(dtype), (index // width).to(dtype)
    u = torch.arange(width, dtype=dtype, device=device).expand(height, width)
    v = torch.arange(height, dtype=dtype, device=device)[:, None].expand(height, width)
    return u, v


def pixel_grid(height: int, width: int, dtype=None, device=None, *, step: int = 1) -> Tensor:
    """Pixel centres ``(H, W, 2)`` as ``(u, v)``; the top-left pixel's centre is (0, 0). With
    ``step`` every ``step``-th row and column: ``(ceil(H / step), ceil(W / step), 2)``.

    Example:
        >>> grid = pixel_grid(2, 3)
        >>> grid.shape, grid[1, 2]
        (torch.Size([2, 3, 2]), tensor([2., 1.]))
        >>> pixel_grid(5, 5, step=2)[:, 0, 1]
        tensor([0., 2., 4.])
    """
    if isinstance(step, bool) or not isinstance(step, int) or step < 1:
        raise ValueError(f"step must be a positive number of pixels, got {step!r}")
    dtype = dtype or torch.get_default_dtype()
    rows = torch.arange(0, height, step, dtype=dtype, device=device)
    columns = torch.arange(0, width, step, dtype=dtype, device=device)
    shape = (len(rows), len(columns))
    return torch.stack((columns.expand(shape), rows[:, None].expand(shape)), -1)


def to_grid(pixels: Tensor, valid: Tensor, size: Sequence[int]) -> Tensor:
    """Pixels ``(..., 2)`` as a grid for ``grid_sample(image, grid, align_corners=False)`` of
    an image of ``size = (width, height)``: ``x = (2 u + 1) / W - 1``, ``y = (2 v + 1) / H - 1``,
    and ``OUTSIDE`` where ``valid`` (``(...)``) is False.

    Example:
        >>> to_grid(torch.tensor([[0.0, 0.0], [3.0, 1.0]]), torch.tensor([True, False]), (4, 2))
        tensor([[-0.7500, -0.5000],
                [-8.0000, -8.0000]])
    """
    width, height = size
    grid = (2 * pixels + 1) / pixels.new_tensor([width, height]) - 1
    return torch.where(valid[..., None], grid, torch.full_like(grid, OUTSIDE))
