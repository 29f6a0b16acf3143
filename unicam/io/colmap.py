"""COLMAP's ``cameras.txt`` and ``cameras.bin``.

One line (or record) per camera: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...``. The models'
``FileForm("colmap", (MODEL,), ...)`` say which unicam model each COLMAP model is; COLMAP's
models that no unicam model is exactly (SIMPLE_DIVISION, DIVISION) are refused by name.

COLMAP puts the centre of the top-left pixel at (0.5, 0.5), unicam (as OpenCV) at (0, 0):
``cx_unicam = cx_colmap - 0.5``, exact in float64 for any principal point of a real image.

Text is written as COLMAP writes it (17 significant digits, ``%.17g``), so a file COLMAP wrote
comes back as the same text; the camera ids are the metadata's (``camera_id``) or 1, 2, ...
"""

from __future__ import annotations

import re
import struct

from ..base import CameraModel
from ._common import (
    Format,
    Metadata,
    _decode,
    _encode,
    _Parsed,
    _Reader,
    _size,
    _table,
    _values,
    _writer_forms,
)

# COLMAP's models: name -> (model id in cameras.bin, number of parameters).
_COLMAP_MODELS = {
    "SIMPLE_PINHOLE": (0, 3),
    "PINHOLE": (1, 4),
    "SIMPLE_RADIAL": (2, 4),
    "RADIAL": (3, 5),
    "OPENCV": (4, 8),
    "OPENCV_FISHEYE": (5, 8),
    "FULL_OPENCV": (6, 12),
    "FOV": (7, 5),
    "SIMPLE_RADIAL_FISHEYE": (8, 4),
    "RADIAL_FISHEYE": (9, 5),
    "THIN_PRISM_FISHEYE": (10, 12),
    "RAD_TAN_THIN_PRISM_FISHEYE": (11, 16),
    "SIMPLE_DIVISION": (12, 4),
    "DIVISION": (13, 5),
    "SIMPLE_FISHEYE": (14, 3),
    "FISHEYE": (15, 4),
    "EUCM": (16, 6),
    "EQUIRECTANGULAR": (17, 2),
}
_BY_ID = {number: name for name, (number, _) in _COLMAP_MODELS.items()}
# COLMAP's models that no unicam model is exactly, and why
_UNMAPPED = {
    "SIMPLE_DIVISION": "COLMAP's division model, which no unicam model is",
    "DIVISION": "COLMAP's division model, which no unicam model is",
    "EQUIRECTANGULAR": "COLMAP's panorama given by its width and height; unicam's "
    "Equirectangular holds w / 2 pi and h / pi, which floating point does not give back exactly",
}
_CENTRE = 0.5  # COLMAP's pixel centre offset
_LINE = re.compile(r"\s*[0-9]+\s+[A-Z][A-Z_]*\s+[0-9]+\s+[0-9]+(\s+\S+)*\s*")


def _rows(text: str) -> list[tuple[int, str]]:
    return [
        (number, line)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]


def _sniff_text(text: str) -> str | bool:
    rows = _rows(text)
    if rows and _LINE.fullmatch(rows[0][1]) and not rows[0][1].rstrip().endswith(":"):
        return "a line 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS'"
    return False


def _sniff_bytes(raw: bytes) -> str | bool:
    if len(raw) >= 8:
        (count,) = struct.unpack_from("<Q", raw)
        if 0 < count <= len(raw) // 24:
            return "a binary camera count"
    return False


def _camera(
    reader: _Reader, where: str, model_name: str, width: int, height: int, numbers: list[float]
) -> _Parsed:
    table = _table("colmap")
    forms = table.get((model_name,))
    if forms is None:
        if model_name in _UNMAPPED:
            what = _UNMAPPED[model_name]
        else:
            what = "COLMAP's, but no unicam model" if model_name in _COLMAP_MODELS else "unknown"
        readable = [key[0] for key in table]
        raise reader.error(
            f"{where}.model", f"model {model_name!r} is {what}; unicam reads {', '.join(readable)}"
        )
    form = forms[0]
    names = form.intrinsics + form.distortion
    if len(numbers) != len(names):
        raise reader.error(
            f"{where}.params",
            f"expected {len(names)} numbers [{', '.join(names)}] for model {model_name!r}, "
            f"got {len(numbers)}",
        )
    values = {}
    for index, (name, number) in enumerate(zip(names, numbers, strict=True)):
        values[name] = reader.number(number, f"{where}.params[{index}]")
    parsed = _decode(reader, forms, values, f"{where}.params", (width, height))
    parsed.values["cx"] -= _CENTRE
    parsed.values["cy"] -= _CENTRE
    if width <= 0 or height <= 0:
        raise reader.error(
            f"{where}.size", f"expected a positive width and height, got {width} x {height}"
        )
    return parsed


def _read_text(reader: _Reader, text: str) -> tuple[list[_Parsed], Metadata]:
    parsed, extras = [], []
    for number, line in _rows(text):
        where = f"line {number}"
        fields = line.split()
        if len(fields) < 4 or not all(f.isdigit() for f in (fields[0], fields[2], fields[3])):
            raise reader.error(
                where, f"expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...', got {line.strip()!r}"
            )
        numbers = []
        for index, item in enumerate(fields[4:]):
            try:
                numbers.append(float(item))
            except ValueError:
                raise reader.error(
                    f"{where}.params[{index}]", f"expected a number, got {item!r}"
                ) from None
        parsed.append(_camera(reader, where, fields[1], int(fields[2]), int(fields[3]), numbers))
        extras.append({"camera_id": int(fields[0]), "model": fields[1]})
    if not parsed:
        raise reader.error("", "expected at least one camera line, the file holds only comments")
    return parsed, Metadata("colmap", {}, extras)


def _read_binary(reader: _Reader, raw: bytes) -> tuple[list[_Parsed], Metadata]:
    (count,) = struct.unpack_from("<Q", raw)
    offset, parsed, extras = 8, [], []
    for index in range(count):
        where = f"camera {index}"
        if offset + 24 > len(raw):
            raise reader.error(
                where, f"the file ends at byte {len(raw)}, inside camera {index} of {count}"
            )
        camera_id, model_id, width, height = struct.unpack_from("<IiQQ", raw, offset)
        offset += 24
        if model_id not in _BY_ID:
            raise reader.error(
                f"{where}.model", f"unknown COLMAP model id {model_id}; COLMAP's are 0 to 17"
            )
        model_name = _BY_ID[model_id]
        size = _COLMAP_MODELS[model_name][1]
        if offset + 8 * size > len(raw):
            raise reader.error(
                where, f"the file ends at byte {len(raw)}, inside camera {index} of {count}"
            )
        numbers = list(struct.unpack_from(f"<{size}d", raw, offset))
        offset += 8 * size
        parsed.append(_camera(reader, where, model_name, width, height, numbers))
        extras.append({"camera_id": camera_id, "model": model_name})
    if offset != len(raw):
        raise reader.error(
            "", f"{len(raw) - offset} bytes after the last of the {count} cameras the file counts"
        )
    return parsed, Metadata("colmap-bin", {}, extras)


def _encoded(cameras: list[CameraModel], metadata: Metadata, format: str) -> list[tuple]:
    """(camera_id, COLMAP model, width, height, params) per camera."""
    by_model = _writer_forms("colmap")
    if metadata.file:
        raise ValueError(
            f"metadata holds file fields ({', '.join(map(str, metadata.file))}); a COLMAP "
            "cameras file has none"
        )
    rows, used = [], set()
    for index, camera in enumerate(cameras):
        if camera.name not in by_model:
            raise ValueError(
                f"camera {index} is {type(camera).__name__} ({camera.name!r}), which a COLMAP "
                f"cameras file cannot hold; COLMAP holds {', '.join(by_model)}"
            )
        extra = metadata.cameras[index] if metadata.cameras else {}
        unknown = [key for key in extra if key not in ("camera_id", "model")]
        if unknown:
            raise ValueError(
                f"metadata of camera {index} holds {unknown[0]!r}; a COLMAP camera has only "
                "camera_id and model"
            )
        forms = by_model[camera.name]
        preferred = [f for f in forms if f.key[0] == extra.get("model")]
        values = _values(camera)
        values["cx"] += _CENTRE
        values["cy"] += _CENTRE
        form, numbers = _encode(preferred + forms, values, f"camera {index}")
        camera_id = extra.get("camera_id", index + 1)
        if isinstance(camera_id, bool) or not isinstance(camera_id, int) or camera_id < 0:
            raise ValueError(f"metadata camera_id of camera {index} is {camera_id!r}, not an id")
        if camera_id in used:
            raise ValueError(f"camera id {camera_id} is given twice")
        used.add(camera_id)
        width, height = _size(camera, index, "a COLMAP cameras file")
        names = form.intrinsics + form.distortion
        rows.append((camera_id, form.key[0], width, height, [numbers[n] for n in names]))
    return rows


def _write_text(cameras: list[CameraModel], metadata: Metadata) -> str:
    rows = _encoded(cameras, metadata, "colmap")
    lines = [
        "# Camera list with one line of data per camera:",
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
        f"# Number of cameras: {len(rows)}",
    ]
    for camera_id, model, width, height, params in rows:
        lines.append(
            " ".join(
                [str(camera_id), model, str(width), str(height)] + [f"{p:.17g}" for p in params]
            )
        )
    return "\n".join(lines) + "\n"


def _write_binary(cameras: list[CameraModel], metadata: Metadata) -> bytes:
    rows = _encoded(cameras, metadata, "colmap-bin")
    out = [struct.pack("<Q", len(rows))]
    for camera_id, model, width, height, params in rows:
        out.append(struct.pack("<IiQQ", camera_id, _COLMAP_MODELS[model][0], width, height))
        out.append(struct.pack(f"<{len(params)}d", *params))
    return b"".join(out)


FORMAT = Format(
    name="colmap",
    title="COLMAP cameras.txt",
    hint="a COLMAP cameras.txt",
    read=_read_text,
    write=_write_text,
    syntax="text",
    sniff=_sniff_text,
)

BINARY = Format(
    name="colmap-bin",
    title="COLMAP cameras.bin",
    hint="a COLMAP cameras.bin",
    read=_read_binary,
    write=_write_binary,
    syntax="bytes",
    sniff=_sniff_bytes,
)
