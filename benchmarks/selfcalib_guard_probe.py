"""The guard on a finished (or running) trainer run: what each way of re-solving the held-out
tracks rates every epoch's camera, and which camera each would keep.

Rebuilds the trainer's geometric start and guard on the run's synthetic sequence (a run of
``benchmarks/selfcalib_routes.py``: the folder's name, ``SEQUENCE_ROUTE``, says which of its
sequences) and, for the size guess (epoch 0, the learned route's start) and each epoch's camera
of the run's ``intrinsics.csv``, prints the mapping error and the guard's error two ways:

- ``fixed``: the keyframe poses held at the calibrator's, only the held-out points re-solved
  (the trainer's guard, ``Guard(poses="fixed")``);
- ``solved``: poses and points re-solved at every camera (the guard of stop 25).

Then the camera each guard keeps (its lowest error), the one a reference would keep (the lowest
mapping error) and how far apart they are. ``--groups`` adds, for a DS run, the same with one
group of each camera's parameters set to the truth (focal lengths; principal point; xi and
alpha; all three), which shows why the two guards rank differently.

    python benchmarks/selfcalib_guard_probe.py runs/drift36/room_learned
    python benchmarks/selfcalib_guard_probe.py runs/drift36/ucm_learned --every 3

Minutes on one core (the calibrator, then 2 solves per camera).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "examples"))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

from selfcalib.cameras import build_cameras  # noqa: E402
from selfcalib.cli import arguments  # noqa: E402
from selfcalib.data import build_sequences  # noqa: E402
from selfcalib.geometry import start_from_geometry  # noqa: E402
from selfcalib_routes import SEQUENCES, reference_file  # noqa: E402

from unicam import MODELS  # noqa: E402
from unicam.convert import mapping_error  # noqa: E402

GROUPS = {
    "focal := truth": ["fx", "fy"],
    "principal point := truth": ["cx", "cy"],
    "shape := truth": ["xi", "alpha", "beta"],
    "focal, shape := truth": ["fx", "fy", "xi", "alpha", "beta"],
}
MODES = ("fixed", "solved")


def rate(guard, camera, mode: str) -> float:
    guard.poses = mode
    return guard.error(camera)[0]


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", help="a run folder of selfcalib_routes.py (SEQUENCE_ROUTE)")
    parser.add_argument("--every", type=int, default=1, help="rate every N-th epoch only")
    parser.add_argument("--groups", action="store_true", help="the parameter-group table")
    options = parser.parse_args(argv)
    torch.set_num_threads(1)
    folder = os.path.normpath(options.run)
    sequence_name = os.path.basename(folder).split("_")[0]
    if sequence_name not in SEQUENCES:
        raise SystemExit(f"run: the folder's name should start with one of {sorted(SEQUENCES)}")
    argv = ["--preset", "cpu", "--init", "size", "--out", folder, *SEQUENCES[sequence_name]]
    args = arguments(argv + reference_file(os.path.dirname(folder), sequence_name))
    (sequence,) = build_sequences(args)
    truth = sequence.truth.to(torch.float64)
    model = MODELS[args.model]
    start = start_from_geometry(sequence, model, log=lambda *a: None)
    guard = start.guard
    size_guess = build_cameras(args, [sequence])[sequence.name].camera(sequence.size)
    with open(os.path.join(folder, "intrinsics.csv")) as file:
        rows = list(csv.DictReader(file))
    cameras = [(0, size_guess)] + [
        (
            int(row["epoch"]),
            model.from_params(
                torch.tensor([float(row[n]) for n in model.param_names], dtype=torch.float64),
                sequence.size,
            ),
        )
        for row in rows
        if int(row["epoch"]) % options.every == 0
    ]

    def mapping(camera) -> float:
        return float(mapping_error(camera, truth, sequence.size))

    calibrated = start.camera.to(torch.float64)
    print(
        f"{sequence_name}: {args.model}, calibrator {mapping(calibrated):.4f} px "
        f"(reliable {start.report['reliable']}), {guard.tracks} held-out tracks\n"
    )
    print("| epoch | mapping error | guard, poses fixed | guard, poses solved |")
    print("|---|---|---|---|")
    table = []
    for name, camera in [("truth", truth), ("calibrator", calibrated)] + cameras:
        entry = {"epoch": name, "mapping_px": mapping(camera)}
        entry.update({mode: rate(guard, camera, mode) for mode in MODES})
        table.append(entry)
        print(
            f"| {name} | {entry['mapping_px']:.3f} | {entry['fixed']:.4f} | {entry['solved']:.4f} |"
        )
    epochs = [e for e in table if isinstance(e["epoch"], int)]
    best = min(epochs, key=lambda e: e["mapping_px"])
    print(f"\nreference keeps epoch {best['epoch']}: {best['mapping_px']:.3f} px")
    for mode in MODES:
        kept = min(epochs, key=lambda e: e[mode])
        print(
            f"guard ({mode} poses) keeps epoch {kept['epoch']}: {kept['mapping_px']:.3f} px, "
            f"{kept['mapping_px'] - best['mapping_px']:+.3f} px from the reference's"
        )
    if options.groups:
        names = model.param_names
        print("\nmapping error / guard fixed / guard solved (px), one group set to the truth:\n")
        print("| epoch | as learned | " + " | ".join(GROUPS) + " |")
        print("|---|---|" + "---|" * len(GROUPS))
        for epoch, camera in cameras[1:]:
            cells = []
            for group in [[], *GROUPS.values()]:
                params = camera.params.to(torch.float64).clone()
                for parameter in group:
                    if parameter in names:
                        params[names.index(parameter)] = truth.params[names.index(parameter)]
                changed = model.from_params(params, sequence.size)
                cells.append(
                    f"{mapping(changed):.2f} / {rate(guard, changed, 'fixed'):.3f}"
                    f" / {rate(guard, changed, 'solved'):.3f}"
                )
            print(f"| {epoch} | " + " | ".join(cells) + " |")
    return table


if __name__ == "__main__":
    main()
