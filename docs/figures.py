"""Regenerate the pictures and tables of the docs from the library itself.

    python docs/figures.py                  (from the repository root, in the project's venv)
    python docs/figures.py --only curves --only frames      (some steps; --list names them)

Writes docs/images/*.png, *.jpg and docs/generated/*.md; the pages include them. Every step
takes seconds on two cores except ``conversions``, which fits over every pixel (one to
four minutes, depending on the load). The output is the same bit for bit on every run.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from unicam import DS, EUCM, KB4, UCM, Cylindrical, Equirectangular, Pinhole, RadTan, io
from unicam.convert import convert, fit
from unicam.rectify import pinhole_for, remap_maps
from unicam.synthetic import reference_camera

ROOT = Path(__file__).resolve().parent
IMAGES = ROOT / "images"
GENERATED = ROOT / "generated"
DATA = ROOT.parent / "tests" / "data" / "dscamera"
BASALT = ROOT.parent / "tests" / "data" / "basalt"
F64 = torch.float64

EUROC_DS = DS(349.7560023050409, 348.72454229977037, 365.89440762590149, 249.32995565708704,
              -0.2409573942178872, 0.566996899163044, size=(752, 480), dtype=F64)  # fmt: skip
EUROC_EUCM = EUCM(460.76484651566468, 459.4051018049483, 365.8937161309615, 249.33499869752445,
                  0.5903365915227143, 1.127468196965374, size=(752, 480), dtype=F64)  # fmt: skip


def checker_room(camera, supersample: int = 3) -> np.ndarray:
    """The camera at the centre of a cube room whose walls carry a checkerboard, ray-cast."""
    width, height = camera.size
    offsets = (torch.arange(supersample, dtype=F64) + 0.5) / supersample - 0.5
    v, u = torch.meshgrid(
        torch.arange(height, dtype=F64), torch.arange(width, dtype=F64), indexing="ij"
    )
    total = torch.zeros(height, width, dtype=F64)
    for dy in offsets:
        for dx in offsets:
            rays, valid = camera.unproject(torch.stack((u + dx, v + dy), -1))
            # the wall hit first is the axis the ray leans along most; the point is ray / max|r_i|
            point = rays / rays.abs().amax(-1, keepdim=True)
            cells = torch.floor((point + 1) * 4).long().sum(-1) % 2
            total += torch.where(valid, 0.15 + 0.7 * cells.to(F64), 0.0)
    return (total / supersample**2 * 255).round().numpy().astype(np.uint8)


def label(image: np.ndarray, text: str, scale: float = 0.8) -> np.ndarray:
    """``image`` (grey or BGR) in colour with ``text`` in red on a white box at its top left."""
    image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    font, thickness = cv2.FONT_HERSHEY_SIMPLEX, 2 if scale >= 0.7 else 1
    (width, height), _ = cv2.getTextSize(text, font, scale, thickness)
    x, y = round(12 * scale), round(35 * scale)
    cv2.rectangle(image, (x - 4, y - height - 4), (x + width + 4, y + 6), (255, 255, 255), -1)
    cv2.putText(image, text, (x, y), font, scale, (0, 0, 255), thickness, cv2.LINE_AA)
    return image


def tile(images: list[np.ndarray], axis: int, gap: int = 3) -> np.ndarray:
    """``images`` side by side (``axis=1``) or stacked (0), with a white gap between them."""
    pieces = []
    for index, image in enumerate(images):
        if index:
            shape = list(image.shape)
            shape[axis] = gap
            pieces.append(np.full(shape, 255, image.dtype))
        pieces.append(image)
    return np.concatenate(pieces, axis)


def rectification_figures() -> None:
    """images/rectify_*: the synthetic DS frame and the dscamera photograph, rectified."""
    fisheye = checker_room(EUROC_DS)
    view = pinhole_for(EUROC_DS, fov=100.0)
    map_x, map_y, _ = remap_maps(EUROC_DS, view)
    rectified = cv2.remap(fisheye, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    both = tile([label(fisheye, "DS (EuRoC cam0)"), label(rectified, "pinhole, 100 deg")], 1)
    cv2.imwrite(str(IMAGES / "rectify_synthetic.png"), both)

    values = json.loads((DATA / "calibration.json").read_text())["value0"]["intrinsics"][0][
        "intrinsics"
    ]
    lens = DS(
        *(values[n] for n in ("fx", "fy", "cx", "cy", "xi", "alpha")), size=(640, 480), dtype=F64
    )
    photo = cv2.imread(str(DATA / "sample.jpg"))
    map_x, map_y, _ = remap_maps(lens, Pinhole(128.0, 128.0, 256.0, 256.0), size=(512, 512))
    perspective = cv2.remap(photo, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    map_x, map_y, _ = remap_maps(lens, Equirectangular.full((1024, 512)))
    panorama = cv2.remap(photo, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    top = np.concatenate(
        (label(cv2.resize(photo, (682, 512)), "DS fisheye photo"), label(perspective, "pinhole")), 1
    )
    quality = [cv2.IMWRITE_JPEG_QUALITY, 85]  # keeps each picture well under 150 KB
    cv2.imwrite(str(IMAGES / "rectify_photo.jpg"), top, quality)
    cv2.imwrite(
        str(IMAGES / "rectify_panorama.jpg"),
        label(panorama, "equirectangular, 360 x 180 deg"),
        quality,
    )


def conversion_table() -> None:
    """generated/conversions.md: the EuRoC conversions, fitted over every pixel (slow)."""
    rows = [
        "| conversion | result | RMS px | max px | coverage | mapping error px |",
        "|---|---|---|---|---|---|",
    ]
    for name, src, target in (
        ("EuRoC DS to UCM", EUROC_DS, UCM),
        ("EuRoC DS to EUCM", EUROC_DS, EUCM),
        ("EuRoC EUCM to DS", EUROC_EUCM, DS),
        ("EuRoC DS to Pinhole", EUROC_DS, Pinhole),
    ):
        camera, report = convert(src, target, allow_fit=True, step=1)
        values = ", ".join(
            f"{n} {v:.6g}" for n, v in zip(camera.param_names, camera.params.tolist(), strict=True)
        )
        rows.append(
            f"| {name} | {values} | {float(report.rms):.4f} | {float(report.max):.4f} "
            f"| {float(report.coverage) * 100:.1f} % | {float(report.mapping_error):.4f} |"
        )
    (GENERATED / "conversions.md").write_text("\n".join(rows) + "\n")


# ---------------------------------------------------------------------------------------------
# the model pages: every model at EuRoC cam0, and a wider lens where one fits the model

SIZE = (752, 480)
ORDER = ("pinhole", "ucm", "eucm", "ds", "kb4", "radtan")
LABELS = {"pinhole": "Pinhole", "ucm": "UCM", "eucm": "EUCM", "ds": "DS", "kb4": "KB4"}
LABELS["radtan"] = "RadTan"
COLOURS = {
    "pinhole": "#555555",
    "ucm": "#1f77b4",
    "eucm": "#ff7f0e",
    "ds": "#2ca02c",
    "kb4": "#d62728",
    "radtan": "#9467bd",
}
_CAMERAS: dict[str, dict] = {}


def dscamera_lens() -> DS:
    """The Double Sphere lens of the dscamera photograph (640 x 480, past 180 degrees)."""
    values = json.loads((DATA / "calibration.json").read_text())["value0"]["intrinsics"][0][
        "intrinsics"
    ]
    names = ("fx", "fy", "cx", "cy", "xi", "alpha")
    return DS(*(values[n] for n in names), size=(640, 480), dtype=F64)


def euroc_cameras() -> dict:
    """Each model at EuRoC cam0 (752 x 480), as the pages describe them.

    Pinhole: EuRoC's sensor.yaml without its distortion; UCM: Fang et al.'s learned calibration
    resized from 384 x 256; EUCM and DS: Basalt's; KB4: fitted to Basalt's DS by
    ``unicam.convert.fit`` (EuRoC publishes no KB4); RadTan: EuRoC's sensor.yaml.
    """
    if "euroc" not in _CAMERAS:
        kb4, _ = fit(EUROC_DS, KB4, step=16)
        _CAMERAS["euroc"] = {
            "pinhole": reference_camera("pinhole"),
            "ucm": reference_camera("ucm"),
            "eucm": EUROC_EUCM,
            "ds": EUROC_DS,
            "kb4": kb4,
            "radtan": RadTan(
                458.654,
                457.296,
                367.215,
                248.375,
                -0.28340811,
                0.07395907,
                0.00019359,
                1.76187114e-05,
                size=SIZE,
                dtype=F64,
            ),  # fmt: skip
        }
    return _CAMERAS["euroc"]


def wide_cameras() -> dict:
    """A lens wider than EuRoC's for the models that can hold one, with its caption.

    UCM, EUCM: fitted to the dscamera lens; DS: the dscamera lens itself; KB4: Basalt's
    RealSense T265 calibration. A pinhole and RadTan see less than 180 degrees: none.
    """
    if "wide" not in _CAMERAS:
        lens = dscamera_lens()
        t265 = io.load(BASALT / "t265_kb4_calib.json")[0]
        _CAMERAS["wide"] = {
            "ucm": (fit(lens, UCM, step=16)[0], "UCM fitted to the dscamera lens"),
            "eucm": (fit(lens, EUCM, step=16)[0], "EUCM fitted to the dscamera lens"),
            "ds": (lens, "the dscamera lens (DS)"),
            "kb4": (t265, "RealSense T265 (Basalt, KB4)"),
        }
    return _CAMERAS["wide"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(figure, name: str) -> None:
    figure.savefig(IMAGES / name, dpi=100, metadata={"Software": None})
    _pyplot().close(figure)


def radius_curve(camera, degrees: np.ndarray) -> np.ndarray:
    """``r(theta)``: the distance in pixels from the principal point of the projection of a
    ray ``theta`` degrees off the axis towards +x; NaN where the model cannot project it."""
    theta = torch.deg2rad(torch.as_tensor(degrees, dtype=F64))
    rays = torch.stack((torch.sin(theta), torch.zeros_like(theta), torch.cos(theta)), -1)
    pixels, valid = camera.to(F64).project(rays)
    radius = (pixels[..., 0] - camera.cx.to(F64)).numpy()
    return np.where(valid.numpy(), radius, np.nan)


def curve_figures() -> None:
    """images/models_curves.png (every model) and images/model_NAME_curve.png (one stands out)."""
    plt = _pyplot()
    cameras = euroc_cameras()
    degrees = np.linspace(0.0, 179.9, 1800)
    curves = {name: radius_curve(cameras[name], degrees) for name in ORDER}
    edge = SIZE[0] - 0.5 - float(EUROC_DS.cx)
    corner = float(np.hypot(edge, SIZE[1] - 0.5 - float(EUROC_DS.cy)))

    def axes(title: str):
        figure, axis = plt.subplots(figsize=(6.4, 3.6))
        axis.axhline(edge, color="black", linestyle="--", linewidth=0.8)
        axis.axhline(corner, color="black", linestyle=":", linewidth=0.8)
        axis.text(2, edge + 12, "image edge (x)", fontsize=8)
        axis.text(2, corner + 12, "image corner", fontsize=8)
        axis.set_xlim(0, 180)
        axis.set_ylim(0, 1100)
        axis.set_xticks(range(0, 181, 30))
        axis.set_xlabel("angle from the optical axis, degrees")
        axis.set_ylabel("r(theta), pixels")
        axis.set_title(title, fontsize=10)
        axis.grid(alpha=0.3)
        return figure, axis

    figure, axis = axes("Every model at its EuRoC cam0 calibration (752 x 480)")
    for name in ORDER:
        axis.plot(degrees, curves[name], color=COLOURS[name], label=LABELS[name], linewidth=1.6)
    axis.legend(fontsize=8, loc="lower right")
    figure.tight_layout()
    _save(figure, "models_curves.png")
    for name in ORDER:
        figure, axis = axes(f"{LABELS[name]} at EuRoC cam0 (the others in grey)")
        for other in ORDER:
            if other != name:
                axis.plot(degrees, curves[other], color="#bbbbbb", linewidth=1.0)
        axis.plot(degrees, curves[name], color=COLOURS[name], linewidth=2.2, label=LABELS[name])
        axis.legend(fontsize=8, loc="lower right")
        figure.tight_layout()
        _save(figure, f"model_{name}_curve.png")


def angle_map(camera) -> np.ndarray:
    """Degrees from the optical axis of the ray of every pixel of the camera's image (NaN where
    ``unproject`` says invalid)."""
    width, height = camera.size
    v, u = torch.meshgrid(
        torch.arange(height, dtype=F64), torch.arange(width, dtype=F64), indexing="ij"
    )
    rays, valid = camera.to(F64).unproject(torch.stack((u, v), -1))
    degrees = torch.rad2deg(torch.atan2(rays[..., :2].norm(dim=-1), rays[..., 2]))
    return np.where(valid.numpy(), degrees.numpy(), np.nan)


def valid_figures() -> None:
    """images/model_NAME_valid.png: the unprojection domain over the image, as the angle of
    each pixel's ray; grey where ``unproject`` returns valid = False."""
    plt = _pyplot()
    euroc, wide = euroc_cameras(), wide_cameras()
    levels = np.arange(0, 181, 10)
    for name in ORDER:
        panels = [(euroc[name], f"{LABELS[name]} at EuRoC cam0, 752 x 480")]
        if name in wide:
            camera, caption = wide[name]
            panels.append((camera, f"{caption}, {camera.size[0]} x {camera.size[1]}"))
        figure, axes = plt.subplots(
            1, len(panels), figsize=(4.2 * len(panels) + 1.0, 3.0), squeeze=False,
            layout="constrained",
        )  # fmt: skip
        for axis, (camera, caption) in zip(axes[0], panels, strict=True):
            angles = angle_map(camera)
            axis.set_facecolor("#cccccc")
            filled = axis.contourf(np.ma.masked_invalid(angles), levels, cmap="viridis")
            lines = axis.contour(
                np.ma.masked_invalid(angles), [30, 60, 90, 120, 150], colors="white",
                linewidths=0.8,
            )  # fmt: skip
            axis.clabel(lines, fmt="%d°", fontsize=7)
            axis.set_xlim(-0.5, camera.size[0] - 0.5)
            axis.set_ylim(camera.size[1] - 0.5, -0.5)
            axis.set_aspect("equal")
            share = np.isfinite(angles).mean() * 100
            axis.set_title(f"{caption}\nvalid: {share:.1f} % of the pixels", fontsize=9)
            axis.tick_params(labelsize=7)
        figure.colorbar(filled, ax=axes[0].tolist(), label="degrees off axis", shrink=0.9)
        _save(figure, f"model_{name}_valid.png")


def frame(camera, height: int = 240) -> np.ndarray:
    """The checkerboard room seen through ``camera``, rendered at ``height`` rows."""
    width, full_height = camera.size
    small = camera.resize((round(width * height / full_height), height))
    return checker_room(small, supersample=2)


def frame_figures() -> None:
    """images/model_NAME_frame.png (EuRoC cam0, and the wider lens where there is one) and
    images/models_frames.png (every model at EuRoC cam0)."""
    euroc, wide = euroc_cameras(), wide_cameras()
    small = {}
    for name in ORDER:
        small[name] = frame(euroc[name])
        panels = [label(small[name], f"{LABELS[name]}, EuRoC cam0", 0.5)]
        if name in wide:
            camera, caption = wide[name]
            panels.append(label(frame(camera), caption, 0.5))
        cv2.imwrite(str(IMAGES / f"model_{name}_frame.png"), tile(panels, 1))
    rows = [
        tile([label(small[n], LABELS[n], 0.6) for n in names], 1)
        for names in (ORDER[:3], ORDER[3:])
    ]
    cv2.imwrite(str(IMAGES / "models_frames.png"), tile(rows, 0))


def panoramic_figures() -> None:
    """images/panoramic_frames.png: the room as a full equirectangular panorama and as a
    cylinder over a full turn."""
    width = 512
    pano = Equirectangular.full((width, 256), dtype=F64)
    focal = width / (2 * np.pi)
    cylinder = Cylindrical(focal, focal, width / 2 - 0.5, 95.5, size=(width, 192), dtype=F64)
    images = [
        label(checker_room(pano, 2), "Equirectangular.full((512, 256))", 0.5),
        label(checker_room(cylinder, 2), "Cylindrical, 360 deg x 512 px", 0.5),
    ]
    cv2.imwrite(str(IMAGES / "panoramic_frames.png"), tile(images, 0))


def parameter_tables() -> None:
    """generated/params_NAME.md: each parameter, its bound (``Model.bound(name)``) and its
    value at EuRoC cam0, and the field of view there."""
    euroc = euroc_cameras()
    for name in ORDER:
        camera = euroc[name]
        rows = ["| parameter | bound, `Model.bound(name)` | EuRoC cam0 |", "|---|---|---|"]
        for index, parameter in enumerate(camera.param_names):
            bound = type(camera).bound(parameter).describe()
            rows.append(f"| `{parameter}` | {bound} | {float(camera.params[index]):.6g} |")
        h, v, d = camera.fov().tolist()
        rows.append("")
        rows.append(
            f"Field of view at this calibration (`camera.fov()`): {h:.1f} degrees horizontally, "
            f"{v:.1f} vertically, {d:.1f} along the diagonal."
        )
        (GENERATED / f"params_{name}.md").write_text("\n".join(rows) + "\n")


STEPS = {
    "rectification": rectification_figures,
    "conversions": conversion_table,
    "params": parameter_tables,
    "curves": curve_figures,
    "valid": valid_figures,
    "frames": frame_figures,
    "panoramic": panoramic_figures,
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--only",
        action="append",
        choices=list(STEPS),
        metavar="NAME",
        help=f"run this step only (repeatable): {', '.join(STEPS)}",
    )
    parser.add_argument("--list", action="store_true", help="list the steps and exit")
    args = parser.parse_args(argv)
    if args.list:
        for name, step in STEPS.items():
            print(f"{name:14} {(step.__doc__ or '').splitlines()[0]}")
        return
    IMAGES.mkdir(exist_ok=True)
    GENERATED.mkdir(exist_ok=True)
    for name in args.only or STEPS:
        start = time.time()
        STEPS[name]()
        print(f"{name}: {time.time() - start:.1f} s", flush=True)


if __name__ == "__main__":
    main()
