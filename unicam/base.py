"""The shared machinery of every camera model: parameter storage, batching, checks, drivers.

A model file (``unicam/models/*.py``) declares its parameter names and bounds and implements two
functions on *normalised* coordinates, ``_project`` and ``_unproject``. Everything else, the
linear part ``u = fx * mx + cx``, broadcasting, dtype handling, input checks, depth helpers and
the image-plane transforms (resize, crop, flip), lives here once.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
from torch import Tensor
from torch.autograd import forward_ad

__all__ = ["Bound", "CameraModel", "FileForm", "SpecialCase"]

_HALF_DTYPES = (torch.float16, torch.bfloat16)


@dataclass(frozen=True)
class Bound:
    """An interval a parameter must lie in, for example ``Bound(0, 1)`` for alpha.

    Attributes:
        low: lower end (``-inf`` for none).
        high: upper end (``inf`` for none).
        low_open: whether ``low`` itself is excluded.
        high_open: whether ``high`` itself is excluded.

    Example:
        >>> Bound(0.0, 1.0).describe()
        '[0, 1]'
        >>> Bound(0.0, math.inf, low_open=True).describe()
        '> 0'
    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def describe(self) -> str:
        """A short human-readable form used in error messages."""
        if math.isinf(self.high) and math.isinf(self.low):
            return "finite"
        if math.isinf(self.high):
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        if math.isinf(self.low):
            return f"{'<' if self.high_open else '<='} {self.high:g}"
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        return f"{left}{self.low:g}, {self.high:g}{right}"

    def outside(self, values: Tensor) -> Tensor:
        """Boolean mask of the entries of ``values`` that violate the bound (or are not finite).

        Example:
            >>> Bound(0.0, 1.0).outside(torch.tensor([0.0, 0.5, 1.5, float("nan")]))
            tensor([False, False,  True,  True])
        """
        bad = ~torch.isfinite(values)
        bad |= values <= self.low if self.low_open else values < self.low
        bad |= values >= self.high if self.high_open else values > self.high
        return bad


POSITIVE = Bound(0.0, math.inf, low_open=True)
FINITE = Bound()


@dataclass(frozen=True)
class FileForm:
    """How one calibration-file format writes a model: a model declares its forms in ``files``
    and ``unicam.io`` builds its tables from them (a new model touches no table in io.py).

    Attributes:
        format: the file format (a name in ``unicam.io.READS``: ``"basalt"``, ``"kalibr"``,
            ``"euroc"``, ``"colmap"``, ...).
        key: the format's name of the model: Basalt's ``(camera_type,)``, Kalibr's and
            EuRoC's ``(camera_model, distortion_model)``, COLMAP's ``(model,)``, ...
        intrinsics: the values of the format's intrinsics list, in the file's order, by
            unicam's names (``unicam.io`` spells them as the format does: Kalibr's ``fu``
            for ``fx``, ``r1`` for ``p1``, ...). Empty for a format with named values
            (Basalt), which then holds exactly ``param_names``.
        distortion: likewise, the values of the distortion list.
        to_unicam: where the file's values are not the model's parameters (Kalibr's omni is
            Mei's form of UCM): maps a dict of the file's values, keyed by the names above,
            to a dict of the model's parameters; raises ``ValueError`` for values with no
            equivalent. ``from_unicam`` is its inverse. None for a plain renaming.
        from_unicam: see ``to_unicam``.
        fixed: names that must hold a given value for this form to describe the camera
            exactly, by the names above. A name the file lists (ORB-SLAM3's ``k3`` for RadTan)
            must have that value in the file; a parameter of the model the file lacks
            (COLMAP's SIMPLE_RADIAL has no ``k2``) is set to it when read and must have it to
            be written. ``"f"`` in ``intrinsics`` is one focal length for ``fx`` and ``fy``.

    A model may have several forms in one format (all are read); ``save`` writes the first
    that holds the camera. Several models may share a key: a file is read as the first, in
    the registry's order, whose ``fixed`` values it has (COLMAP's PINHOLE is Pinhole, ORB-SLAM3's
    PinHole with distortion zero is Pinhole, with distortion RadTan).

    Example:
        >>> from unicam import KB4
        >>> forms = tuple((form.format, form.key) for form in KB4.files)
        >>> forms[0], forms[1]
        (('basalt', ('kb4',)), ('kalibr', ('pinhole', 'equidistant')))
        >>> colmap = tuple(form.key[0] for form in KB4.files if form.format == "colmap")
        >>> colmap[0], colmap[1]
        ('OPENCV_FISHEYE', 'RADIAL_FISHEYE')
    """

    format: str
    key: tuple[str, ...]
    intrinsics: tuple[str, ...] = ()
    distortion: tuple[str, ...] = ()
    to_unicam: Callable[[dict[str, float]], dict[str, float]] | None = None
    from_unicam: Callable[[dict[str, float]], dict[str, float]] | None = None
    fixed: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SpecialCase:
    """Another model that a model contains exactly: the model with some of its parameters
    fixed, the rest shared by name. ``unicam.convert.embed`` converts both ways with it.

    Attributes:
        model: the name of the contained model (``"ucm"`` in EUCM: EUCM with beta = 1).
        values: the fixed parameters' values, by name (``{"beta": 1.0}``).
        free: fixed parameters that do not matter for the identity (EUCM with alpha = 0 is
            the pinhole whatever beta): converting into the contained model does not test
            them; converting out of it sets them to ``values``.

    Example:
        >>> from unicam import EUCM
        >>> EUCM.special_cases[0]
        SpecialCase(model='ucm', values={'beta': 1.0}, free=())
    """

    model: str
    values: dict[str, float]
    free: tuple[str, ...] = ()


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

    A mask needs no autograd graph: it is computed on detached values, in place.
    """
    x, y, z = x.detach(), y.detach(), z.detach()
    squared = x * x
    if squared.shape == y.shape == z.shape:
        # detached, so one scratch buffer can take every product (a fresh buffer costs more
        # than the arithmetic: the allocator hands back untouched pages)
        scratch = torch.mul(y, y)
        squared += scratch
        squared += torch.mul(z, z, out=scratch)
    else:
        squared = squared + y * y + z * z
    nonzero = squared > tiny(x.dtype)
    return (z > squared.sqrt_().mul_(epsilon(x.dtype))) & nonzero


def safe_divide(numerator: Tensor, denominator: Tensor, ok: Tensor) -> Tensor:
    """``numerator / denominator`` where ``ok``, ``numerator`` elsewhere, NaN-free both ways."""
    return numerator / torch.where(ok, denominator, 1.0)


def inside_image(u: Tensor, v: Tensor, size: tuple[int, int], margin: float = 0.0) -> Tensor:
    """``CameraModel.in_image`` on separate ``u`` and ``v`` planes: whether each pixel lies in
    ``[-0.5 + margin, W - 0.5 - margin] x [-0.5 + margin, H - 0.5 - margin]``."""
    width, height = size
    low = -0.5 + margin
    return (u >= low) & (u <= width - 0.5 - margin) & (v >= low) & (v <= height - 0.5 - margin)


def safe_reciprocal(denominator: Tensor, ok: Tensor) -> Tensor:
    """``1 / denominator`` where ``ok``, 1 elsewhere, NaN-free both ways (one division for
    several numerators)."""
    # in place on the fresh output of where (the reciprocal's backward needs only its result)
    return torch.where(ok, denominator, 1.0).reciprocal_()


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


def _plain() -> bool:
    """Whether to stay with plain torch ops: under torch.compile (which fuses them itself), in
    forward-mode AD and under torch.func transforms (which hand-written autograd Functions and
    ``out=`` writes would not carry)."""
    if torch.compiler.is_compiling() or forward_ad._current_level >= 0:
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


def _needs_grad(*tensors: Tensor) -> bool:
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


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
    if dtype in _HALF_DTYPES:
        # saturated, not rounded to inf: a pixel far off the image is still a finite number
        big = torch.finfo(dtype).max
        pixels = torch.stack((f[0] * mx + c[0], f[1] * my + c[1]), dim=-1)
        return pixels.clamp(-big, big).to(dtype)
    if _plain():
        return torch.stack((f[0] * mx + c[0], f[1] * my + c[1]), dim=-1).to(dtype)
    if _needs_grad(mx, my, *f, *c):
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
    if _plain() or len({c.shape for c in columns}) > 1:
        return torch.stack(torch.broadcast_tensors(*columns), dim=-1).to(dtype)
    if _needs_grad(*columns):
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
    plan = None if _plain() or _needs_grad(inputs, params) else _chunk_plan(inputs, params)
    if plan is None:
        return core(inputs, params, out_dtype)
    return _pieces(core, *plan, out_dtype, inputs, params)


# ------------------------------------------------------------------------------------------------
# The whole finite range. A central camera sees a point's direction only: P and s P (s > 0)
# project alike. So a point can be scaled by a power of two, which is exact, until squares of
# its coordinates neither overflow nor underflow; the projection of the scaled point is the
# projection of the point, computed without losing a bit. Eager code on the CPU does so only
# where it is needed (the models mark a point whose computation left the range invalid, so the
# check costs one pass over the mask when every point is valid); compiled code, torch.func and
# other devices, which cannot branch on data without a graph break or a host sync, always do.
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


_BITS = {torch.float32: (torch.int32, 23, 254), torch.float64: (torch.int64, 52, 2046)}


def power_of_two_scale(largest: Tensor) -> Tensor:
    """The power of two ``s`` with ``largest * s`` in ``[1, 2)`` for finite ``largest >= 0``
    (in ``[2, 4)`` for the top binade, whose reciprocal power would be subnormal); zero and
    subnormal values get the largest normal scale, ``2^(-emin)`` (2^126 in float32), which
    brings every subnormal above ``2^-23``. Exact, from the exponent bits.

    Example:
        >>> power_of_two_scale(torch.tensor([3.0, 1e30, 3e38, 0.0]))
        tensor([5.0000e-01, 1.5777e-30, 1.1755e-38, 8.5071e+37])
    """
    integer, shift, top = _BITS[largest.dtype]
    biased = (largest.view(integer) >> shift).clamp(1, top - 1)
    return (torch.full_like(biased, top) - biased).bitwise_left_shift_(shift).view(largest.dtype)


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
    if tensor.dtype in _HALF_DTYPES and _needs_grad(tensor):
        return _function(_Widen, _WidenForward).apply(tensor, dtype)
    return tensor.to(dtype)


def _always_scale(inputs: Tensor) -> bool:
    """Whether the range is handled without looking at the data (no branch on it)."""
    return _plain() or inputs.device.type != "cpu"


def _has_extreme_points(points: Tensor, valid: Tensor) -> bool:
    """Whether a point the model called invalid lies outside ``ordinary_range`` (and is not the
    origin), so that rescaling it may change the answer."""
    suspects = torch.broadcast_to(points.detach(), (*valid.shape, 3))[~valid]
    largest = suspects.abs().amax(-1)
    low, high = ordinary_range(points.dtype)
    return bool(((largest > high) | ((largest < low) & (largest > 0))).any())


def _has_far_pixels(pixels: Tensor, params: Tensor) -> bool:
    """Whether some pixel may lie farther than ``far_radius`` on the normalised image plane
    (a bound from the largest pixel, principal point and the smallest focal length)."""
    p = params.detach()
    low, high = torch.aminmax(pixels.detach())  # one pass, no temporary
    extent = torch.maximum(-low, high) + p[..., 2:4].abs().amax()
    return bool(extent > far_radius(pixels.dtype) * p[..., :2].amin())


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


def epsilon(dtype: torch.dtype) -> float:
    """The relative margin kept from a validity boundary so that divisions stay bounded."""
    return torch.finfo(dtype).eps


def _bind(model: str, names: Sequence[str], values: Sequence[Any], named: dict) -> tuple:
    """Positional and named parameter values in the order of ``names``."""
    for name in named:
        if name not in names:
            raise TypeError(f"{model} has no parameter {name!r}; it takes {tuple(names)}")
    if len(values) > len(names):
        raise TypeError(f"{model} takes {len(names)} parameters {tuple(names)}, got {len(values)}")
    for name in names[: len(values)]:
        if name in named:
            raise TypeError(f"{model} got parameter {name!r} twice (by position and by name)")
    missing = [name for name in names[len(values) :] if name not in named]
    if missing:
        raise TypeError(f"{model} is missing parameter(s) {', '.join(missing)}")
    return (*values, *(named[name] for name in names[len(values) :]))


def _as_size(size: Any, argument: str = "size") -> tuple[int, int] | None:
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


class CameraModel:
    """Base class of every camera model: a batch of cameras of one model.

    A camera holds its parameters as one tensor of shape ``(*B, P)`` in the order of
    ``param_names`` (always ``fx, fy, cx, cy`` first), and optionally the image size
    ``(width, height)`` it was calibrated for. Subclasses only declare ``name``,
    ``param_names``, ``bounds`` and implement ``_project`` / ``_unproject`` on normalised
    coordinates.

    Batching. Points of shape ``(*B, *S, 3)`` (pixels ``(*B, *S, 2)``) carry the camera's
    batch dims first (each may be 1) and at least one sample dim after them, for any sample
    shape ``S`` (``N`` points, an ``H x W`` grid). Points with no more leading dims than the
    camera has batch dims, such as ``(N, 3)`` for a ``(B,)`` batch, are a sample shared by
    every camera. A single camera (``batch_shape == ()``) takes points of any shape. Results
    have shape ``(*broadcast(B, B_points), *S, 2)`` (or ``3`` for rays).

    dtype. Results have the promoted dtype of camera and input (torch's promotion: a float32
    camera and float16 points give float32, a float32 camera and float64 points float64).
    Half precision is computed in float32: a float16 (bfloat16) camera with float16 (bfloat16)
    inputs gives the float32 result rounded once to float16 (bfloat16), saturated at its
    largest finite value rather than rounded to inf, gradients included.

    Validity. ``project`` and ``unproject`` return the model's own domain as a boolean mask.
    Values at invalid entries are finite but meaningless; mask them. Gradients are finite
    for every finite input, so ``(pixels * valid[..., None]).sum().backward()`` leaves zero
    gradient on invalid entries.

    Range. Every finite input counts, from subnormals to the largest finite value: a point is
    projected as its copy scaled by a power of two into the ordinary range (exactly the same
    pixel and mask, the exact gradient, saturated where that overflows the dtype), a pixel
    farther than ``far_radius`` focal lengths from the principal point as its copy pulled in
    to that radius (the same ray to the dtype's precision). See docs/conventions.md.

    Example:
        A batch of two cameras projects one shared point set, and a point set per camera:

        >>> from unicam import UCM
        >>> cams = UCM(torch.tensor([300.0, 310.0]), 300.0, 320.0, 240.0, alpha=0.6)
        >>> cams.batch_shape, cams.params.shape
        (torch.Size([2]), torch.Size([2, 5]))
        >>> pixels, valid = cams.project(torch.randn(100, 3))  # shared by both cameras
        >>> pixels.shape, valid.shape
        (torch.Size([2, 100, 2]), torch.Size([2, 100]))
        >>> pixels, valid = cams.project(torch.randn(2, 100, 3))  # one set per camera
        >>> pixels.shape
        torch.Size([2, 100, 2])
    """

    name: ClassVar[str] = ""
    param_names: ClassVar[tuple[str, ...]] = ()
    bounds: ClassVar[dict[str, Bound]] = {}
    # Parameters that change sign when the image is mirrored, by axis ("x": a horizontal flip).
    # Radially symmetric models have none; RadTan's tangential terms do.
    odd_under_flip: ClassVar[dict[str, tuple[str, ...]]] = {}
    # Whether the ray of a pixel converges as the pixel moves off to infinity (or leaves the
    # domain), so that pixels past ``far_radius`` may be pulled in along their direction; such
    # a model calls a pixel past 8 ``far_radius`` invalid, which tells the driver to do so.
    far_rays_converge: ClassVar[bool] = False
    # How the calibration-file formats name the model (see FileForm) and the models it contains
    # exactly (see SpecialCase): io's tables and convert's embeddings come from these.
    files: ClassVar[tuple[FileForm, ...]] = ()
    special_cases: ClassVar[tuple[SpecialCase, ...]] = ()

    _params: Tensor
    _size: tuple[int, int] | None

    # ----------------------------------------------------------------------------------------
    # construction

    def __init_subclass__(cls, **kwargs: Any) -> None:
        # The constructor takes the parameters by position or by name, as param_names lists
        # them: a model spells its parameters once. The signature says so to help() and IDEs.
        super().__init_subclass__(**kwargs)
        if "__init__" not in cls.__dict__:
            parameter = inspect.Parameter
            named = [parameter(n, parameter.POSITIONAL_OR_KEYWORD) for n in cls.param_names]
            options = [
                parameter(n, parameter.KEYWORD_ONLY, default=None)
                for n in ("size", "dtype", "device")
            ]
            cls.__signature__ = inspect.Signature([*named, *options])

    def __init__(
        self,
        *values: Any,
        size: Sequence[int] | None = None,
        dtype: torch.dtype | None = None,
        device: torch.device | str | None = None,
        **named: Any,
    ) -> None:
        names = type(self).param_names
        if named:
            values = _bind(type(self).__name__, names, values, named)
        if len(values) != len(names):
            raise TypeError(
                f"{type(self).__name__} takes {len(names)} parameters {names}, got {len(values)}"
            )
        tensors = []
        for name, value in zip(names, values, strict=True):
            if not isinstance(value, Tensor):
                if isinstance(value, bool):
                    raise TypeError(f"{name} must be a float or a floating tensor, got bool")
                try:
                    value = value if isinstance(value, int | float) else torch.as_tensor(value)
                except (TypeError, ValueError, RuntimeError):
                    raise TypeError(
                        f"{name} must be a float or a floating tensor, got {type(value).__name__}"
                    ) from None
            if isinstance(value, Tensor) and not value.is_floating_point():
                raise TypeError(
                    f"{name} must be a float or a floating tensor, got dtype {value.dtype}"
                )
            tensors.append(value)
        floating = [t for t in tensors if isinstance(t, Tensor)]
        if dtype is None:
            dtype = torch.get_default_dtype()
            if floating:
                dtype = floating[0].dtype
                for t in floating[1:]:
                    dtype = torch.promote_types(dtype, t.dtype)
        if device is None:
            devices = {t.device for t in floating}
            if len(devices) > 1:
                raise ValueError(
                    f"parameters are on different devices: {sorted(map(str, devices))}"
                )
            device = devices.pop() if devices else torch.device("cpu")
        tensors = [torch.as_tensor(t, dtype=dtype, device=device) for t in tensors]
        try:
            tensors = torch.broadcast_tensors(*tensors)
        except RuntimeError:
            shapes = ", ".join(f"{n}={tuple(t.shape)}" for n, t in zip(names, tensors, strict=True))
            raise ValueError(f"parameter shapes do not broadcast: {shapes}") from None
        self._init(torch.stack(tensors, dim=-1), size, check=True)

    def _init(self, params: Tensor, size: Any, check: bool) -> None:
        self._params = params
        self._size = _as_size(size)
        if check:
            self.check()

    @classmethod
    def from_params(
        cls, params: Tensor, size: Sequence[int] | None = None, *, check: bool = True
    ) -> CameraModel:
        """Build a camera from a parameter tensor of shape ``(*B, P)``.

        The tensor is used as it is (no copy), so gradients flow back into it.

        Args:
            params: ``(*B, P)`` floating tensor in the order of ``param_names``.
            size: optional image size ``(width, height)``.
            check: validate the parameter bounds (a host-device sync on GPU; pass False
                inside a training step when the values are bounded by construction).

        Example:
            >>> from unicam import UCM
            >>> cam = UCM.from_params(torch.tensor([[300., 300., 320., 240., 0.6]] * 4))
            >>> cam.batch_shape
            torch.Size([4])
        """
        if not isinstance(params, Tensor):
            raise TypeError(f"params must be a torch.Tensor, got {type(params).__name__}")
        if not params.is_floating_point():
            raise TypeError(f"params must be a floating tensor, got dtype {params.dtype}")
        count = len(cls.param_names)
        if params.ndim == 0 or params.shape[-1] != count:
            raise ValueError(
                f"params for {cls.__name__} must have shape (*B, {count}) in the order "
                f"{list(cls.param_names)}, got {tuple(params.shape)}"
            )
        camera = cls.__new__(cls)
        camera._init(params, size, check)
        return camera

    def _like(self, params: Tensor, size: Any = "same") -> CameraModel:
        return type(self).from_params(params, self._size if size == "same" else size, check=False)

    def check(self) -> None:
        """Raise ``ValueError`` naming the first parameter outside its bounds.

        Under ``torch.compile`` the same test is compiled into the graph as an asynchronous
        assertion (``torch._assert_async``), so building a camera inside a compiled function
        neither breaks the graph nor waits for the device: on the CPU an out-of-bounds value
        raises ``RuntimeError`` with the same message, less the value (not known when the
        graph is traced), when the compiled function runs; on CUDA it is a device-side assert,
        reported at the next synchronisation, after which CUDA's rule is that the process
        must restart (ROCm builds of triton skip device asserts). Pass ``check=False`` to
        ``from_params`` where the values are bounded by construction (``LearnableCamera``).

        Example:
            >>> from unicam import UCM
            >>> UCM(300., 300., 320., 240., alpha=1.5)
            Traceback (most recent call last):
            ...
            ValueError: UCM parameter alpha must be in [0, 1], got 1.5

        The compiled case is shown in docs/conventions.md ("torch.compile").
        """
        params = self._params.detach()
        if torch.compiler.is_compiling():
            # A data-dependent `if` cannot be traced (and would be a host sync on a GPU):
            # the test goes into the graph, one assertion per parameter so that the message
            # names it.
            for index, name in enumerate(self.param_names):
                bound = self.bound(name)
                ok = ~bound.outside(params[..., index]).any()
                message = f"{type(self).__name__} parameter {name} must be {self._describe(bound)}"
                torch._assert_async(ok, message)
            return
        for index, name in enumerate(self.param_names):
            bound = self.bound(name)
            bad = bound.outside(params[..., index])
            if bool(bad.any()):
                where = torch.nonzero(bad)[0].tolist()
                value = params[..., index][tuple(where)].item()
                at = f" at batch index {tuple(where)}" if where else ""
                raise ValueError(
                    f"{type(self).__name__} parameter {name} must be {self._describe(bound)}"
                    f", got {value:.6g}{at}"
                )

    @classmethod
    def bound(cls, name: str) -> Bound:
        """The interval parameter ``name`` must lie in (focal lengths > 0, others finite unless
        the model says more).

        Example:
            >>> from unicam import EUCM
            >>> EUCM.bound("beta").describe(), EUCM.bound("cx").describe()
            ('> 0', 'finite')
        """
        if name not in cls.param_names:
            raise ValueError(
                f"{cls.__name__} has no parameter {name!r}; it has {list(cls.param_names)}"
            )
        return cls.bounds.get(name, POSITIVE if name in ("fx", "fy") else FINITE)

    @classmethod
    def default_extra(cls) -> tuple[float, ...]:
        """Neutral values of the parameters after ``fx, fy, cx, cy``: the middle of a bounded
        interval, 1 for a positive one, 0 for an unbounded one. That is alpha 0.5, beta 1,
        xi 0 and zero distortion: the starting point of fits and of self-calibration.

        Example:
            >>> from unicam import DS
            >>> DS.default_extra()
            (0.0, 0.5)
        """
        values = []
        for name in cls.param_names[4:]:
            bound = cls.bound(name)
            if math.isfinite(bound.low) and math.isfinite(bound.high):
                values.append((bound.low + bound.high) / 2)
            elif math.isfinite(bound.low):
                values.append(bound.low + 1.0)
            elif math.isfinite(bound.high):
                values.append(bound.high - 1.0)
            else:
                values.append(0.0)
        return tuple(values)

    @classmethod
    def param_groups(cls) -> dict[str, tuple[str, ...]]:
        """The parameters by group, as calibration fixes and releases them: ``"focal"``
        (``fx, fy``), ``"principal_point"`` (``cx, cy``) and ``"shape"`` (everything after:
        alpha, beta, xi, distortion coefficients; empty for the pinhole).

        Example:
            >>> from unicam import RadTan
            >>> RadTan.param_groups()["shape"]
            ('k1', 'k2', 'p1', 'p2')
        """
        return {
            "focal": cls.param_names[:2],
            "principal_point": cls.param_names[2:4],
            "shape": cls.param_names[4:],
        }

    @staticmethod
    def _describe(bound: Bound) -> str:
        text = bound.describe()
        return "in " + text if text[0] in "[(" else text

    # ----------------------------------------------------------------------------------------
    # properties

    @property
    def params(self) -> Tensor:
        """The parameter tensor ``(*B, P)`` in the order of ``param_names`` (not a copy)."""
        return self._params

    @property
    def batch_shape(self) -> torch.Size:
        """The batch shape ``B`` of this camera (``()`` for a single camera)."""
        return self._params.shape[:-1]

    @property
    def size(self) -> tuple[int, int] | None:
        """The image size ``(width, height)`` the camera belongs to, or None."""
        return self._size

    @property
    def dtype(self) -> torch.dtype:
        """The parameters' dtype."""
        return self._params.dtype

    @property
    def device(self) -> torch.device:
        """The parameters' device."""
        return self._params.device

    @property
    def K(self) -> Tensor:
        """The ``(*B, 3, 3)`` matrix of the linear part ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(500., 510., 320., 240.).K
            tensor([[500.,   0., 320.],
                    [  0., 510., 240.],
                    [  0.,   0.,   1.]])
        """
        fx, fy, cx, cy = self._params[..., :4].unbind(-1)
        zero, one = torch.zeros_like(fx), torch.ones_like(fx)
        rows = (fx, zero, cx), (zero, fy, cy), (zero, zero, one)
        return torch.stack([torch.stack(row, -1) for row in rows], -2)

    def __getattr__(self, name: str) -> Tensor:
        # Named access (camera.fx, camera.alpha); only called when normal lookup fails.
        names = type(self).param_names
        if name in names and "_params" in self.__dict__:
            return self._params[..., names.index(name)]
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    def __len__(self) -> int:
        if not self.batch_shape:
            raise TypeError("a single camera (batch_shape ()) has no len()")
        return self.batch_shape[0]

    def __getitem__(self, index: Any) -> CameraModel:
        """Index or slice the batch like a tensor of shape ``B``: ``cams[0]``, ``cams[1:3]``."""
        if not self.batch_shape:
            raise IndexError("a single camera (batch_shape ()) cannot be indexed")
        flat = torch.arange(self.batch_shape.numel(), device=self.device).reshape(self.batch_shape)
        try:
            selected = flat[index]
        except IndexError as error:
            raise IndexError(f"camera batch of shape {tuple(self.batch_shape)}: {error}") from None
        params = self._params.reshape(-1, self._params.shape[-1])[selected]
        return self._like(params)

    def to(self, *args: Any, **kwargs: Any) -> CameraModel:
        """Move or cast the parameters like ``Tensor.to``; the dtype must stay floating.

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(500., 500., 320., 240.).to(torch.float64).dtype
            torch.float64
        """
        params = self._params.to(*args, **kwargs)
        if not params.is_floating_point():
            raise TypeError(f"a camera's parameters must stay floating, got {params.dtype}")
        return self._like(params)

    def detach(self) -> CameraModel:
        """A copy whose parameters are detached from the autograd graph.

        Example:
            >>> from unicam import Pinhole
            >>> params = torch.tensor([500.0, 500.0, 320.0, 240.0], requires_grad=True)
            >>> Pinhole.from_params(params).detach().params.requires_grad
            False
        """
        return self._like(self._params.detach())

    def with_size(self, size: Sequence[int] | None) -> CameraModel:
        """The same camera carrying another image size ``(width, height)`` (or none).

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(500., 500., 319.5, 239.5).with_size((640, 480))
            Pinhole(fx=500, fy=500, cx=319.5, cy=239.5, size=(640, 480))
        """
        return self._like(self._params, size)

    def allclose(self, other: CameraModel, rtol: float = 1e-5, atol: float = 1e-8) -> bool:
        """True if ``other`` is the same model with the same size and close parameters.

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(500., 500., 320., 240.).allclose(Pinhole(500., 500., 320., 240. + 1e-6))
            True
        """
        if type(other) is not type(self) or other.size != self.size:
            return False
        try:
            torch.broadcast_shapes(self.batch_shape, other.batch_shape)
        except RuntimeError:
            return False
        theirs = other.params.to(device=self.device, dtype=self.dtype)
        return bool(torch.allclose(self._params, theirs, rtol=rtol, atol=atol))

    def __repr__(self) -> str:
        names = self.param_names
        params = self._params.detach()
        fields = []
        if self.batch_shape:
            fields.append(f"batch_shape={tuple(self.batch_shape)}")
        for index, name in enumerate(names):
            values = params[..., index].reshape(-1).tolist()
            if not self.batch_shape:
                fields.append(f"{name}={values[0]:.6g}")
            else:
                shown = ", ".join(f"{v:.6g}" for v in values[:4])
                fields.append(f"{name}=[{shown}{', ...' if len(values) > 4 else ''}]")
        if self._size is not None:
            fields.append(f"size={self._size}")
        if self.dtype != torch.get_default_dtype():
            fields.append(f"dtype={self.dtype}")
        if self.device.type != "cpu":
            fields.append(f"device='{self.device}'")
        return f"{type(self).__name__}({', '.join(fields)})"

    # ----------------------------------------------------------------------------------------
    # the model interface, implemented by each model file

    @classmethod
    def _project(
        cls, extra: tuple[Tensor, ...], x: Tensor, y: Tensor, z: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Normalised projection ``(x, y, z) -> (mx, my, valid)``; ``u = fx * mx + cx``."""
        raise NotImplementedError

    @classmethod
    def _unproject(
        cls, extra: tuple[Tensor, ...], mx: Tensor, my: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Normalised unprojection ``(mx, my) -> (rx, ry, rz, valid)`` with a unit ray."""
        raise NotImplementedError

    # ----------------------------------------------------------------------------------------
    # drivers

    def _prepare(
        self, inputs: Tensor, width: int, argument: str
    ) -> tuple[Tensor, Tensor, torch.dtype]:
        """Check ``inputs`` and return (the parameters aligned with it, ``(*B, *1, P)``, the
        inputs in the compute dtype, the output dtype)."""
        if not isinstance(inputs, Tensor):
            raise TypeError(f"{argument} must be a torch.Tensor, got {type(inputs).__name__}")
        if not inputs.is_floating_point():
            raise TypeError(f"{argument} must be a floating tensor, got dtype {inputs.dtype}")
        if inputs.ndim == 0 or inputs.shape[-1] != width:
            raise ValueError(
                f"{argument} must have shape (..., {width}), got {tuple(inputs.shape)}"
            )
        if inputs.device != self._params.device:
            raise ValueError(
                f"{argument} is on {inputs.device} but the camera is on {self._params.device}"
            )
        batch = self.batch_shape
        leading = inputs.ndim - 1
        if leading > len(batch):
            sample_dims = leading - len(batch)
            try:
                broadcast_shape(batch, inputs.shape[: len(batch)])
            except RuntimeError:
                raise ValueError(
                    f"{argument} of shape {tuple(inputs.shape)} does not broadcast with the camera "
                    f"batch {tuple(batch)}: expected (*{tuple(batch)}, *S, {width}) with each batch "
                    f"dim equal or 1, or (*S, {width}) shared by every camera with at most "
                    f"{len(batch)} sample dims"
                ) from None
        else:
            sample_dims = leading
        out_dtype = torch.promote_types(self._params.dtype, inputs.dtype)
        compute = torch.float32 if out_dtype in _HALF_DTYPES else out_dtype
        params = _widen(self._params, compute)
        params = params.reshape(*batch, *([1] * sample_dims), params.shape[-1])
        return params, _widen(inputs, compute), out_dtype

    def project(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """Project 3D points in the camera frame to pixels.

        Args:
            points: ``(*B, *S, 3)`` points ``(x, y, z)``, or ``(*S, 3)`` shared by all cameras.

        Returns:
            ``(pixels, valid)``: ``(*B, *S, 2)`` pixel coordinates (the centre of the top-left
            pixel is (0, 0)) and the ``(*B, *S)`` boolean mask of the model's domain.

        Example:
            >>> from unicam import EUCM
            >>> cam = EUCM(460.76, 459.41, 365.89, 249.33, alpha=0.59, beta=1.13)
            >>> pixels, valid = cam.project(torch.tensor([[0., 0., 1.], [0., 0., -1.]]))
            >>> pixels[0], valid
            (tensor([365.8900, 249.3300]), tensor([ True, False]))
        """
        params, points, out_dtype = self._prepare(points, 3, "points")
        core = type(self)._project_points
        if _always_scale(points):
            return evaluate(core, scale_points(points), params, out_dtype)
        pixels, valid = evaluate(core, points, params, out_dtype)
        if not bool(valid.all()) and _has_extreme_points(points, valid):
            return evaluate(core, scale_points(points), params, out_dtype)
        return pixels, valid

    @classmethod
    def _project_points(cls, points: Tensor, params: Tensor, out_dtype: torch.dtype, out=None):
        fx, fy, cx, cy, *extra = params.unbind(-1)
        x, y, z = points.unbind(-1)
        if points.shape[-2:].numel() >= _COLUMNS_FROM and not (_plain() or _needs_grad(points)):
            # The columns of an interleaved (..., 3) tensor have stride 3, on which ATen's
            # elementwise kernels run about 4x slower than on contiguous data; every model
            # reads each coordinate several times, so one copy per column pays for itself.
            x, y, z = x.contiguous(), y.contiguous(), z.contiguous()
        mx, my, valid = cls._project(tuple(extra), x, y, z)
        pixels = pixels_from(mx, my, (fx, fy), (cx, cy), out_dtype, out)
        # A mask that depends on the points alone (the pinhole's) still gets the full shape.
        return pixels, valid.expand(pixels.shape[:-1])

    def unproject(self, pixels: Tensor) -> tuple[Tensor, Tensor]:
        """Unproject pixels to unit-norm rays (bearing vectors) in the camera frame.

        Args:
            pixels: ``(*B, *S, 2)`` pixel coordinates ``(u, v)``, or ``(*S, 2)`` shared.

        Returns:
            ``(rays, valid)``: ``(*B, *S, 3)`` unit rays and the ``(*B, *S)`` mask of pixels
            inside the model's unprojection domain.

        Example:
            >>> from unicam import DS
            >>> cam = DS(349.76, 348.72, 365.89, 249.33, xi=-0.24, alpha=0.567)
            >>> rays, valid = cam.unproject(torch.tensor([365.89, 249.33]))
            >>> rays, valid
            (tensor([0., 0., 1.]), tensor(True))
        """
        params, pixels, out_dtype = self._prepare(pixels, 2, "pixels")
        cls = type(self)
        if not cls.far_rays_converge:
            return evaluate(cls._unproject_pixels, pixels, params, out_dtype)
        if _always_scale(pixels):
            return evaluate(cls._unproject_pulled_in, pixels, params, out_dtype)
        rays, valid = evaluate(cls._unproject_pixels, pixels, params, out_dtype)
        if not bool(valid.all()) and _has_far_pixels(pixels, params):
            return evaluate(cls._unproject_pulled_in, pixels, params, out_dtype)
        return rays, valid

    @classmethod
    def _unproject_pixels(
        cls, pixels: Tensor, params: Tensor, out_dtype: torch.dtype, out=None, far: bool = False
    ):
        fx, fy, cx, cy, *extra = params.unbind(-1)
        u, v = pixels.unbind(-1)
        mx, my = (u - cx) / fx, (v - cy) / fy
        if far:
            mx, my = pull_in(mx, my)
        rx, ry, rz, valid = cls._unproject(tuple(extra), mx, my)
        rays = interleave((rx, ry, rz), out_dtype, out)
        return rays, valid.expand(rays.shape[:-1])

    @classmethod
    def _unproject_pulled_in(cls, pixels, params, out_dtype, out=None):
        return cls._unproject_pixels(pixels, params, out_dtype, out, far=True)

    def project_depth(self, points: Tensor, kind: str = "z") -> tuple[Tensor, Tensor, Tensor]:
        """Project points and return their depth too.

        Args:
            points: ``(*B, *S, 3)`` points in the camera frame.
            kind: ``"z"`` for z-depth (the point's z), ``"range"`` for the distance along the ray.

        Returns:
            ``(pixels (*B, *S, 2), depth (*B, *S), valid (*B, *S))``; with ``kind="z"`` points
            with ``z <= 0`` are invalid as well, since they have no positive z-depth.

        Example:
            >>> from unicam import Pinhole
            >>> cam = Pinhole(500., 500., 320., 240.)
            >>> pixels, depth, valid = cam.project_depth(torch.tensor([0., 0., 2.]), kind="range")
            >>> depth
            tensor(2.)
        """
        kind = _check_kind(kind)
        pixels, valid = self.project(points)
        if kind == "range":
            # |P| of the point scaled into the ordinary range (exact), scaled back: no square
            # overflows or underflows; a length past the float range saturates
            wide = points.to(torch.promote_types(points.dtype, torch.float32))
            scale = power_of_two_scale(wide.detach().abs().amax(-1))
            scaled = wide * scale[..., None]
            length, nonzero = nonzero_sqrt((scaled * scaled).sum(-1), 0.0)
            big = torch.finfo(pixels.dtype).max
            depth = torch.where(nonzero, length / scale, torch.zeros_like(length)).clamp(max=big)
        else:
            depth = points[..., 2]
            valid = valid & (depth > 0)
        return pixels, depth.to(pixels.dtype).expand(valid.shape), valid

    def unproject_depth(
        self, pixels: Tensor, depth: Tensor, kind: str = "z"
    ) -> tuple[Tensor, Tensor]:
        """Lift pixels with known depth to 3D points.

        Args:
            pixels: ``(*B, *S, 2)`` pixel coordinates.
            depth: depth per pixel, broadcastable with ``(*B, *S)`` (a batch of depth maps
                ``(N, *S)`` with pixels ``(*S, 2)`` of a single camera gives ``N`` point sets);
                z-depth or range.
            kind: ``"z"`` (points get ``z = depth``) or ``"range"`` (``|P| = depth``). Range is
                the only one defined for rays at or past 90 degrees from the optical axis.

        Returns:
            ``(points (*B, *S, 3), valid (*B, *S))``; with ``kind="z"`` rays with no positive z
            are invalid.

        Example:
            >>> from unicam import Pinhole
            >>> cam = Pinhole(500., 500., 320., 240.)
            >>> points, valid = cam.unproject_depth(torch.tensor([820., 240.]), torch.tensor(2.))
            >>> points
            tensor([2., 0., 2.])
        """
        kind = _check_kind(kind)
        if not isinstance(depth, Tensor) or not depth.is_floating_point():
            raise TypeError("depth must be a floating torch.Tensor")
        rays, valid = self.unproject(pixels)
        try:
            shape = broadcast_shape(depth.shape, valid.shape)
        except RuntimeError:
            raise ValueError(
                f"depth of shape {tuple(depth.shape)} does not broadcast to the pixels' "
                f"sample shape {tuple(valid.shape)}"
            ) from None
        depth = torch.broadcast_to(depth, shape).to(rays.dtype)
        valid = valid.expand(shape)
        if kind == "z":
            forward = rays[..., 2] > epsilon(rays.dtype)
            scale = safe_divide(depth, rays[..., 2], forward)
            valid = valid & forward
        else:
            scale = depth
        return rays * scale[..., None], valid

    # ----------------------------------------------------------------------------------------
    # Jacobians (for bundle adjustment and other least-squares code)

    def project_jacobian(self, points: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Project points and return the Jacobians of the pixels for the points and parameters.

        The derivatives are the model's own, by automatic differentiation of ``project``
        (reverse mode for the point, forward mode for the parameters, a fixed number of
        passes whatever the model), so every model has them and they agree with ``project``
        by construction.

        Args:
            points: ``(*B, *S, 3)`` points in the camera frame, or ``(*S, 3)`` shared.

        Returns:
            ``(pixels (*B, *S, 2), J_points (*B, *S, 2, 3), J_params (*B, *S, 2, P), valid
            (*B, *S))``: ``J_points[..., i, j] = d pixel_i / d point_j`` and
            ``J_params[..., i, k] = d pixel_i / d params_k`` (in the order of
            ``param_names``). Entries at invalid points are finite but meaningless.

        Example:
            >>> from unicam import Pinhole
            >>> cam = Pinhole(500.0, 500.0, 320.0, 240.0)
            >>> pixels, J_points, J_params, valid = cam.project_jacobian(torch.tensor([0.2, 0.1, 2.0]))
            >>> J_points  # d(fx x / z + cx) / d(x, y, z) = (fx / z, 0, -fx x / z^2)
            tensor([[250.0000,   0.0000, -25.0000],
                    [  0.0000, 250.0000, -12.5000]])
            >>> J_params  # d u / d(fx, fy, cx, cy) = (x / z, 0, 1, 0)
            tensor([[0.1000, 0.0000, 1.0000, 0.0000],
                    [0.0000, 0.0500, 0.0000, 1.0000]])
        """
        return self._jacobians("project", points, 3, "points")

    def unproject_jacobian(self, pixels: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Unproject pixels and return the Jacobians of the rays for the pixels and parameters.

        As ``project_jacobian``, by automatic differentiation of ``unproject`` (for the
        iterative models, KB4 and RadTan, the implicit function theorem's derivative).

        Args:
            pixels: ``(*B, *S, 2)`` pixel coordinates, or ``(*S, 2)`` shared.

        Returns:
            ``(rays (*B, *S, 3), J_pixels (*B, *S, 3, 2), J_params (*B, *S, 3, P), valid
            (*B, *S))`` with ``J_pixels[..., i, j] = d ray_i / d pixel_j``.

        Example:
            >>> from unicam import Pinhole
            >>> cam = Pinhole(500.0, 500.0, 320.0, 240.0)
            >>> rays, J_pixels, J_params, valid = cam.unproject_jacobian(torch.tensor([320.0, 240.0]))
            >>> J_pixels  # at the centre a pixel turns the ray by 1 / f radians
            tensor([[0.0020, 0.0000],
                    [0.0000, 0.0020],
                    [0.0000, 0.0000]])
        """
        return self._jacobians("unproject", pixels, 2, "pixels")

    def _jacobians(self, method: str, inputs: Tensor, width: int, argument: str):
        """``method`` (``"project"`` or ``"unproject"``) on ``inputs`` and its Jacobians for the
        inputs' last dim and for the parameters.

        For the inputs, reverse mode: each output depends on its own input only, so the
        gradient of one output coordinate summed over the samples holds every sample's row
        (a backward pass per coordinate). For the parameters, forward mode with all ``P``
        tangents in one pass: the camera is replicated ``P`` times, replica ``j`` carrying
        tangent ``e_j`` (a per-sample copy of the parameters would make the polynomial
        models solve for their domain once per sample).
        """
        params, inputs, out_dtype = self._prepare(inputs, width, argument)
        count = params.shape[-1]
        shape = broadcast_shape(params.shape[:-1], inputs.shape[:-1])
        batch = shape[: len(self.batch_shape)]
        # cameras (*batch), one flat sample dim of inputs per camera
        cam_params = params.detach().reshape(*params.shape[: len(batch)], count)
        cam_params = cam_params.broadcast_to(*batch, count)
        flat = inputs.detach().broadcast_to(*shape, width).reshape(*batch, -1, width)
        with torch.enable_grad():
            x = flat.clone().requires_grad_(True)
            result, valid = getattr(self._like(cam_params), method)(x)
            rows = []
            for i in range(result.shape[-1]):
                last = i == result.shape[-1] - 1
                (row,) = torch.autograd.grad(result[..., i].sum(), x, retain_graph=not last)
                rows.append(row)
        J_inputs = torch.stack(rows, -2)
        with forward_ad.dual_level():
            primal = cam_params.expand(count, *batch, count).clone()
            tangent = torch.eye(count, dtype=primal.dtype, device=primal.device)
            tangent = tangent.reshape(count, *([1] * len(batch)), count).expand_as(primal)
            dual = self._like(forward_ad.make_dual(primal, tangent.clone()))
            _, derivative = forward_ad.unpack_dual(getattr(dual, method)(flat[None])[0])
        if derivative is None:
            derivative = torch.zeros(count, *result.shape, dtype=result.dtype)
        J_params = torch.movedim(derivative.expand(count, *result.shape), 0, -1)
        depth = result.shape[-1]
        return (
            result.detach().reshape(*shape, depth).to(out_dtype),
            J_inputs.reshape(*shape, depth, width).to(out_dtype),
            J_params.reshape(*shape, depth, count).to(out_dtype),
            valid.reshape(shape),
        )

    # ----------------------------------------------------------------------------------------
    # the image plane

    def _image_size(self, size: Sequence[int] | None, what: str) -> tuple[int, int]:
        size = _as_size(size)
        if size is None:
            size = self._size
        if size is None:
            raise ValueError(
                f"{what} needs the image size: pass size=(width, height) or set it on the camera"
            )
        return size

    def in_image(
        self, pixels: Tensor, size: Sequence[int] | None = None, margin: float = 0.0
    ) -> Tensor:
        """Whether pixels lie inside the image ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.

        Args:
            pixels: ``(..., 2)`` pixel coordinates.
            size: ``(width, height)``; the camera's own size when omitted.
            margin: shrink the image by this many pixels on every side (0.5 keeps bilinear
                sampling inside the pixel centres).

        Returns:
            ``(...)`` boolean mask. Independent of the model's own validity.

        Example:
            >>> from unicam import Pinhole
            >>> cam = Pinhole(500., 500., 319.5, 239.5, size=(640, 480))
            >>> cam.in_image(torch.tensor([[-0.5, 0.], [639.6, 0.]]))
            tensor([ True, False])
        """
        width, height = self._image_size(size, "in_image")
        if not isinstance(pixels, Tensor) or pixels.ndim == 0 or pixels.shape[-1] != 2:
            raise ValueError("pixels must be a tensor of shape (..., 2)")
        return inside_image(*pixels.unbind(-1), (width, height), margin)

    def scale(self, factor: float | Sequence[float]) -> CameraModel:
        """The camera of the image resized by ``factor`` (or ``(sx, sy)``).

        Follows the pixel-centre convention: ``f' = s f`` and ``c' = s (c + 0.5) - 0.5``. A size
        carried by the camera is scaled too and must come out whole (use ``resize`` otherwise).

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(500., 500., 319.5, 239.5, size=(640, 480)).scale(0.5)
            Pinhole(fx=250, fy=250, cx=159.5, cy=119.5, size=(320, 240))
        """
        sx, sy = (factor, factor) if isinstance(factor, int | float) else tuple(factor)
        if not (sx > 0 and sy > 0 and math.isfinite(sx) and math.isfinite(sy)):
            raise ValueError(f"factor must be positive and finite, got {factor!r}")
        size = None
        if self._size is not None:
            width, height = self._size[0] * sx, self._size[1] * sy
            if abs(width - round(width)) > 1e-9 or abs(height - round(height)) > 1e-9:
                raise ValueError(
                    f"scaling size {self._size} by {factor!r} gives ({width:g}, {height:g}); "
                    "use resize((width, height)) for a size that is not a whole multiple"
                )
            size = (round(width), round(height))
        return self._scaled(sx, sy, size)

    def resize(self, size: Sequence[int], from_size: Sequence[int] | None = None) -> CameraModel:
        """The camera of the image resized (not cropped) to ``size = (width, height)``.

        Args:
            size: the new image size.
            from_size: the current image size; the camera's own size when omitted.

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(458.654, 457.296, 367.215, 248.375, size=(752, 480)).resize((384, 256)).size
            (384, 256)
        """
        new = _as_size(size)
        old = self._image_size(from_size, "resize")
        return self._scaled(new[0] / old[0], new[1] / old[1], new)

    def _scaled(self, sx: float, sy: float, size: tuple[int, int] | None) -> CameraModel:
        p = self._params
        factors = p.new_tensor([sx, sy, sx, sy])
        offsets = p.new_tensor([0.0, 0.0, 0.5 * (sx - 1), 0.5 * (sy - 1)])
        linear = p[..., :4] * factors + offsets
        return self._like(torch.cat((linear, p[..., 4:]), -1), size)

    def crop(self, offset: Sequence[float], size: Sequence[int] | None = None) -> CameraModel:
        """The camera of the image cropped at ``offset = (x0, y0)``: ``c' = c - (x0, y0)``.

        Args:
            offset: the top-left pixel of the crop in the current image.
            size: the crop's ``(width, height)``; with the camera's size known and no size
                given, the crop runs to the bottom-right corner.

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(500., 500., 319.5, 239.5, size=(640, 480)).crop((64, 48), (512, 384))
            Pinhole(fx=500, fy=500, cx=255.5, cy=191.5, size=(512, 384))
        """
        x0, y0 = offset
        if size is None and self._size is not None:
            size = (self._size[0] - x0, self._size[1] - y0)
        new = _as_size(size, "size")
        if self._size is not None and new is not None:
            if x0 < 0 or y0 < 0 or x0 + new[0] > self._size[0] or y0 + new[1] > self._size[1]:
                raise ValueError(f"crop {offset} + {new} lies outside the image {self._size}")
        shift = self._params.new_tensor([0.0, 0.0, float(x0), float(y0)])
        p = self._params
        return self._like(torch.cat((p[..., :4] - shift, p[..., 4:]), -1), new)

    def flip(self, size: Sequence[int] | None = None, axis: str = "x") -> CameraModel:
        """The camera of the mirrored image: ``cx' = W - 1 - cx`` (or ``cy' = H - 1 - cy``).

        The flipped camera sees the mirror image of the scene: a ray ``(x, y, z)`` of the
        original is ``(-x, y, z)`` for the flipped one (``axis="x"``). The principal point
        moves, and the parameters in ``odd_under_flip[axis]`` change sign (RadTan's p2 for
        ``"x"``, p1 for ``"y"``); every other model is symmetric in x and y.

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(500., 500., 300., 240., size=(640, 480)).flip().cx
            tensor(339.)
        """
        width, height = self._image_size(size, "flip")
        if axis not in ("x", "y"):
            raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
        index, extent = (2, width) if axis == "x" else (3, height)
        odd = {index} | {self.param_names.index(n) for n in self.odd_under_flip.get(axis, ())}
        p = self._params
        signs = p.new_tensor([-1.0 if i in odd else 1.0 for i in range(p.shape[-1])])
        offset = p.new_tensor([extent - 1.0 if i == index else 0.0 for i in range(p.shape[-1])])
        return self._like(p * signs + offset)

    def fov(self, size: Sequence[int] | None = None, samples: int = 2001) -> Tensor:
        """Field of view in degrees, ``(*B, 3)``: horizontal, vertical and diagonal.

        Each is measured along a line through the image: the centre row, the centre column
        and the diagonal. It is the sum of the angles from the optical axis of the two
        outermost valid pixels on that line, so it can exceed 180 degrees.

        Example:
            >>> from unicam import Pinhole
            >>> Pinhole(320., 320., 319.5, 239.5, size=(640, 480)).fov()[0].round()
            tensor(90.)
        """
        width, height = self._image_size(size, "fov")
        camera = self.detach().to(torch.float64)
        lines = [
            ((-0.5, (height - 1) / 2), (width - 0.5, (height - 1) / 2)),
            (((width - 1) / 2, -0.5), ((width - 1) / 2, height - 0.5)),
            ((-0.5, -0.5), (width - 0.5, height - 0.5)),
        ]
        t = torch.linspace(0.0, 1.0, samples, dtype=torch.float64, device=self.device)
        t = t.expand(*self.batch_shape, samples)
        result = []
        for (u0, v0), (u1, v1) in lines:

            def unproject(t, u0=u0, v0=v0, u1=u1, v1=v1):
                pixels = torch.stack((u0 + (u1 - u0) * t, v0 + (v1 - v0) * t), -1)
                return camera.unproject(pixels)

            rays, valid = unproject(t)
            index = torch.arange(samples, device=self.device).expand(valid.shape)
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
        return torch.rad2deg(torch.stack(result, -1)).to(self.dtype)


def _check_kind(kind: str) -> str:
    if kind not in ("z", "range"):
        raise ValueError(f"kind must be 'z' or 'range', got {kind!r}")
    return kind
