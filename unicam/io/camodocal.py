"""camodocal's camera YAML, as VINS-Mono and VINS-Fusion read it (``model_type``).

``model_type`` PINHOLE (``distortion_parameters`` k1, k2, p1, p2 and ``projection_parameters``
fx, fy, cx, cy: Pinhole where the distortion is zero, RadTan otherwise), KANNALA_BRANDT
(``projection_parameters`` k2, k3, k4, k5, mu, mv, u0, v0: KB4, whose k1..k4 are camodocal's
k2..k5) and MEI (``mirror_parameters`` xi, ``distortion_parameters``, ``projection_parameters``
gamma1, gamma2, u0, v0: the Mei model). camodocal compares model_type without case, and so does
unicam. Pixel centres as OpenCV's (0, 0). One camera per file; everything else in the file
(a VINS configuration's topics, extrinsics, ...) is metadata.
"""

from __future__ import annotations

from typing import Any

from ..base import CameraModel
from ._common import (
    Format,
    Metadata,
    _decode,
    _dump_opencv_yaml,
    _encode,
    _Parsed,
    _Reader,
    _size,
    _table,
    _values,
    _writer_forms,
)

# Each model_type's groups and their fields, in the file's order; the models' FileForm lists
# unicam's names of these values in the same order.
_LAYOUT = {
    "PINHOLE": (
        ("distortion_parameters", ("k1", "k2", "p1", "p2")),
        ("projection_parameters", ("fx", "fy", "cx", "cy")),
    ),
    "KANNALA_BRANDT": (
        ("projection_parameters", ("k2", "k3", "k4", "k5", "mu", "mv", "u0", "v0")),
    ),
    "MEI": (
        ("mirror_parameters", ("xi",)),
        ("distortion_parameters", ("k1", "k2", "p1", "p2")),
        ("projection_parameters", ("gamma1", "gamma2", "u0", "v0")),
    ),
}
# camodocal's model types with no unicam model
_UNMODELLED = ("SCARAMUZZA",)
_GROUPS = ("mirror_parameters", "distortion_parameters", "projection_parameters")
_CAMERA_KEYS = ("model_type", "image_width", "image_height", *_GROUPS)


def _read_camodocal(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    model_type = reader.string(reader.require(document, "model_type", ""), "model_type")
    name = model_type.upper()
    table = _table("camodocal")
    if name not in _LAYOUT or (name,) not in table:
        what = "camodocal's, but not modelled by unicam" if name in _UNMODELLED else "unknown"
        raise reader.error(
            "model_type", f"model_type {model_type!r} is {what}; unicam reads {', '.join(_LAYOUT)}"
        )
    forms = table[(name,)]
    names = forms[0].intrinsics + forms[0].distortion
    flat = []
    for group, fields in _LAYOUT[name]:
        entry = reader.mapping(reader.require(document, group, ""), group)
        for key in entry:
            if key not in fields:
                raise reader.error(
                    group,
                    f"unexpected {key!r} for model_type {model_type!r}; expected exactly "
                    + ", ".join(fields),
                )
        for key in fields:
            where = f"{group}.{key}"
            flat.append(reader.number(reader.require(entry, key, group, f" for {name}"), where))
    size = reader.size_fields(document, ("image_width", "image_height"))
    values = dict(zip(names, flat, strict=True))
    camera = _decode(reader, forms, values, "projection_parameters", size)
    used = {"model_type", "image_width", "image_height", *(g for g, _ in _LAYOUT[name])}
    file = {k: v for k, v in document.items() if k not in used}
    return [camera], Metadata("camodocal", file, [])


def _write_camodocal(cameras: list[CameraModel], metadata: Metadata) -> str:
    if len(cameras) != 1:
        raise ValueError(
            f"a camodocal file holds one camera, got {len(cameras)}: save each to its own file"
        )
    (camera,) = cameras
    by_model = _writer_forms("camodocal")
    if camera.name not in by_model:
        raise ValueError(
            f"camera 0 is {type(camera).__name__} ({camera.name!r}), which a camodocal file "
            f"cannot hold; camodocal holds {', '.join(by_model)}"
        )
    form, values = _encode(by_model[camera.name], _values(camera), "camera 0")
    clash = [key for key in metadata.file if key in _CAMERA_KEYS]
    if clash:
        raise ValueError(
            f"metadata (file) sets {clash[0]!r}, which the camera itself writes in a camodocal "
            "file; remove it from the metadata"
        )
    flat = [values[n] for n in form.intrinsics + form.distortion]
    width, height = _size(camera, 0, "a camodocal file")
    block: dict[str, Any] = {"model_type": form.key[0]}
    block["camera_name"] = metadata.file.get("camera_name", "camera")
    block.update(image_width=width, image_height=height)
    position = 0
    for group, fields in _LAYOUT[form.key[0]]:
        block[group] = dict(zip(fields, flat[position : position + len(fields)], strict=True))
        position += len(fields)
    # the camera where the file had it (at camera_name), the rest of the file around it
    document: dict[str, Any] = {}
    if "camera_name" not in metadata.file:
        document.update(block)
    for key, value in metadata.file.items():
        if key == "camera_name":
            document.update(block)
        else:
            document[key] = value
    return _dump_opencv_yaml(document, "%YAML:1.0\n---")


def _vins_configuration(document: dict) -> tuple[str, str] | None:
    """VINS-Fusion's main configuration names its cameras' camodocal files."""
    names = [key for key in document if isinstance(key, str) and key.endswith("_calib")]
    if "num_of_cam" in document and names:
        files = ", ".join(f"{key}: {document[key]!r}" for key in names)
        return (
            names[0],
            f"a VINS-Fusion configuration, which holds no camera itself but names its cameras' "
            f"camodocal files ({files}, beside this file): load those",
        )
    return None


FORMAT = Format(
    name="camodocal",
    title="camodocal camera YAML",
    hint="a camodocal camera YAML (model_type)",
    detect=lambda document: "model_type" in document and "'model_type'",
    read=_read_camodocal,
    write=_write_camodocal,
    explain=True,
    refer=_vins_configuration,
)
