"""What handling the whole float range costs on ordinary inputs: this checkout against another.

    python benchmarks/range_cost.py --base /path/to/a/checkout/of/the/previous/commit
    python benchmarks/range_cost.py --base ../main --rounds 9 --sizes 1000 1000000

Issue 13 made projection exact for points near the float maximum and down to subnormals (a
power-of-two rescaling where needed) and unprojection finite for every finite pixel, and asked
for no measurable cost on ordinary inputs. This script times, for each model, ``project`` and
``unproject`` (eager, and the forward + backward pass; ``--compiled`` adds torch.compile) on the
inputs of benchmarks/run.py (rays of pixels over the image, at depths 1 to 10: all valid, as
in a training batch) and, as a second case, on points of which a third lie behind the camera
(a mask with invalid entries, where the eager path looks at the invalid ones).

Each checkout runs in its own worker process (two versions of one package cannot share a
process), the workers take turns, round after round, and each call's best time over all rounds
counts: load from other processes only ever slows a call down. The table gives both and their
ratio (above 1: this checkout is slower).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
MODELS = ("pinhole", "ucm", "eucm", "ds", "kb4", "radtan")
OPS = ("project", "unproject", "project fwd+bwd", "unproject fwd+bwd")


def worker(root: str, sizes: list[int], sample: float, compiled: bool, threads: int) -> dict:
    """One round in this process, for the checkout at ``root``: best seconds per call."""
    sys.path.insert(0, root)
    sys.path.insert(0, str(HERE))
    import run as bench  # benchmarks/run.py of this checkout: the same cameras and inputs
    import torch

    assert Path(sys.modules["unicam"].__file__).resolve().parent.parent == Path(root).resolve()
    torch.set_num_threads(threads)
    times = {}
    for name in MODELS:
        model, params, _ = bench.CAMERAS[name]
        params = torch.tensor(params, dtype=torch.float32)
        for n in sizes:
            points, pixels = bench.inputs(name, n, "cpu")
            behind = points.clone()
            behind[::3] *= -1  # a third of the points behind the camera
            cases = {"valid": (points, pixels), "a third behind": (behind, pixels)}
            for case, (pts, pix) in cases.items():
                for op in OPS:
                    if case != "valid" and not op.startswith("project"):
                        continue
                    data = pts if op.startswith("project") else pix
                    calls = {"eager": bench._unicam_call(model, op)}
                    if compiled:
                        calls["compiled"] = bench.compiled_call(name, op)
                    for label, call in calls.items():
                        if op.endswith("fwd+bwd"):
                            width = 2 if op.startswith("project") else 3
                            function = bench._with_backward(call, data, params, width)
                        else:
                            function = lambda c=call, d=data, p=params: c(d, p)  # noqa: E731
                        key = f"{name}|{op}|{label}|{case}|{n}"
                        times[key] = bench.best_times({key: function}, 1, sample, "cpu")[key]
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the checkout to compare against")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 100_000, 1_000_000])
    parser.add_argument("--sample", type=float, default=0.05, help="seconds per timing")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--compiled", action="store_true", help="also time torch.compile")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        result = worker(args.worker, args.sizes, args.sample, args.compiled, args.threads)
        print(json.dumps(result))
        return 0
    roots = {"base": str(Path(args.base).resolve()), "this": str(ROOT)}
    best: dict[str, dict[str, float]] = {label: {} for label in roots}
    start = time.time()
    load = os.getloadavg()
    for round_ in range(args.rounds):
        for label, root in roots.items() if round_ % 2 == 0 else reversed(roots.items()):
            command = [sys.executable, __file__, "--base", args.base, "--worker", root]
            command += ["--sizes", *map(str, args.sizes), "--sample", str(args.sample)]
            command += ["--threads", str(args.threads)] + (["--compiled"] if args.compiled else [])
            env = dict(os.environ, PYTHONPATH=root)
            output = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
            for key, seconds in json.loads(output.stdout.strip().splitlines()[-1]).items():
                best[label][key] = min(best[label].get(key, math.inf), seconds)
        print(
            f"round {round_ + 1}/{args.rounds} done ({time.time() - start:.0f} s)", file=sys.stderr
        )
    commit = subprocess.run(
        ["git", "-C", roots["base"], "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    print(
        f"Best of {args.rounds} rounds, {args.threads} thread(s), float32; base {roots['base']} "
        f"({commit or '?'}); load average at the start {load[0]:.1f}, {load[1]:.1f}, "
        f"{load[2]:.1f}.\n"
    )
    print("| model | operation | path | inputs | N | base us | this us | this / base |")
    print("|---|---|---|---|---:|---:|---:|---:|")
    ratios = []
    for key in best["base"]:
        name, op, label, case, n = key.split("|")
        base, this = best["base"][key], best["this"][key]
        ratios.append(this / base)
        print(
            f"| {name} | {op} | {label} | {case} | {int(n):.0e} | {base * 1e6:.1f} | "
            f"{this * 1e6:.1f} | {this / base:.3f} |"
        )
    geometric = math.exp(sum(map(math.log, ratios)) / len(ratios))
    print(f"\nGeometric mean of this / base over {len(ratios)} rows: {geometric:.3f}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
