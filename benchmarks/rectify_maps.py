"""Building a 752 x 480 rectification map, unicam against OpenCV: the maps section of run.py.

    python benchmarks/rectify_maps.py [--repeat N] [--threads N]

Kept as its own command for the map numbers alone; ``python benchmarks/run.py`` measures the
same maps (every model, eager float64 and ``compile=True``, against cv2.omnidir, cv2.fisheye
and cv2.initUndistortRectifyMap) along with everything else, and its docstring says how.
"""

from __future__ import annotations

import argparse

from run import main as run

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30, help="rounds; the best one counts")
    parser.add_argument("--threads", type=int, default=None, help="torch and OpenCV threads")
    args = parser.parse_args()
    argv = ["--only", "maps", "--markdown", "", "--rounds", str(args.repeat)]
    run(argv + (["--threads", str(args.threads)] if args.threads else []))
