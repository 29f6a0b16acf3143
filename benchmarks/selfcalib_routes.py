"""The trainer's routes side by side: the main job (the geometric calibrator's start, refined,
with the guard), the learned route alone from the size guess, and what the guard keeps.

Each row is one run of ``examples/selfcalib_euroc.py --preset cpu`` in its own process (one
thread; ``--jobs`` of them side by side) on one synthetic sequence:

- ``room``: the built-in room through the EuRoC DS reference camera (the main job's).
- ``eucm``: another camera and motion, rendered here: EUCM (alpha 0.62, beta 1.15, fx 52,
  principal point off centre), faster rotation (``--rotation 0.08``), less translation.
- ``ucm``: UCM (alpha 0.55, fx 75), slower rotation (``--rotation 0.04``), more translation
  (``--translation 0.06``), another seed (another room and trajectory).
- ``eucmslow``: ``eucm``'s camera and room, slower (``--rotation 0.05 --translation 0.04``):
  the calibrator reconstructs every keyframe here, where on ``eucm`` it is flagged.

Routes (``--routes``): ``main`` (the trainer's defaults), ``learned`` (``--init size``, the
guard on to watch it: the camera it keeps is reported beside the last epoch's), and the
learned route's variants ``pairs`` (``--pose-source frames``: per-frame pose parameters),
``gap2`` (``--frame-gap 2``), ``rot`` (``--rotation-scale 0.02``) and ``oracle`` (``--oracle
pose``: the true poses, the ceiling of any pose from geometry).

Printed: a markdown table with, per run, the mapping error of the camera the learned stage
started from, of the last epoch's and of the camera written (the guard's pick where the
guard is on), the best epoch by mapping error (what a reference would pick) and how far the
guard's pick is from it, and the wall and CPU time. ``--reuse`` reads runs already in OUT.

    python benchmarks/selfcalib_routes.py                              # every row: hours
    python benchmarks/selfcalib_routes.py --sequences room --routes main,learned --jobs 2
    python benchmarks/selfcalib_routes.py --reuse --out runs/routes    # the table only

Other options go to the trainer (``--epochs 6``, ...).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRAINER = os.path.join(ROOT, "examples", "selfcalib_euroc.py")

SEQUENCES = {
    "room": ["--model", "ds"],
    "eucm": ["--model", "eucm", "--rotation", "0.08", "--translation", "0.03", "--seed", "1"],
    "ucm": ["--model", "ucm", "--rotation", "0.04", "--translation", "0.06", "--seed", "2"],
    "eucmslow": ["--model", "eucm", "--rotation", "0.05", "--translation", "0.04", "--seed", "1"],
}
CAMERAS = {  # the cameras the rendered sequences are seen through (room: the trainer's own)
    "eucm": ("EUCM", [52.0, 53.0, 65.0, 46.0, 0.62, 1.15]),
    "ucm": ("UCM", [75.0, 74.0, 62.0, 49.5, 0.55]),
}
CAMERAS["eucmslow"] = CAMERAS["eucm"]  # the same camera, slower motion
ROUTES = {
    "main": [],
    "learned": ["--init", "size", "--guard", "on"],
    "pairs": ["--init", "size", "--guard", "on", "--pose-source", "frames"],
    "gap2": ["--init", "size", "--guard", "on", "--frame-gap", "2"],
    "rot": ["--init", "size", "--guard", "on", "--rotation-scale", "0.02"],
    "oracle": ["--init", "size", "--guard", "on", "--oracle", "pose"],
}


def reference_file(out: str, sequence: str) -> list[str]:
    if sequence not in CAMERAS:
        return []
    import torch

    import unicam
    from unicam import io

    name, values = CAMERAS[sequence]
    path = os.path.join(out, f"{sequence}_truth.json")
    camera = getattr(unicam, name)(*values, size=(128, 96), dtype=torch.float64)
    io.save(path, camera)
    return ["--reference", path]


def run(out: str, sequence: str, route: str, passthrough: list[str]) -> dict:
    folder = os.path.join(out, f"{sequence}_{route}")
    argv = ["--preset", "cpu", "--quiet", "--out", folder]
    argv += SEQUENCES[sequence] + reference_file(out, sequence) + ROUTES[route] + passthrough
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONHASHSEED="0", MPLBACKEND="Agg")
    os.makedirs(folder, exist_ok=True)
    start = time.time()
    with open(os.path.join(folder, "log.txt"), "w") as log:
        process = subprocess.Popen([sys.executable, TRAINER, *argv], env=env, stdout=log,
                                   stderr=subprocess.STDOUT)  # fmt: skip
        _, status, usage = os.wait4(process.pid, 0)  # this run's own CPU time
    wall = time.time() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{sequence} {route} failed: see {folder}/log.txt")
    with open(os.path.join(folder, "timing.json"), "w") as file:
        json.dump({"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "argv": argv}, file)
    return row(out, sequence, route)


def row(out: str, sequence: str, route: str) -> dict:
    folder = os.path.join(out, f"{sequence}_{route}")
    with open(os.path.join(folder, "report.json")) as file:
        report = json.load(file)
    with open(os.path.join(folder, "intrinsics.csv")) as file:
        history = list(csv.DictReader(file))
    timing = {}
    if os.path.isfile(os.path.join(folder, "timing.json")):
        with open(os.path.join(folder, "timing.json")) as file:
            timing = json.load(file)
    name = next(iter(report["sequences"]))
    start = report["start"][name]
    curve = [(0, start["mapping_error_px"])] + [
        (int(r["epoch"]), float(r["mapping_error_px"])) for r in history
    ]
    best_epoch, best = min(curve, key=lambda item: item[1])
    last = report.get("final_learned", report["sequences"])[name]["mapping_error_px"]
    guard = report.get("guard", {}).get(name)
    return {
        "sequence": sequence,
        "route": route,
        "start_px": start["mapping_error_px"],
        "last_px": last,
        "written_px": report["sequences"][name]["mapping_error_px"],
        "kept_epoch": guard["kept_epoch"] if guard else None,
        "best_epoch": best_epoch,
        "best_px": best,
        "steps": report["steps"],
        "calibrator_s": start.get("geometry", {}).get("seconds"),
        "wall_s": timing.get("wall_s", report["wall_time_s"]),
        "cpu_s": timing.get("cpu_s"),
    }


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sequences", default=",".join(SEQUENCES))
    parser.add_argument("--routes", default="main,learned")
    parser.add_argument("--out", default="runs/routes")
    parser.add_argument("--jobs", type=int, default=1, help="runs side by side")
    parser.add_argument("--reuse", action="store_true", help="read the runs already in OUT")
    args, passthrough = parser.parse_known_args(argv)
    os.makedirs(args.out, exist_ok=True)
    todo = [(s, r) for s in args.sequences.split(",") for r in args.routes.split(",")]
    if args.reuse:
        rows = [row(args.out, s, r) for s, r in todo]
    else:
        with ThreadPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(lambda job: run(args.out, *job, passthrough), todo))
    print(
        "| sequence | route | steps | start | last epoch | written | guard kept | best epoch "
        "(reference) | kept - best | calibrator | wall | CPU |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        kept = f"epoch {r['kept_epoch']}" if r["kept_epoch"] is not None else "-"
        gap = f"{r['written_px'] - r['best_px']:+.3f} px" if r["kept_epoch"] is not None else "-"
        calibrator = f"{r['calibrator_s']:.0f} s" if r["calibrator_s"] else "-"
        cpu = f"{r['cpu_s']:.0f} s" if r["cpu_s"] else "-"
        print(
            f"| {r['sequence']} | {r['route']} | {r['steps']} | {r['start_px']:.3f} px | "
            f"{r['last_px']:.3f} px | {r['written_px']:.3f} px | {kept} | epoch "
            f"{r['best_epoch']}: {r['best_px']:.3f} px | {gap} | {calibrator} | "
            f"{r['wall_s']:.0f} s | {cpu} |"
        )
    return rows


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
