"""nerfstudio / instant-ngp ``transforms.json``: intrinsics for all frames, or per frame.

``camera_model`` OPENCV (the default; fl_x, fl_y, cx, cy, k1, k2, p1, p2 and k3, absent ones
zero: Pinhole, RadTan or the OpenCV model as for ROS's plumb_bob), PINHOLE, or OPENCV_FISHEYE
(k1..k4: KB4; nerfstudio ignores p1, p2 there and unicam keeps them as metadata). nerfstudio's
``k4`` for OPENCV is an r^8 term no unicam model has: refused unless zero. ``w``, ``h`` are the
image size; a file that gives only ``camera_angle_x`` is read with ``w`` (fl = w / 2 / tan(angle
/ 2)), and refused without it (Blender scenes leave the size to the images).

Intrinsics at the top level give one camera for every frame; intrinsics in the frames give one
camera per frame, in the frames' order (the top level's values serve frames that lack one).
nerfstudio puts the centre of the top-left pixel at (0.5, 0.5) (it casts rays through
``pixel + 0.5``): ``cx_unicam = cx - 0.5``.
"""

from __future__ import annotations

import math
from typing import Any

from ..base import CameraModel
from ._common import (
    Format,
    Metadata,
    _decode,
    _dump_json,
    _encode,
    _Parsed,
    _Reader,
    _size,
    _table,
    _values,
    _writer_forms,
)

_CENTRE = 0.5
_INTRINSICS = ("fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "k3", "k4", "p1", "p2")
_ANGLES = ("camera_angle_x", "camera_angle_y")
_DEFAULT_MODEL = "OPENCV"


def _detect(document: dict) -> str | bool:
    for key in ("frames", "fl_x", "camera_angle_x"):
        if key in document:
            return repr(key)
    return False


def _camera(
    reader: _Reader, source: dict, where: str, model: str, forms: list
) -> tuple[_Parsed, dict]:
    def number(key: str) -> float:
        return reader.number(source[key], f"{where}{key}")

    size = []
    for key in ("w", "h"):
        value = source.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise reader.error(f"{where}{key}", f"expected the image size in pixels, got {value!r}")
        if value is not None and (value <= 0 or value != int(value)):
            raise reader.error(f"{where}{key}", f"expected a positive integer, got {value!r}")
        size.append(None if value is None else int(value))
    values: dict[str, float] = {}
    if "fl_x" in source:
        values["fl_x"] = number("fl_x")
        values["fl_y"] = number("fl_y") if "fl_y" in source else values["fl_x"]
    elif "camera_angle_x" in source:
        if size[0] is None:
            raise reader.error(
                f"{where}camera_angle_x",
                "gives the focal length only with the image width 'w', which the file lacks "
                "(Blender scenes leave the size to the images)",
            )
        values["fl_x"] = 0.5 * size[0] / math.tan(0.5 * number("camera_angle_x"))
        if "camera_angle_y" in source and size[1] is not None:
            values["fl_y"] = 0.5 * size[1] / math.tan(0.5 * number("camera_angle_y"))
        else:
            values["fl_y"] = values["fl_x"]
    else:
        raise reader.error(f"{where}fl_x", "missing 'fl_x' (or 'camera_angle_x' with 'w')")
    if None in size:
        raise reader.error(f"{where}{'w' if size[0] is None else 'h'}", "missing the image size")
    for key in ("cx", "cy"):
        values[key] = number(key) if key in source else size[key == "cy"] / 2
    for name in forms[0].distortion:
        values[name] = number(name) if name in source else 0.0
    if model != "OPENCV_FISHEYE" and "k4" in source and number("k4") != 0:
        raise reader.error(
            f"{where}k4",
            f"nerfstudio's k4 (an r^8 radial term of {model}) has no unicam model; expected 0",
        )
    parsed = _decode(reader, forms, values, f"{where}camera_model", tuple(size))
    parsed.values["cx"] -= _CENTRE
    parsed.values["cy"] -= _CENTRE
    used = {"fl_x", "fl_y", "cx", "cy", "w", "h", "camera_model", *forms[0].distortion, *_ANGLES}
    if model != "OPENCV_FISHEYE":
        used.add("k4")
    return parsed, {k: v for k, v in source.items() if k not in used}


def _read_nerfstudio(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    model = reader.string(document.get("camera_model", _DEFAULT_MODEL), "camera_model")
    table = _table("nerfstudio")
    forms = table.get((model,))
    if forms is None:
        raise reader.error(
            "camera_model",
            f"camera_model {model!r} is not one unicam reads; it reads "
            + ", ".join(k[0] for k in table),
        )
    frames = reader.sequence(document.get("frames", []), "frames")
    per_frame = any(
        isinstance(frame, dict) and any(k in frame for k in ("fl_x", "camera_angle_x"))
        for frame in frames
    )
    shared = {k: v for k, v in document.items() if k in _INTRINSICS or k in _ANGLES}
    if not per_frame:
        camera, rest = _camera(reader, document, "", model, forms)
        return [camera], Metadata("nerfstudio", rest, [])
    parsed, extras = [], []
    for index, frame in enumerate(frames):
        frame = reader.mapping(frame, f"frames[{index}]")
        camera, rest = _camera(reader, {**shared, **frame}, f"frames[{index}].", model, forms)
        parsed.append(camera)
        extras.append({k: v for k, v in rest.items() if k not in shared or k in frame})
    file = {
        k: v for k, v in document.items() if k not in ("frames", "camera_model") and k not in shared
    }
    return parsed, Metadata("nerfstudio", file, extras)


def _write_nerfstudio(cameras: list[CameraModel], metadata: Metadata) -> str:
    by_model = _writer_forms("nerfstudio")
    entries, models = [], set()
    for index, camera in enumerate(cameras):
        if camera.name not in by_model:
            raise ValueError(
                f"camera {index} is {type(camera).__name__} ({camera.name!r}), which a "
                f"transforms.json cannot hold; it holds {', '.join(by_model)}"
            )
        values = _values(camera)
        values["cx"] += _CENTRE
        values["cy"] += _CENTRE
        form, numbers = _encode(by_model[camera.name], values, f"camera {index}")
        width, height = _size(camera, index, "a transforms.json")
        entry: dict[str, Any] = {name: numbers[name] for name in form.intrinsics}
        entry.update(w=width, h=height)
        entry.update((name, numbers[name]) for name in form.distortion if numbers[name] != 0)
        entries.append(entry)
        models.add(form.key[0])
    if len(models) > 1:
        raise ValueError(
            f"a transforms.json has one camera_model for all frames; the cameras need {sorted(models)}"
        )
    written = {"camera_model", *_ANGLES, *(k for entry in entries for k in entry)}
    clash = [k for k in metadata.file if k in written]
    if clash:
        raise ValueError(
            f"metadata (file) sets {clash[0]!r}, which the cameras themselves write in a "
            "transforms.json; remove it from the metadata"
        )
    document: dict[str, Any] = {"camera_model": models.pop()}
    if len(cameras) == 1 and not metadata.cameras:
        document.update(entries[0])
        document.update(metadata.file)
    else:
        if "frames" in metadata.file:
            raise ValueError(
                "metadata (file) holds 'frames', but the cameras are written one per frame: "
                "give the frames' fields as metadata.cameras"
            )
        document.update(metadata.file)
        frames = []
        for index, entry in enumerate(entries):
            extra = metadata.cameras[index] if metadata.cameras else {}
            frames.append({**extra, **entry})
        document["frames"] = frames
    return _dump_json(document, indent=4)


FORMAT = Format(
    name="nerfstudio",
    title="nerfstudio transforms.json",
    hint="a nerfstudio transforms.json (frames, fl_x)",
    detect=_detect,
    read=_read_nerfstudio,
    write=_write_nerfstudio,
    explain=True,
)
