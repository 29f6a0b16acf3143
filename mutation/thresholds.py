#!/usr/bin/env python3
"""The suite's accuracy thresholds against the values they bound, across thread counts and
instruction sets: a threshold needs a margin over the worst of them, not over one machine's.

Each configuration runs in its own process (ATEN_CPU_CAPABILITY is read when torch loads):

    .venv/bin/python mutation/thresholds.py            # threads 1 and 2 x default/avx2/native
    .venv/bin/python mutation/thresholds.py --quick    # threads 2, the machine's own ISA only

It prints one row per measured quantity: the threshold the test uses, the value in each
configuration, the worst, and the margin (threshold / worst for an upper bound).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# (name, the test that bounds it, threshold, "max" for an upper bound or "min" for a lower one)
QUANTITIES = [
    ("recover ucm: mapping error px", "test_learn::test_intrinsics_alone_recover", 0.1, "max"),
    ("recover eucm: mapping error px", "test_learn::test_intrinsics_alone_recover", 0.1, "max"),
    ("recover ds: mapping error px", "test_learn::test_intrinsics_alone_recover", 0.1, "max"),
    ("warp true depth+pose: mean error", "test_warp::test_true_depth_and_pose", 0.015, "max"),
    ("warp true depth+pose: share < 0.05", "test_warp::test_true_depth_and_pose", 0.97, "min"),
    ("straight lines: residual px", "test_rectify::test_straight_lines", 0.05, "max"),
]


def measure() -> dict[str, float]:
    import torch

    sys.path.insert(0, str(ROOT / "tests"))
    from test_learn import RECOVERY_STEPS, recover
    from test_rectify import EUCM, F64, Pinhole, line_residual, remap_maps, render_lines
    from unicam.synthetic import reference_camera, render_sequence
    from unicam.warp import synthesize

    values = {}
    for model in ("ucm", "eucm", "ds"):
        steps = RECOVERY_STEPS[model]
        values[f"recover {model}: mapping error px"] = recover(model, (96, 64), 10, steps)[1]
    means, shares = [], []
    for model in ("pinhole", "ucm", "eucm", "ds"):
        camera = reference_camera(model, (96, 64)).to(torch.float32)
        seq = render_sequence(camera, frames=3, seed=1, supersample=4)
        for source in (0, 2):
            T = seq.relative_pose(source, 1).float()[None]
            warped, valid = synthesize(
                seq.images[source : source + 1], seq.depth[1:2], T, camera, camera, kind="range"
            )
            valid = valid & seq.valid[1:2]
            error = (warped - seq.images[1:2]).abs()[valid]
            means.append(float(error.mean()))
            shares.append(float((error < 0.05).float().mean()))
    values["warp true depth+pose: mean error"] = max(means)
    values["warp true depth+pose: share < 0.05"] = min(shares)
    import cv2

    src = EUCM(300.0, 300.0, 319.5, 239.5, 0.62, 1.1, size=(640, 480), dtype=F64)
    fisheye = render_lines(src, (640, 480))
    map_x, map_y, _ = remap_maps(src, Pinhole(240.0, 240.0, 319.5, 239.5, size=(640, 480)))
    rectified = cv2.remap(
        fisheye, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=255
    )
    columns = [int(round(319.5 + 60 * k)) for k in (-3, -1, 1, 3)]
    values["straight lines: residual px"] = line_residual(rectified[60:420], columns, axis=1)
    return values


def configurations(quick: bool) -> list[tuple[int, str | None]]:
    if quick:
        return [(2, None)]
    return [(threads, isa) for threads in (1, 2) for isa in (None, "avx2", "default")]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--child", nargs=2, metavar=("THREADS", "ISA"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        import torch

        torch.set_num_threads(int(args.child[0]))
        print(json.dumps(measure()))
        return 0
    columns, results = [], []
    for threads, isa in configurations(args.quick):
        env = dict(os.environ)
        env.pop("ATEN_CPU_CAPABILITY", None)
        if isa:
            env["ATEN_CPU_CAPABILITY"] = isa
        label = f"{threads}t/{isa or 'native'}"
        print(f"measuring {label} ...", file=sys.stderr, flush=True)
        out = subprocess.run(
            [sys.executable, __file__, "--child", str(threads), isa or "native"],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        columns.append(label)
        results.append(json.loads(out.strip().splitlines()[-1]))
        print(f"{label}: {json.dumps(results[-1])}", file=sys.stderr, flush=True)
    print("| quantity | test | threshold | " + " | ".join(columns) + " | worst | margin |")
    print("|---|---|---|" + "---|" * len(columns) + "---|---|")
    for name, test, threshold, kind in QUANTITIES:
        values = [r[name] for r in results]
        worst = max(values) if kind == "max" else min(values)
        margin = threshold / worst if kind == "max" else worst / threshold
        cells = " | ".join(f"{v:.4g}" for v in values)
        bound = f"< {threshold:g}" if kind == "max" else f"> {threshold:g}"
        print(f"| {name} | {test} | {bound} | {cells} | {worst:.4g} | {margin:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
