"""The camera model class: parameter storage, batching, checks and the drivers.

A model file (``unicam/models/*.py``) declares its parameter names and bounds and implements two
functions on *normalised* coordinates, ``_project`` and ``_unproject``. Everything else, the
linear part ``u = fx * mx + cx``, broadcasting, dtype handling, input checks and the depth
helpers, lives here once; the numerics the models share are in ``unicam.numerics``, the CPU
eager fast paths in ``unicam.fastpath``, and the image-plane transforms' arithmetic in
``unicam.imageplane``.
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

from . import fastpath, imageplane
from .fastpath import broadcast_shape, evaluate, interleave, pixels_from
from .imageplane import as_size
from .numerics import (
    HALF_DTYPES,
    _widen,
    epsilon,
    nonzero_sqrt,
    power_of_two_scale,
    pull_in,
    safe_divide,
    scale_extreme_planes,
    scale_planes,
    scale_points,
)

__all__ = ["Bound", "CameraModel", "FileForm", "SpecialCase"]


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
    # Whether ``_project`` itself holds over the whole finite float range, so that the drivers
    # neither rescale points by powers of two nor look for extreme ones (the pinhole's, whose
    # domain and quotients need no squares). Compiled code then has no scaling to pay for.
    whole_range: ClassVar[bool] = False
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
        self._size = as_size(size)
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
        params, compute, out_dtype = self._aligned(inputs.shape[:-1], inputs.dtype, argument, width)
        return params, _widen(inputs, compute), out_dtype

    def _aligned(
        self, leading: Sequence[int], dtype: torch.dtype, argument: str, width: int | str
    ) -> tuple[Tensor, torch.dtype, torch.dtype]:
        """(the parameters aligned with inputs of ``leading`` shape, ``(*B, *1, P)``, in the
        compute dtype; the compute dtype; the output dtype)."""
        batch = self.batch_shape
        if len(leading) > len(batch):
            sample_dims = len(leading) - len(batch)
            try:
                broadcast_shape(batch, leading[: len(batch)])
            except RuntimeError:
                shape = (*leading, width) if isinstance(width, int) else tuple(leading)
                tail = f", {width}" if isinstance(width, int) else ""
                raise ValueError(
                    f"{argument} of shape {tuple(shape)} does not broadcast with the camera "
                    f"batch {tuple(batch)}: expected (*{tuple(batch)}, *S{tail}) with each batch "
                    f"dim equal or 1, or (*S{tail}) shared by every camera with at most "
                    f"{len(batch)} sample dims"
                ) from None
        else:
            sample_dims = len(leading)
        out_dtype = torch.promote_types(self._params.dtype, dtype)
        compute = torch.float32 if out_dtype in HALF_DTYPES else out_dtype
        params = _widen(self._params, compute)
        params = params.reshape(*batch, *([1] * sample_dims), params.shape[-1])
        return params, compute, out_dtype

    def _prepare_planes(
        self, planes: Sequence[Tensor], names: str, argument: str
    ) -> tuple[Tensor, list[Tensor], torch.dtype]:
        """``_prepare`` for coordinate planes (``names`` such as ``"x, y, z"``): each checked,
        all broadcast to one shape, in the compute dtype."""
        for name, plane in zip(names.split(", "), planes, strict=True):
            if not isinstance(plane, Tensor):
                raise TypeError(f"{name} must be a torch.Tensor, got {type(plane).__name__}")
            if not plane.is_floating_point():
                raise TypeError(f"{name} must be a floating tensor, got dtype {plane.dtype}")
            if plane.device != self._params.device:
                raise ValueError(
                    f"{name} is on {plane.device} but the camera is on {self._params.device}"
                )
        try:
            shape = broadcast_shape(*(plane.shape for plane in planes))
        except RuntimeError:
            shapes = ", ".join(
                f"{n}={tuple(t.shape)}" for n, t in zip(names.split(", "), planes, strict=True)
            )
            raise ValueError(f"{argument} planes do not broadcast: {shapes}") from None
        dtype = planes[0].dtype
        for plane in planes[1:]:
            dtype = torch.promote_types(dtype, plane.dtype)
        params, compute, out_dtype = self._aligned(shape, dtype, argument, f"planes {names}")
        planes = [_widen(torch.broadcast_to(plane, shape), compute) for plane in planes]
        return params, planes, out_dtype

    def project_planes(self, x: Tensor, y: Tensor, z: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``project`` for points given as separate coordinate planes, results as planes.

        The same pixels, masks and gradients as ``project`` on ``torch.stack((x, y, z), -1)``,
        without interleaving: no stack on the way in, no unbind on the way out, so compiled
        code over planes vectorises (the rectification maps are built this way).

        Args:
            x, y, z: ``(*B, *S)`` coordinates (or ``(*S)`` shared by every camera), of one
                shape or broadcastable to one.

        Returns:
            ``(u, v, valid)``, each ``(*B, *S)``.

        Example:
            >>> from unicam import UCM
            >>> cam = UCM(300.0, 300.0, 320.0, 240.0, alpha=0.6)
            >>> u, v, valid = cam.project_planes(torch.tensor([0.0, 1.0]), torch.zeros(2), torch.ones(2))
            >>> u, v, valid
            (tensor([320.0000, 560.2830]), tensor([240., 240.]), tensor([True, True]))
        """
        params, (x, y, z), out_dtype = self._prepare_planes((x, y, z), "x, y, z", "points")
        if self.whole_range:
            return self._planes_projected(params, x, y, z, out_dtype)
        if torch.compiler.is_compiling():
            return self._planes_projected(params, *scale_extreme_planes(x, y, z), out_dtype)
        if fastpath.always_scale(x):
            x, y, z = scale_planes(x, y, z)
            return self._planes_projected(params, x, y, z, out_dtype)
        u, v, valid = self._planes_projected(params, x, y, z, out_dtype)
        if not bool(valid.all()) and fastpath.has_extreme_planes((x, y, z), valid):
            return self._planes_projected(params, *scale_planes(x, y, z), out_dtype)
        return u, v, valid

    @classmethod
    def _planes_projected(cls, params, x, y, z, out_dtype):
        fx, fy, cx, cy, *extra = params.unbind(-1)
        mx, my, valid = cls._project(tuple(extra), x, y, z)
        u, v = _saturated(fx * mx + cx, out_dtype), _saturated(fy * my + cy, out_dtype)
        return u, v, valid.expand(u.shape)

    def unproject_planes(self, u: Tensor, v: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """``unproject`` for pixels given as separate planes ``u`` and ``v``, rays as planes.

        The same rays, masks and gradients as ``unproject`` on ``torch.stack((u, v), -1)``.

        Args:
            u, v: ``(*B, *S)`` pixel coordinates (or ``(*S)`` shared by every camera).

        Returns:
            ``(x, y, z, valid)``, each ``(*B, *S)``: the unit rays' coordinates and the mask.

        Example:
            >>> from unicam import Pinhole
            >>> x, y, z, valid = Pinhole(500.0, 500.0, 320.0, 240.0).unproject_planes(
            ...     torch.tensor([320.0]), torch.tensor([240.0]))
            >>> x, y, z, valid
            (tensor([0.]), tensor([0.]), tensor([1.]), tensor([True]))
        """
        params, (u, v), out_dtype = self._prepare_planes((u, v), "u, v", "pixels")
        cls = type(self)
        if not cls.far_rays_converge:
            return cls._planes_unprojected(params, u, v, out_dtype)
        if fastpath.always_scale(u):
            return cls._planes_unprojected(params, u, v, out_dtype, far=True)
        x, y, z, valid = cls._planes_unprojected(params, u, v, out_dtype)
        if not bool(valid.all()) and fastpath.has_far_pixels((u, v), params):
            return cls._planes_unprojected(params, u, v, out_dtype, far=True)
        return x, y, z, valid

    @classmethod
    def _planes_unprojected(cls, params, u, v, out_dtype, far: bool = False):
        fx, fy, cx, cy, *extra = params.unbind(-1)
        mx, my = (u - cx) / fx, (v - cy) / fy
        if far:
            mx, my = pull_in(mx, my)
        x, y, z, valid = cls._unproject(tuple(extra), mx, my)
        x, y, z = torch.broadcast_tensors(x, y, z)
        return x.to(out_dtype), y.to(out_dtype), z.to(out_dtype), valid.expand(x.shape)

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
        if self.whole_range:
            return evaluate(core, points, params, out_dtype)
        if torch.compiler.is_compiling():
            # scaled where needed, point by point: fused into the projection's loop, the
            # choice leaves an ordinary point's arithmetic free of its scale
            return core(points, params, out_dtype, extreme_scaled=True)
        if fastpath.always_scale(points):
            return evaluate(core, scale_points(points), params, out_dtype)
        pixels, valid = evaluate(core, points, params, out_dtype)
        if not bool(valid.all()) and fastpath.has_extreme_points(points, valid):
            return evaluate(core, scale_points(points), params, out_dtype)
        return pixels, valid

    @classmethod
    def _project_points(
        cls,
        points: Tensor,
        params: Tensor,
        out_dtype: torch.dtype,
        out=None,
        extreme_scaled: bool = False,
    ):
        fx, fy, cx, cy, *extra = params.unbind(-1)
        x, y, z = fastpath.columns(points)
        if extreme_scaled:
            x, y, z = scale_extreme_planes(x, y, z)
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
        if fastpath.always_scale(pixels):
            return evaluate(cls._unproject_pulled_in, pixels, params, out_dtype)
        rays, valid = evaluate(cls._unproject_pixels, pixels, params, out_dtype)
        if not bool(valid.all()) and fastpath.has_far_pixels(pixels, params):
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
        size = as_size(size)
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
        return imageplane.inside_image(*pixels.unbind(-1), (width, height), margin)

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
        new = as_size(size)
        old = self._image_size(from_size, "resize")
        return self._scaled(new[0] / old[0], new[1] / old[1], new)

    def _scaled(self, sx: float, sy: float, size: tuple[int, int] | None) -> CameraModel:
        return self._like(imageplane.scaled_params(self._params, sx, sy), size)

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
        new = as_size(size, "size")
        if self._size is not None and new is not None:
            if x0 < 0 or y0 < 0 or x0 + new[0] > self._size[0] or y0 + new[1] > self._size[1]:
                raise ValueError(f"crop {offset} + {new} lies outside the image {self._size}")
        return self._like(imageplane.cropped_params(self._params, x0, y0), new)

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
        odd = [self.param_names.index(n) for n in self.odd_under_flip.get(axis, ())]
        extent = width if axis == "x" else height
        return self._like(imageplane.flipped_params(self._params, extent, axis, odd))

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
        size = self._image_size(size, "fov")
        return imageplane.field_of_view(self, size, samples).to(self.dtype)


def _saturated(values: Tensor, dtype: torch.dtype) -> Tensor:
    """``values.to(dtype)``, saturated at a half dtype's largest finite value (as
    ``fastpath.pixels_from``): a pixel far off the image is still a finite number."""
    if dtype in HALF_DTYPES:
        big = torch.finfo(dtype).max
        values = values.clamp(-big, big)
    return values.to(dtype)


def _check_kind(kind: str) -> str:
    if kind not in ("z", "range"):
        raise ValueError(f"kind must be 'z' or 'range', got {kind!r}")
    return kind
