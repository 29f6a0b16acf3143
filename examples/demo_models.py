"""The four camera models on the EuRoC cam0 reference calibrations, as one markdown table.

For each model: the fraction of random directions (uniform on the sphere) that it projects,
the angle between unproject(project(P)) and P / |P|, the pixel distance between
project(unproject(p)) and p over every pixel of the 752 x 480 image that the model unprojects,
each in float64 and float32, and the field of view from ``cam.fov()``.

    python3 dev.py demo         # or: python examples/demo_models.py
"""

from __future__ import annotations

import time

import torch

from unicam import DS, EUCM, UCM, CameraModel, Pinhole

SIZE = (752, 480)
DIRECTIONS = 100_000
SEED = 0

# EuRoC cam0, 752 x 480: the reference calibrations of the design notes; each row says its source.
CAMERAS: list[tuple[str, CameraModel, str]] = [
    (
        "Pinhole",
        Pinhole(458.654, 457.296, 367.215, 248.375, size=SIZE, dtype=torch.float64),
        "EuRoC sensor.yaml intrinsics, its radtan distortion dropped",
    ),
    (
        "UCM",
        UCM(235.4, 245.1, 186.5, 132.6, 0.650, size=(384, 256), dtype=torch.float64).resize(SIZE),
        "Fang et al. 2022 learned UCM at 384 x 256, resized to 752 x 480",
    ),
    (
        "EUCM",
        EUCM(
            460.76484651566468,
            459.4051018049483,
            365.8937161309615,
            249.33499869752445,
            0.5903365915227143,
            1.127468196965374,
            size=SIZE,
            dtype=torch.float64,
        ),
        "Basalt EuRoC calibration",
    ),
    (
        "DS",
        DS(
            349.7560023050409,
            348.72454229977037,
            365.89440762590149,
            249.32995565708704,
            -0.2409573942178872,
            0.566996899163044,
            size=SIZE,
            dtype=torch.float64,
        ),
        "Basalt EuRoC calibration",
    ),
]


def angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The angle between the rows of ``a`` and ``b`` in degrees, accurate near 0 (float64)."""
    a, b = a.double(), b.double()
    return torch.rad2deg(torch.atan2(torch.linalg.cross(a, b).norm(dim=-1), (a * b).sum(-1)))


def max_rms(errors: torch.Tensor) -> str:
    if errors.numel() == 0:
        return "n/a"
    errors = errors.double()
    return f"{errors.max().item():.1e} / {errors.square().mean().sqrt().item():.1e}"


def directions(count: int, seed: int) -> torch.Tensor:
    """``count`` unit vectors uniform on the sphere, float64."""
    generator = torch.Generator().manual_seed(seed)
    points = torch.randn(count, 3, generator=generator, dtype=torch.float64)
    return points / points.norm(dim=-1, keepdim=True)


def pixel_grid(size: tuple[int, int]) -> torch.Tensor:
    """Every pixel centre of the image, ``(H * W, 2)`` float64."""
    width, height = size
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float64),
        torch.arange(width, dtype=torch.float64),
        indexing="ij",
    )
    return torch.stack((u, v), -1).reshape(-1, 2)


def evaluate(camera: CameraModel, points: torch.Tensor, pixels: torch.Tensor) -> dict[str, str]:
    """Round-trip statistics of one camera in its own dtype."""
    dtype = camera.dtype
    points, pixels = points.to(dtype), pixels.to(dtype)

    projected, valid = camera.project(points)
    back, back_valid = camera.unproject(projected)
    both = valid & back_valid
    ray_error = angle_deg(back[both], points[both])

    rays, ray_valid = camera.unproject(pixels)
    reprojected, again_valid = camera.project(rays)
    ok = ray_valid & again_valid
    pixel_error = (reprojected[ok] - pixels[ok]).double().norm(dim=-1)

    lost = int((valid & ~back_valid).sum()) + int((ray_valid & ~again_valid).sum())
    theta = torch.rad2deg(torch.atan2(points[..., :2].norm(dim=-1), points[..., 2])).double()
    in_image = both & camera.in_image(projected)
    return {
        "edge": f"{theta[valid].max().item():.1f}",
        "rays_in_image": f"{angle_deg(back[in_image], points[in_image]).max().item():.1e}",
        "valid": f"{valid.double().mean().item():.4f}",
        "rays": max_rms(ray_error),
        "pixels": max_rms(pixel_error),
        "in_image": f"{ray_valid.double().mean().item():.4f}",
        "lost": str(lost),
    }


def main() -> None:
    # Element-wise work on 1e5 - 4e5 values gains nothing from threads, and on a small shared
    # machine a second OpenMP thread that waits for a busy core made this 10x slower.
    torch.set_num_threads(1)
    start = time.perf_counter()
    points = directions(DIRECTIONS, SEED)
    pixels = pixel_grid(SIZE)

    header = [
        "model",
        "parameters",
        "valid directions",
        "ray round trip f64, deg (max / rms)",
        "ray round trip f32, deg (max / rms)",
        "valid pixels",
        "pixel round trip f64, px (max / rms)",
        "pixel round trip f32, px (max / rms)",
        "FOV h / v / d, deg",
    ]
    rows = []
    notes = []
    for index, (name, camera, source) in enumerate(CAMERAS, start=1):
        f64 = evaluate(camera.to(torch.float64), points, pixels)
        f32 = evaluate(camera.to(torch.float32), points, pixels)
        params = ", ".join(
            f"{key}={value:.6g}"
            for key, value in zip(camera.param_names, camera.params.tolist(), strict=True)
        )
        fov = " / ".join(f"{value:.1f}" for value in camera.fov().tolist())
        valid = f64["valid"] if f64["valid"] == f32["valid"] else f"{f64['valid']} ({f32['valid']})"
        rows.append(
            [
                f"{name} [{index}]",
                params,
                valid,
                f64["rays"],
                f32["rays"],
                f64["in_image"],
                f64["pixels"],
                f32["pixels"],
                fov,
            ]
        )
        notes.append(
            f"[{index}] {source}. The widest sampled valid direction is {f64['edge']} deg off axis; over the "
            f"directions that land in the image the ray round trip is at most "
            f"{f64['rays_in_image']} deg (f64) / {f32['rays_in_image']} deg (f32)."
        )
        for label, stats in (("float64", f64), ("float32", f32)):
            if stats["lost"] != "0":
                notes.append(
                    f"    {name} {label}: {stats['lost']} samples valid in one direction are invalid on "
                    "the way back (at the domain edge; left out of the round-trip errors)."
                )

    print(f"## unicam camera models on EuRoC cam0 ({SIZE[0]} x {SIZE[1]})\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()
    print(
        f"Valid directions: of {DIRECTIONS:,} directions uniform on the sphere (seed {SEED}), the "
        "fraction the model projects (in float32 in brackets where it differs). Ray round trip: "
        "angle between unproject(project(P)) and P/|P|. Valid pixels: the fraction of the "
        f"{SIZE[0] * SIZE[1]:,} pixel centres the model unprojects. Pixel round trip: "
        "|project(unproject(p)) - p| over those pixels. FOV from cam.fov() along the centre row, "
        "centre column and diagonal. The largest ray errors sit at the edge of the model's "
        "domain, where unprojection is ill-conditioned (the angle changes ever faster with the "
        "pixel radius)."
    )
    print()
    for note in notes:
        print(note)
    print(f"\n({time.perf_counter() - start:.1f} s, torch {torch.__version__})")


if __name__ == "__main__":
    main()
