"""What every format of ``unicam.io`` shares: the error, the metadata, the tables built from the
models' ``FileForm`` declarations, checked access to a parsed document, text parsing and dumping.

A format is one module of this package with a ``FORMAT`` (a ``Format``); ``unicam.io`` lists
them in ``_FORMATS``. Nothing here names a model.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

from .. import models as _models
from ..base import CameraModel, FileForm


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
        directive: OpenCV's ``%YAML:1.0`` line when the file started with it (YAML formats),
            written back by ``save`` so that a file for OpenCV-based readers keeps it.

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
    directive: str | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Format:
    """One file format of ``unicam.io``: how to tell it, read it and (optionally) write it.

    Attributes:
        name: the format's name (``Metadata.format``, ``save``'s ``format``).
        title: what it is, for people (``"Basalt calibration JSON"``).
        hint: what tells it, for the message about a file of no known format.
        detect: a parsed JSON/YAML document -> a short text of what identified the format
            (``"'value0'"``), or a false value. None for a format that is not JSON or YAML.
        read: ``(reader, document) -> (parsed cameras, metadata)``; the document is the parsed
            JSON/YAML, or the file's text (``syntax "text"``) or bytes (``"bytes"``).
        write: ``(cameras, metadata) -> str or bytes``; None for a read-only format.
        syntax: ``"document"`` (JSON or YAML, parsed first), ``"text"`` or ``"bytes"``.
        sniff: for ``"text"`` and ``"bytes"``: the file's text (or bytes) -> what identified
            it, or a false value.
        explain: add what identified the format to every error message (for formats told by
            a single key, where a file of another kind may have that key too).
        refer: a document of this tool that holds no camera itself -> (field, message) saying
            where the cameras are (a VINS-Fusion configuration names its cameras' files).
    """

    name: str
    title: str
    hint: str
    read: Callable[..., tuple[list, Metadata]]
    detect: Callable[[dict], Any] | None = None
    write: Callable[[list, Metadata], str | bytes] | None = None
    syntax: str = "document"
    sniff: Callable[[Any], Any] | None = None
    explain: bool = False
    refer: Callable[[dict], tuple[str, str] | None] | None = None


# ------------------------------------------------------------------------------------------------
# the format tables: which file names mean which unicam model, in which order


# The tables are built from the models' own declarations (``CameraModel.files``, a
# ``FileForm`` per format the model has a name in), each time a file is read or written, so
# that they follow the registry (``unicam.models.MODELS``); nothing here names a model.

# Each format's spelling of unicam's parameter names (names not listed are spelt alike).
# Kalibr calls the tangential coefficients p1, p2 r1, r2.
_SPELLING = {
    "kalibr": {"fx": "fu", "fy": "fv", "cx": "pu", "cy": "pv", "p1": "r1", "p2": "r2"},
    "euroc": {"fx": "fu", "fy": "fv", "cx": "cu", "cy": "cv"},
    "nerfstudio": {"fx": "fl_x", "fy": "fl_y"},
}


@dataclass(frozen=True)
class _Form:
    """One camera layout of a format: the unicam model and the file's own parameter names.

    ``intrinsics`` and ``distortion`` are the file's names in the file's order; ``holds``
    tells whether a file's values fit this form's ``fixed`` values; ``to_unicam`` / ``from_unicam`` map a dict
    of the file's names to the model's parameters and back (``from_unicam`` raises
    ``ValueError`` saying why a camera does not fit).
    """

    model: type[CameraModel]
    name: str
    key: tuple[str, ...]
    intrinsics: tuple[str, ...]
    distortion: tuple[str, ...]
    holds: Callable[[dict[str, float]], bool]
    to_unicam: Callable[[dict[str, float]], dict[str, float]]
    from_unicam: Callable[[dict[str, float]], dict[str, float]]


def _identity(values: dict[str, float]) -> dict[str, float]:
    return values


def _form(model: type[CameraModel], name: str, declared: FileForm) -> _Form:
    spelling = _SPELLING.get(declared.format, {})
    own = declared.intrinsics + declared.distortion  # unicam's names of the file's values
    if not own:  # a format of named values (Basalt): the model's own names
        own = model.param_names
    file_names = tuple(spelling.get(item, item) for item in own)
    renamed = dict(zip(file_names, own, strict=True))
    back = dict(zip(own, file_names, strict=True))
    inward = declared.to_unicam or _identity
    outward = declared.from_unicam or _identity
    fixed = dict(declared.fixed)
    count = len(declared.intrinsics) or len(own)
    params = model.param_names
    label = "/".join(declared.key)

    def holds(values: dict[str, float]) -> bool:
        return all(values.get(back[k], v) == v for k, v in fixed.items() if k in back)

    def to_unicam(values: dict[str, float]) -> dict[str, float]:
        mine = {renamed[k]: v for k, v in values.items()}
        if "f" in mine:
            mine["fx"] = mine["fy"] = mine.pop("f")
        for item, value in fixed.items():
            mine.setdefault(item, value)
        mine = inward(mine)
        return {item: mine[item] for item in params}

    def from_unicam(values: dict[str, float]) -> dict[str, float]:
        mine = dict(outward(values))
        for item, value in fixed.items():
            if item in mine and mine[item] != value:
                raise ValueError(f"{label} needs {item} = {value:g}, the camera has {mine[item]!r}")
            mine.setdefault(item, value)
        if "f" in own:
            if mine["fx"] != mine["fy"]:
                raise ValueError(
                    f"{label} has one focal length, the camera has fx {mine['fx']!r} "
                    f"and fy {mine['fy']!r}"
                )
            mine["f"] = mine["fx"]
        return {back[item]: mine[item] for item in own}

    return _Form(
        model,
        name,
        tuple(declared.key),
        file_names[:count],
        file_names[count:],
        holds,
        to_unicam,
        from_unicam,
    )


def _declarations(format: str) -> list[tuple[type[CameraModel], str, FileForm]]:
    """Every (model, name, form) of ``format``: the registered models' own declarations in
    the registry's order."""
    found = []
    for model in _models.MODELS.values():
        found += [(model, model.name, form) for form in model.files if form.format == format]
    return found


def _table(format: str) -> dict[tuple[str, ...], list[_Form]]:
    """The forms of ``format`` by the format's key; each key's claimants in the order they
    are tried (registry order)."""
    table: dict[tuple[str, ...], list[_Form]] = {}
    for model, name, declared in _declarations(format):
        table.setdefault(tuple(declared.key), []).append(_form(model, name, declared))
    return table


def _writer_forms(format: str) -> dict[str, list[_Form]]:
    """Model name -> the forms ``save`` tries, in the model's order."""
    forms: dict[str, list[_Form]] = {}
    for model, name, declared in _declarations(format):
        forms.setdefault(name, []).append(_form(model, name, declared))
    return forms


def _choose(forms: list[_Form], values: dict[str, float]) -> _Form:
    """The first claimant of a key whose fixed values the file's values have."""
    for form in forms:
        if form.holds(values):
            return form
    raise RuntimeError(f"no form of {forms[0].key} holds {values}")  # a table out of step


def _decode(
    reader: _Reader, forms: list[_Form], values: dict[str, float], where: str, size: Any
) -> _Parsed:
    """A camera from the file's values of one key's layout (keyed by ``forms[0]``'s names)."""
    form = _choose(forms, values)
    try:
        values = form.to_unicam(values)
    except ValueError as error:
        raise reader.error(where, str(error)) from None
    return _Parsed(form.model, values, size, where)


def _encode(forms: list[_Form], values: dict[str, float], what: str) -> tuple[_Form, dict]:
    """The first of a model's forms that holds the camera, and the file's values."""
    reasons = []
    for form in forms:
        try:
            return form, form.from_unicam(values)
        except ValueError as error:
            reasons.append(str(error))
    raise ValueError(f"{what}: {'; '.join(reasons)}")


def _combinations(table: dict[tuple[str, ...], list[_Form]]) -> str:
    """The keys unicam reads (those with a registered model), as camera+distortion."""
    return ", ".join(f"{c}+{d}" for (c, d), forms in table.items() if any(f.model for f in forms))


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

    def size_fields(self, mapping: dict, keys: Sequence[str]) -> tuple[int, int]:
        """The image size from two fields of ``mapping`` (``("image_width", "image_height")``),
        each a positive integer, or an error naming the field."""
        size = []
        for key in keys:
            value = self.require(mapping, key, "")
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise self.error(key, f"expected a positive integer, got {value!r}")
            size.append(value)
        return size[0], size[1]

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


def _read_form(
    reader: _Reader,
    entry: dict,
    prefix: str,
    table: dict[tuple[str, ...], list[_Form]],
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
    forms = table.get((camera_model, distortion))
    if forms is None:
        raise reader.error(
            at("distortion_model"),
            f"camera_model {camera_model!r} with distortion_model {distortion!r} is not a camera "
            f"unicam models; it reads {_combinations(table)}",
        )
    form = forms[0]  # the claimants of a key share its layout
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
    return _decode(reader, forms, values, at("intrinsics"), size)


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


# OpenCV's FileStorage starts YAML files with "%YAML:1.0", which is not a valid YAML directive;
# FileStorage skips blank lines before it, and so does unicam.
_OPENCV_DIRECTIVE = re.compile(r"\A(\s*)%YAML:")


def _opencv_directive(text: str) -> str | None:
    """The OpenCV directive line (``"%YAML:1.0"``) the text starts with, if any."""
    match = re.match(r"\A\s*(%YAML:[^\r\n]*)", text)
    return match[1].rstrip() if match else None


# FileStorage reads "Viewer.PointSize:2" (no space after the colon) as a key and a value, as
# ORB-SLAM3's settings have it; YAML reads one plain string. In files with OpenCV's directive,
# unicam reads it as FileStorage does.
_TIGHT_KEY = re.compile(r"^([ \t]*[A-Za-z_][A-Za-z0-9_.]*):(?=[^\s:/])", re.M)


def _parse_yaml(reader: _Reader, text: str) -> Any:
    yaml = _yaml()
    if _OPENCV_DIRECTIVE.match(text):
        # the directive as a comment: the line numbers in error messages stay right
        text = _TIGHT_KEY.sub(r"\1: ", _OPENCV_DIRECTIVE.sub(r"\1#YAML:", text, count=1))
    try:
        return yaml.load(text, Loader=_yaml_loader())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        problem = getattr(error, "problem", None) or str(error)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise reader.error("", f"not valid YAML: {problem}{where}") from None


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


def _dump_json(document: Any, indent: int) -> str:
    try:
        # json writes floats with repr(): the shortest text that reads back bit for bit.
        return json.dumps(document, indent=indent, allow_nan=False) + "\n"
    except (TypeError, ValueError, RecursionError) as error:
        raise ValueError(f"metadata cannot be written as JSON: {error}") from None


_OPENCV_MATRIX_KEYS = {"rows", "cols", "dt", "data"}


def _dump_opencv_yaml(document: Any, directive: str | None = None) -> str:
    """YAML that both PyYAML and OpenCV's ``cv::FileStorage`` read.

    FileStorage refuses a block sequence at its parent key's indentation (PyYAML's default
    "indentless" lists of matrix rows), so every sequence is indented. A mapping of exactly
    rows, cols, dt and data (how unicam reads FileStorage's ``!!opencv-matrix``) is written
    back with that tag. ``directive`` (``"%YAML:1.0"``) is written first when given: files
    read by OpenCV-based tools carry it, files read by PyYAML-based ones (Kalibr) must not.
    """
    yaml = _yaml()

    class Matrix(dict):
        pass

    class Dumper(yaml.SafeDumper):
        # A shared list (the same matrix row twice) is written out each time, never as an
        # anchor and alias (&id001 / *id001), which readers of these files do not expect.
        def ignore_aliases(self, data):
            return True

        def increase_indent(self, flow=False, indentless=False):
            return super().increase_indent(flow, False)

    def matrix(dumper, data):
        return dumper.represent_mapping("tag:yaml.org,2002:opencv-matrix", dict(data))

    def mapping(dumper, data):  # always a block: "Camera1.fx: 458.654" on its own line
        return dumper.represent_mapping("tag:yaml.org,2002:map", data, flow_style=False)

    def sequence(dumper, data):  # a list of numbers (a matrix row) inline, as Kalibr writes
        flat = not any(isinstance(item, list | dict) for item in data)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)

    Dumper.add_representer(Matrix, matrix)
    Dumper.add_representer(dict, mapping)
    Dumper.add_representer(list, sequence)

    def tagged(value: Any) -> Any:
        if isinstance(value, dict):
            inner = {k: tagged(v) for k, v in value.items()}
            return Matrix(inner) if set(value) == _OPENCV_MATRIX_KEYS else inner
        if isinstance(value, list):
            return [tagged(v) for v in value]
        return value

    try:
        # PyYAML writes floats with repr() too. default_flow_style=None writes lists of numbers
        # inline and 4 x 4 matrices as lists of rows, as Kalibr does.
        text = yaml.dump(tagged(document), Dumper=Dumper, default_flow_style=None, sort_keys=False)
    except (yaml.YAMLError, RecursionError) as error:
        raise ValueError(f"metadata cannot be written as YAML: {error}") from None
    return f"{directive}\n{text}" if directive else text
