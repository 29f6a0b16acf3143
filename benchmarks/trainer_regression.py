"""Bit-for-bit regression check of the reference trainer: run short configurations, compare to a reference.

Refactoring the trainer (examples/selfcalib_euroc.py and its package) must not change a single
bit of what it computes on one machine. This script runs a few 30-step configurations of the
trainer, each in a fresh process started from a scratch working directory (so the entry point
is also checked to work from anywhere), and either writes what they produced as the reference
or compares a new run with it: report.json (all but the timings), intrinsics.csv,
calibration.json and every tensor and value of the final checkpoint (networks, cameras,
optimiser, scheduler, history), all exactly. Fields the trainer gained since the reference was
written are listed, not compared; fields it lost are differences.

    python benchmarks/trainer_regression.py --write runs/regression    # before a change
    python benchmarks/trainer_regression.py --check runs/regression    # after it
    python benchmarks/trainer_regression.py --check runs/regression --torchrun  # 1 process

A reference holds only for the machine, torch build, instruction set (ATEN_CPU_CAPABILITY) and
thread count it was written with (recorded in its meta.json, checked before comparing): float
sums in another order differ in the last bits, and training amplifies them.

Configurations (``--configs``, comma-separated, default all):

- ``synthetic``: ``--preset cpu``, DS, the built-in room (40 frames), 3 epochs of 10 steps.
- ``oracle-depth``: the same with ``--oracle depth``.
- ``euroc-init``: two EuRoC folders rendered through two UCM cameras, read from files, one
  camera per sequence, scored against seq_a's reference, started from a perturbed
  prior (``--init``: the intrinsics frozen for the first epoch), 3 epochs of 10 steps.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile

import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRAINER = os.path.join(ROOT, "examples", "selfcalib_euroc.py")
TIMINGS = ("wall_time_s", "steps_per_second")
# The trainer's start changed default (--init geometry, with the guard) after the references
# of the split were written: --init size keeps the synthetic configurations on the path they
# check (the size guess, no guard), which the new default leaves as it was.
SHORT = ["--epochs", "3", "--steps-per-epoch", "10", "--quiet"]
OLD_START = ["--init", "size"]
CONFIGS = {
    "synthetic": ["--preset", "cpu", "--model", "ds", "--frames", "40", *SHORT, *OLD_START],
    "oracle-depth": ["--preset", "cpu", "--model", "ds", "--frames", "40", "--oracle", "depth"]
    + SHORT
    + OLD_START,
    "euroc-init": [
        "--model",
        "ucm",
        "--size",
        "64x48",
        "--batch-size",
        "2",
        "--width",
        "8",
        "--lr",
        "1e-3",
        "--lr-intrinsics",
        "2e-2",
        *SHORT,
    ],  # fmt: skip
}


def euroc_data(folder: str) -> list[str]:
    """Two EuRoC folders (UCM cameras of two shapes), their references and a perturbed prior."""
    from unicam import UCM, io
    from unicam.synthetic import render_sequence, write_euroc

    cameras = {
        "seq_a": UCM(50.0, 49.0, 31.0, 23.5, 0.62, size=(64, 48)),
        "seq_b": UCM(44.0, 45.0, 32.5, 24.0, 0.55, size=(64, 48)),
    }
    argv = []
    for seed, (name, camera) in enumerate(cameras.items()):
        root = os.path.join(folder, name)
        if not os.path.isdir(root):
            write_euroc(render_sequence(camera, frames=12, seed=seed, supersample=2), root)
        argv += ["--data", root]
    # One reference for both (seq_b is scored against seq_a's camera): the flag as it was.
    argv += ["--reference", os.path.join(folder, "seq_a", "mav0", "cam0", "calibration.json")]
    prior = UCM(55.0, 53.0, 30.0, 22.0, 0.58, size=(64, 48))
    io.save(os.path.join(folder, "prior.json"), prior)
    return argv + ["--init", os.path.join(folder, "prior.json")]


def run(name: str, out: str, data: str, threads: int, launcher: list[str]) -> None:
    argv = CONFIGS[name] + (euroc_data(data) if name == "euroc-init" else [])
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), PYTHONHASHSEED="0", MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as cwd:  # the entry point must work from anywhere
        command = [sys.executable, *launcher, TRAINER, *argv, "--out", out]
        subprocess.run(command, cwd=cwd, env=env, check=True)


def meta(threads: int) -> dict:
    return {
        "torch": torch.__version__,
        "machine": platform.machine(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "threads": threads,
    }


def _compare(a, b, where: str, problems: list[str]) -> None:
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        same = (
            isinstance(a, torch.Tensor)
            and isinstance(b, torch.Tensor)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and torch.equal(a, b)
        )
        if not same:
            detail = ""
            if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.shape == b.shape:
                detail = f" (largest difference {(a.double() - b.double()).abs().max().item():.3g})"
            problems.append(f"{where}: tensors differ{detail}")
    elif isinstance(a, dict) and isinstance(b, dict):
        if set(a) - set(b):
            problems.append(f"{where}: missing keys {sorted(set(a) - set(b), key=str)}")
        if set(b) - set(a):  # a field added since the reference: reported, not a difference
            print(f"  {where}: new keys {sorted(set(b) - set(a), key=str)} (not compared)")
        for key in set(a) & set(b):
            _compare(a[key], b[key], f"{where}.{key}", problems)
    elif isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            problems.append(f"{where}: lengths {len(a)} and {len(b)}")
        for index, (x, y) in enumerate(zip(a, b, strict=False)):
            _compare(x, y, f"{where}[{index}]", problems)
    elif a != b:
        problems.append(f"{where}: {a!r} != {b!r}")


def outputs(folder: str) -> dict:
    """What a run produced, less what may change between identical runs (timings, paths)."""
    with open(os.path.join(folder, "report.json")) as file:
        report = json.load(file)
    for key in TIMINGS:
        report.pop(key, None)
    checkpoint = torch.load(os.path.join(folder, "checkpoint.pt"), weights_only=False)
    checkpoint.pop("args", None)  # holds --out and the data paths
    result = {"report": report, "checkpoint": checkpoint}
    for name in ("intrinsics.csv", "calibration.json"):
        with open(os.path.join(folder, name)) as file:
            result[name] = file.read()
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", metavar="DIR", help="write the reference into DIR")
    mode.add_argument("--check", metavar="DIR", help="compare with the reference in DIR")
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument(
        "--torchrun",
        action="store_true",
        help="run the new outputs under torchrun with one process (it must change nothing)",
    )
    args = parser.parse_args(argv)
    names = args.configs.split(",")
    unknown = [n for n in names if n not in CONFIGS]
    if unknown:
        parser.error(f"--configs: unknown {unknown}; known: {', '.join(CONFIGS)}")
    reference = os.path.abspath(args.write or args.check)
    if args.write:
        os.makedirs(reference, exist_ok=True)
        with open(os.path.join(reference, "meta.json"), "w") as file:
            json.dump(meta(args.threads), file, indent=2)
        for name in names:
            run(
                name,
                os.path.join(reference, name),
                os.path.join(reference, "data"),
                args.threads,
                [],
            )
            print(f"{name}: reference written to {os.path.join(reference, name)}", flush=True)
        return 0
    with open(os.path.join(reference, "meta.json")) as file:
        recorded = json.load(file)
    if recorded != meta(args.threads):
        print(f"the reference was written with {recorded}, this run has {meta(args.threads)}")
        return 2
    failures = 0
    with tempfile.TemporaryDirectory() as scratch:
        for name in names:
            out = os.path.join(scratch, name)
            launcher = ["-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "1"]
            run(
                name,
                out,
                os.path.join(scratch, "data"),
                args.threads,
                launcher if args.torchrun else [],
            )
            problems: list[str] = []
            _compare(outputs(os.path.join(reference, name)), outputs(out), name, problems)
            if problems:
                failures += 1
                print(f"{name}: DIFFERS from the reference")
                for line in problems[:20]:
                    print(f"  {line}")
            else:
                print(
                    f"{name}: identical to the reference (report, history, calibration, checkpoint)"
                )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
