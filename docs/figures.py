"""Regenerate the pictures and tables of the docs from the library itself.

    python docs/figures.py          (from the repository root, in the project's venv)

Writes docs/images/*.png and docs/generated/*.md; the pages include them.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch

from unicam import DS, EUCM, UCM, Pinhole
from unicam.convert import convert
from unicam.models.equirectangular import Equirectangular
from unicam.rectify import pinhole_for, remap_maps

ROOT = Path(__file__).resolve().parent
IMAGES = ROOT / "images"
GENERATED = ROOT / "generated"
DATA = ROOT.parent / "tests" / "data" / "dscamera"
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


def label(image: np.ndarray, text: str) -> np.ndarray:
    image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    cv2.putText(image, text, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 255), 2, cv2.LINE_AA)
    return image


def rectification_figures() -> None:
    fisheye = checker_room(EUROC_DS)
    view = pinhole_for(EUROC_DS, fov=100.0)
    map_x, map_y, _ = remap_maps(EUROC_DS, view)
    rectified = cv2.remap(fisheye, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    both = np.concatenate(
        (label(fisheye, "DS (EuRoC cam0)"), label(rectified, "pinhole, 100 deg")), 1
    )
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
    cv2.imwrite(str(IMAGES / "rectify_photo.jpg"), top)
    cv2.imwrite(
        str(IMAGES / "rectify_panorama.jpg"), label(panorama, "equirectangular, 360 x 180 deg")
    )


def conversion_table() -> None:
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


if __name__ == "__main__":
    IMAGES.mkdir(exist_ok=True)
    GENERATED.mkdir(exist_ok=True)
    rectification_figures()
    conversion_table()
    print((GENERATED / "conversions.md").read_text())
