"""unicam's benchmarks in one run: every model against a naive reference, OpenCV and kornia.

    python benchmarks/run.py                    # the full run (tens of minutes on 2 cores)
    python benchmarks/run.py --quick            # small N, few repeats: a smoke check
    python benchmarks/run.py --threads 1 --out results.json

What it measures, in one process (so that every ratio compares numbers taken side by side):

- the machine's memory-copy bandwidth (``Tensor.copy_``, bytes read + written per second), for
  a buffer the size of the 1e6-point working set and for buffers 4 times the last-level cache
  (at least 1 GiB), the bound;
- per model (EuRoC cam0 calibrations; the T265 for KB4), float32: ``project``, ``unproject``
  and the forward + backward pass of each (gradients for the points or pixels and the
  parameters), at N = 1e3, 1e5, 1e6, 1e7 points, for unicam eager, unicam under
  ``torch.compile``, the naive reference of ``benchmarks/naive.py``, eager and under
  ``torch.compile`` (compiled as unicam is: dynamic shapes), and the peers that
  implement the same model: cv2.omnidir (UCM), cv2.fisheye (KB4), cv2 projectPoints /
  undistortPoints (RadTan and, distortion-free, Pinhole), kornia (Pinhole);
- each result as a fraction of the bandwidth-bound limit, the copy bandwidth beyond the
  cache over the bytes a point must move (float32 in and out, one byte of mask: see
  ``BYTES``);
- the peak memory of forward + backward at 1e6 points, each in a fresh subprocess (Linux:
  the rise of the peak resident set, VmHWM, over the resident set before the call, with
  glibc's malloc returning freed blocks at once; on CUDA torch's own peak counter);
- building a 752 x 480 rectification map for each model (``unicam.rectify.remap_maps``,
  eager float64 and ``compile=True``) against cv2's initUndistortRectifyMap for the models
  OpenCV has.

Times are the best of several rounds in which the contenders take turns, so that load from
other processes, which only ever slows a run down, distorts the ratios as little as possible.
The inputs are points that every model sees (rays of pixels spread over the image, at depths
of 1 to 10), the outputs all valid, as in a training batch. It prints markdown tables and
the targets of issues 6 and 20 as measured ratios, writes everything to a JSON file (``--out``) and
the tables to docs/generated/benchmarks.md (``--markdown``), which docs/benchmarks.md shows.
``--models``, ``--ops`` and ``--sizes`` run a subset.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import functools
import gc
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import isa_cache  # noqa: E402  (benchmarks/ is not a package)
import naive  # noqa: E402

isa_cache.separate()  # before anything compiles: kernels of another ISA must not be reused

from unicam import DS, EUCM, KB4, UCM, Pinhole, RadTan, io  # noqa: E402
from unicam.rectify import remap_maps  # noqa: E402
from unicam.synthetic import reference_camera  # noqa: E402

# Reference calibrations (design.md): EuRoC cam0 at 752 x 480 (pinhole, EUCM, DS: the library's
# reference_camera; UCM: Basalt's UCM fit of it; RadTan: EuRoC's own sensor.yaml) and, for KB4,
# Basalt's RealSense T265 cam0 at 848 x 800.


def _reference(name: str) -> tuple[float, ...]:
    """The library's EuRoC cam0 reference calibration of ``name``, as plain numbers."""
    return tuple(reference_camera(name).params.tolist())


def _t265_kb4() -> tuple[tuple[float, ...], tuple[int, int]]:
    """Basalt's RealSense T265 cam0 (KB4), read from the calibration file the tests use."""
    cam0 = io.load(ROOT / "tests" / "data" / "basalt" / "t265_kb4_calib.json")[0]
    return tuple(cam0.params.tolist()), cam0.size


CAMERAS = {
    "pinhole": (Pinhole, _reference("pinhole"), (752, 480)),
    "ucm": (UCM, (460.008, 458.703, 365.899, 249.331, 0.648148), (752, 480)),
    "eucm": (EUCM, _reference("eucm"), (752, 480)),
    "ds": (DS, _reference("ds"), (752, 480)),
    "kb4": (KB4, *_t265_kb4()),
    "radtan": (
        RadTan,
        (458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05),
        (752, 480),
    ),  # fmt: skip
}
OPS = ("project", "unproject", "project fwd+bwd", "unproject fwd+bwd")
# Bytes a point must move at the least, float32: project reads (x, y, z) and writes (u, v) and
# a bool; unproject reads (u, v) and writes a ray and a bool; backward reads the output's
# gradient and writes the input's (the parameters' gradients are a few numbers in all).
BYTES = {"project": 21, "unproject": 21, "project fwd+bwd": 41, "unproject fwd+bwd": 41}
MAP_VIEW = (300.0, 300.0, 375.5, 239.5)  # the 752 x 480 pinhole every map is built for
MAP_SIZE = (752, 480)
# Iterations OpenCV's iterative undistortPoints runs here: as many as benchmarks/naive.py does,
# so both deliver the same accuracy (OpenCV's own default of 5 is 0.3 px off in the corners).
CV_RADTAN_CRITERIA = (cv2.TERM_CRITERIA_COUNT, naive.RADTAN_ITERATIONS, 0.0)


# ------------------------------------------------------------------------------------------------
# timing


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def best_times(functions: dict[str, Callable], rounds: int, sample: float, device: str):
    """Seconds per call of each function: the best over ``rounds``, contenders in turn.

    Each function is called once to warm up (a compile happens there), then as many times per
    round as fill ``sample`` seconds, so that short calls are timed over many repetitions.
    """
    counts = {}
    for name, function in functions.items():
        function()
        _sync(device)
        start = time.perf_counter()
        function()
        _sync(device)
        once = time.perf_counter() - start
        counts[name] = max(1, min(10_000, math.ceil(sample / max(once, 1e-7))))
    best = dict.fromkeys(functions, math.inf)
    for _ in range(rounds):
        for name, function in functions.items():
            _sync(device)
            start = time.perf_counter()
            for _ in range(counts[name]):
                function()
            _sync(device)
            best[name] = min(best[name], (time.perf_counter() - start) / counts[name])
    return best


def last_level_cache_bytes() -> int | None:
    """The size of the CPU's last-level cache in bytes (Linux: the highest cache level in
    /sys/devices/system/cpu/cpu0/cache, else lscpu's; None where neither says)."""
    levels = {}
    for index in Path("/sys/devices/system/cpu/cpu0/cache").glob("index*"):
        with contextlib.suppress(OSError, ValueError):
            level = int((index / "level").read_text())
            size = (index / "size").read_text().strip()
            units = {"K": 2**10, "M": 2**20, "G": 2**30}
            levels[level] = int(size[:-1]) * units[size[-1]] if size[-1] in units else int(size)
    if levels:
        return levels[max(levels)]
    with contextlib.suppress(OSError, ValueError, subprocess.SubprocessError):
        text = subprocess.run(["lscpu", "-B"], capture_output=True, text=True).stdout
        sizes = [line.split(":")[1].split()[0] for line in text.splitlines() if " cache:" in line]
        return max(int(size) for size in sizes) if sizes else None
    return None


def copy_bandwidth(nbytes: int, rounds: int, device: str, fresh: bool = False) -> float:
    """Bytes read + written per second by ``dst.copy_(src)`` of ``nbytes`` (``fresh``: by
    ``src.clone()``, into a newly allocated tensor, as every operation returns one)."""
    src = torch.ones(nbytes // 4, device=device)
    dst = torch.empty_like(src)
    copy = src.clone if fresh else (lambda: dst.copy_(src))
    seconds = best_times({"copy": copy}, rounds, 0.05, device)["copy"]
    return 2 * nbytes / seconds


# ------------------------------------------------------------------------------------------------
# inputs and contenders


def camera(name: str, device: str = "cpu", dtype=torch.float32):
    model, params, size = CAMERAS[name]
    return model(*params, size=size, dtype=dtype, device=device)


def points_on_rays(cam, n: int, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """``(points (n, 3), pixels (n, 2))``, float64: pixels spread over a ``size`` image (a
    seed of ``n``) and points on ``cam``'s rays through them at depths of 1 to 10, all inside
    the model's domain (asserted)."""
    generator = torch.Generator().manual_seed(n)
    cam = cam.to(torch.float64)
    width, height = size
    pixels = torch.rand(n, 2, generator=generator, dtype=torch.float64)
    pixels = pixels * torch.tensor([width - 1.0, height - 1.0], dtype=torch.float64)
    rays, valid = cam.unproject(pixels)
    assert bool(valid.all()), f"{cam!r}: benchmark pixels outside the unprojection domain"
    depth = 1 + 9 * torch.rand(n, 1, generator=generator, dtype=torch.float64)
    return rays * depth, pixels


@functools.cache
def inputs(name: str, n: int, device: str):
    """``(points (n, 3), pixels (n, 2))``, float32: ``points_on_rays`` of the model's
    camera, over its image."""
    cam = camera(name, dtype=torch.float64)
    points, pixels = points_on_rays(cam, n, cam.size)
    return points.float().to(device), pixels.float().to(device)


def _unicam_call(model, op: str) -> Callable:
    """``f(inputs, params) -> output``: a camera built from ``params`` and one operation."""
    if op.startswith("project"):

        def call(points, params):
            return model.from_params(params, check=False).project(points)

    else:

        def call(pixels, params):
            return model.from_params(params, check=False).unproject(pixels)

    return call


def _naive_call(name: str, op: str) -> Callable:
    project, unproject = naive.NAIVE[name]
    function = project if op.startswith("project") else unproject
    return lambda data, params: function(params, data)


def _with_backward(call: Callable, data, params, width: int) -> Callable:
    """One forward + backward pass of ``call`` (whose output has ``width`` columns): the
    gradients of the inputs and of the parameters, for an output gradient of ones."""
    data = data.clone().requires_grad_(True)
    params = params.clone().requires_grad_(True)
    grad = torch.ones(*data.shape[:-1], width, device=data.device)

    def step():
        output, _ = call(data, params)
        return torch.autograd.grad(output, (data, params), grad)

    return step


def contenders(name: str, op: str, n: int, device: str, compiled: dict) -> dict[str, Callable]:
    """The callables to time for one model, operation and size, by implementation name."""
    model, params, size = CAMERAS[name]
    params = torch.tensor(params, dtype=torch.float32, device=device)
    points, pixels = inputs(name, n, device)
    data = points if op.startswith("project") else pixels
    calls = {"unicam eager": _unicam_call(model, op), "naive eager": _naive_call(name, op)}
    for label in COMPILED:
        if (name, op, device, label) in compiled:
            calls[label] = compiled[(name, op, device, label)]
    planar = compiled.get((name, op, device, PLANAR))
    if name == "pinhole":
        calls["kornia"] = _kornia_call(op)
    functions = {}
    for label, call in calls.items():
        if op.endswith("fwd+bwd"):
            width = 2 if op.startswith("project") else 3
            functions[label] = _with_backward(call, data, params, width)
        else:
            functions[label] = lambda call=call: call(data, params)
    if planar is not None:  # the user holds planes: they are made before the clock starts
        planes = _planes(name, op, n, device)
        functions[PLANAR] = lambda: planar(planes, params)
    if device == "cpu" and not op.endswith("fwd+bwd"):
        functions.update(_opencv_calls(name, op, points, pixels))
    return functions


# The compiled contenders: unicam's operation and the naive formula, each under torch.compile.
COMPILED = ("unicam compiled", "naive compiled")
# and unicam's planar entry point (project_planes / unproject_planes on contiguous planes),
# forward only
PLANAR = "unicam planar compiled"


@functools.cache
def _planes(name: str, op: str, n: int, device: str) -> tuple[torch.Tensor, ...]:
    points, pixels = inputs(name, n, device)
    return tuple((points if op.startswith("project") else pixels).T.contiguous())


def planar_call(name: str, op: str) -> Callable:
    """unicam's planar operation under ``torch.compile``: ``f(planes, params)``."""
    torch._dynamo.config.recompile_limit = max(torch._dynamo.config.recompile_limit, 256)
    model = CAMERAS[name][0]
    method = "project_planes" if op.startswith("project") else "unproject_planes"

    def function(planes, params):
        return getattr(model.from_params(params, check=False), method)(*planes)

    return torch.compile(function, dynamic=True)


def compiled_call(name: str, op: str, label: str = "unicam compiled") -> Callable:
    """``label``'s operation under ``torch.compile`` (one compile for every N: dynamic shapes):
    unicam's (``"unicam compiled"``) or the naive formula's (``"naive compiled"``), compiled
    the same way, so that the two compare what inductor makes of each graph.

    Every model's call is the same Python function with another camera class in its closure,
    which dynamo counts as recompiles of one function: the limit is raised so that it never
    falls back to eager."""
    torch._dynamo.config.recompile_limit = max(torch._dynamo.config.recompile_limit, 256)
    function = _unicam_call(CAMERAS[name][0], op) if label == "unicam compiled" else None
    if label == "naive compiled":
        function = _naive_call(name, op)
    if function is None:
        raise ValueError(f"label must be one of {COMPILED}, got {label!r}")
    compiled = torch.compile(function, dynamic=True)

    def call(data, params):
        return compiled(data, params)

    return call


def _kornia_call(op: str) -> Callable:
    from kornia.geometry.camera import project_points, unproject_points

    def matrix(params):
        fx, fy, cx, cy = params.unbind(-1)
        zero, one = torch.zeros_like(fx), torch.ones_like(fx)
        return torch.stack([fx, zero, cx, zero, fy, cy, zero, zero, one]).reshape(3, 3)

    if op.startswith("project"):

        def call(points, params):
            return project_points(points, matrix(params)), None

    else:

        def call(pixels, params):
            depth = torch.ones_like(pixels[..., :1])
            return unproject_points(pixels, depth, matrix(params), normalize=True), None

    return call


def opencv_matrices(name: str):
    """``(K, D, xi)`` of the reference camera in OpenCV's parameterisation (xi: cv2.omnidir)."""
    _, params, _ = CAMERAS[name]
    fx, fy, cx, cy, *extra = params
    if name == "ucm":  # Mei with D = 0: xi = alpha / (1 - alpha), gamma = f / (1 - alpha)
        (alpha,) = extra
        K = np.array([[fx / (1 - alpha), 0, cx], [0, fy / (1 - alpha), cy], [0, 0, 1.0]])
        return K, np.zeros((1, 4)), alpha / (1 - alpha)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    if name == "kb4":
        return K, np.array(extra, dtype=np.float64), None
    if name == "radtan":
        return K, np.array(extra, dtype=np.float64), None
    return K, np.zeros(4), None


def _opencv_calls(name: str, op: str, points, pixels) -> dict[str, Callable]:
    """OpenCV's functions for the same model, on the float32 arrays they take (1 x N, 3 or 2
    channels). The Python bindings of projectPoints always compute the Jacobian too."""
    if name not in ("ucm", "kb4", "radtan", "pinhole"):
        return {}
    K, D, xi = opencv_matrices(name)
    obj = points.numpy().reshape(1, -1, 3)
    pix = pixels.numpy().reshape(1, -1, 2)
    zero = np.zeros((1, 3))  # rvec and tvec
    if name == "ucm":
        if op == "project":
            return {
                "cv2.omnidir.projectPoints": lambda: cv2.omnidir.projectPoints(
                    obj, zero, zero, K, xi, D
                )
            }
        return {
            "cv2.omnidir.undistortPoints": lambda: cv2.omnidir.undistortPoints(
                pix, K, D, np.array([[xi]]), np.eye(3)
            )
        }
    if name == "kb4":
        if op == "project":
            return {
                "cv2.fisheye.projectPoints": lambda: cv2.fisheye.projectPoints(
                    obj, zero[None], zero[None], K, D
                )
            }
        return {"cv2.fisheye.undistortPoints": lambda: cv2.fisheye.undistortPoints(pix, K, D)}
    if op == "project":
        return {"cv2.projectPoints": lambda: cv2.projectPoints(obj, zero[0], zero[0], K, D)}
    return {
        f"cv2.undistortPoints ({naive.RADTAN_ITERATIONS} it.)"
        if name == "radtan"
        else "cv2.undistortPoints": lambda: cv2.undistortPoints(
            pix, K, D, criteria=CV_RADTAN_CRITERIA
        )
    }


def opencv_agreement(name: str, n: int = 4096) -> float | None:
    """Largest pixel distance between OpenCV's projection and unicam's over the benchmark's
    points in front of the camera (cv2.fisheye is defined there only): a check that the peer
    computes the same model."""
    points, pixels = inputs(name, n, "cpu")
    front = points[:, 2] > 0
    calls = _opencv_calls(name, "project", points[front].contiguous(), pixels[front])
    if not calls:
        return None
    (theirs, *_) = next(iter(calls.values()))()
    ours, _ = camera(name).project(points[front])
    return float(np.abs(theirs.reshape(-1, 2) - ours.numpy()).max())


# ------------------------------------------------------------------------------------------------
# peak memory


def _resident() -> tuple[int, int]:
    """(VmRSS, VmHWM) of this process in bytes."""
    values = {}
    with open("/proc/self/status") as status:
        for line in status:
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                values[key] = int(rest.split()[0]) * 1024
    return values["VmRSS"], values["VmHWM"]


def memory_probe(name: str, op: str, label: str, n: int, device: str) -> int:
    """Peak bytes one forward + backward pass allocates beyond its inputs (run in a fresh
    process: see ``measure_memory``)."""
    compiled = {}
    if label in COMPILED:
        compiled[(name, op, device, label)] = compiled_call(name, op, label)
    step = contenders(name, op, n, device, compiled)[label]
    step()  # warm up: compile, lazy initialisation
    gc.collect()
    if device == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
        before = torch.cuda.memory_allocated()
        step()
        torch.cuda.synchronize()
        return torch.cuda.max_memory_allocated() - before
    before, _ = _resident()
    with open("/proc/self/clear_refs", "w") as refs:
        refs.write("5")  # reset VmHWM to the current resident set
    step()
    _, peak = _resident()
    return peak - before


def measure_memory(name, op, label, n, device, threads) -> int | None:
    """``memory_probe`` in a fresh Python process (nothing left over from other runs). glibc's
    malloc is told to return every block of 64 KiB or more to the system when it is freed, so
    the resident set follows the live allocations."""
    env = dict(os.environ, MALLOC_MMAP_THRESHOLD_="65536")
    command = [sys.executable, __file__, "--probe", name, op, label, str(n), device]
    command += ["--threads", str(threads)]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
    if result.returncode != 0:
        print(f"memory probe {name} {op} {label} failed:\n{result.stderr[-2000:]}", file=sys.stderr)
        return None
    return int(result.stdout.strip().splitlines()[-1])


def memory_method(device: str) -> str:
    if device == "cuda":
        return "torch.cuda.max_memory_allocated over memory_allocated before the call"
    return (
        "a fresh process per measurement: the rise of the peak resident set (VmHWM, reset "
        "through /proc/self/clear_refs after a warm-up call) over the resident set before "
        "the call, with MALLOC_MMAP_THRESHOLD_=65536 so that freed buffers leave at once"
    )


# ------------------------------------------------------------------------------------------------
# rectification maps


def map_contenders(name: str) -> dict[str, Callable]:
    src = camera(name, dtype=torch.float64)
    view = Pinhole(*MAP_VIEW, size=MAP_SIZE, dtype=torch.float64)
    functions = {
        "unicam eager (float64)": lambda: remap_maps(src, view),
        "unicam compile=True (float32)": lambda: remap_maps(src, view, compile=True),
    }
    K, D, xi = opencv_matrices(name)
    P = view.K.numpy()
    if name == "ucm":
        flags = cv2.omnidir.RECTIFY_PERSPECTIVE
        functions["cv2.omnidir.initUndistortRectifyMap"] = lambda: (
            cv2.omnidir.initUndistortRectifyMap(
                K, D, np.array([[xi]]), np.eye(3), P, MAP_SIZE, cv2.CV_32FC1, flags
            )
        )
    elif name == "kb4":
        functions["cv2.fisheye.initUndistortRectifyMap"] = lambda: (
            cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), P, MAP_SIZE, cv2.CV_32FC1)
        )
    elif name in ("radtan", "pinhole"):
        functions["cv2.initUndistortRectifyMap"] = lambda: cv2.initUndistortRectifyMap(
            K, D, np.eye(3), P, MAP_SIZE, cv2.CV_32FC1
        )
    return functions


def map_agreement(name: str) -> dict[str, float]:
    """Per unicam implementation, the largest distance (px) between OpenCV's map and unicam's
    over pixels valid in both (none for a model OpenCV lacks)."""
    functions = map_contenders(name)
    theirs = [f for label, f in functions.items() if label.startswith("cv2")]
    if not theirs:
        return {}
    map_x, map_y = theirs[0]()
    agreement = {}
    for label, function in functions.items():
        if label.startswith("unicam"):
            ours_x, ours_y, valid = function()
            inside = valid & (map_x > -1) & (map_y > -1)
            if inside.any():
                agreement[label] = float(
                    max(np.abs(map_x - ours_x)[inside].max(), np.abs(map_y - ours_y)[inside].max())
                )
    return agreement


# ------------------------------------------------------------------------------------------------
# the run


def meta(args) -> dict:
    return {
        "date": datetime.date.today().isoformat(),
        "machine": platform.processor() or platform.machine(),
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "opencv": cv2.__version__,
        "kornia": _kornia_version(),
        "python": platform.python_version(),
        "cuda": torch.cuda.get_device_name() if torch.cuda.is_available() else None,
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "isa": torch.backends.cpu.get_cpu_capability(),
        "command": (
            f"ATEN_CPU_CAPABILITY={os.environ['ATEN_CPU_CAPABILITY']} "
            if os.environ.get("ATEN_CPU_CAPABILITY")
            else ""
        )
        + "python benchmarks/run.py"
        + (" --quick" if args.quick else "")
        + (f" --threads {args.threads}" if args.threads else "")
        + (f" --sizes {args.sizes_text}" if args.sizes_text else "")
        + (f" --models {args.models_text}" if args.models_text != ",".join(CAMERAS) else "")
        + (f" --only {args.only}" if args.only != "throughput,memory,maps" else "")
        + (f" --ops '{','.join(args.ops)}'" if tuple(args.ops) != OPS else ""),
        "quick": args.quick,
    }


def _cpu_name() -> str:
    with contextlib.suppress(OSError):
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor()


def _kornia_version() -> str | None:
    try:
        import kornia
    except ImportError:
        return None
    return kornia.__version__


def run_throughput(args, devices, bandwidth, results) -> None:
    sizes = args.sizes
    rounds, sample = (2, 0.002) if args.quick else (7, 0.02)
    rounds = args.rounds or rounds
    for device in devices:
        compiled = {}
        for name in args.models:
            for op in args.ops:
                for label in () if args.no_compile else COMPILED:
                    key = (name, op, device, label)
                    compiled[key] = compiled_call(name, op, label)
                    data, params = _probe_inputs(name, op, device)
                    start = time.perf_counter()
                    if op.endswith("fwd+bwd"):  # the forward and backward graphs
                        width = 2 if op.startswith("p") else 3
                        _with_backward(compiled[key], data, params, width)()
                    else:
                        compiled[key](data, params)
                    seconds = time.perf_counter() - start
                    results["compile_seconds"][f"{name} {op} {device} {label}"] = seconds
                if not args.no_compile and not op.endswith("fwd+bwd"):
                    key = (name, op, device, PLANAR)
                    compiled[key] = planar_call(name, op)
                    data, params = _probe_inputs(name, op, device)
                    start = time.perf_counter()
                    compiled[key](tuple(data.T.contiguous()), params)
                    seconds = time.perf_counter() - start
                    results["compile_seconds"][f"{name} {op} {device} {PLANAR}"] = seconds
            for op in args.ops:
                for n in sizes:
                    times = best_times(
                        contenders(name, op, n, device, compiled), rounds, sample, device
                    )
                    for label, seconds in times.items():
                        row = {"device": device, "model": name, "op": op, "impl": label, "n": n}
                        row["ns_per_point"] = seconds / n * 1e9
                        row["points_per_s"] = n / seconds
                        limit = bandwidth[device]["large"] / BYTES[op]
                        row["fraction_of_bound"] = row["points_per_s"] / limit
                        fresh = bandwidth[device].get("large_fresh")
                        if fresh:
                            row["fraction_of_fresh_bound"] = row["points_per_s"] * BYTES[op] / fresh
                        cached = bandwidth[device]["working_set"] / BYTES[op]
                        row["fraction_of_cached_bound"] = row["points_per_s"] / cached
                        results["throughput"].append(row)
                    print(
                        f"  {device} {name:7s} {op:18s} N={n:<8d}"
                        + "  ".join(f"{k} {v / n * 1e9:.1f}" for k, v in times.items()),
                        file=sys.stderr,
                        flush=True,
                    )


def _probe_inputs(name, op, device):
    points, pixels = inputs(name, 64, device)
    params = torch.tensor(CAMERAS[name][1], dtype=torch.float32, device=device)
    return (points if op.startswith("project") else pixels), params


def run_memory(args, devices, results) -> None:
    # below 1e5 the allocator's small blocks blur the peak; above 1e6 the naive iterations'
    # saved tensors outgrow a small machine's memory
    n = max(min(args.sizes[-1], 1_000_000), 100_000)
    labels = ["unicam eager", "naive eager"] + ([] if args.no_compile else list(COMPILED))
    for device in devices:
        for name in args.models:
            for op in ("project fwd+bwd", "unproject fwd+bwd"):
                for label in labels:
                    peak = measure_memory(name, op, label, n, device, torch.get_num_threads())
                    row = {"device": device, "model": name, "op": op, "impl": label, "n": n}
                    row["peak_bytes"] = peak
                    results["memory"].append(row)
                    print(f"  memory {device} {name} {op} {label}: {peak}", file=sys.stderr)


def run_maps(args, results) -> None:
    rounds = args.rounds or (2 if args.quick else 10)
    for name in args.models:
        times = best_times(map_contenders(name), rounds, 0.0, "cpu")
        agreement = map_agreement(name)
        for label, seconds in times.items():
            results["maps"].append(
                {
                    "model": name,
                    "impl": label,
                    "ms": seconds * 1e3,
                    "opencv_max_px": agreement.get(label),
                }  # fmt: skip
            )
        print(f"  maps {name}: " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in times.items()),
              file=sys.stderr)  # fmt: skip


# ------------------------------------------------------------------------------------------------
# targets and tables


def _lookup(results, key, **match):
    for row in results[key]:
        if all(row.get(k) == v for k, v in match.items()):
            return row
    return None


def targets(results) -> list[dict]:
    """The targets of issue 6 as measured ratios at the largest N (CPU)."""
    rows = []
    n = max(r["n"] for r in results["throughput"]) if results["throughput"] else None
    get = lambda **m: _lookup(results, "throughput", device="cpu", n=n, **m)  # noqa: E731
    models = sorted({r["model"] for r in results["throughput"]}, key=list(CAMERAS).index)
    for name in models:
        for op in OPS:
            ours, theirs = (
                get(model=name, op=op, impl="unicam eager"),
                get(model=name, op=op, impl="naive eager"),
            )
            if ours and theirs:
                ratio = theirs["ns_per_point"] / ours["ns_per_point"]
                rows.append({"target": f"{name} {op}: unicam eager vs naive, speed", "ratio": ratio,
                             "goal": ">= 1", "pass": ratio >= 1})  # fmt: skip
        for op in ("project fwd+bwd", "unproject fwd+bwd"):
            ours = _lookup(results, "memory", device="cpu", model=name, op=op, impl="unicam eager")
            theirs = _lookup(results, "memory", device="cpu", model=name, op=op, impl="naive eager")
            if ours and theirs and ours["peak_bytes"] and theirs["peak_bytes"]:
                ratio = ours["peak_bytes"] / theirs["peak_bytes"]
                rows.append({"target": f"{name} {op}: unicam eager peak memory / naive", "ratio": ratio,
                             "goal": "<= 1", "pass": ratio <= 1})  # fmt: skip
    for name in models:
        eager = get(model=name, op="project", impl="unicam eager")
        fast = get(model=name, op="project", impl="unicam compiled")
        if eager and fast:
            ratio = eager["ns_per_point"] / fast["ns_per_point"]
            rows.append({"target": f"{name} project: compiled vs eager, speed", "ratio": ratio,
                         "goal": ">= 3", "pass": ratio >= 3, "n": n})  # fmt: skip
            fraction = fast["fraction_of_cached_bound"]
            rows.append({"target": f"{name} project: compiled, fraction of the working set's bound",
                         "ratio": fraction, "goal": ">= 0.333", "pass": fraction >= 1 / 3, "n": n})  # fmt: skip
    # issue 20: unicam compiled against the naive formula compiled, at every N from 1e5 (or
    # the largest N of a smaller run), and the compiled projection at the largest N against
    # the bandwidth beyond the cache
    sizes = sorted({r["n"] for r in results["throughput"]})
    for name in models:
        for op in OPS:
            for size in [s for s in sizes if s >= 100_000] or sizes[-1:]:
                get_n = lambda **m: _lookup(results, "throughput", device="cpu", n=size, **m)  # noqa: E731,B023
                ours, theirs = (
                    get_n(model=name, op=op, impl="unicam compiled"),
                    get_n(model=name, op=op, impl="naive compiled"),
                )
                if ours and theirs:
                    ratio = theirs["ns_per_point"] / ours["ns_per_point"]
                    rows.append({"target": f"{name} {op}: unicam compiled vs naive compiled, speed",
                                 "ratio": ratio, "goal": ">= 1", "pass": ratio >= 1, "n": size})  # fmt: skip
                planar = get_n(model=name, op=op, impl=PLANAR)
                if planar and theirs:
                    ratio = theirs["ns_per_point"] / planar["ns_per_point"]
                    rows.append({"target": f"{name} {op}: unicam planar compiled vs naive compiled, speed",
                                 "ratio": ratio, "goal": ">= 1", "pass": ratio >= 1, "n": size})  # fmt: skip
        if name in ("pinhole", "ucm", "eucm", "ds"):
            for label in ("unicam compiled", PLANAR):
                fast = get(model=name, op="project", impl=label)
                if fast:
                    fraction = fast["fraction_of_bound"]
                    what = "compiled" if label == "unicam compiled" else "planar compiled"
                    rows.append({"target": f"{name} project: {what}, fraction of the bandwidth bound",
                                 "ratio": fraction, "goal": ">= 0.5", "pass": fraction >= 0.5, "n": n})  # fmt: skip
                    fresh = fast.get("fraction_of_fresh_bound")
                    if fresh is not None:
                        rows.append({"target": f"{name} project: {what}, fraction of the bound into fresh pages",
                                     "ratio": fresh, "goal": ">= 0.5", "pass": fresh >= 0.5, "n": n})  # fmt: skip
    cv = get(model="ucm", op="project", impl="cv2.omnidir.projectPoints")
    for label in ("unicam eager", "unicam compiled"):
        ours = get(model="ucm", op="project", impl=label)
        if cv and ours:
            ratio = cv["ns_per_point"] / ours["ns_per_point"]
            rows.append({"target": f"ucm project: {label} vs cv2.omnidir.projectPoints, speed",
                         "ratio": ratio, "goal": ">= 10", "pass": ratio >= 10})  # fmt: skip
    for row in rows:
        row.setdefault("n", n)
    return rows


def _mib(nbytes: int | None) -> str:
    return f"{nbytes / 2**20:.0f} MiB" if nbytes else "unknown"


def _si(n: int) -> str:
    exponent = round(math.log10(n))
    return f"1e{exponent}" if 10**exponent == n else str(n)


def markdown(results) -> str:
    m = results["meta"]
    lines = [
        f"Measured {m['date']} on {m['cpu']} ({m['cores']} cores, {m['threads']} torch threads, "
        f"ATen CPU capability {m.get('isa')}), "
        f"torch {m['torch']}, OpenCV {m['opencv']}, kornia {m['kornia']}, Python {m['python']}"
        + (f", {m['cuda']}" if m["cuda"] else "")
        + f"; load average at the start {', '.join(f'{x:.1f}' for x in m['load_average'])}.",
        f"Reproduce: `{m['command']}`.",
        "",
    ]
    bw = results["bandwidth"]
    for device, values in bw.items():
        lines.append(
            f"Memory-copy bandwidth ({device}, bytes read + written): "
            f"{values['large'] / 1e9:.1f} GB/s for {values['large_bytes'] / 2**20:.0f} MiB buffers "
            f"(at least 4x the last-level cache, {_mib(results.get('last_level_cache_bytes'))}: "
            f"the bound below), {values['working_set'] / 1e9:.1f} GB/s for a "
            f"{values['working_set_bytes'] / 2**20:.0f} MiB buffer (the 1e6-point working set, "
            f"which may sit in the cache); "
            + (
                f"{values['large_fresh'] / 1e9:.1f} GB/s for the large buffer copied into a new "
                "tensor (`clone`: pages mapped and zeroed on first touch, as every result "
                "beyond 32 MiB lands in: the bound into fresh pages); "
                if values.get("large_fresh")
                else ""
            )
            + f"{values['fresh_output'] / 1e9:.1f} GB/s "
            "for the working set copied into a new tensor (`clone`: the fresh pages an "
            "operation's result lands in cost extra)."
        )
    lines.append("")
    rows = results["throughput"]
    if rows:
        sizes = sorted({r["n"] for r in rows})
        top = sizes[-1]
        for device in sorted({r["device"] for r in rows}, key=["cpu", "cuda"].index):
            lines += [
                f"### Throughput, float32, {device}",
                "",
                "ns per point at each N (lower is better); at N = " + _si(top) + ": million points "
                "per second, the fraction of the bandwidth-bound limit (the copy bandwidth beyond "
                "the last-level cache over the bytes a point moves: 21 for project and "
                "unproject, 41 with the backward pass) and the time relative to unicam eager "
                "(above 1: slower than unicam eager).",
                "",
                "| model | operation | implementation | "
                + " | ".join(f"ns/pt N={_si(n)}" for n in sizes)
                + f" | Mpt/s N={_si(top)} | of bound | / unicam eager |",
                "|---|---|---|" + "---:|" * (len(sizes) + 3),
            ]
            for name in CAMERAS:
                for op in OPS:
                    selected = [
                        r for r in rows if (r["device"], r["model"], r["op"]) == (device, name, op)
                    ]
                    labels = list(dict.fromkeys(r["impl"] for r in selected))
                    eager = _lookup(results, "throughput", device=device, model=name, op=op,
                                    impl="unicam eager", n=top)  # fmt: skip
                    for label in labels:
                        found = [_lookup(results, "throughput", device=device, model=name,
                                         op=op, impl=label, n=n) for n in sizes]  # fmt: skip
                        cells = [f"{r['ns_per_point']:.1f}" if r else "" for r in found]
                        r = found[-1]  # at N = top, the largest size
                        relative = (
                            r["ns_per_point"] / eager["ns_per_point"] if r and eager else math.nan
                        )
                        lines.append(
                            f"| {name} | {op} | {label} | " + " | ".join(cells)
                            + f" | {r['points_per_s'] / 1e6:.1f} | {r['fraction_of_bound']:.2f} | {relative:.2f} |"
                        )  # fmt: skip
            lines.append("")
    if results["compile_seconds"]:
        total = sum(results["compile_seconds"].values())
        slowest = max(results["compile_seconds"].items(), key=lambda kv: kv[1])
        lines += [f"torch.compile took {total:.0f} s for all {len(results['compile_seconds'])} "
                  f"functions (the slowest, {slowest[0]}, {slowest[1]:.0f} s), once per function "
                  "for every N (dynamic shapes).", ""]  # fmt: skip
    if results["memory"]:
        n = results["memory"][0]["n"]
        lines += [
            f"### Peak memory of forward + backward, N = {_si(n)}, float32",
            "",
            f"MiB beyond the inputs; {memory_method('cpu')}.",
            "",
            "| device | model | operation | unicam eager | naive eager | unicam compiled "
            "| naive compiled | unicam / naive |",
            "|---|---|---|---:|---:|---:|---:|---:|",
        ]
        for device in sorted({r["device"] for r in results["memory"]}):
            for name in CAMERAS:
                for op in ("project fwd+bwd", "unproject fwd+bwd"):
                    cells = []
                    values = {}
                    for label in ("unicam eager", "naive eager", *COMPILED):
                        r = _lookup(results, "memory", device=device, model=name, op=op, impl=label)
                        values[label] = r["peak_bytes"] if r else None
                        cells.append(f"{values[label] / 2**20:.1f}" if values[label] else "")
                    if not any(cells):
                        continue
                    ratio = (values["unicam eager"] / values["naive eager"]
                             if values["unicam eager"] and values["naive eager"] else math.nan)  # fmt: skip
                    lines.append(
                        f"| {device} | {name} | {op} | " + " | ".join(cells) + f" | {ratio:.2f} |"
                    )
        lines.append("")
    if results["maps"]:
        lines += [
            "### Building a 752 x 480 rectification map to a pinhole (CPU)",
            "",
            "Milliseconds, best of the rounds; the last column is the largest distance in pixels "
            "between OpenCV's map and that row's over pixels valid in both (both float32 arrays: "
            "the float64 path rounds to OpenCV's values exactly).",
            "",
            "| model | implementation | ms | OpenCV / this | max px vs OpenCV |",
            "|---|---|---:|---:|---:|",
        ]
        for name in CAMERAS:
            selected = [r for r in results["maps"] if r["model"] == name]
            cv = [r for r in selected if r["impl"].startswith("cv2")]
            for r in selected:
                ratio = f"{cv[0]['ms'] / r['ms']:.2f}" if cv else ""
                agree = f"{r['opencv_max_px']:.1e}" if r["opencv_max_px"] is not None else ""
                lines.append(f"| {name} | {r['impl']} | {r['ms']:.2f} | {ratio} | {agree} |")
        lines.append("")
    if results["targets"]:
        lines += [
            "### Targets (issues 6 and 20), CPU",
            "",
            "Speed targets are ratios of times (above 1: unicam is faster); fractions of the bound "
            "are of the copy bandwidth beyond the last-level cache (issue 20) or of the "
            "1e6-point working set's (issue 6, which measured it that way).",
            "",
            "| target | N | measured | goal | |",
            "|---|---:|---:|---|---|",
        ]
        for t in results["targets"]:
            lines.append(
                f"| {t['target']} | {_si(t['n'])} | {t['ratio']:.2f} | {t['goal']} "
                f"| {'pass' if t['pass'] else 'miss'} |"
            )
        lines.append("")
    if results["opencv_agreement"]:
        lines.append(
            "OpenCV's projections agree with unicam's to "
            + ", ".join(f"{v:.1e} px ({k})" for k, v in results["opencv_agreement"].items())
            + " on the benchmark's points in front of the camera."
        )
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small N, few repeats")
    parser.add_argument("--threads", type=int, default=None, help="torch and OpenCV threads")
    parser.add_argument("--out", default=None, help="JSON results (default: none)")
    parser.add_argument(
        "--markdown",
        default=str(ROOT / "docs" / "generated" / "benchmarks.md"),
        help="markdown tables for the docs ('' for none)",
    )
    parser.add_argument("--models", default=",".join(CAMERAS), help="comma-separated subset")
    parser.add_argument(
        "--only", default="throughput,memory,maps", help="sections: throughput, memory, maps"
    )
    parser.add_argument("--ops", default=",".join(OPS), help="comma-separated operations")
    parser.add_argument("--sizes", default=None, help="comma-separated N (default 1e3,...,1e7)")
    parser.add_argument("--rounds", type=int, default=None, help="timing rounds (default 7)")
    parser.add_argument("--no-compile", action="store_true", help="skip torch.compile")
    parser.add_argument("--cpu-only", action="store_true", help="skip CUDA even if present")
    parser.add_argument("--probe", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
        cv2.setNumThreads(args.threads)
    if args.probe:
        name, op, label, n, device = args.probe
        print(memory_probe(name, op, label, int(n), device))
        return
    args.models = [m for m in args.models.split(",") if m]
    for name in args.models:
        if name not in CAMERAS:
            parser.error(f"unknown model {name!r}; choose from {', '.join(CAMERAS)}")
    sections = set(args.only.split(","))
    args.ops = [op for op in args.ops.split(",") if op]
    for op in args.ops:
        if op not in OPS:
            parser.error(f"unknown operation {op!r}; choose from {', '.join(OPS)}")
    args.sizes_text, args.models_text = args.sizes, ",".join(args.models)
    if args.sizes:
        args.sizes = [int(float(n)) for n in args.sizes.split(",")]
    else:
        args.sizes = [1_000, 10_000] if args.quick else [1_000, 100_000, 1_000_000, 10_000_000]
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() and not args.cpu_only else [])
    results = {"meta": meta(args), "bandwidth": {}, "throughput": [], "memory": [], "maps": []}
    results.update({"targets": [], "compile_seconds": {}, "opencv_agreement": {}})
    working_set = min(args.sizes[-1], 1_000_000) * BYTES["project"]
    # The bound: a copy far beyond the last-level cache (4x it, at least 1 GiB), so that it
    # measures the memory, not the cache; the 1e6-point working set may fit the cache.
    llc = last_level_cache_bytes()
    large = max(4 * (llc or 0), 2**30)
    results["last_level_cache_bytes"] = llc
    print(f"  last-level cache {llc} bytes; bound measured on {large} byte buffers",
          file=sys.stderr)  # fmt: skip
    for device in devices:
        rounds = 3 if args.quick else 10
        results["bandwidth"][device] = {
            "working_set": copy_bandwidth(working_set, rounds, device),
            "working_set_bytes": working_set,
            "fresh_output": copy_bandwidth(working_set, rounds, device, fresh=True),
            "large": copy_bandwidth(large, rounds, device),
            "large_bytes": large,
            # every operation's result lands in new pages, which past glibc's mmap threshold
            # (32 MiB at most) the kernel maps and zeroes on first touch, call after call
            "large_fresh": copy_bandwidth(large, rounds, device, fresh=True),
        }
        gc.collect()
    results["memory_method"] = {device: memory_method(device) for device in devices}
    for name in args.models:
        agreement = opencv_agreement(name)
        if agreement is not None:
            results["opencv_agreement"][name] = agreement
    if "throughput" in sections:
        run_throughput(args, devices, results["bandwidth"], results)
    if "memory" in sections:
        run_memory(args, devices, results)
    if "maps" in sections:
        run_maps(args, results)
    results["targets"] = targets(results)
    results["meta"]["load_average_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    text = markdown(results)
    print(text)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1, default=str) + "\n")
    if args.markdown:
        path = Path(args.markdown)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


if __name__ == "__main__":
    main()
