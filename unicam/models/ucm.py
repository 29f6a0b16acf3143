"""The Unified Camera Model (UCM) in Usenko's alpha form.

The two helpers here are the core shared by the whole unified family: EUCM changes the norm
``d`` and scales ``r^2`` by beta, DS applies UCM to a point shifted along z.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..base import Bound, CameraModel, FileForm, SpecialCase
from ..numerics import epsilon, far_squared, floored, nonzero_sqrt, sum_of_squares, tiny


def unified_project(alpha: Tensor, x: Tensor, y: Tensor, z: Tensor, d: Tensor, nonzero: Tensor):
    """``(x, y) / (alpha d + (1 - alpha) z)`` and the exact domain ``z > -w1 d``.

    With ``w1 = alpha / (1 - alpha)`` for alpha <= 0.5 and ``(1 - alpha) / alpha`` above, the
    condition multiplies out to ``max(alpha, 1 - alpha) z + min(alpha, 1 - alpha) d > 0``, which
    needs no division and so no special case at alpha = 0 or 1. A relative margin of one
    machine epsilon, the floor ``eps d``, keeps the denominator (which vanishes on the
    boundary for alpha <= 0.5) bounded away from zero.

    For alpha <= 0.5 the condition's left side is computed exactly as the denominator (the
    same operations on the same values), so the mask tests the very number divided by; above
    0.5 the denominator exceeds the left side by ``(2 alpha - 1)(d - z) >= 0``. So inside the
    domain the denominator is above the floor, and ``floored`` leaves it as it is, while
    outside it ``floored`` puts a stand-in of at least the floor (and a zero gradient): the
    pixels of invalid points are finite, ``|x| / (eps d)`` at most.
    """
    # the mask on detached values: it needs no autograd graph
    zd, dd = z.detach(), d.detach()
    complement = 1 - alpha
    # max and min by a select: compiled per point, a float maximum also tests for NaN
    above = alpha > 0.5
    high = torch.where(above, alpha, complement).detach()
    low = torch.where(above, complement, alpha).detach()
    left, scratch = high * zd, low * dd
    left += scratch
    same = scratch.shape == dd.shape
    floor = torch.mul(dd, epsilon(z.dtype), out=scratch) if same else dd * epsilon(z.dtype)
    valid = left > floor
    valid &= nonzero
    # floored: a clamp when no gradient is recorded (compiled, a select there becomes a branch),
    # a select on the mask when one is (the clamp's backward recomputes the comparison);
    # docs/benchmarks.md, stops 28 and 29. In place on its fresh output: neither form's
    # backward needs its result.
    inverse = floored((alpha * d).add_(complement * z), floor, valid).reciprocal_()
    return x * inverse, y * inverse, valid


def unified_mz(alpha: Tensor, r2: Tensor) -> tuple[Tensor, Tensor]:
    """``mz = (1 - alpha^2 r2) / (alpha sqrt(1 - (2 alpha - 1) r2) + 1 - alpha)`` and its domain.

    Valid where the square root's argument is positive: always for alpha <= 0.5, inside the
    circle ``r2 < 1 / (2 alpha - 1)`` above. ``r2`` is the *unscaled* squared radius (Basalt
    tests the ``(1 - alpha)``-scaled one, which admits pixels outside the circle). Pixels
    whose ``r2`` reaches ``far_squared`` are called invalid too, for the driver to pull them
    in (``CameraModel.far_rays_converge``).
    """
    root_arg = 1 - (2 * alpha - 1) * r2
    valid = root_arg > 0
    valid &= r2 < far_squared(r2.dtype)
    root = torch.sqrt(torch.where(valid, root_arg, 1.0))
    return (1 - alpha * alpha * r2) / (alpha * root + 1 - alpha), valid


def from_mei(gamma_x: float, gamma_y: float, xi: float) -> tuple[float, float, float]:
    """UCM's ``(fx, fy, alpha)`` for Mei's (Geyer's) unified model without distortion.

    Mei projects ``u = gamma_x x / (z + xi |P|) + cx``; dividing its numerator and denominator
    by ``1 + xi`` gives UCM with ``alpha = xi / (1 + xi)`` and ``f = gamma / (1 + xi)``. This
    is OpenCV's omnidir and Kalibr's omni with zero distortion.

    Raises:
        ValueError: ``xi < 0``, which has no UCM form (alpha would be negative).

    Example:
        >>> from_mei(600.0, 600.0, 1.0)
        (300.0, 300.0, 0.5)
    """
    if not xi >= 0:
        raise ValueError(
            f"omni xi must be >= 0 for a UCM camera (alpha = xi / (1 + xi) in [0, 1)), got {xi:g}"
        )
    return gamma_x / (1 + xi), gamma_y / (1 + xi), xi / (1 + xi)


def to_mei(fx: float, fy: float, alpha: float) -> tuple[float, float, float]:
    """Mei's ``(gamma_x, gamma_y, xi)`` for UCM's ``(fx, fy, alpha)``: the inverse of
    ``from_mei``, ``xi = alpha / (1 - alpha)``, ``gamma = f / (1 - alpha)``.

    Raises:
        ValueError: ``alpha = 1``, whose xi is infinite.

    Example:
        >>> to_mei(300.0, 300.0, 0.5)
        (600.0, 600.0, 1.0)
    """
    if alpha >= 1:
        raise ValueError(
            "UCM alpha = 1 has no Kalibr omni form (xi = alpha / (1 - alpha) is infinite)"
        )
    return fx / (1 - alpha), fy / (1 - alpha), alpha / (1 - alpha)


def _omni_to_ucm(values: dict[str, float]) -> dict[str, float]:
    fx, fy, alpha = from_mei(values["fx"], values["fy"], values["xi"])
    return {"fx": fx, "fy": fy, "cx": values["cx"], "cy": values["cy"], "alpha": alpha}


def _ucm_to_omni(values: dict[str, float]) -> dict[str, float]:
    gamma_x, gamma_y, xi = to_mei(values["fx"], values["fy"], values["alpha"])
    return {"xi": xi, "fx": gamma_x, "fy": gamma_y, "cx": values["cx"], "cy": values["cy"]}


class UCM(CameraModel):
    """The Unified Camera Model, parameters ``[fx, fy, cx, cy, alpha]``.

    Projection ``u = fx x / (alpha d + (1 - alpha) z) + cx`` with ``d = |P|``, valid for
    ``z > -w1 d``. It equals Geyer's / Mei's form with ``xi = alpha / (1 - alpha)`` and focal
    ``f / (1 - alpha)``. ``alpha = 0`` is the pinhole; any ``alpha > 0`` sees past 90 degrees
    off axis, widest (all but straight back) at ``alpha = 0.5``.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        alpha: in [0, 1].
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        >>> from unicam import UCM
        >>> cam = UCM(235.4, 245.1, 186.5, 132.6, alpha=0.65, size=(384, 256))
        >>> rays, valid = cam.unproject(torch.tensor([[186.5, 132.6], [0.0, 0.0]]))
        >>> rays[0], valid
        (tensor([0., 0., 1.]), tensor([True, True]))
    """

    name = "ucm"
    param_names = ("fx", "fy", "cx", "cy", "alpha")
    far_rays_converge = True
    bounds = {"alpha": Bound(0.0, 1.0)}
    files = (
        FileForm("basalt", ("ucm",)),
        # Kalibr's omni is Mei's form: xi, gamma_x, gamma_y, cx, cy
        FileForm(
            "kalibr",
            ("omni", "none"),
            ("xi", "fx", "fy", "cx", "cy"),
            (),
            _omni_to_ucm,
            _ucm_to_omni,
        ),
    )
    special_cases = (SpecialCase("pinhole", {"alpha": 0.0}),)

    @classmethod
    def _project(cls, extra, x, y, z):
        (alpha,) = extra
        d, nonzero = nonzero_sqrt(sum_of_squares(x, y, z), tiny(x.dtype))
        return unified_project(alpha, x, y, z, d, nonzero)

    @classmethod
    def _unproject(cls, extra, mx, my):
        (alpha,) = extra
        mz, valid = unified_mz(alpha, mx * mx + my * my)
        inverse = torch.rsqrt(mx * mx + my * my + mz * mz)
        return mx * inverse, my * inverse, mz * inverse, valid
