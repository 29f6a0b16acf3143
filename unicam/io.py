"""Calibration files: Basalt JSON, Kalibr camchain YAML, EuRoC sensor.yaml and unicam's own JSON.

``load(path)`` reads any of the four, telling them apart by their content (never by the file's
extension), and returns one camera for a single-camera file or a list of cameras for a
multi-camera file. Every camera carries its image size and holds float64 parameters on the CPU.
``save(path, cameras, format=...)`` writes unicam, Basalt or Kalibr files (a EuRoC sensor.yaml
is read only).

- ``"unicam"``: unicam's own JSON, ``{"format": "unicam", "version": 1, "cameras": [...]}``;
  every registered model.
- ``"basalt"``: Basalt's calibration JSON (``value0``); camera_type pinhole, ucm, eucm, ds, kb4.
- ``"kalibr"``: a Kalibr camchain YAML (``cam0``, ``cam1``, ...); pinhole + none / radtan /
  equidistant (Pinhole, RadTan, KB4), omni + none (UCM), ds + none (DS), eucm + none (EUCM).
- ``"euroc"``: a EuRoC ``sensor.yaml`` (read only); pinhole + radial-tangential (RadTan) or
  equidistant (KB4).

Everything in a file that is not the cameras' intrinsics and image size (extrinsics, IMU
noise, vignetting, topics, time offsets, ...) is kept: ``load(path, with_metadata=True)``
returns it as a ``Metadata`` next to the cameras, and ``save(..., metadata=metadata)`` writes it
back unchanged, so a file loaded and saved again holds the same content.

A file that cannot be used raises ``CalibrationError`` (a ``ValueError``) naming the file, the
field and what was expected. The whole file is checked, parameter bounds included, before
``load`` returns anything, so a bad file never loads partly.

Reading or writing YAML (Kalibr, EuRoC) needs PyYAML (``pip install "unicam[yaml]"``); JSON
needs nothing beyond the standard library.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

from . import models as _models
from .base import CameraModel, FileForm

__all__ = ["FORMATS", "CalibrationError", "Metadata", "load", "save"]

#: The formats ``save`` writes. ``load`` reads these and EuRoC's ``sensor.yaml`` too.
FORMATS = ("unicam", "basalt", "kalibr")
"""The formats ``save`` writes: ``("unicam", "basalt", "kalibr")``; ``load`` reads these and
EuRoC's ``sensor.yaml`` too."""

_READ_ONLY = ("euroc",)
_UNICAM_VERSION = 1


class CalibrationError(ValueError):
    """A calibration file that cannot be used: it names the file, the field and the problem.

    Attributes:
        path: the file, as it was given to ``load``.
        field: where in the file, for example ``"value0.intrinsics[0].intrinsics"`` or
            ``"cam1.distortion_coeffs"`` (empty for a problem with the whole file).
        message: what is wrong and what was expected.

    Example:
        >>> import os, tempfile
        >>> from unicam import io
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = os.path.join(folder, "calib.json")
        ...     with open(path, "w") as file:
        ...         _ = file.write('{"value0": {"intrinsics": [], "resolution": []}}')
        ...     try:
        ...         io.load(path)
        ...     except io.CalibrationError as error:
        ...         print(error.field, "|", error.message)
        value0.intrinsics | expected at least one camera, got an empty list
    """

    def __init__(self, path: str, field: str, message: str) -> None:
        self.path = path
        self.field = field
        self.message = message
        super().__init__(f"{path}: {field}: {message}" if field else f"{path}: {message}")

    def __reduce__(self):  # keep pickling (multiprocessing) working with three arguments
        return type(self), (self.path, self.field, self.message)


@dataclass
class Metadata:
    """What a calibration file holds besides the cameras' intrinsics and image sizes.

    ``load(path, with_metadata=True)`` returns it; ``save(path, cameras, metadata=...)``
    writes it back. The values are the file's own (dicts, lists, numbers, strings), in the
    file's order, untouched, for example ``T_imu_cam`` and the IMU noise of a Basalt file or
    ``T_cam_imu`` and ``rostopic`` of a Kalibr camera.

    Attributes:
        format: the format it was read from (``"basalt"``, ``"kalibr"``, ``"euroc"`` or
            ``"unicam"``); its fields only mean something in that format, so ``save`` writes
            it only to that format.
        file: the file-level fields. Basalt: every field of ``value0`` except ``intrinsics``
            and ``resolution`` (so the per-camera lists ``T_imu_cam`` and ``vignette`` are
            here, as Basalt stores them). Kalibr: top-level keys other than ``camN``. EuRoC:
            every key except the camera's (``sensor_type``, ``comment``, ``T_BS``,
            ``rate_hz``, ...). unicam: the file's ``"metadata"`` object.
        cameras: one dict per camera, in order: the per-camera fields. Kalibr: every key of
            ``camN`` except the intrinsics, distortion and resolution (``T_cam_imu``,
            ``T_cn_cnm1``, ``cam_overlaps``, ``rostopic``, ``timeshift_cam_imu``, ...).
            Basalt: unknown keys of an ``intrinsics`` entry (normally none). unicam: each
            camera's ``"metadata"`` object. An empty list means none for every camera.

    Example:
        >>> import os, tempfile
        >>> from unicam import Pinhole, io
        >>> cam = Pinhole(458.654, 457.296, 367.215, 248.375, size=(752, 480))
        >>> meta = io.Metadata("kalibr", cameras=[{"rostopic": "/cam0/image_raw"}])
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = os.path.join(folder, "camchain.yaml")
        ...     io.save(path, cam, metadata=meta)  # format: the metadata's, here "kalibr"
        ...     loaded, again = io.load(path, with_metadata=True)
        >>> again
        Metadata(format='kalibr', file={}, cameras=[{'rostopic': '/cam0/image_raw'}])
    """

    format: str
    file: dict[str, Any] = field(default_factory=dict)
    cameras: list[dict[str, Any]] = field(default_factory=list)


# ------------------------------------------------------------------------------------------------
# the format tables: which file names mean which unicam model, in which order


# The tables are built from the models' own declarations (``CameraModel.files``, a
# ``FileForm`` per format the model has a name in), each time a file is read or written, so
# that they follow the registry (``unicam.models.MODELS``); nothing here names a model. What is
# here is each format's own vocabulary: how it spells unicam's parameter names, which names it
# knows (for messages that tell a format's camera unicam lacks from a typo).

# Basalt's camera types that have no unicam model.
_BASALT_UNMODELLED = ("fov", "bal", "pinhole-radtan8")

# Each format's spelling of unicam's parameter names (names not listed are spelt alike).
# Kalibr calls the tangential coefficients p1, p2 r1, r2.
_SPELLING = {
    "kalibr": {"fx": "fu", "fy": "fv", "cx": "pu", "cy": "pv", "p1": "r1", "p2": "r2"},
    "euroc": {"fx": "fu", "fy": "fv", "cx": "cu", "cy": "cv"},
}


@dataclass(frozen=True)
class _Form:
    """One camera layout of a format: the unicam model and the file's own parameter names.

    ``intrinsics`` and ``distortion`` are the file's names in the file's order; ``to_unicam``
    and ``from_unicam`` map a dict of the file's names to unicam's names and back.
    """

    model: type[CameraModel]
    intrinsics: tuple[str, ...]
    distortion: tuple[str, ...]
    to_unicam: Callable[[dict[str, float]], dict[str, float]]
    from_unicam: Callable[[dict[str, float]], dict[str, float]]


def _identity(values: dict[str, float]) -> dict[str, float]:
    return values


def _form(model: type[CameraModel], declared: FileForm) -> _Form:
    spelling = _SPELLING.get(declared.format, {})
    own = declared.intrinsics + declared.distortion  # unicam's names of the file's values
    if not own:  # a format of named values (Basalt): the model's own names
        own = model.param_names
    file_names = tuple(spelling.get(name, name) for name in own)
    renamed = dict(zip(file_names, own, strict=True))
    back = dict(zip(own, file_names, strict=True))
    inward = declared.to_unicam or _identity
    outward = declared.from_unicam or _identity
    count = len(declared.intrinsics) or len(own)
    return _Form(
        model,
        file_names[:count],
        file_names[count:],
        lambda values: inward({renamed[k]: v for k, v in values.items()}),
        lambda values: {back[k]: v for k, v in outward(values).items()},
    )


def _table(format: str) -> dict[tuple[str, ...], _Form]:
    """Every registered model's forms in ``format``, by the format's key; in the order of the
    format's vocabulary where it has one (Kalibr's), else of the registry."""
    table: dict[tuple[str, ...], _Form] = {}
    for model in _models.MODELS.values():
        for declared in model.files:
            if declared.format == format and declared.key not in table:
                table[declared.key] = _form(model, declared)
    if format == "kalibr":

        def order(key: tuple[str, ...]) -> tuple[int, int]:
            camera, distortion = key
            known = _KALIBR_CAMERA_MODELS, _KALIBR_DISTORTIONS
            return tuple(v.index(k) if k in v else len(v) for v, k in zip(known, key, strict=True))

        table = {key: table[key] for key in sorted(table, key=order)}
    return table


def _writer_forms(format: str) -> dict[str, tuple[tuple[str, ...], _Form]]:
    """Model name -> the key and form ``save`` writes it with: the model's first in ``format``."""
    forms: dict[str, tuple[tuple[str, ...], _Form]] = {}
    for model in _models.MODELS.values():
        for declared in model.files:
            if declared.format == format and model.name not in forms:
                forms[model.name] = (declared.key, _form(model, declared))
    return forms


_KALIBR_CAMERA_MODELS = ("pinhole", "omni", "ds", "eucm")
_KALIBR_DISTORTIONS = ("none", "radtan", "equidistant", "fov")
_KALIBR_CAMERA_KEYS = ("camera_model", "intrinsics", "distortion_model", "distortion_coeffs")
_KALIBR_CAMERA_KEYS += ("resolution",)

_EUROC_CAMERA_KEYS = (
    "camera_model",
    "intrinsics",
    "distortion_model",
    "distortion_coefficients",
    "resolution",
)

_CAM_KEY = re.compile(r"cam(0|[1-9][0-9]*)")


def _combinations(table: dict[tuple[str, ...], _Form]) -> str:
    return ", ".join(f"{c}+{d}" for c, d in table)


# ------------------------------------------------------------------------------------------------
# reading: checked access to the parsed document


class _Reader:
    """Checked access to a parsed document; every failure is a CalibrationError for one field."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, where: str, message: str) -> CalibrationError:
        return CalibrationError(self.path, where, message)

    def mapping(self, value: Any, where: str) -> dict:
        if not isinstance(value, dict):
            raise self.error(
                where, f"expected a mapping (an object of named fields), got {_kind(value)}"
            )
        return value

    def require(self, mapping: dict, key: str, where: str, context: str = "") -> Any:
        if key not in mapping:
            raise self.error(where, f"missing {key!r}{context}")
        return mapping[key]

    def sequence(self, value: Any, where: str) -> list:
        if not isinstance(value, list):
            raise self.error(where, f"expected a list, got {_kind(value)}")
        return value

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise self.error(where, f"expected a string, got {_kind(value)}")
        return value

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(where, f"expected a number, got {_kind(value)}")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise self.error(where, f"expected a finite number, got {number}")
        return number

    def numbers(self, value: Any, where: str, names: Sequence[str], context: str) -> dict:
        """A list of ``len(names)`` numbers, returned as {name: value}."""
        values = self.sequence(value, where)
        if len(values) != len(names):
            raise self.error(
                where,
                f"expected {len(names)} numbers [{', '.join(names)}] for {context}, "
                f"got {len(values)}",
            )
        return {
            name: self.number(item, f"{where}[{index}]")
            for index, (name, item) in enumerate(zip(names, values, strict=True))
        }

    def named(self, value: Any, where: str, names: Sequence[str], context: str) -> dict:
        """A mapping with exactly the keys ``names``, each a number."""
        values = self.mapping(value, where)
        for name in names:
            if name not in values:
                raise self.error(where, f"missing {name!r} for {context}")
        for name in values:
            if name not in names:
                raise self.error(
                    where,
                    f"unexpected {name!r} for {context}; expected exactly {', '.join(names)}",
                )
        return {name: self.number(values[name], f"{where}.{name}") for name in names}

    def size(self, value: Any, where: str) -> tuple[int, int]:
        values = self.sequence(value, where)
        if len(values) != 2:
            raise self.error(where, f"expected [width, height], got {len(values)} values")
        for item in values:
            if isinstance(item, bool) or not isinstance(item, int) or item <= 0:
                raise self.error(
                    where, f"expected [width, height] as two positive integers, got {values!r}"
                )
        return values[0], values[1]


@dataclass
class _Parsed:
    """One camera as read from a file, before it is built."""

    model: type[CameraModel]
    values: dict[str, float]
    size: tuple[int, int] | None
    where: str


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{type(value).__name__} {text}"


def _build(reader: _Reader, parsed: list[_Parsed]) -> list[CameraModel]:
    cameras = []
    for camera in parsed:
        if set(camera.values) != set(camera.model.param_names):  # a table out of step
            raise RuntimeError(
                f"unicam.io gives {camera.model.name!r} the parameters {sorted(camera.values)}, "
                f"but the model takes {list(camera.model.param_names)}: check the model's FileForm declarations (CameraModel.files)"
            )
        params = torch.tensor(
            [camera.values[name] for name in camera.model.param_names], dtype=torch.float64
        )
        try:
            cameras.append(camera.model.from_params(params, camera.size))
        except ValueError as error:
            raise reader.error(camera.where, str(error)) from None
    return cameras


def _read_basalt(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    others = [key for key in document if key != "value0"]
    if others:
        raise reader.error(
            "", f"unexpected top-level {others[0]!r}; a Basalt calibration holds only 'value0'"
        )
    value0 = reader.mapping(document["value0"], "value0")
    intrinsics = reader.sequence(
        reader.require(value0, "intrinsics", "value0"), "value0.intrinsics"
    )
    resolution = reader.sequence(
        reader.require(value0, "resolution", "value0"), "value0.resolution"
    )
    if not intrinsics:
        raise reader.error("value0.intrinsics", "expected at least one camera, got an empty list")
    if len(resolution) != len(intrinsics):
        raise reader.error(
            "value0.resolution",
            f"expected one [width, height] per camera ({len(intrinsics)} in value0.intrinsics), "
            f"got {len(resolution)}",
        )
    basalt = _table("basalt")
    parsed, extras = [], []
    for index, entry in enumerate(intrinsics):
        where = f"value0.intrinsics[{index}]"
        entry = reader.mapping(entry, where)
        camera_type = reader.string(
            reader.require(entry, "camera_type", where), f"{where}.camera_type"
        )
        form = basalt.get((camera_type,))
        if form is None:
            known = (
                "Basalt's, but not modelled by unicam"
                if camera_type in _BASALT_UNMODELLED
                else "unknown"
            )
            names = ", ".join(key[0] for key in basalt)
            raise reader.error(
                f"{where}.camera_type",
                f"camera_type {camera_type!r} is {known}; unicam reads {names}",
            )
        context = f"camera_type {camera_type!r}"
        model = form.model
        values = reader.named(
            reader.require(entry, "intrinsics", where),
            f"{where}.intrinsics",
            model.param_names,
            context,
        )
        size = reader.size(resolution[index], f"value0.resolution[{index}]")
        parsed.append(_Parsed(model, values, size, f"{where}.intrinsics"))
        extras.append({k: v for k, v in entry.items() if k not in ("camera_type", "intrinsics")})
    file = {k: v for k, v in value0.items() if k not in ("intrinsics", "resolution")}
    return parsed, Metadata("basalt", file, extras)


def _read_form(
    reader: _Reader,
    entry: dict,
    prefix: str,
    table: dict[tuple[str, ...], _Form],
    known: str,  # introduces the list of known names in messages
    coefficients_key: str,
    camera_models: Sequence[str],
    distortions: Sequence[str],
) -> _Parsed:
    """One camera of a Kalibr camchain or a EuRoC sensor.yaml."""
    at = (lambda key: f"{prefix}.{key}") if prefix else (lambda key: key)
    where = prefix or ""
    camera_model = reader.string(reader.require(entry, "camera_model", where), at("camera_model"))
    distortion = reader.string(
        reader.require(entry, "distortion_model", where), at("distortion_model")
    )
    if camera_model not in camera_models:
        raise reader.error(
            at("camera_model"),
            f"unknown camera_model {camera_model!r}; {known} {', '.join(camera_models)}",
        )
    if distortion not in distortions:
        raise reader.error(
            at("distortion_model"),
            f"unknown distortion_model {distortion!r}; {known} {', '.join(distortions)}",
        )
    form = table.get((camera_model, distortion))
    if form is None:
        raise reader.error(
            at("distortion_model"),
            f"camera_model {camera_model!r} with distortion_model {distortion!r} is not a camera "
            f"unicam models; it reads {_combinations(table)}",
        )
    context = f"camera_model {camera_model!r}"
    values = reader.numbers(
        reader.require(entry, "intrinsics", where), at("intrinsics"), form.intrinsics, context
    )
    if form.distortion or coefficients_key in entry:
        coefficients = reader.require(entry, coefficients_key, where)
        if not form.distortion and coefficients is None:
            coefficients = []
        values.update(
            reader.numbers(
                coefficients,
                at(coefficients_key),
                form.distortion,
                f"distortion_model {distortion!r}",
            )
        )
    size = reader.size(reader.require(entry, "resolution", where), at("resolution"))
    try:
        values = form.to_unicam(values)
    except ValueError as error:
        raise reader.error(at("intrinsics"), str(error)) from None
    return _Parsed(form.model, values, size, at("intrinsics"))


def _read_kalibr(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    indices = sorted(int(_CAM_KEY.fullmatch(key)[1]) for key in document if _is_cam_key(key))
    for expected, index in enumerate(indices):
        if index != expected:
            raise reader.error(
                f"cam{index}",
                f"cameras must be numbered cam0, cam1, ... without gaps: cam{expected} is missing",
            )
    parsed, extras = [], []
    for index in indices:
        prefix = f"cam{index}"
        entry = reader.mapping(document[prefix], prefix)
        parsed.append(
            _read_form(
                reader,
                entry,
                prefix,
                _table("kalibr"),
                "Kalibr's are",
                "distortion_coeffs",
                _KALIBR_CAMERA_MODELS,
                _KALIBR_DISTORTIONS,
            )
        )
        extras.append({k: v for k, v in entry.items() if k not in _KALIBR_CAMERA_KEYS})
    file = {k: v for k, v in document.items() if not _is_cam_key(k)}
    return parsed, Metadata("kalibr", file, extras)


def _read_euroc(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    table = _table("euroc")
    camera_models = sorted({c for c, _ in table})
    distortions = sorted({d for _, d in table})
    camera = _read_form(
        reader,
        document,
        "",
        table,
        "unicam reads EuRoC's",
        "distortion_coefficients",
        camera_models,
        distortions,
    )
    file = {k: v for k, v in document.items() if k not in _EUROC_CAMERA_KEYS}
    return [camera], Metadata("euroc", file, [])


def _read_unicam(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    for key in document:
        if key not in ("format", "version", "cameras", "metadata"):
            raise reader.error(
                "", f"unexpected top-level {key!r}; expected format, version, cameras, metadata"
            )
    version = reader.require(document, "version", "")
    if isinstance(version, bool) or not isinstance(version, int):
        raise reader.error("version", f"expected an integer, got {_kind(version)}")
    if version != _UNICAM_VERSION:
        raise reader.error(
            "version", f"this unicam reads version {_UNICAM_VERSION} files, got version {version}"
        )
    cameras = reader.sequence(reader.require(document, "cameras", ""), "cameras")
    if not cameras:
        raise reader.error("cameras", "expected at least one camera, got an empty list")
    parsed, extras = [], []
    for index, entry in enumerate(cameras):
        where = f"cameras[{index}]"
        entry = reader.mapping(entry, where)
        for key in entry:
            if key not in ("model", "params", "size", "metadata"):
                raise reader.error(
                    where, f"unexpected {key!r}; expected model, params, size, metadata"
                )
        name = reader.string(reader.require(entry, "model", where), f"{where}.model")
        try:
            model = _models.get_model(name)
        except ValueError:
            known = ", ".join(sorted(_models.MODELS))
            raise reader.error(
                f"{where}.model", f"unknown model {name!r}; expected one of {known}"
            ) from None
        values = reader.named(
            reader.require(entry, "params", where),
            f"{where}.params",
            model.param_names,
            f"model {name!r}",
        )
        size = entry.get("size")
        size = None if size is None else reader.size(size, f"{where}.size")
        parsed.append(_Parsed(model, values, size, f"{where}.params"))
        extras.append(reader.mapping(entry.get("metadata", {}), f"{where}.metadata"))
    file = reader.mapping(document.get("metadata", {}), "metadata")
    return parsed, Metadata("unicam", file, extras)


def _is_cam_key(key: Any) -> bool:
    return isinstance(key, str) and _CAM_KEY.fullmatch(key) is not None


_READERS = {
    "unicam": _read_unicam,
    "basalt": _read_basalt,
    "kalibr": _read_kalibr,
    "euroc": _read_euroc,
}


def _detect(reader: _Reader, document: Any) -> str:
    if document is None:
        raise reader.error("", "the file holds no data; expected a calibration")
    if not isinstance(document, dict):
        raise reader.error(
            "", f"expected a calibration (a mapping of named fields), got {_kind(document)}"
        )
    if document.get("format") == "unicam":
        return "unicam"
    if "value0" in document:
        return "basalt"
    if any(_is_cam_key(key) for key in document):
        return "kalibr"
    sensor = document.get("sensor_type")
    if sensor is not None and sensor != "camera":
        raise reader.error("sensor_type", f"a EuRoC sensor.yaml of a {sensor!r}, not of a 'camera'")
    if "camera_model" in document:
        return "euroc"
    keys = ", ".join(repr(key) for key in list(document)[:6])
    raise reader.error(
        "",
        'not a calibration format unicam reads: expected unicam JSON ("format": "unicam"), '
        "Basalt JSON (value0), a Kalibr camchain (cam0, cam1, ...) or a EuRoC sensor.yaml "
        f"(camera_model, intrinsics, ...); found keys {keys}",
    )


# ------------------------------------------------------------------------------------------------
# parsing text


class _DuplicateKey(Exception):
    pass


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict:
    result = {}
    for key, value in pairs:
        if key in result:
            raise _DuplicateKey(key)
        result[key] = value
    return result


def _parse_json(reader: _Reader, text: str) -> Any:
    try:
        return json.loads(text, object_pairs_hook=_no_duplicates)
    except _DuplicateKey as error:
        raise reader.error(
            "", f"not valid JSON for a calibration: duplicate key {error.args[0]!r}"
        ) from None
    except json.JSONDecodeError as error:
        raise reader.error(
            "", f"not valid JSON: {error.msg} (line {error.lineno}, column {error.colno})"
        ) from None


def _yaml() -> Any:
    try:
        import yaml
    except ImportError as error:
        raise ImportError(
            "reading or writing YAML calibration files (Kalibr camchain, EuRoC sensor.yaml) "
            'needs PyYAML: pip install pyyaml (or pip install "unicam[yaml]")'
        ) from error
    return yaml


_YAML_LOADER = None

# YAML 1.2 floats. PyYAML follows YAML 1.1, where a float needs a dot, so "1e-05" (as numpy and
# C++ tools write it) would load as the string '1e-05'.
_YAML_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


def _yaml_loader() -> Any:
    """A SafeLoader for calibration files: YAML 1.2 floats, OpenCV matrices, no duplicate keys."""
    global _YAML_LOADER
    if _YAML_LOADER is not None:
        return _YAML_LOADER
    yaml = _yaml()

    class Loader(yaml.SafeLoader):
        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                if (
                    isinstance(key_node, yaml.ScalarNode)
                    and key_node.tag != "tag:yaml.org,2002:merge"
                ):
                    if key_node.value in seen:
                        raise yaml.constructor.ConstructorError(
                            "while constructing a mapping",
                            node.start_mark,
                            f"found duplicate key {key_node.value!r}",
                            key_node.start_mark,
                        )
                    seen.add(key_node.value)
            return super().construct_mapping(node, deep)

    # A private copy of the resolver table, so that PyYAML's own SafeLoader is left as it is.
    Loader.yaml_implicit_resolvers = {
        first: list(resolvers)
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML_FLOAT, list("-+0123456789."))
    # OpenCV's FileStorage writes matrices as "!!opencv-matrix {rows, cols, dt, data}".
    Loader.add_constructor(
        "tag:yaml.org,2002:opencv-matrix",
        lambda loader, node: loader.construct_mapping(node, deep=True),
    )
    _YAML_LOADER = Loader
    return Loader


# OpenCV's FileStorage starts YAML files with "%YAML:1.0", which is not a valid YAML directive.
_OPENCV_DIRECTIVE = re.compile(r"\A%YAML:")


def _parse_yaml(reader: _Reader, text: str) -> Any:
    yaml = _yaml()
    # Turn the OpenCV directive into a comment: the line numbers in error messages stay right.
    text = _OPENCV_DIRECTIVE.sub("#YAML:", text, count=1)
    try:
        return yaml.load(text, Loader=_yaml_loader())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        problem = getattr(error, "problem", None) or str(error)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise reader.error("", f"not valid YAML: {problem}{where}") from None


def _read(path: str | os.PathLike) -> tuple[list[CameraModel], Metadata]:
    reader = _Reader(os.fsdecode(path))
    with open(path, "rb") as file:
        raw = file.read()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise reader.error(
            "", f"not a text file (not UTF-8 at byte {error.start}); expected JSON or YAML"
        ) from None
    stripped = text.lstrip()
    if not stripped:
        raise reader.error("", "the file is empty; expected a JSON or YAML calibration")
    # JSON is (nearly) YAML, but a broken JSON file reads best with JSON's own error message.
    document = _parse_json(reader, text) if stripped[0] in "{[" else _parse_yaml(reader, text)
    format = _detect(reader, document)
    parsed, metadata = _READERS[format](reader, document)
    return _build(reader, parsed), metadata


def load(
    path: str | os.PathLike, *, with_metadata: bool = False
) -> CameraModel | list[CameraModel] | tuple[CameraModel | list[CameraModel], Metadata]:
    """Read a calibration file: Basalt JSON, Kalibr camchain, EuRoC sensor.yaml or unicam JSON.

    The format is detected from the content, not the extension. Parameters are float64 on the
    CPU; each camera carries its image size (``camera.size``). The whole file is checked,
    parameter bounds included, before any camera is built: a file with a problem anywhere
    raises and returns nothing.

    Args:
        path: the file.
        with_metadata: also return what the file holds besides the cameras (see ``Metadata``).

    Returns:
        One camera for a single-camera file, a list of cameras for a multi-camera file; with
        ``with_metadata=True`` the pair ``(cameras, metadata)``.

    Raises:
        CalibrationError: (a ``ValueError``) the file cannot be used; the message names the
            file, the field and what was expected.
        OSError: the file cannot be opened.
        ImportError: a YAML file and no PyYAML (``pip install "unicam[yaml]"``).

    Example:
        >>> import os, tempfile
        >>> from unicam import io
        >>> text = '''{"value0": {"intrinsics": [{"camera_type": "ds", "intrinsics":
        ...     {"fx": 349.7560023050409, "fy": 348.72454229977035, "cx": 365.89440762590147,
        ...      "cy": 249.32995565708703, "xi": -0.2409573942178872, "alpha": 0.566996899163044}}],
        ...     "resolution": [[752, 480]]}}'''
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = os.path.join(folder, "euroc_ds_calib.json")
        ...     with open(path, "w") as file:
        ...         _ = file.write(text)
        ...     cam = io.load(path)
        >>> cam
        DS(fx=349.756, fy=348.725, cx=365.894, cy=249.33, xi=-0.240957, alpha=0.566997, size=(752, 480), dtype=torch.float64)
        >>> cam.alpha.item()
        0.566996899163044
    """
    cameras, metadata = _read(path)
    result = cameras[0] if len(cameras) == 1 else cameras
    return (result, metadata) if with_metadata else result


# ------------------------------------------------------------------------------------------------
# writing


def _values(camera: CameraModel) -> dict[str, float]:
    params = camera.params.detach().to(device="cpu", dtype=torch.float64).tolist()
    return dict(zip(camera.param_names, params, strict=True))


def _size(camera: CameraModel, index: int, what: str) -> list[int]:
    if camera.size is None:
        raise ValueError(
            f"camera {index} has no image size, which {what} needs: build it with "
            "size=(width, height)"
        )
    return list(camera.size)


def _no_clash(fields: dict, reserved: Callable[[Any], bool], owner: str, where: str) -> None:
    """Refuse metadata that would overwrite what the cameras themselves write."""
    for key in fields:
        if reserved(key):
            raise ValueError(
                f"metadata ({owner}) sets {key!r}, which the cameras themselves write in {where}; "
                "remove it from the metadata"
            )


def _write_unicam(cameras: list[CameraModel], metadata: Metadata) -> str:
    entries = []
    for index, camera in enumerate(cameras):
        entry: dict[str, Any] = {
            "model": camera.name,
            "params": _values(camera),
            "size": None if camera.size is None else list(camera.size),
        }
        if metadata.cameras and metadata.cameras[index]:
            entry["metadata"] = metadata.cameras[index]
        entries.append(entry)
    document: dict[str, Any] = {"format": "unicam", "version": _UNICAM_VERSION, "cameras": entries}
    if metadata.file:
        document["metadata"] = metadata.file
    return _dump_json(document, indent=2)


def _write_basalt(cameras: list[CameraModel], metadata: Metadata) -> str:
    by_model = _writer_forms("basalt")
    intrinsics, resolution = [], []
    _no_clash(
        metadata.file, lambda key: key in ("intrinsics", "resolution"), "file", "a Basalt file"
    )
    for index, camera in enumerate(cameras):
        if camera.name not in by_model:
            raise ValueError(
                f"camera {index} is {type(camera).__name__} ({camera.name!r}), which Basalt has "
                f"no camera_type for; Basalt files hold {', '.join(by_model)}"
            )
        (camera_type,), form = by_model[camera.name]
        entry = {"camera_type": camera_type, "intrinsics": form.from_unicam(_values(camera))}
        if metadata.cameras:
            _no_clash(
                metadata.cameras[index],
                lambda key: key in ("camera_type", "intrinsics"),
                f"camera {index}",
                "a Basalt file",
            )
            entry.update(metadata.cameras[index])
        intrinsics.append(entry)
        resolution.append(_size(camera, index, "a Basalt file"))
    for key in ("T_imu_cam", "vignette"):  # Basalt's per-camera lists
        value = metadata.file.get(key)
        if isinstance(value, list) and len(value) != len(cameras):
            raise ValueError(
                f"metadata {key!r} holds {len(value)} entries (one per camera); saving {len(cameras)}"
            )
    # Basalt's own order: T_imu_cam, intrinsics, resolution, then the rest.
    value0: dict[str, Any] = {}
    if "T_imu_cam" in metadata.file:
        value0["T_imu_cam"] = metadata.file["T_imu_cam"]
    value0["intrinsics"] = intrinsics
    value0["resolution"] = resolution
    value0.update((k, v) for k, v in metadata.file.items() if k != "T_imu_cam")
    return _dump_json({"value0": value0}, indent=4)


def _write_kalibr(cameras: list[CameraModel], metadata: Metadata) -> str:
    by_model = _writer_forms("kalibr")
    _no_clash(metadata.file, _is_cam_key, "file", "a Kalibr camchain")
    document: dict[str, Any] = {}
    for index, camera in enumerate(cameras):
        if camera.name not in by_model:
            raise ValueError(
                f"camera {index} is {type(camera).__name__} ({camera.name!r}), which a Kalibr "
                "camchain cannot hold; Kalibr holds "
                + ", ".join(form.model.name for form in _table("kalibr").values())
            )
        key, form = by_model[camera.name]
        try:
            values = form.from_unicam(_values(camera))
        except ValueError as error:
            raise ValueError(f"camera {index}: {error}") from None
        entry = {
            "camera_model": key[0],
            "intrinsics": [values[name] for name in form.intrinsics],
            "distortion_model": key[1],
            "distortion_coeffs": [values[name] for name in form.distortion],
            "resolution": _size(camera, index, "a Kalibr camchain"),
        }
        if metadata.cameras:
            _no_clash(
                metadata.cameras[index],
                lambda key: key in _KALIBR_CAMERA_KEYS,
                f"camera {index}",
                "a Kalibr camchain",
            )
            entry.update(metadata.cameras[index])
        # Kalibr writes its camchain with PyYAML's sorted keys; keep that layout.
        document[f"cam{index}"] = {k: entry[k] for k in sorted(entry, key=str)}
    document.update(metadata.file)
    return _dump_yaml(document)


def _dump_json(document: Any, indent: int) -> str:
    try:
        # json writes floats with repr(): the shortest text that reads back bit for bit.
        return json.dumps(document, indent=indent, allow_nan=False) + "\n"
    except (TypeError, ValueError) as error:
        raise ValueError(f"metadata cannot be written as JSON: {error}") from None


def _dump_yaml(document: Any) -> str:
    yaml = _yaml()

    class Dumper(yaml.SafeDumper):
        # A shared list (the same matrix row twice) is written out each time, never as an
        # anchor and alias (&id001 / *id001), which readers of Kalibr files do not expect.
        def ignore_aliases(self, data):
            return True

    try:
        # PyYAML writes floats with repr() too. default_flow_style=None writes lists of numbers
        # inline and 4 x 4 matrices as lists of rows, as Kalibr does.
        return yaml.dump(document, Dumper=Dumper, default_flow_style=None, sort_keys=False)
    except yaml.YAMLError as error:
        raise ValueError(f"metadata cannot be written as YAML: {error}") from None


_WRITERS = {"unicam": _write_unicam, "basalt": _write_basalt, "kalibr": _write_kalibr}


def save(
    path: str | os.PathLike,
    cameras: CameraModel | Sequence[CameraModel],
    format: str | None = None,
    *,
    metadata: Metadata | None = None,
) -> None:
    """Write cameras to a calibration file: unicam JSON, Basalt JSON or a Kalibr camchain.

    Floats are written with full precision, so ``load`` gives back the same float64 values
    (Kalibr's omni form of a UCM camera is converted, which costs a few units in the last
    place). Everything is checked before the file is opened: a refused save leaves an existing
    file as it was.

    Args:
        path: the file to write (replaced if it exists).
        cameras: one camera or a sequence of cameras; each must be single
            (``batch_shape == ()``). Basalt and Kalibr need each camera's image size.
        format: ``"unicam"``, ``"basalt"`` or ``"kalibr"``. By default the metadata's format
            when metadata is given, else ``"unicam"``.
        metadata: extra fields to write back, as ``load(..., with_metadata=True)`` returned
            them; it must come from the same format and hold one entry per camera (or none).

    Raises:
        ValueError: a batched camera, a camera without a size where one is needed, a model the
            format cannot hold (RadTan in Basalt, for example), an unknown format, or metadata
            that does not fit.
        TypeError: something that is not a camera.
        ImportError: ``format="kalibr"`` and no PyYAML.

    Example:
        >>> import os, tempfile
        >>> from unicam import EUCM, io
        >>> cam = EUCM(460.76484651566466, 459.4051018049483, 365.8937161309615,
        ...            249.33499869752444, alpha=0.5903365915227143, beta=1.127468196965374,
        ...            size=(752, 480), dtype=torch.float64)
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     for format in ("unicam", "basalt", "kalibr"):
        ...         path = os.path.join(folder, "calib." + format)
        ...         io.save(path, [cam, cam.flip()], format=format)
        ...         cams = io.load(path)
        ...         print(format, len(cams), torch.equal(cams[0].params, cam.params), cams[1].size)
        unicam 2 True (752, 480)
        basalt 2 True (752, 480)
        kalibr 2 True (752, 480)
    """
    if isinstance(cameras, CameraModel):
        cameras = [cameras]
    elif not isinstance(cameras, Sequence) or isinstance(cameras, str | bytes):
        raise TypeError(
            f"cameras must be a camera or a sequence of cameras, got {type(cameras).__name__}"
        )
    cameras = list(cameras)
    if not cameras:
        raise ValueError("cameras is empty; expected at least one camera to save")
    for index, camera in enumerate(cameras):
        if not isinstance(camera, CameraModel):
            raise TypeError(f"camera {index} is a {type(camera).__name__}, not a unicam camera")
        if camera.batch_shape != ():
            raise ValueError(
                f"camera {index} is a batch of shape {tuple(camera.batch_shape)}; only single "
                "cameras (batch_shape ()) can be saved: save its cameras one by one, "
                "for example [cams[i] for i in range(len(cams))]"
            )
    if metadata is not None and not isinstance(metadata, Metadata):
        raise TypeError(f"metadata must be a unicam.io.Metadata, got {type(metadata).__name__}")
    if format is None:
        format = metadata.format if metadata is not None else "unicam"
    if format in _READ_ONLY:
        raise ValueError(f"format {format!r} is read only; save writes {', '.join(FORMATS)}")
    if format not in _WRITERS:
        raise ValueError(f"unknown format {format!r}; expected one of {', '.join(FORMATS)}")
    if metadata is None:
        metadata = Metadata(format)
    if metadata.format != format:
        raise ValueError(
            f"metadata was read from a {metadata.format!r} file; its fields mean nothing in a "
            f"{format!r} file: save with format={metadata.format!r} or without metadata"
        )
    if not isinstance(metadata.file, dict) or not isinstance(metadata.cameras, list):
        raise TypeError("metadata.file must be a dict and metadata.cameras a list of dicts")
    if metadata.cameras and len(metadata.cameras) != len(cameras):
        raise ValueError(
            f"metadata holds per-camera fields for {len(metadata.cameras)} cameras; "
            f"saving {len(cameras)}"
        )
    if not all(isinstance(entry, dict) for entry in metadata.cameras):
        raise TypeError("metadata.cameras must be a list of dicts, one per camera")
    text = _WRITERS[format](cameras, metadata)
    with open(path, "w", encoding="utf-8", newline="\n") as file:
        file.write(text)
