"""The CPU eager fast paths: what makes eager projection as fast as a hand-written formula.

Nothing here changes a result beyond the last bit of a transcendental function: every value
goes through the same operations as with plain torch ops. They only change how memory is used
(cache-sized chunks, results written column by column into their final tensor, coordinate
columns copied out once), and, for the whole float range, whether a rescaling pass is needed
(eager CPU code looks at the mask first; compiled code always rescales). They are skipped under
``torch.compile``, forward-mode AD and ``torch.func`` transforms, and when switched off:

    >>> import torch, unicam.fastpath
    >>> from unicam import UCM
    >>> cam = UCM(300.0, 300.0, 320.0, 240.0, alpha=0.6)
    >>> points = torch.randn(200_000, 3)
    >>> with unicam.fastpath.disabled():  # plain torch ops only
    ...     plain, _ = cam.project(points)
    >>> fast, valid = cam.project(points)
    >>> torch.equal(plain[valid], fast[valid])  # invalid entries' values are meaningless
    True
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence

import torch
from torch import Tensor
from torch.autograd import forward_ad

from .numerics import HALF_DTYPES, far_radius, needs_grad, ordinary_range

__all__ = ["CHUNK", "broadcast_shape", "disabled", "enabled", "evaluate", "set_enabled"]

_ENABLED = True


def enabled() -> bool:
    """Whether the eager fast paths are on (they are by default).

    Example:
        >>> import unicam.fastpath
        >>> unicam.fastpath.enabled()
        True
    """
    return _ENABLED


def set_enabled(on: bool) -> bool:
    """Switch the eager fast paths on or off for the whole process; returns the previous
    setting. Off, every driver runs plain torch ops (what compiled code runs): for debugging,
    for profiling the plain path, or for code that must not meet a custom autograd Function.

    Example:
        >>> import unicam.fastpath
        >>> previous = unicam.fastpath.set_enabled(False)
        >>> unicam.fastpath.enabled(), previous
        (False, True)
        >>> _ = unicam.fastpath.set_enabled(previous)
    """
    global _ENABLED
    if not isinstance(on, bool):
        raise TypeError(f"on must be a bool, got {type(on).__name__}")
    previous, _ENABLED = _ENABLED, on
    return previous


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """A context in which the eager fast paths are off (see ``set_enabled``).

    Example:
        >>> import torch, unicam.fastpath
        >>> from unicam import Pinhole
        >>> with unicam.fastpath.disabled():
        ...     pixels, valid = Pinhole(500.0, 500.0, 320.0, 240.0).project(torch.ones(3))
        >>> pixels
        tensor([820., 740.])
    """
    previous = set_enabled(False)
    try:
        yield
    finally:
        set_enabled(previous)


# ------------------------------------------------------------------------------------------------
# The CPU eager path. Eager torch makes one pass over memory per operation and a fresh buffer
# for every result. At a million points the buffers outgrow the caches and the allocator hands
# back untouched pages, which costs more than the arithmetic; and torch.stack along the last
# dim, which interleaves the result, costs as much as several elementwise ops. So large inputs
# are evaluated in chunks whose temporaries stay in a core's cache, and results are written
# column by column into their final tensor. Every value goes through the same operations as
# with plain torch ops, so results agree bit for bit, but for the last bit of transcendental
# functions (atan2, sin, ...): ATen evaluates those with a vectorised kernel and the tail of
# an array with the scalar one, and a chunk moves where the tail falls.

#: Results per chunk and pair of threads (ATen gives a thread at least 32768 elements).
CHUNK = 1 << 16
#: Points in the last two dims from which projection copies the coordinates out (see there).
_COLUMNS_FROM = 3 * 4096


def plain() -> bool:
    """Whether to stay with plain torch ops: when switched off (``set_enabled``), under
    torch.compile (which fuses them itself), in forward-mode AD and under torch.func transforms
    (which hand-written autograd Functions and ``out=`` writes would not carry)."""
    if not _ENABLED or torch.compiler.is_compiling() or forward_ad._current_level >= 0:
        return True
    return torch._C._functorch.peek_interpreter_stack() is not None


def broadcast_shape(*shapes: Sequence[int]) -> torch.Size:
    """``torch.broadcast_shapes`` in plain Python: that one goes through torch's symbolic-shape
    machinery and costs tens of microseconds a call, more than a small projection.

    Example:
        >>> broadcast_shape((4, 1, 3), (5, 1), ())
        torch.Size([4, 5, 3])
    """
    ndim = max(map(len, shapes))
    out = [1] * ndim
    for shape in shapes:
        for i, size in enumerate(shape, ndim - len(shape)):
            if size != 1:
                if out[i] != 1 and out[i] != size:
                    raise RuntimeError(f"shapes {[tuple(s) for s in shapes]} do not broadcast")
                out[i] = size
    return torch.Size(out)


def _affine_into(out: Tensor, mx: Tensor, my: Tensor, f: Sequence[Tensor], c: Sequence[Tensor]):
    # A product and a sum, rounded as f * m + c is everywhere else (torch.compile's kernels
    # included); addcmul would fuse them (one rounding) and differ in the last bit.
    torch.add(mx * f[0], c[0], out=out[..., 0])
    torch.add(my * f[1], c[1], out=out[..., 1])
    return out


class _Pixels(torch.autograd.Function):
    """``(fx mx + cx, fy my + cy)`` written straight into one ``(..., 2)`` tensor of ``dtype``;
    the gradients are the affine map's, reduced to each input's shape."""

    @staticmethod
    def forward(ctx, mx, my, fx, fy, cx, cy, dtype):
        shape = broadcast_shape(mx.shape, my.shape, fx.shape, fy.shape, cx.shape, cy.shape)
        out = _affine_into(mx.new_empty((*shape, 2), dtype=dtype), mx, my, (fx, fy), (cx, cy))
        ctx.save_for_backward(mx, my, fx, fy)
        ctx.shapes = (cx.shape, cy.shape)
        return out

    @staticmethod
    def backward(ctx, grad):
        mx, my, fx, fy = ctx.saved_tensors
        gu, gv = grad.to(mx.dtype).unbind(-1)
        need = ctx.needs_input_grad
        grads = [None] * 7
        for i, (g, m, f) in enumerate(((gu, mx, fx), (gv, my, fy))):
            if need[i]:
                grads[i] = (g * f).sum_to_size(m.shape)
            if need[2 + i]:
                grads[2 + i] = (g * m).sum_to_size(f.shape)
            if need[4 + i]:
                grads[4 + i] = g.sum_to_size(ctx.shapes[i])
        return tuple(grads)


def pixels_from(
    mx: Tensor, my: Tensor, f: Sequence[Tensor], c: Sequence[Tensor], dtype, out=None
) -> Tensor:
    """``torch.stack((f[0] * mx + c[0], f[1] * my + c[1]), -1).to(dtype)``, without the stack
    (and into ``out`` where given and no gradient is wanted).

    Example:
        >>> one = torch.tensor(1.0)
        >>> pixels_from(torch.tensor([0.5]), torch.tensor([2.0]), (one, one), (one, one), torch.float32)
        tensor([[1.5000, 3.0000]])
    """
    if dtype in HALF_DTYPES:
        # saturated, not rounded to inf: a pixel far off the image is still a finite number
        big = torch.finfo(dtype).max
        pixels = torch.stack((f[0] * mx + c[0], f[1] * my + c[1]), dim=-1)
        return pixels.clamp(-big, big).to(dtype)
    if plain():
        return torch.stack((f[0] * mx + c[0], f[1] * my + c[1]), dim=-1).to(dtype)
    if needs_grad(mx, my, *f, *c):
        return _Pixels.apply(mx, my, *f, *c, dtype)
    if out is None:
        shape = broadcast_shape(mx.shape, my.shape, *(t.shape for t in (*f, *c)))
        out = mx.new_empty((*shape, 2), dtype=dtype)
    return _affine_into(out, mx, my, f, c)


class _Interleave(torch.autograd.Function):
    """``torch.stack(columns, -1).to(dtype)`` for columns of one shape, column by column."""

    @staticmethod
    def forward(ctx, dtype, *columns):
        ctx.dtypes = [c.dtype for c in columns]
        return _interleave_into(columns, dtype)

    @staticmethod
    def backward(ctx, grad):
        return (None, *(g.to(d) for g, d in zip(grad.unbind(-1), ctx.dtypes, strict=True)))


def _interleave_into(columns: Sequence[Tensor], dtype: torch.dtype, out=None) -> Tensor:
    if out is None:
        out = columns[0].new_empty((*columns[0].shape, len(columns)), dtype=dtype)
    for i, column in enumerate(columns):
        out[..., i] = column
    return out


def interleave(columns: Sequence[Tensor], dtype: torch.dtype, out=None) -> Tensor:
    """``torch.stack(columns, -1).to(dtype)``, each column copied into its strided slot (of
    ``out`` where given and no gradient is wanted).

    Example:
        >>> interleave([torch.tensor([1.0, 2.0]), torch.tensor([3.0, 4.0])], torch.float64)
        tensor([[1., 3.],
                [2., 4.]], dtype=torch.float64)
    """
    if plain() or len({c.shape for c in columns}) > 1:
        return torch.stack(torch.broadcast_tensors(*columns), dim=-1).to(dtype)
    if needs_grad(*columns):
        return _Interleave.apply(dtype, *columns)
    return _interleave_into(columns, dtype, out)


def _chunk_plan(inputs: Tensor, params: Tensor) -> tuple[int, int] | None:
    """``(dim, step)``: split ``inputs`` (``(..., W)``) along ``dim`` into pieces of ``step``,
    or None for one piece. The dim is the outermost one along which the parameters are shared
    (size 1) whose pieces hold about ``CHUNK`` results; small or GPU inputs stay whole."""
    target = CHUNK * max(1, torch.get_num_threads() // 2)
    # the product of the two sizes bounds the result's: most calls stop here, cheaply
    if inputs.numel() // inputs.shape[-1] * (params.numel() // params.shape[-1]) < 2 * target:
        return None
    if inputs.device.type != "cpu":
        return None
    shape = broadcast_shape(inputs.shape[:-1], params.shape[:-1])
    total = math.prod(shape)
    if total < 2 * target:
        return None
    offset_in, offset_params = len(shape) - (inputs.ndim - 1), len(shape) - (params.ndim - 1)
    per = total
    for i, size in enumerate(shape):
        per //= size  # results per index of dim i
        shared = i < offset_params or params.shape[i - offset_params] == 1
        if i < offset_in or inputs.shape[i - offset_in] != size or not shared:
            if per < target:
                return None
            continue
        if per <= target:
            step = target // per
            return (i - offset_in, step) if size > step else None
    return None


def _pieces(core, dim: int, step: int, out_dtype, inputs: Tensor, params: Tensor):
    """``core(inputs, params, out_dtype, out)`` piece by piece along ``dim``: the first piece
    gives the shape of the whole, every later one is written straight into its slice."""
    out = valid = None
    start = 0
    for piece in inputs.split(step, dim):
        length = piece.shape[dim]
        if out is None:
            result, mask = core(piece, params, out_dtype)
            at = result.ndim - (inputs.ndim - dim)  # the same dim of the result
            shape = list(result.shape)
            shape[at] = inputs.shape[dim]
            out = result.new_empty(shape)
            valid = mask.new_empty(shape[:-1])
            out.narrow(at, 0, length).copy_(result)
        else:
            target = out.narrow(at, start, length)
            result, mask = core(piece, params, out_dtype, target)
            if result is not target:  # a path that could not write in place
                target.copy_(result)
        valid.narrow(at, start, length).copy_(mask)
        start += length
    return out, valid


def evaluate(core, inputs: Tensor, params: Tensor, out_dtype: torch.dtype):
    """``core(inputs, params, out_dtype) -> (result, valid)``, in cache-sized pieces where that
    pays: large inputs on the CPU, when no gradient is wanted. (With gradients the pieces'
    saved tensors outgrow the cache anyway, and recomputing them in the backward pass, which
    would keep only the inputs, costs more time than the cache saves.)"""
    plan = None if plain() or needs_grad(inputs, params) else _chunk_plan(inputs, params)
    if plan is None:
        return core(inputs, params, out_dtype)
    return _pieces(core, *plan, out_dtype, inputs, params)


def columns(points: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """``points.unbind(-1)``, each column copied out contiguously where that pays. The columns
    of an interleaved ``(..., 3)`` tensor have stride 3, on which ATen's elementwise kernels run
    about 4x slower than on contiguous data; every model reads each coordinate several times,
    so one copy per column pays for itself from ``_COLUMNS_FROM`` points on."""
    x, y, z = points.unbind(-1)
    if points.shape[-2:].numel() >= _COLUMNS_FROM and not (plain() or needs_grad(points)):
        x, y, z = x.contiguous(), y.contiguous(), z.contiguous()
    return x, y, z


# The whole float range on the eager CPU path: look at the mask before rescaling.


def always_scale(inputs: Tensor) -> bool:
    """Whether the range is handled without looking at the data (no branch on it)."""
    return plain() or inputs.device.type != "cpu"


def has_extreme_points(points: Tensor, valid: Tensor) -> bool:
    """Whether a point the model called invalid lies outside ``ordinary_range`` (and is not the
    origin), so that rescaling it may change the answer."""
    suspects = torch.broadcast_to(points.detach(), (*valid.shape, 3))[~valid]
    largest = suspects.abs().amax(-1)
    low, high = ordinary_range(points.dtype)
    return bool(((largest > high) | ((largest < low) & (largest > 0))).any())


def has_extreme_planes(planes: Sequence[Tensor], valid: Tensor) -> bool:
    """``has_extreme_points`` for points given as coordinate planes ``(x, y, z)``."""
    largest = torch.maximum(torch.maximum(planes[0].abs(), planes[1].abs()), planes[2].abs())
    suspects = torch.broadcast_to(largest.detach(), valid.shape)[~valid]
    low, high = ordinary_range(largest.dtype)
    return bool(((suspects > high) | ((suspects < low) & (suspects > 0))).any())


def has_far_pixels(pixels: Tensor | Sequence[Tensor], params: Tensor) -> bool:
    """Whether some pixel (``(..., 2)``, or the planes ``(u, v)``) may lie farther than
    ``far_radius`` on the normalised image plane (a bound from the largest pixel, principal
    point and the smallest focal length)."""
    p = params.detach()
    planes = (pixels,) if isinstance(pixels, Tensor) else tuple(pixels)
    extent = None
    for plane in planes:
        low, high = torch.aminmax(plane.detach())  # one pass, no temporary
        far = torch.maximum(-low, high)
        extent = far if extent is None else torch.maximum(extent, far)
    extent = extent + p[..., 2:4].abs().amax()
    return bool(extent > far_radius(planes[0].dtype) * p[..., :2].amin())
