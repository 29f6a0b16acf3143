"""Training speed of the reference trainer at the paper's setting: steps per second and peak GPU memory.

Runs ``examples/selfcalib_euroc.py`` at Fang et al.'s setting (384 x 256, batch 16, network
width 32, DS intrinsics, the synthetic room) for a short fixed number of steps on every device
asked for, and prints a markdown table with each device's steps per second, its speed relative
to the first device in the same run, and on CUDA the peak memory that PyTorch allocated (the
paper reports about 6 GB at this setting with its ResNet-18 networks).

    python benchmarks/selfcalib_speed.py                        # cpu, and cuda when present
    python benchmarks/selfcalib_speed.py --devices cuda --steps 50

Every other option is passed to the trainer as it is (``--size``, ``--batch-size``, ...). The
first step of each device (allocation, kernel selection) is left out of the rate.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from selfcalib_synthetic import load_trainer  # noqa: E402

PAPER = ["--preset", "paper", "--model", "ds", "--size", "384x256", "--batch-size", "16"]


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    default = "cpu,cuda" if torch.cuda.is_available() else "cpu"
    parser.add_argument("--devices", default=default, help=f"comma-separated (default {default})")
    parser.add_argument("--steps", type=int, default=6, help="steps per device (default 6)")
    parser.add_argument("--cpu-steps", type=int, help="steps on the cpu (default: --steps)")
    parser.add_argument("--frames", type=int, default=40, help="synthetic frames to render")
    args, passthrough = parser.parse_known_args(argv)
    cpu_steps = args.cpu_steps or args.steps
    if min(args.steps, cpu_steps) < 2:
        parser.error("--steps and --cpu-steps must be at least 2: the first step is not timed")
    trainer = load_trainer()
    rows = []
    for device in args.devices.split(","):
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise SystemExit(f"--devices {device}: CUDA is not available here")
        with tempfile.TemporaryDirectory() as out:
            report = trainer.train(
                PAPER
                + ["--epochs", "1"]
                + ["--steps-per-epoch", str(cpu_steps if device == "cpu" else args.steps)]
                + ["--frames", str(args.frames), "--quiet"]
                + passthrough
                + ["--device", device, "--out", out]
            )
        name = torch.cuda.get_device_name(device) if device.startswith("cuda") else "cpu"
        rows.append(
            {
                "device": device,
                "name": name,
                "threads": torch.get_num_threads(),
                "size": report["size"],
                "steps": report["steps"],
                "steps_per_second": report["steps_per_second"],
                "peak_gpu_memory_bytes": report["peak_gpu_memory_bytes"],
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    print()
    print("| device | size | steps timed | steps/s | vs first row | peak GPU memory |")
    print("|---|---|---:|---:|---:|---:|")
    first = rows[0]["steps_per_second"]
    for row in rows:
        size = "x".join(map(str, row["size"]))
        memory = row["peak_gpu_memory_bytes"]
        memory = f"{memory / 2**30:.2f} GiB" if memory is not None else "-"
        threads = f"{row['threads']} thread" + ("s" if row["threads"] > 1 else "")
        label = row["name"] if row["device"] != "cpu" else f"cpu ({threads})"
        print(
            f"| {label} | {size} | {row['steps'] - 1} | {row['steps_per_second']:.3g} | "
            f"{row['steps_per_second'] / first:.2f}x | {memory} |"
        )
    return rows


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
