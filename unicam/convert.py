"""Conversions between camera models: exact embeddings, least-squares fits, the mapping error.

Raw parameters are a poor way to compare two cameras (focal length and alpha or xi trade off),
so every conversion here reports errors in pixels: the reprojection error of the fit and the
mapping error of Hagemann et al. (IJCV 2021), the RMS pixel distance between the two cameras
after the rotation that best aligns their rays.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.autograd import forward_ad

from .base import CameraModel
from .geometry import pixel_grid, so3_exp
from .models import MODELS, UCM, get_model
from .models.ucm import from_mei, to_mei

__all__ = ["FitReport", "convert", "embed", "fit", "from_omnidir", "mapping_error", "to_omnidir"]

Target = type[CameraModel] | str

#: Pixels closer than this to the edge of the source's valid region are not fitted.
RIM = 2.0


# ---------------------------------------------------------------------------------------------
# exact embeddings, from the models' own SpecialCase declarations


def _special_case(src: type[CameraModel], target: type[CameraModel]):
    """``(case, into_special)``: the declaration relating the two models, and whether it is
    ``target`` that is the special case of ``src``; None when neither contains the other."""
    for case in src.special_cases:
        if case.model == target.name:
            return case, True
    for case in target.special_cases:
        if case.model == src.name:
            return case, False
    return None


def _embedding(src: type[CameraModel], target: type[CameraModel]):
    """``(condition, params)`` for ``src -> target``, or None: ``condition(params)`` says whether
    a source camera's ``(*B, P)`` parameters lie in the embedding's domain, ``params(params)``
    maps them to the target's, by name."""
    found = _special_case(src, target)
    if found is None:
        return None
    case, into_special = found
    if into_special:  # the general src with the fixed values is the special target
        tested = [n for n in case.values if n not in case.free]
        index = [src.param_names.index(n) for n in tested]
        wanted = [case.values[n] for n in tested]
        picked = [src.param_names.index(n) for n in target.param_names]

        def condition(params: Tensor) -> Tensor:
            return (params[..., index] == params.new_tensor(wanted)).all()

        return condition, lambda params: params[..., picked]

    def extend(params: Tensor) -> Tensor:
        columns = []
        for name in target.param_names:
            if name in src.param_names:
                i = src.param_names.index(name)
                columns.append(params[..., i : i + 1])
            else:
                columns.append(params.new_full((*params.shape[:-1], 1), case.values[name]))
        return torch.cat(columns, -1)

    return (lambda params: torch.tensor(True)), extend


EMBEDDINGS: dict[tuple[str, str], tuple[Callable[[Tensor], Tensor], Callable[[Tensor], Tensor]]] = {
    (a.name, b.name): rule
    for a in MODELS.values()
    for b in MODELS.values()
    if (rule := _embedding(a, b)) is not None
}
"""The exact identities between models (design.md): EUCM(beta=1) == UCM, DS(xi=0) == UCM,
UCM(alpha=0) == Pinhole, RadTan(0) == Pinhole, and their compositions, keyed by model names:
``(condition, params)`` on the full ``(*B, P)`` parameters. Derived from the models'
``special_cases`` (which ``embed`` reads directly, so a model registered later counts too)."""


def embed(src: CameraModel, target: Target) -> CameraModel | None:
    """The exact equivalent of ``src`` in the ``target`` model, or None if there is none.

    Exact means the same pixel for every ray: Pinhole into UCM/EUCM/DS, UCM into EUCM and DS,
    and back where the extra parameters take their special values (EUCM with beta = 1, DS
    with xi = 0, UCM with alpha = 0).

    Example:
        >>> from unicam import UCM, DS
        >>> embed(UCM(235.4, 245.1, 186.5, 132.6, 0.65), DS)
        DS(fx=235.4, fy=245.1, cx=186.5, cy=132.6, xi=0, alpha=0.65)
        >>> embed(DS(181.4, 188.9, 186.4, 132.6, -0.23, 0.571), UCM) is None
        True
    """
    model = get_model(target)
    if type(src) is model:
        return src
    rule = _embedding(type(src), model)
    if rule is None:
        return None
    condition, params = rule
    if not bool(condition(src.params.detach())):
        return None
    return model.from_params(params(src.params), src.size)


def from_omnidir(
    K: np.ndarray | Tensor,
    xi: float,
    D: np.ndarray | Tensor | None = None,
    size: Sequence[int] | None = None,
) -> UCM:
    """The UCM equal to OpenCV's omnidir (Mei) model with zero distortion.

    Mei projects ``u = gamma_x x / (z + xi |P|) + cx``; UCM has ``alpha = xi / (1 + xi)`` and
    ``f = gamma (1 - alpha)``.

    Args:
        K: ``3 x 3`` camera matrix ``[[gamma_x, s, cx], [0, gamma_y, cy], [0, 0, 1]]``, s = 0.
        xi: Mei's xi, >= 0.
        D: distortion ``(k1, k2, p1, p2)``; must be zero (otherwise fit the distorted model).
        size: optional image size.

    Example:
        >>> import numpy as np
        >>> from_omnidir(np.array([[600., 0., 320.], [0., 600., 240.], [0., 0., 1.]]), 1.0)
        UCM(fx=300, fy=300, cx=320, cy=240, alpha=0.5, dtype=torch.float64)
    """
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise ValueError(f"K must be a 3 x 3 camera matrix, got {K.tolist()}")
    if K[0, 1] != 0:
        raise ValueError(f"K has skew {K[0, 1]}: UCM has none")
    if D is not None and np.any(np.asarray(D, dtype=np.float64) != 0):
        raise ValueError(
            "omnidir distortion D is not zero: Mei with distortion is not UCM; fit it instead"
        )
    xi = float(np.asarray(xi, dtype=np.float64).reshape(-1)[0])
    fx, fy, alpha = from_mei(float(K[0, 0]), float(K[1, 1]), xi)
    return UCM(fx, fy, K[0, 2], K[1, 2], alpha, size=size, dtype=torch.float64)


def to_omnidir(camera: UCM) -> tuple[np.ndarray, float]:
    """OpenCV omnidir's ``(K, xi)`` for a single UCM camera (use ``D = 0``).

    Example:
        >>> K, xi = to_omnidir(UCM(300., 300., 320., 240., 0.5))
        >>> K.tolist(), xi
        ([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]], 1.0)
    """
    if not isinstance(camera, UCM) or camera.batch_shape:
        raise ValueError("to_omnidir takes a single UCM camera (convert other models first)")
    fx, fy, cx, cy, alpha = camera.params.tolist()
    if alpha >= 1:
        raise ValueError("UCM with alpha = 1 has xi = infinity in Mei's form")
    gamma_x, gamma_y, xi = to_mei(fx, fy, alpha)
    return np.array([[gamma_x, 0.0, cx], [0.0, gamma_y, cy], [0.0, 0.0, 1.0]]), xi


# ---------------------------------------------------------------------------------------------
# fitting


@dataclass
class FitReport:
    """What a conversion cost, in pixels. Tensors have the cameras' batch shape.

    Attributes:
        rms: RMS reprojection error of the fitted camera over the fitted pixels.
        max: largest reprojection error over them.
        coverage: fraction of the source image (valid pixels) whose rays the target sees.
        mapping_error: Hagemann et al.'s mapping error between source and result.
        points: number of pixels fitted.
        iterations: Levenberg-Marquardt iterations run (0 for an exact embedding).
        exact: whether the result is an exact embedding (no fit).

    Example:
        >>> from unicam import EUCM, UCM
        >>> eucm = EUCM(460.76, 459.41, 365.89, 249.33, alpha=0.59, beta=1.13, size=(752, 480))
        >>> ucm, report = convert(eucm, UCM, allow_fit=True, step=16)
        >>> report.exact, report.rms.shape, bool(report.mapping_error < 0.2)
        (False, torch.Size([]), True)
        >>> print(convert(ucm, EUCM)[1])
        exact embedding: the same pixel for every ray (0 px error, full coverage)
    """

    rms: Tensor
    max: Tensor
    coverage: Tensor
    mapping_error: Tensor
    points: int
    iterations: int
    exact: bool

    def __str__(self) -> str:
        def show(values: Tensor, digits: str) -> str:
            values = values.reshape(-1).tolist()
            return ", ".join(format(v, digits) for v in values)

        if self.exact:
            return "exact embedding: the same pixel for every ray (0 px error, full coverage)"
        return (
            f"least-squares fit, {self.iterations} iterations over {self.points} pixels: rms {show(self.rms, '.4f')} px, "
            f"max {show(self.max, '.4f')} px, coverage {show(self.coverage * 100, '.1f')} %, "
            f"mapping error {show(self.mapping_error, '.4f')} px"
        )


def _pixel_grid(size: tuple[int, int], step: int | None, dtype: torch.dtype, device) -> Tensor:
    width, height = size
    if step is None:
        step = max(1, int(math.sqrt(width * height / 50_000)))
    return pixel_grid(height, width, dtype, device, step=step).reshape(-1, 2)


def _size(camera: CameraModel, size) -> tuple[int, int]:
    return camera._image_size(size, "this conversion")


def _least_squares(
    residuals: Callable[[Tensor], tuple[Tensor, Tensor]],
    theta: Tensor,
    project: Callable[[Tensor], Tensor],
    iterations: int,
) -> tuple[Tensor, int]:
    """Batched Levenberg-Marquardt on ``sum |r|^2`` over the last dims of ``residuals(theta)``.

    ``residuals(theta)`` returns ``(r (*B, N, 2), ok (*B, N))``; a step that makes any point
    not ``ok`` is rejected like one that raises the cost. ``project`` maps a step's result back
    into the parameter bounds. Jacobians come from forward-mode AD, one column per parameter.
    """
    count = theta.shape[-1]
    batch = theta.shape[:-1]
    damping = torch.full(batch, 1e-3, dtype=theta.dtype, device=theta.device)  # relative to |J_i|^2

    def cost_of(theta: Tensor) -> Tensor:
        r, ok = residuals(theta)
        cost = (r * r).sum((-1, -2))
        return torch.where(ok.all(-1), cost, torch.full_like(cost, math.inf))

    cost = cost_of(theta)
    done = 0
    while done < iterations:
        done += 1
        columns = []
        # Forward-mode AD with dual tensors, one column per parameter (cheaper per operation
        # than torch.func.jvp's functional wrapper).
        with forward_ad.dual_level():
            for j in range(count):
                tangent = torch.zeros_like(theta)
                tangent[..., j] = 1
                r, dr = forward_ad.unpack_dual(residuals(forward_ad.make_dual(theta, tangent))[0])
                columns.append(dr.reshape(*batch, -1))
            r = r.detach()
        J = torch.stack(columns, -1)  # (*B, 2N, P)
        r = r.reshape(*batch, -1)
        # Damped Gauss-Newton on the column-scaled Jacobian through its QR factors, not the
        # normal equations: those square a condition number that is already large where
        # parameters trade off (DS's xi, alpha and focal length).
        scale = torch.linalg.vector_norm(J, dim=-2).clamp(min=torch.finfo(theta.dtype).tiny)
        Q, R = torch.linalg.qr(J / scale[..., None, :])
        rhs = -(Q.transpose(-1, -2) @ r[..., None])
        eye = torch.eye(count, dtype=theta.dtype, device=theta.device)
        improved = torch.zeros(batch, dtype=torch.bool, device=theta.device)
        for _ in range(12):
            A = torch.cat((R, damping[..., None, None].sqrt() * eye), -2)
            b = torch.cat((rhs, torch.zeros_like(rhs)), -2)
            step = torch.linalg.lstsq(A, b).solution[..., 0] / scale
            candidate = project(theta + step)
            new_cost = cost_of(candidate)
            accept = new_cost < cost
            theta = torch.where(accept[..., None], candidate, theta)
            relative = (cost - new_cost) / cost.clamp(min=torch.finfo(theta.dtype).tiny)
            cost = torch.where(accept, new_cost, cost)
            damping = torch.where(accept, damping * 0.3, damping * 10).clamp(1e-12, 1e12)
            improved = improved | (accept & (relative > 1e-14))
            if bool(accept.all()):
                break
        if not bool(improved.any()):
            break
    return theta, done


def _bounds(model: type[CameraModel], dtype: torch.dtype, device) -> tuple[Tensor, Tensor]:
    low, high = [], []
    for name in model.param_names:
        bound = model.bound(name)
        # open ends are kept a hair inside
        low.append(bound.low + (1e-9 if bound.low_open else 0.0))
        high.append(bound.high - (1e-9 if bound.high_open else 0.0))
    return torch.tensor(low, dtype=dtype, device=device), torch.tensor(
        high, dtype=dtype, device=device
    )


def _effective_focal(camera: CameraModel) -> Tensor:
    """``(*B, 2)`` pixels per unit of x/z at the optical axis: every model is a pinhole there."""
    eps = 1e-6
    rays = torch.tensor(
        [[0.0, 0.0, 1.0], [eps, 0.0, 1.0], [0.0, eps, 1.0]],
        dtype=camera.dtype,
        device=camera.device,
    )
    pixels, _ = camera.project(rays)
    return torch.stack(
        (
            (pixels[..., 1, 0] - pixels[..., 0, 0]) / eps,
            (pixels[..., 2, 1] - pixels[..., 0, 1]) / eps,
        ),
        -1,
    )


def _initial(src: CameraModel, model: type[CameraModel]) -> Tensor:
    """Start from the target's neutral extra parameters with the source's focal length and
    principal point at the optical axis, so both agree to first order at the image centre."""
    src = src.detach().to(torch.float64)
    axis, _ = src.project(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=src.device))
    extra = torch.tensor(model.default_extra(), dtype=torch.float64, device=src.device)
    unit = model.from_params(
        torch.cat((torch.tensor([1.0, 1.0, 0.0, 0.0], dtype=torch.float64), extra))
    )
    focal = _effective_focal(src) / _effective_focal(unit)
    extra = extra.expand(*src.batch_shape, len(extra))
    return torch.cat((focal, axis, extra), -1)


def fit(
    src: CameraModel,
    target: Target,
    size: Sequence[int] | None = None,
    *,
    max_angle: float | None = None,
    step: int | None = None,
    init: CameraModel | None = None,
    iterations: int = 100,
) -> tuple[CameraModel, FitReport]:
    """Least-squares fit of a ``target`` model to the camera ``src``.

    The pixels of a regular grid over the source image, valid in the source (and within
    ``max_angle`` of the optical axis when given, and more than ``RIM`` = 2 pixels inside the
    edge of a fisheye circle), are unprojected with ``src``; the target's
    parameters minimise the squared reprojection error of those rays by Levenberg-Marquardt,
    batched over cameras, in float64. Rays the target cannot see at the starting point are
    left out (their share shows in ``coverage``) and steps that would lose a fitted ray are
    rejected.

    Args:
        src: the camera to approximate (any model, any batch shape, with its size).
        target: the model to fit, a class (``UCM``) or a name (``"ucm"``).
        size: the image ``(width, height)``; ``src.size`` when omitted.
        max_angle: only fit pixels within this many degrees of the optical axis.
        step: grid spacing in pixels (default: about 50 000 pixels over the image).
        init: a starting camera of the target model (default: the target's neutral extra
            parameters with the source's focal length and principal point).
        iterations: the most Levenberg-Marquardt iterations.

    Returns:
        ``(camera, report)``: the fitted camera in float64 with the source's size, and a
        ``FitReport``.

    Example:
        >>> from unicam import DS, UCM
        >>> ds = DS(349.756, 348.725, 365.894, 249.330, xi=-0.2410, alpha=0.5670, size=(752, 480))
        >>> ucm, report = fit(ds, UCM, step=8)
        >>> round(report.rms.item(), 2), round(ucm.alpha.item(), 2)
        (0.1, 0.65)
    """
    model = get_model(target)
    size = _size(src, size)
    camera = src.detach().to(torch.float64)
    pixels = _pixel_grid(size, step, torch.float64, camera.device)
    rays, keep = camera.unproject(pixels)
    # Leave out the rim of a fisheye circle: rays there sit on the edge of the source's domain,
    # so any target that is not the source itself would lose them and no step could move.
    for offset in ((RIM, 0.0), (-RIM, 0.0), (0.0, RIM), (0.0, -RIM)):
        keep = keep & camera.unproject(pixels + pixels.new_tensor(offset))[1]
    if max_angle is not None:
        keep = keep & (rays[..., 2] >= math.cos(math.radians(max_angle)))
    theta = init.detach().to(torch.float64).params if init is not None else _initial(camera, model)
    if init is not None and type(init) is not model:
        raise ValueError(f"init must be a {model.__name__} camera, got {type(init).__name__}")
    theta = theta.expand(
        *torch.broadcast_shapes(theta.shape[:-1], camera.batch_shape), theta.shape[-1]
    ).clone()
    _, target_ok = model.from_params(theta, check=False).project(rays)
    fitted = keep & target_ok
    weight = fitted.to(torch.float64)[..., None]
    low, high = _bounds(model, torch.float64, camera.device)

    def residuals(theta: Tensor) -> tuple[Tensor, Tensor]:
        projected, ok = model.from_params(theta, check=False).project(rays)
        return (projected - pixels) * weight, ok | ~fitted

    theta, done = _least_squares(
        residuals, theta, lambda t: torch.maximum(torch.minimum(t, high), low), iterations
    )
    result = model.from_params(theta, size)
    projected, ok = result.project(rays)
    error = (projected - pixels).norm(dim=-1)
    count = fitted.sum(-1).clamp(min=1)
    rms = torch.sqrt(torch.where(fitted, error * error, 0).sum(-1) / count)
    worst = torch.where(fitted, error, 0).amax(-1)
    covered = keep & ok & result.in_image(projected, size)
    coverage = covered.sum(-1) / keep.sum(-1).clamp(min=1)
    report = FitReport(
        rms=rms,
        max=worst,
        coverage=coverage.to(torch.float64),
        mapping_error=mapping_error(camera, result, size, step=step),
        points=int(fitted.sum(-1).min()),
        iterations=done,
        exact=False,
    )
    return result, report


def convert(
    src: CameraModel,
    target: Target,
    size: Sequence[int] | None = None,
    *,
    allow_fit: bool = False,
    **fit_options: Any,
) -> tuple[CameraModel, FitReport]:
    """``src`` as a ``target`` camera: exact when an identity exists, otherwise fitted on request.

    Args:
        src: the camera to convert.
        target: the model, a class or a name.
        size: image size for a fit (``src.size`` when omitted).
        allow_fit: fit when no exact embedding exists (otherwise that raises).
        **fit_options: passed to ``fit``.

    Returns:
        ``(camera, report)``; an exact embedding reports zero error and full coverage.

    Example:
        >>> from unicam import Pinhole, EUCM
        >>> eucm, report = convert(Pinhole(458.654, 457.296, 367.215, 248.375), EUCM)
        >>> report.exact, eucm.beta.item()
        (True, 1.0)
        >>> convert(eucm.with_size((752, 480)), "ds")
        Traceback (most recent call last):
        ...
        ValueError: no exact conversion from EUCM to DS: pass allow_fit=True to fit one (or call unicam.convert.fit)
    """
    model = get_model(target)
    exact = embed(src, model)
    if exact is not None:
        zero = torch.zeros(src.batch_shape, dtype=src.dtype, device=src.device)
        return exact, FitReport(zero, zero, zero + 1, zero, 0, 0, True)
    if not allow_fit:
        raise ValueError(
            f"no exact conversion from {type(src).__name__} to {model.__name__}: "
            "pass allow_fit=True to fit one (or call unicam.convert.fit)"
        )
    return fit(src, model, size, **fit_options)


# ---------------------------------------------------------------------------------------------
# mapping error


def _align(source: Tensor, target: Tensor, weight: Tensor) -> Tensor:
    """The rotation R minimising ``sum w |R source - target|^2`` (Kabsch), batched."""
    M = (target[..., :, None] * source[..., None, :] * weight[..., None, None]).sum(-3)
    U, _, Vh = torch.linalg.svd(M)
    d = torch.sign(torch.linalg.det(U @ Vh))
    D = torch.diag_embed(torch.stack((torch.ones_like(d), torch.ones_like(d), d), -1))
    return U @ D @ Vh


def mapping_error(
    a: CameraModel,
    b: CameraModel,
    size: Sequence[int] | None = None,
    *,
    R: Tensor | None = None,
    step: int | None = None,
) -> Tensor:
    """Hagemann et al.'s mapping error between two cameras of the same image, in pixels.

    A regular grid of pixels valid in both cameras is unprojected with ``a``; the rotation
    that best aligns those rays with ``b`` (Kabsch on the rays, then Gauss-Newton on the
    pixel error) compensates what a rotation can explain; the result is the RMS distance
    between each pixel and its ray projected by ``b``.

    Args:
        a: the first camera (any model).
        b: the second camera (any model, batch shape broadcastable with ``a``'s).
        size: image ``(width, height)``; ``a.size`` when omitted.
        R: an optional ``(*B, 3, 3)`` rotation applied to ``a``'s rays first (it is
            compensated like any other, so the result does not depend on it).
        step: grid spacing in pixels (default: about 50 000 pixels).

    Returns:
        ``(*B,)`` RMS pixel error.

    Example:
        >>> from unicam import EUCM, UCM
        >>> a = EUCM(460.76, 459.41, 365.89, 249.33, alpha=0.5903, beta=1.1275, size=(752, 480))
        >>> float(mapping_error(a, a)) < 1e-9
        True
    """
    size = _size(a, size)
    a = a.detach().to(torch.float64)
    b = b.detach().to(torch.float64)
    pixels = _pixel_grid(size, step, torch.float64, a.device)
    rays_a, valid_a = a.unproject(pixels)
    rays_b, valid_b = b.unproject(pixels)
    if R is not None:
        R = torch.as_tensor(R, dtype=torch.float64, device=a.device)
        rays_a = (R[..., None, :, :] @ rays_a[..., None])[..., 0]
    both = valid_a & valid_b
    rotation = _align(rays_a, rays_b, both.to(torch.float64))
    # Gauss-Newton on the pixel error over the rays b sees at the start.
    start = (rotation[..., None, :, :] @ rays_a[..., None])[..., 0]
    _, seen = b.project(start)
    used = both & seen
    weight = used.to(torch.float64)[..., None]
    omega = torch.zeros(*rotation.shape[:-2], 3, dtype=torch.float64, device=a.device)

    def residuals(omega: Tensor) -> tuple[Tensor, Tensor]:
        turned = (so3_exp(omega)[..., None, :, :] @ start[..., None])[..., 0]
        projected, ok = b.project(turned)
        return (projected - pixels) * weight, ok | ~used

    omega, _ = _least_squares(residuals, omega, lambda t: t, 20)
    r, _ = residuals(omega)
    return torch.sqrt((r * r).sum((-1, -2)) / used.sum(-1).clamp(min=1))
