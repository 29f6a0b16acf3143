"""Building a 752 x 480 rectification map: unicam against cv2.omnidir, in one run.

    python benchmarks/rectify_maps.py [--repeat N]

OpenCV has no Double Sphere model; the reference is cv2.omnidir.initUndistortRectifyMap
building the UCM (Mei) map, the closest thing it offers. unicam builds the EuRoC cam0 DS map
(and the UCM one, for a like-for-like row), eagerly in float64 and with the torch.compile-fused
kernel, which computes in float32 (about 1e-4 px from the float64 maps).
Times are the best of N runs (robust to other load on the machine); ratios are OpenCV's time
over unicam's, so > 1 means unicam is faster.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import cv2
import numpy as np
import torch

from unicam import DS, UCM, Pinhole
from unicam.rectify import remap_maps

SIZE = (752, 480)
DS_EUROC = DS(349.7560023050409, 348.72454229977037, 365.89440762590149, 249.32995565708704,
              -0.2409573942178872, 0.566996899163044, size=SIZE, dtype=torch.float64)  # fmt: skip
UCM_EUROC = UCM(460.008, 458.703, 365.899, 249.331, 0.648148, size=SIZE, dtype=torch.float64)
VIEW = Pinhole(300.0, 300.0, 375.5, 239.5, size=SIZE, dtype=torch.float64)


def best_of(function, repeat: int) -> float:
    function()
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def opencv_ucm():
    fx, fy, cx, cy, alpha = UCM_EUROC.params.tolist()
    K = np.array([[fx / (1 - alpha), 0, cx], [0, fy / (1 - alpha), cy], [0, 0, 1.0]])
    P = VIEW.K.numpy()
    xi = np.array([[alpha / (1 - alpha)]])
    flags = cv2.omnidir.RECTIFY_PERSPECTIVE
    return lambda: cv2.omnidir.initUndistortRectifyMap(
        K, np.zeros((1, 4)), xi, np.eye(3), P, SIZE, cv2.CV_32FC1, flags
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30)
    parser.add_argument("--threads", type=int, default=None, help="torch and OpenCV threads")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
        cv2.setNumThreads(args.threads)
    rows = [("cv2.omnidir.initUndistortRectifyMap, UCM", opencv_ucm())]
    rows.append(("unicam remap_maps, UCM, eager", lambda: remap_maps(UCM_EUROC, VIEW)))
    rows.append(("unicam remap_maps, DS, eager", lambda: remap_maps(DS_EUROC, VIEW)))
    start = time.perf_counter()
    remap_maps(DS_EUROC, VIEW, compile=True)
    compile_seconds = time.perf_counter() - start
    rows.append(
        (
            "unicam remap_maps, DS, compile=True (float32 kernel)",
            lambda: remap_maps(DS_EUROC, VIEW, compile=True),
        )
    )
    rows.append(
        (
            "unicam remap_maps, UCM, compile=True (float32 kernel)",
            lambda: remap_maps(UCM_EUROC, VIEW, compile=True),
        )
    )
    times = [(name, best_of(function, args.repeat)) for name, function in rows]
    reference = times[0][1]
    print(f"752 x 480 map to a pinhole; best of {args.repeat}; {time.strftime('%Y-%m-%d')}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"torch {torch.__version__} ({torch.get_num_threads()} threads), OpenCV {cv2.__version__} "
          f"({cv2.getNumThreads()} threads)\n")  # fmt: skip
    print("| map | ms | OpenCV / this |")
    print("|---|---|---|")
    for name, ms in times:
        print(f"| {name} | {ms:.2f} | {reference / ms:.2f} |")
    print(
        f"\nFirst compile=True call (compiling the fused kernel, once per models and size): {compile_seconds:.1f} s"
    )


if __name__ == "__main__":
    main()
