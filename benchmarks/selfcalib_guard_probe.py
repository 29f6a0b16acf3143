"""Why the guard ranks cameras pixels off the truth differently from the mapping error.

Rebuilds the trainer's guard on the built-in room (``--preset cpu``'s sequence: DS, 100
frames at 128 x 96, rotation 0.06, translation 0.05, seed 0; the same guard as the trainer's,
so its numbers match ``intrinsics.csv``'s ``guard_px``) and, for each epoch's camera of a run's
``intrinsics.csv``, prints the mapping error and the guard's error (held-out tracks
re-solved with 15, 60 and 200 Levenberg-Marquardt iterations), then the same with one group
of the camera's parameters set to the truth (focal lengths; principal point; xi and alpha;
focal lengths, xi and alpha).

    python benchmarks/selfcalib_guard_probe.py runs/drift36/room_learned/intrinsics.csv

A run on the room with ``--model ds`` (any route) gives the cameras; minutes on one core.
"""

from __future__ import annotations

import csv
import os
import sys

import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "examples"))
sys.path.insert(0, ROOT)

from selfcalib.data import synthetic_sequence  # noqa: E402
from selfcalib.geometry import start_from_geometry  # noqa: E402

from unicam import DS  # noqa: E402
from unicam.convert import mapping_error  # noqa: E402
from unicam.synthetic import reference_camera  # noqa: E402

SIZE = (128, 96)
GROUPS = {
    "focal := truth": [0, 1],
    "principal point := truth": [2, 3],
    "xi, alpha := truth": [4, 5],
    "focal, xi, alpha := truth": [0, 1, 4, 5],
}


def main(path: str) -> None:
    torch.set_num_threads(1)
    truth = reference_camera("ds", SIZE).to(torch.float64)
    guard = start_from_geometry(synthetic_sequence(truth, SIZE, 100, 0, 0.06, 0.05), DS).guard
    with open(path) as file:
        cameras = [
            (
                f"epoch {row['epoch']}",
                DS.from_params(torch.tensor([float(row[n]) for n in DS.param_names]), SIZE),
            )
            for row in csv.DictReader(file)
        ]

    def score(camera) -> str:
        return f"{float(mapping_error(camera, truth, SIZE)):.3f}"

    print("| camera | mapping error | guard, 15 iterations | 60 | 200 |")
    print("|---|---|---|---|---|")
    for name, camera in [("truth", truth)] + cameras:
        errors = []
        for iterations in (15, 60, 200):
            guard.iterations = iterations
            errors.append(f"{guard.error(camera)[0]:.4f}")
        print(f"| {name} | {score(camera)} | " + " | ".join(errors) + " |")
    guard.iterations = 15
    print("\nmapping error / guard (px), one group of parameters set to the truth:\n")
    print("| camera | as learned | " + " | ".join(GROUPS) + " |")
    print("|---|---|" + "---|" * len(GROUPS))
    for name, camera in cameras:
        cells = []
        for indices in [None, *GROUPS.values()]:
            params = camera.params.to(torch.float64).clone()
            if indices is not None:
                params[indices] = truth.params[indices]
            changed = DS.from_params(params, SIZE)
            cells.append(f"{score(changed)} / {guard.error(changed)[0]:.3f}")
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1])
