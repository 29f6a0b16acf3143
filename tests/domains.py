"""Each model's domain boundary as a signed, relative margin: for the mask comparisons of
``tolerances.assert_masks_agree`` and the conditioning of value tolerances near the boundary.

For a camera's parameters (floats) and float64 points ``(N, 3)`` or pixels ``(N, 2)``, a
margin is the model's closed-form boundary quantity divided by the size of the terms it is
computed from: positive inside the domain, negative outside, and within ``k eps`` of zero only
where ``k`` roundings of those terms can move a point across. Written from the formulas of
design.md, independently of unicam's code (the polynomial models take their limits from the
numpy oracles of models_spec).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from models_spec import (
    fov_r_max,
    kb4_half_angle,
    kb4_r2_max,
    mei_r2_along,
    mei_radius,
    opencv_r2_along,
    opencv_r_max,
    radtan_r2_along,
    radtan_r_max,
    rttp_half_angle,
    rttp_r2_along,
    tpf_r2_along,
    tpf_r_max,
)

F64 = torch.float64


def _norm(*columns: Tensor) -> Tensor:
    # float64 on values of at most float32's range: squares cannot overflow, and points of any
    # float64 size are rescaled by the callers first
    return torch.sqrt(sum(c * c for c in columns))


def _unified(alpha: float, z: Tensor, d: Tensor, z_size: Tensor) -> Tensor:
    # max(a, 1 - a) z + min(a, 1 - a) d > 0 (design.md's w1 test), relative to the size of
    # the terms z and d are computed from: a relative margin of eps in d is how close to the
    # boundary a division stays bounded, and d's own rounding is of that order
    high, low = max(alpha, 1 - alpha), min(alpha, 1 - alpha)
    return (high * z + low * d) / (z_size + d)


def _unit(points: Tensor) -> Tensor:
    """Points scaled by their largest |coordinate| (the domain is a cone: scale-free)."""
    points = points.to(F64)
    largest = points.abs().amax(-1, keepdim=True)
    return points / torch.where(largest > 0, largest, 1.0)


def project_margin(name: str, params, points: Tensor, dtype: torch.dtype = F64) -> Tensor:
    """The margin of each point from the projection domain's boundary (the origin: 0), for a
    camera computing in ``dtype`` (RadTan's domain stops at ``eps^-1/2`` of it)."""
    x, y, z = _unit(points).unbind(-1)
    d = _norm(x, y, z)
    extra = tuple(float(v) for v in params[4:])
    if name in ("pinhole", "radtan", "fov"):
        margin = z / torch.where(d > 0, d, 1.0)
        if name == "radtan":
            r_max = min(radtan_r_max(*extra), torch.finfo(dtype).eps ** -0.5)
            r = _norm(x, y) / torch.where(z > 0, z, 1.0)
            inside = (r_max - r) / (r_max + r) if math.isfinite(r_max) else torch.ones_like(r)
            margin = torch.minimum(margin, torch.where(z > 0, inside, margin))
    elif name == "ucm":
        margin = _unified(extra[0], z, d, z.abs())
    elif name == "eucm":
        alpha, beta = extra
        margin = _unified(alpha, z, _norm(math.sqrt(beta) * x, math.sqrt(beta) * y, z), z.abs())
    elif name == "ds":
        xi, alpha = extra
        k = xi * d + z
        margin = _unified(alpha, k, _norm(x, y, k), abs(xi) * d + z.abs())
    elif name == "opencv":
        margin = z / torch.where(d > 0, d, 1.0)
        r_max = min(opencv_r_max(*extra), torch.finfo(dtype).eps ** -0.5)
        r = _norm(x, y) / torch.where(z > 0, z, 1.0)
        inside = (r_max - r) / (r_max + r) if math.isfinite(r_max) else torch.ones_like(r)
        margin = torch.minimum(margin, torch.where(z > 0, inside, margin))
    elif name == "mei":
        xi, *k = extra
        alpha = xi / (1 + xi)
        margin = _unified(alpha, z, d, z.abs())
        # the disk on the plane (x, y) / (z + xi d), where the unified projection is defined
        r_max = min(mei_radius(xi, *k), torch.finfo(dtype).eps ** -0.5)
        front = margin > 0
        r = _norm(x, y) / torch.where(front, z + xi * d, 1.0)
        inside = (r_max - r) / (r_max + r) if math.isfinite(r_max) else torch.ones_like(r)
        margin = torch.minimum(margin, torch.where(front, inside, margin))
    elif name == "thin_prism_fisheye":
        theta = torch.atan2(_norm(x, y), z)
        margin = (tpf_r_max(*extra) - theta) / math.pi
    elif name == "rad_tan_thin_prism_fisheye":
        theta = torch.atan2(_norm(x, y), z)
        margin = (rttp_half_angle(*extra) - theta) / math.pi
    elif name == "kb4":
        theta = torch.atan2(_norm(x, y), z)
        margin = (kb4_half_angle(*extra) - theta) / math.pi
    elif name == "cylindrical":
        margin = _norm(x, z) / torch.where(d > 0, d, 1.0)
    elif name == "equirectangular":
        margin = torch.ones_like(d)
    else:
        raise KeyError(f"no projection margin for {name!r}")
    return torch.where(d > 0, margin, 0.0)


def _normalised(params, pixels: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``(mx, my, size2, one)`` divided by ``M = max(|mx|, |my|, 1)``: the normalised pixel,
    the squared size of the terms it is computed from, ``((|u| + |cx|) / fx)^2 + ((|v| +
    |cy|) / fy)^2``, and ``1 / M^2`` for the constant terms, so that no square overflows for
    any float64 pixel (the margins below are ratios of quantities of one degree)."""
    fx, fy, cx, cy = (float(v) for v in params[:4])
    u, v = pixels.to(F64).unbind(-1)
    mx, my = (u - cx) / fx, (v - cy) / fy
    sx, sy = (u.abs() + abs(cx)) / fx, (v.abs() + abs(cy)) / fy
    M = torch.maximum(torch.maximum(sx, sy), torch.ones_like(sx))
    # (1 / M)^2, not 1 / M^2: M^2 overflows for M = 2^512 (subnormal (1 / M)^2 keeps bits)
    return mx / M, my / M, (sx / M) ** 2 + (sy / M) ** 2, (1 / M) ** 2


def unproject_margin(name: str, params, pixels: Tensor, dtype: torch.dtype = F64) -> Tensor:
    """The margin of each pixel from the unprojection domain's boundary, for a camera
    computing in ``dtype`` (FOV's domain stops where its ray is within eps of z = 0)."""
    mx, my, size2, one = _normalised(params, pixels)
    r2 = mx * mx + my * my
    extra = tuple(float(v) for v in params[4:])
    if name == "pinhole":
        return torch.ones_like(r2)
    if name in ("ucm", "eucm", "ds"):
        alpha = extra[0] if name != "ds" else extra[1]
        beta = extra[1] if name == "eucm" else 1.0
        c = (2 * alpha - 1) * beta
        # c = 0: the whole plane (and the ratio 0 / 0 where the pixel's 1 / M^2 underflows)
        margin = (one - c * r2) / (one + abs(c) * size2) if c != 0 else torch.ones_like(r2)
        if name == "ds" and abs(extra[0]) == 1:
            # |xi| = 1: the sphere's centre lies on it, and pixels whose ray meets it there
            # see nothing (s = 0 in design.md's unprojection); elsewhere s > 0 always
            xi = extra[0]
            root_arg = (one - c * r2).clamp(min=0)
            mz = (one - alpha * alpha * r2) / (
                alpha * torch.sqrt(root_arg * one) + (1 - alpha) * one
            )
            root = torch.sqrt(mz * mz)
            sphere = (mz * xi + root) / ((mz * xi).abs() + root).clamp(min=1e-300)
            margin = torch.minimum(margin, sphere)
        return margin
    if name == "fov":
        # w r_d < pi / 2, in radii (the squared radius overflows for tiny w)
        if extra[0] == 0:
            return torch.ones_like(r2)
        # 1 / M itself: one = (1 / M)^2 underflows for M past 1e154
        fx, fy, cx, cy = (float(v) for v in params[:4])
        u, v = pixels.to(F64).unbind(-1)
        sx, sy = (u.abs() + abs(cx)) / fx, (v.abs() + abs(cy)) / fy
        inverse = 1 / torch.maximum(torch.maximum(sx, sy), torch.ones_like(sx))
        r_max = fov_r_max(extra[0], torch.finfo(dtype).eps)
        return (r_max * inverse - r2.sqrt()) / (r_max * inverse + size2.sqrt())
    if name == "kb4":
        r2_max = kb4_r2_max(*extra)
        return (r2_max * one - r2) / (r2_max * one + size2)
    if name in ("radtan", "mei", "opencv", "thin_prism_fisheye", "rad_tan_thin_prism_fisheye"):
        along = {
            "radtan": radtan_r2_along,
            "mei": mei_r2_along,
            "opencv": opencv_r2_along,
            "thin_prism_fisheye": tpf_r2_along,
            "rad_tan_thin_prism_fisheye": rttp_r2_along,
        }[name]
        boundary = torch.from_numpy(
            np.asarray(along(*extra, torch.atan2(my, mx).numpy()), dtype=float)
        )
        finite = torch.isfinite(boundary)
        safe = torch.where(finite, boundary, 1.0) * one
        return torch.where(finite, (safe - r2) / (safe + size2), 1.0)
    # the panoramic ones: |longitude| <= pi (and |latitude| <= pi / 2), on m / M
    inverse = one.sqrt()
    lon = (math.pi * inverse - mx.abs()) / (math.pi * inverse + size2.sqrt())
    if name == "cylindrical":
        return lon
    if name == "equirectangular":
        lat = (math.pi / 2 * inverse - my.abs()) / (math.pi / 2 * inverse + size2.sqrt())
        return torch.minimum(lon, lat)
    raise KeyError(f"no unprojection margin for {name!r}")


def broadcast_margin(
    kind: str, name: str, params: Tensor, inputs: Tensor, dtype: torch.dtype = F64
) -> Tensor:
    """``project_margin`` (``kind="project"``) or ``unproject_margin`` for a camera batch
    ``(*B, P)`` and inputs batched as unicam batches them (the camera's batch dims first, or
    a sample shared by every camera): the margin of every entry of the result's mask, for a
    camera computing in ``dtype``."""
    batch = params.shape[:-1]
    sample_dims = inputs.ndim - 1 - len(batch) if inputs.ndim - 1 > len(batch) else inputs.ndim - 1
    aligned = params.reshape(*batch, *([1] * sample_dims), params.shape[-1])
    shape = torch.broadcast_shapes(aligned.shape[:-1], inputs.shape[:-1])
    flat_params = torch.broadcast_to(aligned, (*shape, params.shape[-1])).reshape(
        -1, params.shape[-1]
    )
    flat_inputs = torch.broadcast_to(inputs, (*shape, inputs.shape[-1])).reshape(
        -1, inputs.shape[-1]
    )
    out = torch.empty(len(flat_inputs), dtype=F64)
    for row in torch.unique(flat_params.double(), dim=0):
        rows = (flat_params.double() == row).all(-1)
        if kind == "project":
            out[rows] = project_margin(name, row.tolist(), flat_inputs[rows], dtype)
        else:
            out[rows] = unproject_margin(name, row.tolist(), flat_inputs[rows], dtype)
    return out.reshape(shape)


def in_front_directions(model, reference, dtype):
    """Unit directions well inside the projection domain (the margin above 0.1)."""
    g = torch.Generator().manual_seed(0)
    directions = torch.randn(24, 3, dtype=torch.float64, generator=g)
    directions[:, 2] = directions[:, 2].abs() + 1.0
    # and on the axes, where the largest coordinate is one alone: a point's scale must come
    # from its largest coordinate, not from x or y
    axes = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.3, 1.0], [0.3, 0.0, 1.0], [1e-3, 0.0, 1.0]])
    directions = torch.cat((directions, axes.double()))
    margin = broadcast_margin("project", model.name, torch.tensor(reference), directions, dtype)
    return directions[margin > 0.1].to(dtype)


def times_power_of_two(values, exponents):
    """``values * 2^exponents`` in float64, exactly (two steps: one power may overflow)."""
    half = torch.div(exponents, 2, rounding_mode="floor")
    one = torch.ones(exponents.shape, dtype=torch.float64)
    return values * torch.ldexp(one, half) * torch.ldexp(one, exponents - half)


def points_of_every_binade(model, reference, dtype):
    """In-front points ``(N, 3)`` scaled by every power of two the dtype holds, from the
    largest finite down to subnormal (of float64 every 7th binade, and the ends and the middle
    in full), their ``copies`` scaled so that the largest coordinate lies in [0.5, 1), and the
    power ``exponent`` ``(N, 1)`` taken off: ``points = copies * 2^exponent`` exactly."""
    directions = in_front_directions(model, reference, dtype)
    info = torch.finfo(dtype)
    top, bottom = math.frexp(info.max)[1] - 1, math.frexp(info.tiny)[1] - 1 - info.bits // 4
    step = 1 if dtype == torch.float32 else 7
    exponents = torch.cat(
        (
            torch.arange(bottom, top + 1, step),
            torch.arange(bottom, bottom + 40),
            torch.arange(top - 40, top + 1),
            torch.arange(-40, 41),
        )
    ).unique()
    points = times_power_of_two(directions[:, None].double(), exponents[:, None]).to(dtype)
    points = points.reshape(-1, 3)
    points = points[torch.isfinite(points).all(-1)]  # the largest binade may overflow
    # exact, in float64: the copies are of the rounded points
    _, exponent = torch.frexp(points.double().abs().amax(-1, keepdim=True))
    copies = times_power_of_two(points.double(), -exponent).to(dtype)
    return points, copies, exponent


def assert_gradient_of_copies(grad, copy_grad, exponent, dtype):
    """The gradient of ``points`` against that of their ``copies`` (``points_of_every_binade``):
    finite, the copy's times the copy's scale ``2^-exponent`` to four roundings where that is a
    normal number, and saturated at the dtype's largest finite value where it overflows."""
    info = torch.finfo(dtype)
    exact = times_power_of_two(copy_grad.double(), -exponent)
    got = grad.double()
    assert torch.isfinite(got).all()
    saturated = exact.abs() > info.max
    normal = ~saturated & (exact.abs() >= info.tiny)  # subnormal gradients keep fewer bits
    torch.testing.assert_close(got[normal], exact[normal], rtol=4 * info.eps, atol=0)
    assert (got[saturated].abs() == info.max).all(), "gradients past the range saturate"
