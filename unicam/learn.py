"""Learnable cameras: intrinsics as unconstrained parameters for gradient descent.

``LearnableCamera`` holds one unconstrained tensor per parameter and maps it to a value inside
the model's bounds, by the bound's shape and never by the model's name:

- positive (``fx``, ``fy``, beta): ``value = init * exp(step * raw / init)``
- an interval ``(low, high)`` (alpha in (0, 1), xi in (-1, 1)): a scaled sigmoid
- unbounded (``cx``, ``cy``, distortion): ``value = init + step * raw``

``step`` is how far one unit of ``raw`` moves the value near the start, so a first-order
optimiser takes comparable steps on every parameter: by default ``scale`` pixels for focal
lengths and the principal point and ``scale / 100`` for the dimensionless parameters (alpha
and xi move in units of 0.01 when focal lengths move in pixels). With Adam, whose step is
about ``lr`` in raw units, ``scale = 100`` and ``lr = 1e-3`` start at 0.1 px and 0.001.

``CameraSet`` keeps one ``LearnableCamera`` per sequence or camera id, keyed by name, and
builds the batched camera of a training batch that mixes sequences (and flips).

Example:
    >>> import torch
    >>> from unicam import UCM
    >>> from unicam.learn import LearnableCamera
    >>> learnable = LearnableCamera.from_size(UCM, (384, 256))
    >>> learnable()
    UCM(fx=320, fy=320, cx=191.5, cy=127.5, alpha=0.5, size=(384, 256))
    >>> sum(p.numel() for p in learnable.parameters())  # one raw value per parameter
    5
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import torch
from torch import Tensor, nn

from .base import CameraModel
from .imageplane import as_size

__all__ = ["CameraSet", "LearnableCamera"]

_PIXEL = ("fx", "fy", "cx", "cy")
# Keep initial values this far inside an open interval, so the inverse map stays finite.
_MARGIN = 1e-4


def _kind(model: type[CameraModel], name: str) -> tuple[str, float, float]:
    bound = model.bound(name)
    low, high = bound.low, bound.high
    if math.isfinite(low) and math.isfinite(high):
        return "interval", low, high
    if math.isfinite(low) and low == 0.0 and math.isinf(high):
        return "positive", low, high
    if math.isinf(low) and math.isinf(high):
        return "free", low, high
    raise ValueError(f"{model.__name__}.{name}: no reparameterisation for bound {bound.describe()}")


class LearnableCamera(nn.Module):
    """A camera of ``model`` whose intrinsics are learned; calling it returns the camera.

    Args:
        model: the camera model class (``UCM``, ``DS``, ...).
        size: the image ``(width, height)`` the intrinsics belong to.
        init: the starting parameters ``(P,)`` in the model's order (inside its bounds).
        scale: how far one raw unit moves a pixel parameter (``scale / 100`` for the others).
        steps: per-parameter overrides of that step, by name.

    Build one with ``from_size`` (the image size alone) or ``from_camera`` (a prior).
    The raw parameters start at zero; ``raw`` is the only ``nn.Parameter``.

    Example:
        One Adam step (``lr=1e-3``) moves ``fx`` by 0.1 px (``scale / 1000``), and no step
        can leave the model's bounds:

        >>> from unicam import DS
        >>> learnable = LearnableCamera(DS, (384, 256), [181.4, 188.9, 186.4, 132.6, -0.23, 0.571])
        >>> optimiser = torch.optim.Adam(learnable.parameters(), lr=1e-3)
        >>> pixels, valid = learnable().project(torch.tensor([[0.3, -0.2, 1.0]]))
        >>> (pixels - torch.tensor([[240.0, 100.0]])).square().sum().backward()
        >>> optimiser.step()
        >>> camera = learnable.camera()  # detached, float64, bounds checked
        >>> camera.size, round(camera.fx.item(), 1)
        ((384, 256), 181.3)
    """

    def __init__(
        self,
        model: type[CameraModel],
        size: Sequence[int],
        init: Tensor | Sequence[float],
        *,
        scale: float = 100.0,
        steps: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__()
        self.model = model
        self.size = as_size(size)
        if self.size is None:
            raise ValueError("size must be (width, height)")
        names = model.param_names
        init = torch.as_tensor(init, dtype=torch.float64).detach().cpu()
        if init.shape != (len(names),):
            raise ValueError(
                f"init for {model.__name__} must have shape ({len(names)},) in the order "
                f"{list(names)}, got {tuple(init.shape)}"
            )
        model.from_params(init.clone(), self.size)  # checks the bounds, names the culprit
        steps = dict(steps or {})
        unknown = set(steps) - set(names)
        if unknown:
            raise ValueError(f"steps names unknown parameters {sorted(unknown)}; has {list(names)}")
        kinds, lows, highs, step, offset = [], [], [], [], []
        for index, name in enumerate(names):
            kind, low, high = _kind(model, name)
            value = float(init[index])
            s = float(steps.get(name, scale if name in _PIXEL else scale / 100))
            if not s > 0:
                raise ValueError(f"the step of {name} must be positive, got {s}")
            if kind == "interval":
                width = high - low
                fraction = (value - low) / width
                fraction = min(max(fraction, _MARGIN), 1 - _MARGIN)
                offset.append(math.log(fraction / (1 - fraction)))
                # d value / d raw = width * sigmoid' * gain: s at the interval's middle.
                step.append(4 * s / width)
            elif kind == "positive":
                value = max(value, _MARGIN)
                offset.append(math.log(value))
                step.append(s / value)
            else:
                offset.append(value)
                step.append(s)
            kinds.append(kind)
            lows.append(low if math.isfinite(low) else 0.0)
            highs.append(high if math.isfinite(high) else 0.0)
        self.kinds = tuple(kinds)
        self.register_buffer("offset", torch.tensor(offset, dtype=torch.float64))
        self.register_buffer("step", torch.tensor(step, dtype=torch.float64))
        self.register_buffer("low", torch.tensor(lows, dtype=torch.float64))
        self.register_buffer("high", torch.tensor(highs, dtype=torch.float64))
        self.raw = nn.Parameter(torch.zeros(len(names), dtype=torch.float32))
        for flag in ("interval", "positive", "free"):
            mask = torch.tensor([k == flag for k in kinds])
            self.register_buffer(f"_{flag}", mask, persistent=False)
        # Parameters held by freeze(groups): their raw value as it was, used in place of raw.
        self.register_buffer("_held", torch.zeros(len(names), dtype=torch.bool), persistent=False)
        self.register_buffer("_held_raw", torch.zeros(len(names)), persistent=False)
        self._holding = False  # whether any is held (a Python flag: no device sync per call)

    # -----------------------------------------------------------------------------------------
    # construction

    @classmethod
    def from_size(cls, model: type[CameraModel], size: Sequence[int], **options) -> LearnableCamera:
        """Start from the image size alone: ``fx = fy = (W + H) / 2``, the principal point at
        the image centre, the other parameters at ``model.default_extra()`` (alpha 0.5,
        beta 1, xi 0).

        Example:
            >>> from unicam import EUCM
            >>> LearnableCamera.from_size(EUCM, (384, 256)).camera()
            EUCM(fx=320, fy=320, cx=191.5, cy=127.5, alpha=0.5, beta=1, size=(384, 256), dtype=torch.float64)
        """
        width, height = as_size(size)
        focal = (width + height) / 2
        init = [focal, focal, (width - 1) / 2, (height - 1) / 2, *model.default_extra()]
        return cls(model, (width, height), init, **options)

    @classmethod
    def from_camera(
        cls, camera: CameraModel, size: Sequence[int] | None = None, **options
    ) -> LearnableCamera:
        """Start from a prior camera (single), resized to ``size`` when that differs from its
        own. Values on a closed bound (alpha = 0) start just inside it.

        Example:
            >>> from unicam import UCM
            >>> prior = UCM(460.9, 459.5, 365.2, 248.6, alpha=0.65, size=(752, 480))
            >>> LearnableCamera.from_camera(prior, (376, 240)).camera().fx.item()
            230.45
        """
        if camera.batch_shape != ():
            raise ValueError(f"from_camera takes a single camera, got {tuple(camera.batch_shape)}")
        size = as_size(size) or camera.size
        if size is None:
            raise ValueError("from_camera needs the image size: pass size= or set it on the camera")
        if camera.size is not None and camera.size != size:
            camera = camera.resize(size)
        return cls(type(camera), size, camera.params.detach().double().cpu(), **options)

    # -----------------------------------------------------------------------------------------
    # use

    @property
    def param_names(self) -> tuple[str, ...]:
        """The model's parameter names, the order of ``values()``."""
        return self.model.param_names

    def values(self) -> Tensor:
        """The bounded parameter values ``(P,)`` (float32, differentiable in ``raw``)."""
        raw = self.raw
        if self._holding:
            raw = torch.where(self._held, self._held_raw.to(raw.dtype), raw)
        offset, step = self.offset.to(raw.dtype), self.step.to(raw.dtype)
        z = offset + step * raw
        low, high = self.low.to(raw.dtype), self.high.to(raw.dtype)
        # Clamped so that float32 never rounds onto a bound (sigmoid(15) < 1, exp(-80) > 0).
        interval = low + (high - low) * torch.sigmoid(z.clamp(-15.0, 15.0))
        positive = torch.exp(torch.where(self._positive, z, torch.zeros_like(z)).clamp(-80, 80))
        return torch.where(self._interval, interval, torch.where(self._positive, positive, z))

    def forward(self, size: Sequence[int] | None = None) -> CameraModel:
        """The camera (``batch_shape ()``), at ``size`` if given (a resize), else its own."""
        camera = self.model.from_params(self.values(), self.size, check=False)
        size = as_size(size)
        return camera if size is None or size == self.size else camera.resize(size)

    def camera(self, size: Sequence[int] | None = None) -> CameraModel:
        """A detached copy of the current camera, float64, checked; for reports and files."""
        with torch.no_grad():
            values = self.values().detach().double().cpu()
        camera = self.model.from_params(values, self.size)
        size = as_size(size)
        return camera if size is None or size == self.size else camera.resize(size)

    def _indices(self, groups: Sequence[str]) -> list[int]:
        """Parameter indices of group names (``"focal"``, ...) or parameter names."""
        known = self.model.param_groups()
        names = []
        for group in groups:
            if group in known:
                names.extend(known[group])
            elif group in self.param_names:
                names.append(group)
            else:
                raise ValueError(
                    f"unknown parameter group {group!r}; {self.model.__name__} has groups "
                    f"{list(known)} and parameters {list(self.param_names)}"
                )
        return sorted({self.param_names.index(name) for name in names})

    def freeze(self, *groups: str) -> LearnableCamera:
        """Stop learning the intrinsics, all of them or the given groups.

        Without arguments (a warm-up from a prior) ``raw`` gets no gradient. With groups
        (``"focal"``, ``"principal_point"``, ``"shape"``; see ``CameraModel.param_groups``) or
        parameter names, those parameters keep their current value whatever the optimiser
        does to ``raw``, until ``unfreeze`` releases them, as a calibration fixes the principal
        point and releases the shape parameters last.

        Example:
            >>> from unicam import DS
            >>> learnable = LearnableCamera.from_size(DS, (384, 256)).freeze("principal_point", "shape")
            >>> learnable.frozen_names
            ('cx', 'cy', 'xi', 'alpha')
            >>> optimiser = torch.optim.Adam(learnable.parameters(), lr=0.1)
            >>> pixels, _ = learnable().project(torch.tensor([[0.3, -0.2, 1.0]]))
            >>> pixels.sum().backward(); optimiser.step()
            >>> camera = learnable.camera()
            >>> camera.cx.item(), camera.alpha.item(), camera.fx.item() < 320  # only the focal moved
            (191.5, 0.5, True)
        """
        if not groups:
            self.raw.requires_grad_(False)
            return self
        index = self._indices(groups)
        with torch.no_grad():
            fresh = [i for i in index if not bool(self._held[i])]
            self._held_raw[fresh] = self.raw.detach()[fresh].to(self._held_raw.dtype)
            self._held[index] = True
        self._holding = True
        return self

    def unfreeze(self, *groups: str) -> LearnableCamera:
        """Learn the intrinsics again: all of them, or the given groups (or parameter names).

        A released parameter goes on from the value it was held at (``raw`` is set back to it).
        """
        index = list(range(len(self.param_names))) if not groups else self._indices(groups)
        with torch.no_grad():
            held = [i for i in index if bool(self._held[i])]
            self.raw[held] = self._held_raw[held].to(self.raw.dtype)
            self._held[index] = False
        self._holding = bool(self._held.any())
        if not groups:
            self.raw.requires_grad_(True)
        return self

    @property
    def frozen_names(self) -> tuple[str, ...]:
        """The parameters not being learned (all when ``frozen``), in the model's order."""
        if self.frozen:
            return self.param_names
        return tuple(
            n for n, held in zip(self.param_names, self._held.tolist(), strict=True) if held
        )

    @property
    def frozen(self) -> bool:
        """Whether ``freeze`` stopped the learning (``raw`` takes no gradient).

        Example:
            >>> from unicam import UCM
            >>> learnable = LearnableCamera.from_size(UCM, (384, 256)).freeze()
            >>> learnable.frozen, learnable.unfreeze().frozen
            (True, False)
        """
        return not self.raw.requires_grad

    def extra_repr(self) -> str:
        return f"{self.model.__name__}, size={self.size}"


class CameraSet(nn.Module):
    """One ``LearnableCamera`` per sequence or camera id, keyed by name.

    Example:
        >>> from unicam import DS
        >>> cams = CameraSet({"MH_01": LearnableCamera.from_size(DS, (384, 256)),
        ...                   "V1_01": LearnableCamera.from_size(DS, (384, 256))})
        >>> batch = cams.batch(["MH_01", "V1_01", "MH_01"], flip=torch.tensor([False, True, False]))
        >>> batch.batch_shape, batch.cx.tolist()
        (torch.Size([3]), [191.5, 191.5, 191.5])
    """

    def __init__(self, cameras: Mapping[str, LearnableCamera] | None = None) -> None:
        super().__init__()
        self.cameras = nn.ModuleDict(dict(cameras or {}))

    def __getitem__(self, name: str) -> LearnableCamera:
        return self.cameras[name]

    def __setitem__(self, name: str, camera: LearnableCamera) -> None:
        self.cameras[name] = camera

    def __contains__(self, name: str) -> bool:
        return name in self.cameras

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self):
        return iter(self.cameras)

    def keys(self) -> Iterable[str]:
        """The names, in insertion order."""
        return self.cameras.keys()

    def items(self):
        """``(name, LearnableCamera)`` pairs, in insertion order."""
        return self.cameras.items()

    def batch(self, names: Sequence[str], flip: Tensor | None = None) -> CameraModel:
        """The batched camera ``(B,)`` of a batch whose sample ``i`` comes from ``names[i]``.

        ``flip`` ``(B,)`` bool marks samples whose images were mirrored horizontally: their
        principal point becomes ``W - 1 - cx`` and the parameters odd in x change sign
        (``CameraModel.flip``), so the intrinsics stay consistent with the flipped image and
        gradients flow back correctly.
        All cameras must be of one model and size.
        """
        if not names:
            raise ValueError("names is empty")
        unique = list(dict.fromkeys(names))
        first = self.cameras[unique[0]]
        values = {}
        for name in unique:
            camera = self.cameras[name]
            if camera.model is not first.model or camera.size != first.size:
                raise ValueError("cameras of one batch must share the model and the image size")
            values[name] = camera.values()
        params = torch.stack([values[name] for name in names])
        if flip is not None:
            flip = torch.as_tensor(flip, dtype=torch.bool, device=params.device).reshape(-1, 1)
            if flip.shape[0] != params.shape[0]:
                raise ValueError(
                    f"flip must have shape ({params.shape[0]},), got {tuple(flip.shape)}"
                )
            # The model's own flip rule (cx' = W - 1 - cx, odd parameters negated), so a
            # model with an x-odd parameter (RadTan's p2) flips correctly too.
            flipped = first.model.from_params(params, first.size, check=False).flip().params
            params = torch.where(flip, flipped, params)
        return first.model.from_params(params, first.size, check=False)
