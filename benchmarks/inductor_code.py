"""What inductor makes of unicam's graphs and of the naive formulas: read off the generated C++.

    python benchmarks/inductor_code.py                 # Pinhole, UCM, EUCM, DS; N = 1e6
    python benchmarks/inductor_code.py --models ucm --n 1e7 --threads 1
    python benchmarks/inductor_code.py --models pinhole --ops project --stores --n 1e5
    python benchmarks/inductor_code.py --models pinhole,ucm,ds --ops '' --stores  # stores only
    python benchmarks/inductor_code.py --ops project --backward --threads 1  # + loops per graph

For each model and operation (project, unproject) it compiles, with ``dynamic=True`` as
benchmarks/run.py does, the naive formula (benchmarks/naive.py), unicam's interleaved call and
unicam's planar call (``project_planes`` / ``unproject_planes`` on contiguous planes), and
prints per contender: the C++ kernels inductor generated, whether their loops use
``at::vec::Vectorized`` (SIMD) or stay scalar, the ``tmp`` values the kernels compute after
common-subexpression elimination (a rough count of the operations a point costs), what the
tiling heuristic counted before CSE (operations, non-contiguous loads) and the throughput, the
contenders timed in turns in one process, best of the rounds. ``--stores`` adds what a
vectorised kernel pays for each output dtype (a bool mask against bytes, int32 and floats), for
loading a bool mask, and, per model, for the vectorised calls' mask returned, returned through
an op inductor cannot fuse, and consumed in the graph (docs/benchmarks.md, stop 28).
``--backward`` compiles and times forward + backward instead (the gradients of every input for
an output gradient of ones, as benchmarks/compiled_variations.py does) and adds the loops over
the points in each graph's code, forward and backward: a backward that inductor splits into
several passes over memory shows there (docs/benchmarks.md, stops 29 and 30).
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
import compiled_variations  # noqa: E402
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


@torch.library.custom_op("unicam_benchmarks::opaque_bool", mutates_args=())
def _opaque_bool(mask: torch.Tensor) -> torch.Tensor:
    """``mask != 0`` in one ATen pass, which inductor cannot see into (a fallback kernel): the
    compiled kernel writes the mask as int32 and this call turns it into bool."""
    return mask != 0


@_opaque_bool.register_fake
def _(mask):
    return torch.empty_like(mask, dtype=torch.bool)


def _mask_variants(name: str, n: int) -> dict:
    """What the bool mask costs a whole call, and what routing it around the vectorised bool
    store would cost where the mask is consumed in the same graph instead of returned:
    ``(label, function, inputs)`` for the planar projection and the interleaved unprojection
    of ``name``, each as is, with the mask leaving through ``_opaque_bool``, and each
    consumed by a ``where`` in the graph (what a masked loss does)."""
    model, params, _ = run.CAMERAS[name]
    params = torch.tensor(params, dtype=torch.float32)
    points, pixels = run.inputs(name, n, "cpu")
    planes = tuple(points.T.contiguous())

    def planar(p, x, y, z):
        return model.from_params(p, check=False).project_planes(x, y, z)

    def unproject(p, uv):
        return model.from_params(p, check=False).unproject(uv)

    def opaque(outputs):
        return (*outputs[:-1], _opaque_bool(outputs[-1].to(torch.int32)))

    def consumed(outputs):
        *values, valid = outputs
        # rays (N, 3) and pixels (N, 2) take the mask along their last dimension
        return tuple(
            torch.where(valid if value.shape == valid.shape else valid[..., None], value, -1.0)
            for value in values
        )

    def consumed_opaque(outputs):
        return consumed(opaque(outputs))

    variants = {}
    for op, function, inputs in (
        ("project_planes", planar, (params, *planes)),
        ("unproject", unproject, (params, pixels)),
    ):
        variants[f"{name} {op}, mask returned"] = (function, inputs)
        for label, wrap in (
            ("mask returned through an opaque int32 -> bool op", opaque),
            ("mask consumed in the graph", consumed),
            ("mask consumed, through the opaque op", consumed_opaque),
        ):
            variants[f"{name} {op}, {label}"] = (
                lambda *a, f=function, w=wrap: w(f(*a)),
                inputs,
            )
    return variants


def store_costs(n: int, rounds: int, models: list[str]) -> None:
    """What a vectorised kernel pays per point for its output dtype: ``z > 0`` on a contiguous
    plane, stored as bool (what a mask is), as 0/1 bytes, int32 and float32, and a bool or
    int32 mask loaded by a ``where``; beside them, for each model, the planar projection and
    the interleaved unprojection (both vectorised) with their mask returned, returned through
    an op inductor cannot fuse (``_opaque_bool``), and consumed in the graph. On torch 2.13
    the bool store goes through a generic 64-lane ``Vectorized<bool>`` (AVX-512; 32 lanes on
    AVX2) and costs more than the projection."""
    z = torch.rand(n) - 0.25
    values = torch.rand(n)
    mask, mask_int = z > 0, (z > 0).to(torch.int32)
    functions = {
        "z > 0 as bool": (lambda z: z > 0, (z,)),
        "z > 0 as uint8 (where, to)": (lambda z: torch.where(z > 0, 1, 0).to(torch.uint8), (z,)),
        "z > 0 as int32": (lambda z: (z > 0).to(torch.int32), (z,)),
        "z > 0 as float32": (lambda z: (z > 0).float(), (z,)),
        "z > 0 as int32, then bool by the opaque op": (
            lambda z: _opaque_bool((z > 0).to(torch.int32)),
            (z,),
        ),
        "where(bool mask, x, -1)": (lambda m, x: torch.where(m, x, -1.0), (mask, values)),
        "where(int32 mask != 0, x, -1)": (
            lambda m, x: torch.where(m != 0, x, -1.0),
            (mask_int, values),
        ),
    }
    for name in models:
        functions.update(_mask_variants(name, n))
    calls = {}
    for label, (function, inputs) in functions.items():
        compiled = torch.compile(function, dynamic=True)
        compiled(*inputs)
        calls[label] = lambda c=compiled, i=inputs: c(*i)
    best = run.best_times(calls, rounds, 0.05, "cpu")
    print(f"\n| compiled, N = {n} | ns per point |\n|---|---:|")
    for label, seconds in best.items():
        print(f"| {label} | {seconds / n * 1e9:.2f} |")


def kernel_summary(code: str) -> dict:
    kernels = re.findall(r"cpp_fused\w*", code)
    return {
        "kernels": len(set(kernels)),
        "vectorized": "at::vec::Vectorized" in code,
        "tmps": len(set(re.findall(r"auto (tmp\d+)", code))),
    }


def loops_over_points(code: str) -> int:
    """The loops over the points in one graph's generated code: each is a pass over memory
    (a vectorised loop handles its tail inside, so it counts once)."""
    return len(re.findall(r"for\(int64_t x0=static_cast<int64_t>\(0L\)", code))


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
    parser.add_argument(
        "--backward",
        action="store_true",
        help="forward + backward: the loops over the points in each graph, and their speed",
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
    loops_column = " loops (forward, backward) |" if args.backward else ""
    print("| model | op | contender | kernels | SIMD | tmps | ops before CSE | non-contig "
          f"loads |{loops_column} Mpt/s | / naive compiled |")  # fmt: skip
    print(
        "|---|---|---|---:|---|---:|---:|---:|" + ("---|" if args.backward else "") + "---:|---:|"
    )
    for name in args.models.split(","):
        for op in filter(None, args.ops.split(",")):
            calls, rows = {}, {}
            for label, (function, inputs) in contenders(name, op, n, args.scaled).items():
                compiled = torch.compile(function, dynamic=True)
                if args.backward:  # (which compiles the call without a gradient first)
                    call = compiled_variations._backward_step(compiled, inputs)
                else:
                    call = lambda c=compiled, i=inputs: c(*i)  # noqa: E731
                del STATS[:]
                # with a gradient: the forward graph's code, then the backward's
                _, codes = run_and_get_code(call)
                code = "\n".join(codes)
                if args.dump:
                    path = Path(args.dump) / f"{name}_{op}_{label.replace(' ', '_')}.py"
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_text(code)
                rows[label] = kernel_summary(code)
                rows[label]["ops"] = sum(s["ops"] for s in STATS)
                rows[label]["noncontig"] = sum(s["noncontig"] for s in STATS)
                rows[label]["loops"] = ", ".join(str(loops_over_points(c)) for c in codes)
                calls[label] = call
            best = run.best_times(calls, args.rounds, 0.05, "cpu")
            for label, row in rows.items():
                print(
                    f"| {name} | {op} | {label} | {row['kernels']} | "
                    f"{'vector' if row['vectorized'] else 'scalar'} | {row['tmps']} | "
                    f"{row['ops']} | {row['noncontig']} | "
                    + (f"{row['loops']} | " if args.backward else "")
                    + f"{n / best[label] / 1e6:.0f} | "
                    f"{best['naive compiled'] / best[label]:.2f} |",
                    flush=True,
                )

    if args.stores:
        store_costs(n, args.rounds, args.models.split(","))


if __name__ == "__main__":
    main()
