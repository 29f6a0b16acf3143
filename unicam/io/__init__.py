"""Calibration files: read and write the files of the tools unicam's users calibrate with.

``load(path)`` reads any of the formats below, telling them apart by their content (never by
the file's extension), and returns one camera for a single-camera file or a list of cameras for
a multi-camera file. Every camera carries its image size and holds float64 parameters on the
CPU. ``save(path, cameras, format=...)`` writes any format in ``FORMATS``.

- ``"unicam"``: unicam's own JSON, ``{"format": "unicam", "version": 1, "cameras": [...]}``;
  every registered model.
- ``"basalt"``: Basalt's calibration JSON (``value0``); camera_type pinhole, ucm, eucm, ds, kb4.
- ``"kalibr"``: a Kalibr camchain YAML (``cam0``, ``cam1``, ...); pinhole + none / radtan /
  equidistant (Pinhole, RadTan, KB4), omni + none (UCM), ds + none (DS), eucm + none (EUCM).
  Written so that both PyYAML (Kalibr) and OpenCV's ``cv::FileStorage`` (OpenVINS, VINS,
  ORB-SLAM3) read it.
- ``"euroc"``: a EuRoC ``sensor.yaml`` (read only); pinhole + radial-tangential (RadTan) or
  equidistant (KB4).
- ``"colmap"`` / ``"colmap-bin"``: COLMAP's ``cameras.txt`` / ``cameras.bin``.
- ``"camodocal"``: camodocal's camera YAML (VINS-Mono, VINS-Fusion): ``model_type`` PINHOLE,
  KANNALA_BRANDT, MEI.
- ``"orbslam3"``: ORB-SLAM3 settings (``Camera.type`` PinHole, KannalaBrandt8, Rectified; the
  old layout and ``File.version: "1.0"``; stereo pairs as two cameras).
- ``"ros"``: a ROS ``camera_info`` YAML (``distortion_model`` plumb_bob, rational_polynomial,
  equidistant).
- ``"nerfstudio"``: nerfstudio / instant-ngp ``transforms.json`` (global or per-frame
  intrinsics).

The table in docs/calibration-files.md says which model each of a format's names maps to; a
name that no unicam model holds exactly is refused by that name.

Everything in a file that is not the cameras' intrinsics and image size (extrinsics, IMU
noise, vignetting, topics, time offsets, ...) is kept: ``load(path, with_metadata=True)``
returns it as a ``Metadata`` next to the cameras, and ``save(..., metadata=metadata)`` writes it
back, so a file loaded and saved again holds the same content.

A file that cannot be used raises ``CalibrationError`` (a ``ValueError``) naming the file, the
field and what was expected. The whole file is checked, parameter bounds included, before
``load`` returns anything, so a bad file never loads partly.

Reading or writing YAML needs PyYAML (``pip install "unicam[yaml]"``); JSON and COLMAP files
need nothing beyond the standard library.

A new format is one module here with a ``FORMAT`` (a ``Format``) and one entry in ``_FORMATS``;
the models declare their names in it (``FileForm`` in the model's class).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from ..base import CameraModel
from . import basalt, camodocal, colmap, euroc, kalibr, nerfstudio, orbslam3, ros, unicam
from ._common import (
    CalibrationError,
    Format,
    Metadata,
    _build,
    _kind,
    _opencv_directive,
    _parse_json,
    _parse_yaml,
    _Reader,
)

__all__ = ["FORMATS", "READS", "TITLES", "CalibrationError", "Metadata", "load", "save"]

# The registry of formats, in the order they are detected (a document is taken for the first
# whose detect says yes; the specific keys before the generic ones).
_FORMATS: tuple[Format, ...] = (
    unicam.FORMAT,
    basalt.FORMAT,
    kalibr.FORMAT,
    nerfstudio.FORMAT,
    orbslam3.FORMAT,
    camodocal.FORMAT,
    ros.FORMAT,
    euroc.FORMAT,
    colmap.FORMAT,
    colmap.BINARY,
)
_BY_NAME = {form.name: form for form in _FORMATS}

READS = tuple(form.name for form in _FORMATS)
"""Every format ``load`` reads, by name."""

FORMATS = tuple(form.name for form in _FORMATS if form.write is not None)
"""The formats ``save`` writes: every format ``load`` reads but EuRoC's ``sensor.yaml``."""

TITLES = {form.name: form.title for form in _FORMATS}
"""Each format's name to what it is, for people: ``TITLES["basalt"]`` is
``"Basalt calibration JSON"``."""


def _detect(reader: _Reader, document: Any) -> tuple[Format, str]:
    if document is None:
        raise reader.error("", "the file holds no data; expected a calibration")
    if not isinstance(document, dict):
        raise reader.error(
            "", f"expected a calibration (a mapping of named fields), got {_kind(document)}"
        )
    for form in _FORMATS:
        if form.detect is not None:
            seen = form.detect(document)
            if seen:
                return form, seen
    for form in _FORMATS:
        referred = form.refer(document) if form.refer is not None else None
        if referred:
            raise reader.error(*referred)
    sensor = document.get("sensor_type")
    if sensor is not None and sensor != "camera":
        raise reader.error("sensor_type", f"a EuRoC sensor.yaml of a {sensor!r}, not of a 'camera'")
    keys = ", ".join(repr(key) for key in list(document)[:6])
    hints = [form.hint for form in _FORMATS if form.detect is not None]
    raise reader.error(
        "",
        f"not a calibration format unicam reads: expected {', '.join(hints[:-1])} or "
        f"{hints[-1]}; found keys {keys}",
    )


def _sniffed(syntax: str, content: Any) -> tuple[Format, str] | None:
    for form in _FORMATS:
        if form.syntax == syntax:
            seen = form.sniff(content)
            if seen:
                return form, seen
    return None


def _explained(form: Format, seen: str, error: CalibrationError) -> CalibrationError:
    if not form.explain:
        return error
    message = f"{error.message} (read as {form.title}: the file has {seen})"
    return CalibrationError(error.path, error.field, message)


def _read(path: str | os.PathLike) -> tuple[list[CameraModel], Metadata]:
    reader = _Reader(os.fsdecode(path))
    with open(path, "rb") as file:
        raw = file.read()
    try:
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError as error:
            text, undecodable = None, error.start
        if text is None or "\x00" in text:
            found = _sniffed("bytes", raw)
            if found is None:
                where = f"not UTF-8 at byte {undecodable}" if text is None else "a NUL byte"
                raise reader.error(
                    "",
                    f"not a text file ({where}) and not a COLMAP cameras.bin; expected JSON, "
                    "YAML, a COLMAP cameras.txt or cameras.bin",
                )
            form, seen = found
            parsed, metadata = form.read(reader, raw)
            return _build(reader, parsed), metadata
        stripped = text.lstrip()
        if not stripped:
            raise reader.error("", "the file is empty; expected a JSON or YAML calibration")
        found = _sniffed("text", text)
        if found is not None:
            form, seen = found
            document = text
        else:
            # JSON is (nearly) YAML, but a broken JSON file reads best with JSON's own message.
            is_json = stripped[0] in "{["
            document = _parse_json(reader, text) if is_json else _parse_yaml(reader, text)
            form, seen = _detect(reader, document)
        try:
            parsed, metadata = form.read(reader, document)
        except CalibrationError as error:
            raise _explained(form, seen, error) from None
        if found is None and not is_json:
            metadata.directive = _opencv_directive(text)
        cameras = _build(reader, parsed)
    except RecursionError:
        raise reader.error(
            "", "nested too deeply to be a calibration (lists or mappings inside each other)"
        ) from None
    return cameras, metadata


def load(
    path: str | os.PathLike, *, with_metadata: bool = False
) -> CameraModel | list[CameraModel] | tuple[CameraModel | list[CameraModel], Metadata]:
    """Read a calibration file of any format in ``READS``.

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
        >>> import os, tempfile, torch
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
    if format in _BY_NAME and format not in FORMATS:
        raise ValueError(f"format {format!r} is read only; save writes {', '.join(FORMATS)}")
    if format not in FORMATS:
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
    content = _BY_NAME[format].write(cameras, metadata)
    if isinstance(content, bytes):
        with open(path, "wb") as file:
            file.write(content)
        return
    with open(path, "w", encoding="utf-8", newline="\n") as file:
        file.write(content)
