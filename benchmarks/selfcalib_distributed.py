"""The trainer on one process and on several (torchrun, DDP): same global batch, numbers side by side.

Runs ``examples/selfcalib_euroc.py`` with one global batch on one process (one thread, then
all the threads asked for) and under ``torchrun --standalone --nproc_per_node N`` (one thread
a process), and prints a markdown table: processes, threads, the per-process batch, steps,
seconds per step (after the first; epoch bookkeeping included) and its ratio to the first
row, the final loss, the learned parameters, the largest parameter difference from the first
row, and the mapping error against the truth. On a CPU the point is that the numbers agree
(expect no speed-up from processes sharing the same cores); on a multi-GPU node pass
``--device cuda`` to measure the speed-up.

    python benchmarks/selfcalib_distributed.py                        # DS, --preset cpu, 20 steps
    python benchmarks/selfcalib_distributed.py --nproc 2,4 --local-bn --epochs 3

Every other option goes to the trainer (``--model``, ``--batch-size`` (global), ``--data`` ...).
On a machine shared with other work, run it with ``OMP_WAIT_POLICY=PASSIVE``: threads that
spin while waiting for a descheduled peer made a 2-thread run 15 times slower under a load
of 16 on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRAINER = os.path.join(ROOT, "examples", "selfcalib_euroc.py")
DEFAULTS = ["--preset", "cpu", "--model", "ds", "--frames", "40", "--epochs", "2"]
DEFAULTS += ["--steps-per-epoch", "10", "--quiet"]


def run(out: str, passthrough: list[str], processes: int, threads: int, extra=()) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), PYTHONHASHSEED="0", MPLBACKEND="Agg")
    launcher = []
    if processes > 1:
        launcher = ["-m", "torch.distributed.run", "--standalone"]
        launcher += ["--nproc_per_node", str(processes)]
    command = [sys.executable, *launcher, TRAINER, *DEFAULTS, *passthrough, *extra, "--out", out]
    with tempfile.TemporaryDirectory() as cwd:
        subprocess.run(command, cwd=cwd, env=env, check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(out, "report.json")) as file:
        report = json.load(file)
    report["threads"], report["label"] = threads, " ".join(extra)
    return report


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nproc", default="2", help="process counts for torchrun (default 2)")
    parser.add_argument("--threads", type=int, default=2, help="threads of the 1-process peer")
    parser.add_argument(
        "--local-bn", action="store_true", help="also run --batch-norm local (per process)"
    )
    parser.add_argument("--out", default=None, help="keep the runs here (default: temporary)")
    args, passthrough = parser.parse_known_args(argv)
    reports = []
    with tempfile.TemporaryDirectory() as scratch:
        out = os.path.abspath(args.out or scratch)
        plan = [(1, 1, ())] + ([(1, args.threads, ())] if args.threads > 1 else [])
        for n in map(int, args.nproc.split(",")):
            plan.append((n, 1, ()))
            if args.local_bn:
                plan.append((n, 1, ("--batch-norm", "local")))
        for index, (processes, threads, extra) in enumerate(plan):
            folder = os.path.join(out, f"{index}_{processes}x{threads}")
            reports.append(run(folder, passthrough, processes, threads, extra))
            print(json.dumps({k: reports[-1][k] for k in ("world_size", "threads", "label", "steps", "steps_per_second", "final_loss")}), flush=True)  # fmt: skip
    first = reports[0]
    print()
    print(
        "| processes x threads | batch per process | steps | s / step | vs first row | "
        "final loss | learned parameters | largest difference from the first row | "
        "mapping error |"
    )
    print("|---|---:|---:|---:|---:|---:|---|---:|---:|")
    for report in reports:
        rate = report["steps_per_second"]
        seconds = 1 / rate if rate else float("nan")
        ratio = seconds * first["steps_per_second"]
        label = f"{report['world_size']} x {report['threads']}" + (
            f" ({report['label']})" if report["label"] else ""
        )
        for name, entry in report["sequences"].items():
            params = entry["parameters"]
            reference = first["sequences"][name]["parameters"]
            shown = ", ".join(f"{k} {v:.5g}" for k, v in params.items())
            largest = max(abs(params[k] - reference[k]) for k in params)
            error = entry.get("mapping_error_px")
            error = f"{error:.4f} px" if error is not None else "-"
            print(
                f"| {label} | {report['per_rank_batch']} | {report['steps']} | {seconds:.3f} | "
                f"{ratio:.2f} | {report['final_loss']:.6f} | {name}: {shown} | {largest:.2g} | "
                f"{error} |"
            )
    return reports


if __name__ == "__main__":
    main()
