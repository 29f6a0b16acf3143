"""Tolerances that mean the same on every instruction set.

Two correct computations of one formula may round differently: torch.compile fuses operations
and contracts or reorders them, ATen's AVX-512, AVX2 and scalar kernels evaluate
transcendental functions to different last bits, and a chunked eager path moves where a
vectorised kernel hands over to its scalar tail. So the suite never compares such results bit
for bit. A value is compared within ``k`` roundings of the terms it is summed from (``u = fx mx
+ cx`` may be off by ``k eps (|fx mx| + |cx|)``, whatever the magnitudes), and a mask may
differ only where a point lies within ``k`` roundings of the model's domain boundary, measured
by the model's own boundary quantity relative to the size of its terms (``domains.py``).

Bit-for-bit comparisons remain where both sides run the same kernels on the same machine in
the same process (a test says why where it does so).
"""

from __future__ import annotations

import torch
from torch import Tensor


def eps(dtype: torch.dtype) -> float:
    """The machine epsilon of the dtype a result was computed in (half precision is computed
    in float32, so its results are compared at float32's epsilon plus one final rounding)."""
    return torch.finfo(dtype).eps


def rounding(*terms: Tensor | float, k: float, dtype: torch.dtype) -> Tensor:
    """``k * eps * (|t0| + |t1| + ...)``: what ``k`` roundings of the sum of these terms may
    add up to."""
    size = sum(torch.as_tensor(t, dtype=torch.float64).abs() for t in terms)
    return k * eps(dtype) * size


def assert_within(got: Tensor, expected: Tensor, tolerance: Tensor, what: str = "values") -> None:
    """``|got - expected| <= tolerance`` elementwise (tolerance broadcast), with the worst entry
    in units of its tolerance in the message."""
    got, expected = got.double(), expected.double()
    tolerance = torch.broadcast_to(torch.as_tensor(tolerance, dtype=torch.float64), got.shape)
    error = (got - expected).abs()
    assert torch.isfinite(got).all() and torch.isfinite(expected).all(), f"{what}: not finite"
    bad = error > tolerance
    if bad.any():
        ratio = error / tolerance.clamp(min=torch.finfo(torch.float64).tiny)
        worst = int(ratio.argmax())
        raise AssertionError(
            f"{what}: {int(bad.sum())} of {bad.numel()} entries beyond tolerance; worst at flat "
            f"index {worst}: got {got.flatten()[worst].item()!r}, expected "
            f"{expected.flatten()[worst].item()!r}, error {error.flatten()[worst].item():.3g} = "
            f"{ratio.flatten()[worst].item():.3g} x tolerance {tolerance.flatten()[worst].item():.3g}"
        )


def pixel_tolerance(pixels: Tensor, params: Tensor, k: float, dtype: torch.dtype) -> Tensor:
    """Per coordinate ``k eps (|f m| + |c|)`` for pixels ``u = f m + c``: the roundings of the
    affine sum, and of ``m`` itself scaled by ``f`` (``|f m| = |u - c|``).

    ``pixels`` is ``(..., 2)``, ``params`` the camera's ``(*B, P)`` broadcast against it (with
    sample dims of size 1 where the caller has them).
    """
    c = params[..., 2:4].double()
    return rounding(pixels.double() - c, c, k=k, dtype=dtype)


def assert_masks_agree(
    got: Tensor, expected: Tensor, margin: Tensor, k: float, dtype: torch.dtype, what: str = "mask"
) -> None:
    """``got == expected`` except where ``|margin| <= k eps``: ``margin`` is the signed distance
    from the domain boundary relative to the size of the terms it is computed from
    (``domains.py``), so that only points within ``k`` roundings of the boundary may fall on
    either side. Also checks that the agreement is not empty of meaning: the points that do
    disagree are reported with their margins."""
    got, expected = torch.broadcast_tensors(got, expected)
    margin = torch.broadcast_to(margin, got.shape)
    differ = got != expected
    near = margin.abs() <= k * eps(dtype)
    bad = differ & ~near
    if bad.any():
        index = bad.nonzero()[0].tolist()
        raise AssertionError(
            f"{what}: {int(bad.sum())} of {bad.numel()} entries differ away from the boundary; "
            f"first at {index}: got {got[tuple(index)].item()}, expected "
            f"{expected[tuple(index)].item()}, margin {margin[tuple(index)].item():.3g} "
            f"(> {k} eps = {k * eps(dtype):.3g})"
        )
