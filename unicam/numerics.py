"""The numerics every model shares: square roots and divisions with finite gradients, the
pinhole's domain, the tolerances, and the whole float range (points scaled by powers of two,
far pixels pulled in).

These are the building blocks of the model files (``unicam/models/*.py``); each keeps the
value and the gradient finite for every finite input, so a model built from them returns no
NaN, forwards or backwards.

Example:
    >>> import torch
    >>> from unicam.numerics import nonzero_sqrt, tiny
    >>> root, nonzero = nonzero_sqrt(torch.tensor([4.0, 0.0]), tiny(torch.float32))
    >>> root, nonzero
    (tensor([2., 1.]), tensor([ True, False]))
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = [
    "HALF_DTYPES",
    "epsilon",
    "far_radius",
    "far_squared",
    "in_front",
    "nonzero_sqrt",
    "ordinary_range",
    "plane_quotients",
    "power_of_two_scale",
    "pull_in",
    "safe_divide",
    "safe_reciprocal",
    "scale_extreme_planes",
    "scale_planes",
    "scale_points",
    "smallest_subnormal",
    "sum_of_squares",
    "tiny",
]

#: The dtypes computed in float32 and rounded once at the end.
HALF_DTYPES = (torch.float16, torch.bfloat16)


def needs_grad(*tensors: Tensor) -> bool:
    """Whether autograd records an operation on any of ``tensors``."""
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


def nonzero_sqrt(squared: Tensor, eps: float) -> tuple[Tensor, Tensor]:
    """``sqrt(squared)`` with a finite gradient everywhere, and where it is (numerically) zero.

    Returns ``(root, nonzero)``. Where ``squared <= eps`` the root is computed on 1 instead,
    so neither the value nor the gradient is inf or NaN there; callers mask those entries.
    The ``torch.where`` sits on the *input* of the square root, which is what keeps the
    backward pass finite (a ``where`` on the output alone still propagates NaN).
    """
    nonzero = squared > eps
    # in place on the fresh output of where (sqrt's backward needs only its result)
    return torch.where(nonzero, squared, 1.0).sqrt_(), nonzero


def sum_of_squares(*terms: Tensor) -> Tensor:
    """``t0 * t0 + t1 * t1 + ...``, summed in place into the first product: one buffer less
    per term (the products' backward keeps their inputs, not their results). Plain products
    and sums, not addcmul: rounded as torch.compile's kernels round them."""
    total = terms[0] * terms[0]
    for term in terms[1:]:
        square = term * term
        total = total.add_(square) if total.shape == square.shape else total + square
    return total


def in_front(x: Tensor, y: Tensor, z: Tensor) -> Tensor:
    """The pinhole's domain ``z > eps |P|`` with ``|P|^2 > tiny``: bounded ``1 / z``.

    Compared as squares, ``z > 0`` and ``z^2 > eps^2 |P|^2``: no square root, which costs
    a compiled projection more than the rest of the mask.

    A mask needs no autograd graph: it is computed on detached values, in place.
    """
    x, y, z = x.detach(), y.detach(), z.detach()
    squared = x * x
    along = z * z
    if squared.shape == y.shape == z.shape:
        # detached, so one scratch buffer can take every product (a fresh buffer costs more
        # than the arithmetic: the allocator hands back untouched pages)
        scratch = torch.mul(y, y)
        squared += scratch
        squared += along
    else:
        squared = squared + y * y + along
    nonzero = squared > tiny(x.dtype)
    valid = along > squared.mul_(epsilon(x.dtype) ** 2)
    return valid.logical_and_(z > 0).logical_and_(nonzero)


def safe_divide(numerator: Tensor, denominator: Tensor, ok: Tensor) -> Tensor:
    """``numerator / denominator`` where ``ok``, ``numerator`` elsewhere, NaN-free both ways."""
    return numerator / torch.where(ok, denominator, 1.0)


def safe_reciprocal(denominator: Tensor, ok: Tensor) -> Tensor:
    """``1 / denominator`` where ``ok``, 1 elsewhere, NaN-free both ways (one division for
    several numerators)."""
    # in place on the fresh output of where (the reciprocal's backward needs only its result)
    return torch.where(ok, denominator, 1.0).reciprocal_()


def floored(values: Tensor, floor: Tensor, valid: Tensor) -> Tensor:
    """``values`` where ``valid``, and a positive stand-in at least ``floor`` elsewhere: a
    denominator kept off zero outside the domain, whose gradient is passed where ``valid``.
    ``floor`` is detached and positive, and ``valid`` must imply ``values > floor``.

    Two forms, for torch.compile's sake (docs/benchmarks.md, stops 28 and 29); they agree
    where ``valid`` and are placeholders elsewhere:

    - without a gradient, ``max(values, floor)``: GCC turns a select on the mask that feeds
      a division into a branch around it, which mispredicts where valid and invalid points
      alternate (0.5 of the naive formula's speed);
    - with one, ``where(valid, values, floor)``: the backward pass then reads the mask that
      the forward pass returns. A max's backward recomputes ``values >= floor``, and under
      inductor's heuristics that split a UCM projection's backward into three loops instead
      of one (0.92 of the naive formula's forward + backward instead of 1.2).

    Example:
        >>> values = torch.tensor([2.0, -1.0], requires_grad=True)
        >>> out = floored(values, torch.tensor([0.5, 0.5]), torch.tensor([True, False]))
        >>> out.sum().backward()
        >>> out.detach(), values.grad
        (tensor([2.0000, 0.5000]), tensor([1., 0.]))
    """
    if needs_grad(values):
        return torch.where(valid, values, floor)
    return torch.clamp(values, min=floor)


# ------------------------------------------------------------------------------------------------
# The whole finite range. A central camera sees a point's direction only: P and s P (s > 0)
# project alike. So a point can be scaled by a power of two, which is exact, until squares of
# its coordinates neither overflow nor underflow; the projection of the scaled point is the
# projection of the point, computed without losing a bit. Eager code on the CPU does so only
# where it is needed (the models mark a point whose computation left the range invalid, so the
# check costs one pass over the mask when every point is valid); torch.func and other devices,
# which cannot branch on data without a graph break or a host sync, always do; compiled code
# selects, point by point, the scaled copy of the points outside the ordinary range
# (``scale_extreme_planes``), which its scalar loops turn into a branch the processor predicts.
# Pixels have no such symmetry, but a ray converges as its pixel moves off to infinity: far
# pixels are pulled in along their direction to a radius past which the ray does not change
# in the dtype's precision (for the models that say so, ``far_rays_converge``).


def ordinary_range(dtype: torch.dtype) -> tuple[float, float]:
    """``(low, high)``: magnitudes ``2^(emin/4)`` and ``2^(emax/4)`` (2.3e-10 and 4.3e9 in
    float32, 1.7e-77 and 1.2e77 in float64) between which squares, their sums and the models'
    products of a few of them stay normal and finite. Points are scaled into it when needed.

    Example:
        >>> ordinary_range(torch.float32)
        (2.3283064365386963e-10, 4294967296.0)
    """
    high = 2.0 ** (math.frexp(torch.finfo(dtype).max)[1] // 4)
    return 1.0 / high, high


def far_radius(dtype: torch.dtype) -> float:
    """The radius ``R = 2^(emax/4 - 4)`` of the normalised image plane (2.7e8 in float32,
    7.2e75 in float64) to which a farther pixel is pulled in along its direction. A ray of the
    unified models differs from its limit at infinity by O(1 / r), below the dtype's precision
    at ``R``; up to ``8 R``, from which on those models call a pixel invalid until it is pulled
    in, ``r^4`` (the square of their ``mz``) stays finite.

    Example:
        >>> far_radius(torch.float32)
        268435456.0
    """
    return ordinary_range(dtype)[1] / 16


def far_squared(dtype: torch.dtype) -> float:
    """``(8 R)^2`` for ``R = far_radius(dtype)``: from this squared radius of the normalised
    image plane on, a model with ``far_rays_converge`` calls a pixel invalid (the driver then
    pulls it in to ``[R, 2 R)``)."""
    return (8 * far_radius(dtype)) ** 2


# per dtype: the integer type of its bits, the mantissa's width, the largest biased exponent
# of a normal number plus one (254 in float32: 2^127 is the largest normal power of two)
_BITS = {torch.float32: (torch.int32, 23, 254), torch.float64: (torch.int64, 52, 2046)}


def _exponent_field(values: Tensor) -> Tensor:
    """The biased exponent of ``|values|``, left where it sits in the bits (sign and mantissa
    cleared), as integers: ordered as the magnitudes' binades, and compared, maxed and clamped
    by integer instructions, which carry none of the NaN checks of a float ``maximum``."""
    integer, shift, top = _BITS[values.dtype]
    return values.detach().view(integer) & ((top + 1) << shift)


def _scale_of_field(field: Tensor, dtype: torch.dtype) -> Tensor:
    """``power_of_two_scale`` of a magnitude given by its ``_exponent_field``."""
    _, shift, top = _BITS[dtype]
    clamped = field.clamp(1 << shift, (top - 1) << shift)
    return ((top << shift) - clamped).view(dtype)


def power_of_two_scale(largest: Tensor) -> Tensor:
    """The power of two ``s`` with ``largest * s`` in ``[1, 2)`` for finite ``largest >= 0``
    (in ``[2, 4)`` for the top binade, whose reciprocal power would be subnormal); zero and
    subnormal values get the largest normal scale, ``2^(-emin)`` (2^126 in float32), which
    brings every subnormal above ``2^-23``. Exact, from the exponent bits.

    Example:
        >>> power_of_two_scale(torch.tensor([3.0, 1e30, 3e38, 0.0]))
        tensor([5.0000e-01, 1.5777e-30, 1.1755e-38, 8.5071e+37])
    """
    return _scale_of_field(_exponent_field(largest), largest.dtype)


class _Scale(torch.autograd.Function):
    """``inputs * scale`` for a detached ``scale`` that the result does not depend on (the
    model is invariant to it): the gradient is the exact one, ``scale * grad``, saturated at the
    dtype's largest finite value where the exact gradient of a point within about
    ``f / finfo.max`` of the camera centre overflows."""

    generate_vmap_rule = True

    @staticmethod
    def forward(inputs, scale):
        return inputs * scale

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(inputs[1])
        ctx.save_for_forward(inputs[1])

    @staticmethod
    def backward(ctx, grad):
        (scale,) = ctx.saved_tensors
        big = torch.finfo(grad.dtype).max
        return (grad * scale).clamp(-big, big), None


class _ScaleForward(_Scale):
    """``_Scale`` with forward-mode AD (dynamo cannot trace a custom ``jvp``: compiled code
    takes ``_Scale``)."""

    @staticmethod
    def jvp(ctx, tangent, _):
        (scale,) = ctx.saved_tensors
        big = torch.finfo(tangent.dtype).max
        return (tangent * scale).clamp(-big, big)


def _function(compiled: type[torch.autograd.Function], eager: type[torch.autograd.Function]):
    """The autograd Function to apply: ``eager`` (with forward-mode AD) unless compiling."""
    return compiled if torch.compiler.is_compiling() else eager


def scale_points(points: Tensor) -> Tensor:
    """``points`` ``(..., 3)``, each multiplied by ``power_of_two_scale`` of its largest
    ``|coordinate|`` (into ``[1, 2)``; subnormal points by ``2^(-emin)``; the origin stays):
    what a central projection sees alike.

    Example:
        >>> scale_points(torch.tensor([[1e30, 0.0, -1e30], [1e-20, 3e-20, 0.0]]))
        tensor([[ 1.5777,  0.0000, -1.5777],
                [ 0.3689,  1.1068,  0.0000]])
    """
    largest = points.detach().abs().amax(-1, keepdim=True)
    return _function(_Scale, _ScaleForward).apply(points, power_of_two_scale(largest))


def scale_planes(x: Tensor, y: Tensor, z: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """``scale_points`` for points given as coordinate planes of one (broadcast) shape.

    Example:
        >>> scale_planes(torch.tensor([1e30]), torch.tensor([0.0]), torch.tensor([-1e30]))
        (tensor([1.5777]), tensor([0.]), tensor([-1.5777]))
    """
    largest = torch.maximum(torch.maximum(x.detach().abs(), y.detach().abs()), z.detach().abs())
    scale = power_of_two_scale(largest)
    apply = _function(_Scale, _ScaleForward).apply
    return apply(x, scale), apply(y, scale), apply(z, scale)


def _ordinary_fields(dtype: torch.dtype) -> tuple[int, int]:
    """``ordinary_range(dtype)`` as ``_exponent_field`` values: a magnitude ``m`` lies in
    ``[low, high)`` exactly when its field lies in ``[first, stop)``."""
    _, shift, top = _BITS[dtype]
    bias = top // 2
    low, high = ordinary_range(dtype)
    # frexp's exponent is one above the binade's: 2^k = 0.5 * 2^(k + 1)
    return tuple((bias + math.frexp(bound)[1] - 1) << shift for bound in (low, high))


def scale_extreme_planes(x: Tensor, y: Tensor, z: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """``scale_planes`` for the points that need it: a point whose largest ``|coordinate|``
    lies outside ``ordinary_range`` is scaled, every other one passes through unchanged.

    A model computes an ordinary point and its power-of-two copy alike, to the last bit (the
    scaling is exact and every operation of a projection commutes with it), so the pixels,
    masks and gradients are those of ``scale_planes``. What changes is the machine code: in
    compiled scalar loops the choice becomes a branch the processor predicts, and an ordinary
    point's arithmetic no longer waits for its scale (under torch.compile on the CPU a UCM
    projection ran 1.8 times faster this way; docs/benchmarks.md, stop 27).

    Args:
        x, y, z: the points' coordinates, float32 or float64 planes of one shape ``(*S)``.

    Returns:
        ``(x, y, z)``, each ``(*S)``: the extreme points scaled, the others as they were.

    Example:
        >>> scale_extreme_planes(torch.tensor([1e30, 3.0]), torch.tensor([0.0, 0.5]),
        ...                      torch.tensor([-1e30, 1.0]))
        (tensor([1.5777, 3.0000]), tensor([0.0000, 0.5000]), tensor([-1.5777,  1.0000]))
    """
    fields = [_exponent_field(plane) for plane in (x, y, z)]
    # integer maxima: the exponent of the largest magnitude, without a float max's NaN test
    field = torch.maximum(torch.maximum(fields[0], fields[1]), fields[2])
    first, stop = _ordinary_fields(x.dtype)
    ordinary = (field >= first) & (field < stop)
    scale = _scale_of_field(field, x.dtype)
    apply = _function(_Scale, _ScaleForward).apply
    return tuple(torch.where(ordinary, plane, apply(plane, scale)) for plane in (x, y, z))


def _quotient_gradients(
    grad_x: Tensor,
    grad_y: Tensor,
    qx: Tensor,
    qy: Tensor,
    denominator: Tensor,
    inside: Tensor | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """The gradients of ``(x / d, y / d)`` to ``x``, ``y`` and ``d`` from the quotients
    ``qx``, ``qy``, each saturated at the dtype's largest finite value; the one to ``d``
    multiplied by ``inside`` (1 or 0) where the caller gates it."""
    big = torch.finfo(denominator.dtype).max
    along = (grad_x * qx).add_(grad_y * qy).neg_().clamp_(-big, big)
    grad_d = (along / denominator).clamp_(-big, big)
    if inside is not None:
        grad_d = grad_d.mul_(inside)
    grad_x, grad_y = ((grad / denominator).clamp_(-big, big) for grad in (grad_x, grad_y))
    return grad_x, grad_y, grad_d


def _quotient_tangents(
    tangent_x: Tensor,
    tangent_y: Tensor,
    tangent_d: Tensor,
    qx: Tensor,
    qy: Tensor,
    denominator: Tensor,
) -> tuple[Tensor, Tensor]:
    """The tangents of ``(x / d, y / d)`` from those of ``x``, ``y``, ``d`` and the quotients,
    saturated as ``_quotient_gradients``."""
    big = torch.finfo(denominator.dtype).max
    return tuple(
        ((t - q * tangent_d).clamp(-big, big) / denominator).clamp(-big, big)
        for t, q in ((tangent_x, qx), (tangent_y, qy))
    )


class _Quotients(torch.autograd.Function):
    """``(x / z, y / z)`` for ``z > 0`` and ``|x|, |y| <= z / eps``: bounded values at any
    scale, and gradients saturated at the dtype's largest finite value where the exact ones
    (``1 / z``, ``x / z^2``) overflow next to the camera centre. True divisions, not a
    reciprocal: ``1 / z`` overflows for subnormal ``z`` where ``x / z`` does not."""

    generate_vmap_rule = True

    @staticmethod
    def forward(x, y, z):
        return x / z, y / z

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(inputs[2], *output)
        ctx.save_for_forward(inputs[2], *output)

    @staticmethod
    def backward(ctx, grad_x, grad_y):
        z, qx, qy = ctx.saved_tensors
        return _quotient_gradients(grad_x, grad_y, qx, qy, z)


class _QuotientsForward(_Quotients):
    """``_Quotients`` with forward-mode AD (see ``_ScaleForward``)."""

    @staticmethod
    def jvp(ctx, tangent_x, tangent_y, tangent_z):
        z, qx, qy = ctx.saved_tensors
        return _quotient_tangents(tangent_x, tangent_y, tangent_z, qx, qy, z)


def _floor_above(boundary: Tensor) -> Tensor:
    """A positive floor at most the next float above ``boundary`` (``>= 0``), so that every
    ``z > boundary`` is at least the floor: ``boundary`` plus the smallest subnormal, which
    keeps it positive where ``boundary`` is zero or underflows. A process that flushes
    denormals reads that subnormal as zero; there ``tiny`` stands in (a ``z`` above the
    boundary is normal then), on a condition that is always true otherwise, so predicted."""
    floor = boundary + smallest_subnormal(boundary.dtype)
    return torch.where(floor > 0, floor, tiny(boundary.dtype))


class _FlooredQuotients(torch.autograd.Function):
    """``(x / d, y / d)`` with ``d = max(z, floor)`` and ``floor`` just above the detached
    ``boundary`` (``_floor_above``): ``_Quotients`` for ``z > boundary``, bounded quotients
    (``|x| / floor <= |x| / boundary``) elsewhere, where the gradient to ``z`` is zero.

    For torch.compile (docs/benchmarks.md, stops 30 and 31): the gradient's gate is the
    comparison ``z > boundary`` recomputed and multiplied in, not a select (GCC branches around
    the division a select guards, which mispredicts where valid and invalid points alternate)
    and not the caller's mask (a mask the backward reads makes AOT autograd's partitioner save
    the denominator and both quotients as well, 13 bytes a point, instead of recomputing them
    from the points)."""

    generate_vmap_rule = True

    @staticmethod
    def forward(x, y, z, boundary):
        denominator = torch.maximum(z, _floor_above(boundary))
        return x / denominator, y / denominator

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.save_for_backward(*inputs[2:], *output)
        ctx.save_for_forward(*inputs[2:], *output)

    @staticmethod
    def backward(ctx, grad_x, grad_y):
        z, boundary, qx, qy = ctx.saved_tensors
        denominator = torch.maximum(z, _floor_above(boundary))
        inside = (z > boundary).to(z.dtype)
        return *_quotient_gradients(grad_x, grad_y, qx, qy, denominator, inside), None


class _FlooredQuotientsForward(_FlooredQuotients):
    """``_FlooredQuotients`` with forward-mode AD (see ``_ScaleForward``)."""

    @staticmethod
    def jvp(ctx, tangent_x, tangent_y, tangent_z, _):
        z, boundary, qx, qy = ctx.saved_tensors
        denominator = torch.maximum(z, _floor_above(boundary))
        tangent_z = tangent_z * (z > boundary).to(z.dtype)
        return _quotient_tangents(tangent_x, tangent_y, tangent_z, qx, qy, denominator)


def plane_quotients(
    x: Tensor, y: Tensor, z: Tensor, boundary: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """``(x / z, y / z)``, the pinhole's normalised plane, for ``z > 0`` with ``|x|`` and
    ``|y|`` at most ``z / eps``: exact at every scale of the float range without rescaling the
    point, with finite (saturated) gradients.

    Outside that domain the caller keeps the quotients bounded: eagerly the pinhole puts
    ``max(|x|, |y|) + 1`` in ``z``; compiled it passes the domain's ``boundary`` (detached,
    ``eps max(|x|, |y|)``; the domain is ``z > boundary``), and the quotients divide by ``z``
    clamped at a floor just above it, with ``z``'s gradient zero outside the domain.

    Example:
        >>> x, y = torch.tensor([3e30, 2e-37]), torch.tensor([0.0, -1e-36])
        >>> plane_quotients(x, y, torch.tensor([1e30, 4e-37]))
        (tensor([3.0000, 0.5000]), tensor([ 0.0000, -2.5000]))
        >>> z = torch.tensor([2.0, -1.0, 0.5], requires_grad=True)
        >>> mx, my = plane_quotients(torch.ones(3), torch.zeros(3), z, torch.full((3,), 0.5))
        >>> mx.sum().backward()
        >>> mx.detach(), z.grad
        (tensor([0.5000, 2.0000, 2.0000]), tensor([-0.2500,  0.0000,  0.0000]))
    """
    if boundary is None:
        return _function(_Quotients, _QuotientsForward).apply(x, y, z)
    return _function(_FlooredQuotients, _FlooredQuotientsForward).apply(x, y, z, boundary)


class _Widen(torch.autograd.Function):
    """``inputs.to(dtype)`` for half-precision inputs, whose gradient is saturated at the
    input dtype's largest finite value on the way back (float16 overflows at 65504, which the
    gradient of a point a millimetre from the camera exceeds) instead of rounded to inf."""

    generate_vmap_rule = True

    @staticmethod
    def forward(inputs, dtype):
        return inputs.to(dtype)

    @staticmethod
    def setup_context(ctx, inputs, output):
        ctx.dtype, ctx.compute = inputs[0].dtype, inputs[1]

    @staticmethod
    def backward(ctx, grad):
        big = torch.finfo(ctx.dtype).max
        return grad.clamp(-big, big).to(ctx.dtype), None


class _WidenForward(_Widen):
    """``_Widen`` with forward-mode AD (see ``_ScaleForward``)."""

    @staticmethod
    def jvp(ctx, tangent, _):
        return tangent.to(ctx.compute)


def _widen(tensor: Tensor, dtype: torch.dtype) -> Tensor:
    """``tensor.to(dtype)``, with ``_Widen``'s saturating gradient for half precision."""
    if tensor.dtype in HALF_DTYPES and needs_grad(tensor):
        return _function(_Widen, _WidenForward).apply(tensor, dtype)
    return tensor.to(dtype)


def pull_in(mx: Tensor, my: Tensor) -> tuple[Tensor, Tensor]:
    """``(mx, my)`` shortened along its direction, by a power of two, to a length within
    ``[R, 2 R)`` (``R = far_radius``) where it is longer; inf (a pixel offset past the float
    range over a focal length below 1) counts as the largest finite value."""
    big = torch.finfo(mx.dtype).max
    mx, my = mx.clamp(-big, big), my.clamp(-big, big)
    largest = torch.maximum(mx.detach().abs(), my.detach().abs())
    radius = far_radius(mx.dtype)
    factor = torch.where(largest > radius, power_of_two_scale(largest) * radius, 1.0)
    return mx * factor, my * factor


def tiny(dtype: torch.dtype) -> float:
    """The smallest squared length treated as non-zero: keeps 1 / sqrt(.) finite in ``dtype``."""
    return torch.finfo(dtype).tiny


def smallest_subnormal(dtype: torch.dtype) -> float:
    """The smallest positive value of ``dtype`` (2^-149 in float32): the one next to zero.

    Example:
        >>> smallest_subnormal(torch.float32) == 2.0**-149
        True
    """
    return torch.finfo(dtype).smallest_normal * torch.finfo(dtype).eps


def epsilon(dtype: torch.dtype) -> float:
    """The relative margin kept from a validity boundary so that divisions stay bounded."""
    return torch.finfo(dtype).eps
