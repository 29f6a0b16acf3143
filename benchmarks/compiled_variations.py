"""unicam compiled against the naive formula compiled, on cameras and points beyond run.py's.

    python benchmarks/compiled_variations.py                      # N = 1e6, one thread
    python benchmarks/compiled_variations.py --n 1e5 --rounds 5
    python benchmarks/compiled_variations.py --backward         # forward + backward

benchmarks/run.py times each model at one calibration (EuRoC's, where every unified model has
alpha above 0.5) on points inside the model's domain. This times the projection (interleaved
and planar) against the naive formula of benchmarks/naive.py on other parameters (alpha at or
below 0.5, where the exact mask takes the other branch; a wide Double Sphere) and on two point
sets: ``domain``, every point inside the model's domain as in run.py, and ``sphere``, directions
uniform over the whole sphere at depths of 1 to 10, of which the model sees only a part, so
that valid and invalid points alternate at random (what a scalar loop's branches pay for). It
prints the fraction of valid points and each contender's throughput, timed in turns in one
process (best of the rounds), with the ratio to the naive formula. With ``--backward`` each
call is one forward + backward pass instead (run.py's: the gradients of the points, or planes,
and of the parameters for an output gradient of ones), so that the masks' and the guards'
backward is timed where validity alternates too.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import naive  # noqa: E402
import run  # noqa: E402

from unicam import DS, EUCM, UCM, Pinhole  # noqa: E402

# (label, model, naive name, parameters in unicam's order)
CAMERAS = (
    ("pinhole EuRoC", Pinhole, "pinhole", run.CAMERAS["pinhole"][1]),
    ("pinhole f=150 (wide)", Pinhole, "pinhole", (150.0, 150.0, 376.0, 240.0)),
    ("UCM EuRoC alpha=0.65", UCM, "ucm", run.CAMERAS["ucm"][1]),
    ("UCM alpha=0.5", UCM, "ucm", (300.0, 300.0, 376.0, 240.0, 0.5)),
    ("UCM alpha=0.3", UCM, "ucm", (350.0, 350.0, 376.0, 240.0, 0.3)),
    ("EUCM EuRoC", EUCM, "eucm", run.CAMERAS["eucm"][1]),
    ("EUCM alpha=0.4 beta=0.8", EUCM, "eucm", (350.0, 350.0, 376.0, 240.0, 0.4, 0.8)),
    ("DS EuRoC", DS, "ds", run.CAMERAS["ds"][1]),
    ("DS xi=0.9 alpha=0.7 (wide)", DS, "ds", (300.0, 300.0, 376.0, 240.0, 0.9, 0.7)),
    ("DS xi=0.2 alpha=0.3", DS, "ds", (300.0, 300.0, 376.0, 240.0, 0.2, 0.3)),
)


# the size of EuRoC's images, over which the domain points' pixels are spread
IMAGE = (752, 480)


def points(kind: str, camera, n: int) -> torch.Tensor:
    """``(n, 3)`` float32 points: ``domain`` (``run.points_on_rays`` over a 752 x 480 image)
    or ``sphere`` (uniform directions at depths of 1 to 10, from a seed of ``n``)."""
    if kind == "domain":
        return run.points_on_rays(camera, n, IMAGE)[0].float()
    generator = torch.Generator().manual_seed(n)
    rays = torch.nn.functional.normalize(
        torch.randn(n, 3, generator=generator, dtype=torch.float64), dim=-1
    )
    depth = 1 + 9 * torch.rand(n, 1, generator=generator, dtype=torch.float64)
    return (rays * depth).float()


def _backward_step(function, inputs):
    """One forward + backward pass of ``function(params, *data)``, whose outputs are the pixels
    (``(n, 2)``, or ``u`` and ``v`` planes) and the mask: the gradients of every input for an
    output gradient of ones (made once, before the clock starts, as run._with_backward does)."""
    inputs = tuple(tensor.clone().requires_grad_(True) for tensor in inputs)
    with torch.no_grad():
        *outputs, _ = function(*(tensor.detach() for tensor in inputs))
    ones = [torch.ones_like(out) for out in outputs]

    def step():
        *outputs, _ = function(*inputs)
        return torch.autograd.grad(outputs, inputs, ones)

    return step


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", default="1e6")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--points", default="domain,sphere")
    parser.add_argument(
        "--cameras", default="", help="only the cameras whose label contains one of these"
    )
    parser.add_argument("--backward", action="store_true", help="time forward + backward")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch._dynamo.config.recompile_limit = 256
    n = int(float(args.n))
    compiled = {}  # one compile per model and contender: parameters and points are inputs
    print(f"ATen CPU capability {torch.backends.cpu.get_cpu_capability()}, "
          f"{torch.get_num_threads()} threads, N = {n}, "
          f"{'forward + backward' if args.backward else 'forward'}; Mpt/s (ratio to naive compiled)")  # fmt: skip
    print("| camera | points | valid | naive compiled | unicam compiled | unicam planar compiled |")
    print("|---|---|---:|---:|---:|---:|")
    wanted = [part for part in args.cameras.split(",") if part]
    for label, model, name, values in CAMERAS:
        if wanted and not any(part in label for part in wanted):
            continue
        if name not in compiled:
            compiled[name] = {
                "naive": torch.compile(naive.NAIVE[name][0], dynamic=True),
                "unicam": torch.compile(
                    lambda p, q, m=model: m.from_params(p, check=False).project(q), dynamic=True
                ),
                "planar": torch.compile(
                    lambda p, x, y, z, m=model: m.from_params(p, check=False).project_planes(
                        x, y, z
                    ),
                    dynamic=True,
                ),
            }
        params = torch.tensor(values, dtype=torch.float32)
        camera = model(*values)
        for kind in args.points.split(","):
            data = points(kind, camera, n)
            planes = tuple(data.T.contiguous())
            functions = compiled[name]
            _, valid = camera.project(data)
            inputs = {
                "naive": (params, data),
                "unicam": (params, data),
                "planar": (params, *planes),
            }
            if args.backward:
                calls = {key: _backward_step(functions[key], inputs[key]) for key in inputs}
            else:
                calls = {key: lambda f=functions[key], a=inputs[key]: f(*a) for key in inputs}
            best = run.best_times(calls, args.rounds, 0.05, "cpu")
            cells = [
                f"{n / best[key] / 1e6:.0f} ({best['naive'] / best[key]:.2f})"
                for key in ("naive", "unicam", "planar")
            ]
            print(
                f"| {label} | {kind} | {valid.float().mean().item():.2f} | {' | '.join(cells)} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
