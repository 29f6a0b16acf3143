"""What inductor makes of unicam's graphs and of the naive formulas: read off the generated C++.

    python benchmarks/inductor_code.py                 # Pinhole, UCM, EUCM, DS; N = 1e6
    python benchmarks/inductor_code.py --models ucm --n 1e7 --threads 1
    python benchmarks/inductor_code.py --models pinhole --ops project --stores --n 1e5

For each model and operation (project, unproject) it compiles, with ``dynamic=True`` as
benchmarks/run.py does, the naive formula (benchmarks/naive.py), unicam's interleaved call and
unicam's planar call (``project_planes`` / ``unproject_planes`` on contiguous planes), and
prints per contender: the C++ kernels inductor generated, whether their loops use
``at::vec::Vectorized`` (SIMD) or stay scalar, the ``tmp`` values the kernels compute after
common-subexpression elimination (a rough count of the operations a point costs), what the
tiling heuristic counted before CSE (operations, non-contiguous loads) and the throughput, the
contenders timed in turns in one process, best of the rounds. ``--stores`` adds what a
vectorised kernel pays for each output dtype (a bool mask against bytes and floats).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import torch
from torch._inductor.codegen import cpp
from torch._inductor.utils import run_and_get_code

sys.path.insert(0, str(Path(__file__).resolve().parent))
import naive  # noqa: E402
import run  # noqa: E402

from unicam.numerics import scale_points  # noqa: E402

STATS: list[dict] = []
_select_tiling = cpp.TilingSelect.select_tiling


def _recording_select_tiling(self, *args, **kwargs):
    """inductor's tiling choice, with what its heuristic counted kept in STATS."""
    out = _select_tiling(self, *args, **kwargs)
    stats = out[2] if len(out) > 2 else None
    if stats is not None:
        STATS.append(
            {
                "ops": sum(stats.op_counter.values()),
                "noncontig": sum(stats.non_contig_indexing_op_counter.values()),
                "vectorised": bool(out[0]),
            }
        )
    return out


cpp.TilingSelect.select_tiling = _recording_select_tiling


def contenders(name: str, op: str, n: int, scaled: bool = False):
    model, params, _ = run.CAMERAS[name]
    params = torch.tensor(params, dtype=torch.float32)
    points, pixels = run.inputs(name, n, "cpu")
    data = points if op == "project" else pixels
    planes = tuple(data.T.contiguous())
    naive_function = naive.NAIVE[name][0 if op == "project" else 1]
    planar = "project_planes" if op == "project" else "unproject_planes"
    if op == "project" and scaled:
        # the naive formula on points scaled as unicam scales them under compile: what the
        # float-range handling alone costs
        return {
            "naive compiled": (lambda p, d: naive_function(p, d), (params, data)),
            "naive + scale_points compiled": (
                lambda p, d: naive_function(p, scale_points(d)),
                (params, data),
            ),
            "unicam compiled": (run._unicam_call(model, op), (data, params)),
        }
    return {
        "naive compiled": (lambda p, d: naive_function(p, d), (params, data)),
        "unicam compiled": (run._unicam_call(model, op), (data, params)),
        "unicam planar compiled": (
            lambda p, *xs: getattr(model.from_params(p, check=False), planar)(*xs),
            (params, *planes),
        ),
    }


def store_costs(n: int, rounds: int) -> None:
    """What a vectorised kernel pays per point for its output dtype: ``z > 0`` on a contiguous
    plane, stored as bool (what a mask is), as 0/1 bytes, and as float32; beside them the whole
    planar Pinhole projection. On torch 2.13 the bool store goes through a generic 64-lane
    ``Vectorized<bool>`` (AVX-512; 32 lanes on AVX2) and costs more than the projection."""
    z = torch.rand(n) - 0.25
    planes = tuple(torch.rand(3, n).add_(0.5).unbind(0))
    planes = tuple(plane.contiguous() for plane in planes)
    params = torch.tensor(run.CAMERAS["pinhole"][1], dtype=torch.float32)
    model = run.CAMERAS["pinhole"][0]
    functions = {
        "z > 0 as bool": (lambda z: z > 0, (z,)),
        "z > 0 as uint8 (where, to)": (lambda z: torch.where(z > 0, 1, 0).to(torch.uint8), (z,)),
        "z > 0 as float32": (lambda z: (z > 0).float(), (z,)),
        "Pinhole project_planes (u, v, bool mask)": (
            lambda p, x, y, z: model.from_params(p, check=False).project_planes(x, y, z),
            (params, *planes),
        ),
        "Pinhole project_planes, mask dropped": (
            lambda p, x, y, z: model.from_params(p, check=False).project_planes(x, y, z)[:2],
            (params, *planes),
        ),
    }
    calls = {}
    for label, (function, inputs) in functions.items():
        compiled = torch.compile(function, dynamic=True)
        compiled(*inputs)
        calls[label] = lambda c=compiled, i=inputs: c(*i)
    best = run.best_times(calls, rounds, 0.05, "cpu")
    print(f"\n| compiled, N = {n} contiguous | ns per point |\n|---|---:|")
    for label, seconds in best.items():
        print(f"| {label} | {seconds / n * 1e9:.2f} |")


def kernel_summary(code: str) -> dict:
    kernels = re.findall(r"cpp_fused\w*", code)
    return {
        "kernels": len(set(kernels)),
        "vectorized": "at::vec::Vectorized" in code,
        "tmps": len(set(re.findall(r"auto (tmp\d+)", code))),
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="pinhole,ucm,eucm,ds")
    parser.add_argument("--ops", default="project,unproject")
    parser.add_argument("--n", default="1e6")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument(
        "--scaled", action="store_true", help="project: naive with unicam's scaling instead"
    )
    parser.add_argument("--dump", default=None, help="folder for the generated code")
    parser.add_argument(
        "--stores", action="store_true", help="also time a vectorised kernel's output dtypes"
    )
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch._dynamo.config.recompile_limit = 256
    # compile afresh: a kernel loaded from the on-disk cache skips the tiling heuristic
    torch._inductor.config.fx_graph_cache = False
    n = int(float(args.n))
    print(f"ATen CPU capability {torch.backends.cpu.get_cpu_capability()}, "
          f"{torch.get_num_threads()} threads, N = {n}")  # fmt: skip
    print("| model | op | contender | kernels | SIMD | tmps | ops before CSE | non-contig "
          "loads | Mpt/s | / naive compiled |")  # fmt: skip
    print("|---|---|---|---:|---|---:|---:|---:|---:|---:|")
    for name in args.models.split(","):
        for op in args.ops.split(","):
            calls, rows = {}, {}
            for label, (function, inputs) in contenders(name, op, n, args.scaled).items():
                compiled = torch.compile(function, dynamic=True)
                del STATS[:]
                _, codes = run_and_get_code(compiled, *inputs)
                code = "\n".join(codes)
                if args.dump:
                    path = Path(args.dump) / f"{name}_{op}_{label.replace(' ', '_')}.py"
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_text(code)
                rows[label] = kernel_summary(code)
                rows[label]["ops"] = sum(s["ops"] for s in STATS)
                rows[label]["noncontig"] = sum(s["noncontig"] for s in STATS)
                calls[label] = lambda c=compiled, i=inputs: c(*i)
            best = run.best_times(calls, args.rounds, 0.05, "cpu")
            for label, row in rows.items():
                print(
                    f"| {name} | {op} | {label} | {row['kernels']} | "
                    f"{'vector' if row['vectorized'] else 'scalar'} | {row['tmps']} | "
                    f"{row['ops']} | {row['noncontig']} | {n / best[label] / 1e6:.0f} | "
                    f"{best['naive compiled'] / best[label]:.2f} |",
                    flush=True,
                )

    if args.stores:
        store_costs(n, args.rounds)


if __name__ == "__main__":
    main()
