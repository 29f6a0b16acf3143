"""What the polynomial models (KB4, RadTan) share: Horner evaluation, the real roots of a
polynomial on an interval, the per-camera cache of their root searches, and the convention for
their iterative solvers.

The convention: the iterations run detached inside a ``torch.library`` custom op (one opaque
node for ``torch.compile``, which otherwise unrolls and fuses every iteration into one huge
kernel), and one differentiable Newton step on the converged value (``newton_step``) carries
the gradient of the implicit function theorem. A model file keeps only its math: its
polynomial, its solver op's body and its convergence test.

Example:
    >>> import torch
    >>> coeffs = [torch.tensor(-2.0), torch.tensor(0.0), torch.tensor(1.0)]
    >>> roots, found = polynomial_roots(coeffs, torch.tensor(0.0), torch.tensor(3.0))
    >>> roots[found]  # x^2 - 2 on [0, 3]
    tensor([1.4142])
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import torch
from torch import Tensor

from .fastpath import plain

__all__ = [
    "count_below",
    "detached_root",
    "first_root",
    "newton_step",
    "per_camera",
    "per_camera_op",
    "polynomial_roots",
    "polyval",
]

# batched, fixed work (no data-dependent Python control flow)

_SECTIONS = 64  # samples per interval and step of the multisection root search: 6 bits a step


def polyval(coeffs: Sequence[Any], x: Tensor, trailing: int = 0) -> Tensor:
    """``c0 + c1 x + ... + cn x^n`` by Horner's rule.

    The coefficients (tensors or numbers) broadcast with ``x`` once ``trailing`` singleton dims
    are appended to them: ``x`` may carry that many sample dims more than they do.
    """
    coeffs = [c[(...,) + (None,) * trailing] if isinstance(c, Tensor) else c for c in coeffs]
    if len(coeffs) == 1:
        return torch.zeros_like(x) + coeffs[0]
    result = x * coeffs[-1]
    for i, c in enumerate(reversed(coeffs[:-1])):
        # a literal zero coefficient (the odd polynomials) adds nothing: skip the pass
        if not (isinstance(c, int | float) and c == 0):
            result = result + c
        if i < len(coeffs) - 2:
            result = result * x
    return result


def _derivative(coeffs: Sequence[Tensor]) -> list[Tensor]:
    return [i * c for i, c in enumerate(coeffs)][1:]


def _bits(dtype: torch.dtype) -> int:
    return 60 if dtype == torch.float64 else 30


def _monotone_roots(
    coeffs: Sequence[Tensor], a: Tensor, b: Tensor, steps: int
) -> tuple[Tensor, Tensor]:
    """The root of a polynomial that is monotone on each interval ``[a_i, b_i]`` (last dim).

    Returns ``(root, found)``: where the polynomial changes sign on the interval (``p > 0`` at
    one end, ``p <= 0`` at the other) its root, else ``b``. Each step samples every interval
    at ``_SECTIONS + 1`` points and keeps the cell where the sign changes: monotonicity makes
    the samples on ``a``'s side of zero a prefix, so counting them finds the cell.
    """
    positive = polyval(coeffs, a, 1) > 0
    found = positive != (polyval(coeffs, b, 1) > 0)
    end = b
    t = torch.linspace(0.0, 1.0, _SECTIONS + 1, dtype=a.dtype, device=a.device)
    for _ in range(steps):
        x = a[..., None] + (b - a)[..., None] * t
        same = (polyval(coeffs, x, 2) > 0) == positive[..., None]
        cell = (same.sum(-1, keepdim=True) - 1).clamp(0, _SECTIONS - 1)
        a, b = x.gather(-1, cell)[..., 0], x.gather(-1, cell + 1)[..., 0]
    return torch.where(found, 0.5 * (a + b), end), found


def _breakpoints(coeffs: Sequence[Tensor], lo: Tensor, hi: Tensor, steps: int) -> Tensor:
    """Sorted points ``lo = b_0 <= ... <= b_n = hi`` (last dim) between which the polynomial
    is monotone: the roots of its derivative in ``[lo, hi]``, found on the monotone pieces of
    the derivative (recursively), and the ends."""
    if len(coeffs) <= 2:  # constant or linear: monotone throughout
        return torch.stack((lo, hi), -1)
    derivative = _derivative(coeffs)
    if len(derivative) == 2:  # quadratic: the derivative's root in closed form
        c0, c1 = derivative
        nonzero = c1 != 0
        root = -c0 / torch.where(nonzero, c1, torch.ones_like(c1))
        root = torch.where(nonzero, root, hi)
        root = torch.minimum(torch.maximum(root, lo), hi)
        return torch.stack((lo, root, hi), -1)
    points = _breakpoints(derivative, lo, hi, steps)
    roots, _ = _monotone_roots(derivative, points[..., :-1], points[..., 1:], steps)
    # each root lies in its own interval, so interleaving keeps the order
    merged = torch.stack((points[..., :-1], roots), -1).flatten(-2)
    return torch.cat((merged, points[..., -1:]), -1)


def polynomial_roots(coeffs: Sequence[Tensor], lo: Tensor, hi: Tensor) -> tuple[Tensor, Tensor]:
    """The real roots of ``sum c_i x^i`` in ``[lo, hi]`` where it changes sign, in order.

    Returns ``(roots, found)`` of shape ``(*lo.shape, n)``: the interval is cut where the
    polynomial stops being monotone (the roots of its derivative, found the same way, down to
    a linear derivative in closed form) and each piece holds at most one root, found by
    multisection to the dtype's precision. Exact up to rounding for any coefficients, and
    fixed work. Pieces without a sign change report ``found = False``. Not differentiable
    (use it on detached values).
    """
    bits = _bits(lo.dtype)
    steps = math.ceil(bits / math.log2(_SECTIONS))
    # breakpoints need only half the digits: the polynomial is flat around them
    points = _breakpoints(coeffs, lo, hi, math.ceil(steps / 2) + 1)
    return _monotone_roots(coeffs, points[..., :-1], points[..., 1:], steps)


def first_root(coeffs: Sequence[Tensor], lo: Tensor, hi: Tensor) -> tuple[Tensor, Tensor]:
    """The smallest sign change of a polynomial in ``[lo, hi]`` (``hi`` if none), and whether
    there is one; see ``polynomial_roots``."""
    roots, found = polynomial_roots(coeffs, lo, hi)
    first = torch.where(found, roots, torch.full_like(roots, math.inf)).amin(-1)
    any_root = found.any(-1)
    return torch.where(any_root, first, hi), any_root


def detached_root(squared: Tensor) -> Tensor:
    """``sqrt(max(squared, 0))`` for detached solver internals, as ``x * rsqrt(x)`` (inf stays).

    On CPU ``torch.sqrt`` of more than a few dozen elements goes through MKL's threaded vector
    library, whose thread wake-up dominates on a loaded machine; inside a loop of iterations
    that adds up. ``rsqrt`` stays in ATen's own kernel. The value agrees to an ulp.
    """
    ordinary = (squared > 0) & (squared < math.inf)
    safe = torch.where(ordinary, squared, 1.0)
    return torch.where(ordinary, safe * torch.rsqrt(safe), squared.clamp(min=0))


def count_below(table: Tensor, t: Tensor) -> Tensor:
    """``(table < t[..., None]).sum(-1, keepdim=True)`` for a table ascending along its last
    dim: a binary search where one table serves every entry (a single camera), which saves
    comparing each entry with every row of the table."""
    if table.numel() == table.shape[-1]:
        return torch.searchsorted(table.reshape(-1).contiguous(), t.contiguous())[..., None]
    return (table < t[..., None]).sum(-1, keepdim=True)


_PER_CAMERA: dict = {}


def per_camera(op, k: Tensor):
    """``op(k)`` for per-camera constants (root searches over the coefficients ``k``),
    remembered for the last 256 distinct coefficient values on the CPU: every call with the
    same camera would otherwise repeat a search that costs more than projecting a thousand
    points. Fresh copies are returned (a compiled graph may reuse an op's output buffer).
    Other devices, torch.func and forward-mode AD compute it each time."""
    if k.device.type != "cpu" or k.dtype not in (torch.float32, torch.float64) or plain():
        return op(k)
    if k.numel() > 4096:
        return op(k)
    key = (op, k.dtype, tuple(k.shape), k.contiguous().numpy().tobytes())
    found = _PER_CAMERA.get(key)
    if found is None:
        if len(_PER_CAMERA) >= 256:
            _PER_CAMERA.pop(next(iter(_PER_CAMERA)))
        found = _PER_CAMERA[key] = op(k)
    return tuple(t.clone() for t in found)


def per_camera_op(
    name: str,
    function: Callable[[Tensor], tuple[Tensor, ...]],
    outputs: Sequence[torch.dtype | None],
):
    """``function(k)`` of the per-camera coefficients ``k`` (``(*B, n)``) as the custom op
    ``unicam::<name>``, remembered per camera (``per_camera``); the body runs eagerly even
    inside a compiled graph, so compiled code reuses the cache too.

    ``outputs`` gives each result's dtype (None: ``k``'s); every result has ``k``'s batch shape.

    Example:
        >>> op = per_camera_op("doc_norms", lambda k: (k.norm(dim=-1),), [None])
        >>> op(torch.tensor([[3.0, 4.0]]))
        (tensor([5.]),)
    """

    def body(k: Tensor) -> tuple[Tensor, ...]:
        return per_camera(function, k)

    body.__annotations__ = {"k": Tensor, "return": tuple[(Tensor,) * len(outputs)]}
    op = torch.library.custom_op(f"unicam::{name}", mutates_args=())(body)

    @op.register_fake
    def _(k):
        shape = k.shape[:-1]
        return tuple(k.new_empty(shape, dtype=dtype or k.dtype) for dtype in outputs)

    return op


def newton_step(root: Tensor, residual: Tensor, slope: Tensor, converged: Tensor) -> Tensor:
    """One Newton step ``root - residual / slope`` where ``converged``, ``root`` elsewhere.

    ``root`` comes detached from a solver; ``residual`` (the function at ``root``) is computed
    with the inputs attached and ``slope`` (its derivative there) detached. The value does not
    move (at a root the residual is down to rounding), and the gradient is the implicit
    function theorem's, ``d root = -d residual / slope``. NaN-free: the slope is replaced by 1
    where not converged. For a 2D root pass ``residual`` already multiplied by the inverse
    Jacobian and ``slope = 1``.

    Example:
        >>> r = torch.tensor(2.0, requires_grad=True)
        >>> root = newton_step(r.detach().sqrt(), r.detach().sqrt() ** 2 - r, 2 * r.detach().sqrt(), torch.tensor(True))
        >>> root.backward(); round(r.grad.item(), 6)  # d sqrt(r) / dr = 1 / (2 sqrt(r))
        0.353553
    """
    if isinstance(slope, Tensor):
        step = residual / torch.where(converged, slope, torch.ones_like(slope))
    else:  # a number: no pass over the data for a slope of 1
        step = residual if slope == 1 else residual / slope
    return root - torch.where(converged, step, torch.zeros_like(step))
