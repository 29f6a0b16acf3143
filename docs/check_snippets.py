"""Run every Python code block of the docs, page by page, and say which fail.

    python docs/check_snippets.py                 (from the repository root, in the project's venv)
    python docs/check_snippets.py docs/conventions.md docs/tutorials/depth-network.md

The blocks of one page run in order in one namespace, as a reader would paste them, in a
temporary folder that holds what the pages name: ``tests/`` and ``examples/`` of this checkout,
the Basalt calibrations (``euroc_ds_calib.json``, ...), EuRoC's ``mav0/cam0/sensor.yaml`` and
the dscamera photograph (``sample.jpg``, ``calibration.json``), a 752 x 480 ``frame.png`` and
the ``maps.npz`` of ``unicam rectify euroc_ds_calib.json -o maps.npz``. A block right after a line
``<!-- not run: REASON -->`` is skipped. Exits 1 if any block fails.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path

import cv2

from unicam import cli

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
BLOCK = re.compile(r"^(?P<skip><!-- not run:[^\n]*-->\n)?```python\n(?P<code>.*?)^```", re.S | re.M)

SENSOR_YAML = """\
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
"""


def prepare(folder: Path) -> None:
    for name in ("tests", "examples"):
        (folder / name).symlink_to(ROOT / name)
    for path in (ROOT / "tests" / "data" / "basalt").glob("*.json"):
        shutil.copy(path, folder / path.name)
    for name in ("sample.jpg", "calibration.json"):
        shutil.copy(ROOT / "tests" / "data" / "dscamera" / name, folder / name)
    (folder / "mav0" / "cam0").mkdir(parents=True)
    (folder / "mav0" / "cam0" / "sensor.yaml").write_text(SENSOR_YAML)
    photo = cv2.imread(str(folder / "sample.jpg"))
    cv2.imwrite(str(folder / "frame.png"), cv2.resize(photo, (752, 480)))
    here = os.getcwd()
    os.chdir(folder)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            cli.main(["rectify", "euroc_ds_calib.json", "-o", "maps.npz"])
    finally:
        os.chdir(here)


def pages(arguments: list[str]) -> list[Path]:
    if arguments:
        return [Path(a).resolve() for a in arguments]
    return sorted(p for p in DOCS.rglob("*.md") if "generated" not in p.parts)


def main(arguments: list[str]) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    failures = total = skipped = 0
    for page in pages(arguments):
        blocks = list(BLOCK.finditer(page.read_text()))
        if not blocks:
            continue
        namespace: dict = {"__name__": "__snippet__"}
        with tempfile.TemporaryDirectory(prefix="unicam-snippets-") as folder:
            prepare(Path(folder))
            here = os.getcwd()
            os.chdir(folder)
            try:
                for block in blocks:
                    line = page.read_text()[: block.start("code")].count("\n") + 1
                    where = f"{page.relative_to(ROOT)}:{line}"
                    if block["skip"]:
                        skipped += 1
                        print(f"skip  {where}")
                        continue
                    total += 1
                    start = time.time()
                    try:
                        exec(compile(block["code"], where, "exec"), namespace)
                    except Exception:
                        failures += 1
                        print(f"FAIL  {where}")
                        traceback.print_exc()
                    else:
                        print(f"ok    {where} ({time.time() - start:.1f} s)")
            finally:
                os.chdir(here)
    print(f"{total - failures} passed, {failures} failed ({skipped} skipped)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
