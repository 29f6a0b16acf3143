"""Functions over plain tensors: ``project(model, params, points)`` and ``unproject``.

For code that keeps intrinsics as a tensor (an optimiser's state, a network's output, a
``torch.func`` transform) rather than a camera object. ``model`` is a registered name
(``"ds"``) or a model class; ``params`` is ``(*B, P)`` in the model's ``param_names`` order.
The results are exactly the camera methods' (the same code runs), with the same batching,
validity masks and gradients.

Example:
    >>> import torch
    >>> from unicam import functional
    >>> params = torch.tensor([349.76, 348.72, 365.89, 249.33, -0.241, 0.567])
    >>> pixels, valid = functional.project("ds", params, torch.tensor([[0.0, 0.0, 1.0]]))
    >>> pixels, valid
    (tensor([[365.8900, 249.3300]]), tensor([True]))
    >>> rays, valid = functional.unproject("ds", params, pixels)
    >>> rays
    tensor([[0., 0., 1.]])
"""

from __future__ import annotations

from torch import Tensor

from .base import CameraModel
from .models import get_model

__all__ = ["param_groups", "project", "unproject"]


def _camera(model: str | type[CameraModel], params: Tensor, check: bool) -> CameraModel:
    return get_model(model).from_params(params, check=check)


def project(
    model: str | type[CameraModel], params: Tensor, points: Tensor, *, check: bool = True
) -> tuple[Tensor, Tensor]:
    """``model`` with parameters ``params`` ``(*B, P)`` projects ``points`` ``(*B, *S, 3)``.

    Args:
        model: a registered name or a model class.
        params: ``(*B, P)`` in the order of the model's ``param_names``.
        points: ``(*B, *S, 3)`` or ``(*S, 3)`` shared (see ``CameraModel.project``).
        check: test the parameter bounds (pass False where they hold by construction).

    Returns:
        ``(pixels (*B, *S, 2), valid (*B, *S))``.

    Example:
        >>> import torch
        >>> project("pinhole", torch.tensor([500.0, 500.0, 320.0, 240.0]), torch.tensor([0.1, 0.0, 1.0]))
        (tensor([370., 240.]), tensor(True))
    """
    return _camera(model, params, check).project(points)


def unproject(
    model: str | type[CameraModel], params: Tensor, pixels: Tensor, *, check: bool = True
) -> tuple[Tensor, Tensor]:
    """``model`` with parameters ``params`` ``(*B, P)`` unprojects ``pixels`` ``(*B, *S, 2)``
    to unit rays.

    Args:
        model: a registered name or a model class.
        params: ``(*B, P)`` in the order of the model's ``param_names``.
        pixels: ``(*B, *S, 2)`` or ``(*S, 2)`` shared (see ``CameraModel.unproject``).
        check: test the parameter bounds.

    Returns:
        ``(rays (*B, *S, 3), valid (*B, *S))``.

    Example:
        >>> import torch
        >>> unproject("pinhole", torch.tensor([500.0, 500.0, 320.0, 240.0]), torch.tensor([320.0, 240.0]))
        (tensor([0., 0., 1.]), tensor(True))
    """
    return _camera(model, params, check).unproject(pixels)


def param_groups(model: str | type[CameraModel]) -> dict[str, tuple[str, ...]]:
    """The model's parameters by group: ``"focal"`` (fx, fy), ``"principal_point"`` (cx, cy)
    and ``"shape"`` (the rest: alpha, beta, xi, distortion coefficients), as calibration
    releases them one by one (see ``LearnableCamera.freeze``).

    Example:
        >>> param_groups("eucm")
        {'focal': ('fx', 'fy'), 'principal_point': ('cx', 'cy'), 'shape': ('alpha', 'beta')}
    """
    return get_model(model).param_groups()
