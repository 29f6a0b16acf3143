"""Self-calibration on synthetic sequences: the full trainer, intrinsics from the image size only.

For each model (UCM, EUCM, DS) the room is rendered through the model's EuRoC reference camera
(resized to the training size) and ``examples/selfcalib_euroc.py`` learns depth, pose and the
intrinsics from the frames alone, initialised from the image size (fx = fy = (W + H) / 2,
centre, alpha 0.5, beta 1, xi 0, at the reference camera's own 752 x 480, where its pixels are
square, and resized to the training size). Printed: a markdown table of the parameter errors, the
mapping error against the truth and the wall time per model.

    python benchmarks/selfcalib_synthetic.py                       # --preset cpu, 3 models
    python benchmarks/selfcalib_synthetic.py --models ds --epochs 4 --out runs/bench

Every other option is passed to the trainer as it is (``--size``, ``--batch-size``, ...).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))

# The trainer's CPU preset (2 cores, about 10 minutes per model); on a GPU pass the paper's
# settings instead: --preset paper (384x256, batch 16, 50 epochs, width 32).
# --init size: this table is the learned route alone (the trainer's default start is the
# geometric calibrator's camera; benchmarks/selfcalib_routes.py compares the two).
DEFAULTS = ["--preset", "cpu", "--quiet", "--init", "size"]


def load_trainer():
    """examples/selfcalib_euroc.py as a module (a script, not part of unicam; it puts its own
    package, examples/selfcalib/, on sys.path)."""
    path = os.path.join(HERE, os.pardir, "examples", "selfcalib_euroc.py")
    spec = importlib.util.spec_from_file_location("selfcalib_euroc", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", default="ucm,eucm,ds")
    parser.add_argument("--out", default="runs/selfcalib_synthetic")
    args, passthrough = parser.parse_known_args(argv)
    trainer = load_trainer()
    rows = []
    for model in args.models.split(","):
        out = os.path.join(args.out, model)
        start = time.time()
        report = trainer.train(DEFAULTS + passthrough + ["--model", model, "--out", out])
        entry = report["sequences"]["synthetic"]
        rows.append(
            {
                "model": model,
                "errors": entry["parameter_errors"],
                "mapping_error_px": entry["mapping_error_px"],
                "wall_s": time.time() - start,
                "size": report["size"],
                "steps": report["steps"],
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    print()
    print(
        "| model | size | steps | parameter errors (learned - true) | mapping error | wall time |"
    )
    print("|---|---|---|---|---|---|")
    for row in rows:
        errors = ", ".join(f"{k} {v:+.3g}" for k, v in row["errors"].items())
        size = "x".join(map(str, row["size"]))
        print(
            f"| {row['model']} | {size} | {row['steps']} | {errors} | "
            f"{row['mapping_error_px']:.3f} px | {row['wall_s']:.0f} s |"
        )
    return rows


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
