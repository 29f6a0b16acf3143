"""The ``unicam`` command line, through real processes on real files.

What a user types runs in a subprocess (``python -m unicam ...`` and the installed console
script), on files written to ``tmp_path``: conversions of a Basalt file and of a EuRoC
sensor.yaml, ``info`` on the real Basalt files, maps that ``cv2.remap`` takes, an image written.
Starting torch costs a second or two per process, so the many error paths (each exit 2 with one
``unicam: error:`` line) and the help texts run in-process through ``unicam.cli.main``, the
function the console script calls; two errors also go through a real process (``python -m
unicam`` and the console script) to pin down the exit status.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import unicam
from unicam import io
from unicam.cli import main
from unicam.convert import mapping_error
from unicam.rectify import pinhole_for, remap_maps

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
BASALT = DATA / "basalt"
DSCAMERA = DATA / "dscamera"
EUROC_DS = BASALT / "euroc_ds_calib.json"


def run(*args: object, command: list[str] | None = None) -> subprocess.CompletedProcess:
    """Run the command line in a new process, on this source tree."""
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    return subprocess.run(
        [*(command or [sys.executable, "-m", "unicam"]), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


def cli(capsys, *args: object) -> tuple[int, str, str]:
    """Run the command line in this process: (exit status, stdout, stderr)."""
    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def assert_one_line_error(status: int, err: str, match: str) -> None:
    assert status == 2, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    assert err.startswith("unicam: error: ") and "Traceback" not in err
    assert re.search(match, err), err


REPORT = re.compile(
    r"least-squares fit, \d+ iterations over \d+ pixels: rms (\S+) px, max (\S+) px, "
    r"coverage (\S+) %, mapping error (\S+) px"
)


def reports(stdout: str) -> list[tuple[float, float, float, float]]:
    return [tuple(map(float, m.groups())) for m in REPORT.finditer(stdout)]


# ------------------------------------------------------------------------------------------------
# entry points


def test_help(capsys):
    # In-process: every other test here that starts a process runs python -m unicam already.
    status, out, err = cli(capsys, "--help")
    assert status == 0 and err == ""
    for command in ("info", "convert", "rectify", "undistort"):
        assert f"    {command}" in out


def test_console_script_is_installed():
    script = shutil.which("unicam", path=os.path.dirname(sys.executable))
    assert script is not None, (
        f"no unicam console script next to {sys.executable}: pip install -e . installs it"
    )
    result = run("info", "no-such-calib.json", command=[script])
    assert result.returncode == 2 and result.stdout == ""
    assert (
        result.stderr
        == "unicam: error: cannot read no-such-calib.json: No such file or directory\n"
    )


@pytest.mark.parametrize("command", ["info", "convert", "rectify", "undistort"])
def test_every_command_has_help(capsys, command):
    status, out, err = cli(capsys, command, "--help")
    assert status == 0 and err == ""
    assert out.startswith(f"usage: unicam {command}")


def test_version(capsys):
    assert cli(capsys, "--version") == (0, f"unicam {unicam.__version__}\n", "")


# ------------------------------------------------------------------------------------------------
# info


def test_info_on_the_real_basalt_files():
    files = sorted(BASALT.glob("*.json"))
    result = run("info", *files)
    assert result.returncode == 0, result.stderr
    blocks = result.stdout.split("\n\n")
    assert len(blocks) == len(files)
    for path, block in zip(files, blocks, strict=True):
        cameras = io.load(path)
        lines = block.splitlines()
        assert lines[0] == f"{path}: Basalt calibration JSON (basalt), {len(cameras)} cameras"
        assert lines[1].startswith("  other fields: T_imu_cam")
        for index, camera in enumerate(cameras):
            start = lines.index(
                f"cam{index}: {type(camera).__name__} ({camera.name}), "
                f"{camera.size[0]} x {camera.size[1]}"
            )
            shown = dict(
                line.split() for line in lines[start + 1 : start + 1 + camera.params.numel()]
            )
            # every parameter by name, at full precision
            assert list(shown) == list(camera.param_names)
            assert [float(v) for v in shown.values()] == camera.params.tolist()
            fov = lines[start + 1 + camera.params.numel()]
            assert re.fullmatch(
                r"  field of view: horizontal \d+\.\d\d, vertical \d+\.\d\d, "
                r"diagonal \d+\.\d\d degrees",
                fov,
            ), fov
            if path == EUROC_DS:  # camera.fov() itself (KB4's is slow to compute twice)
                h, v, d = camera.fov().tolist()
                assert (
                    fov
                    == f"  field of view: horizontal {h:.2f}, vertical {v:.2f}, diagonal {d:.2f} degrees"
                )
    euroc = blocks[files.index(EUROC_DS)]
    assert "cam0: DS (ds), 752 x 480\n  fx     349.7560023050409\n" in euroc
    assert "horizontal 93.33, vertical 59.88, diagonal 110.66 degrees" in euroc


def test_info_names_each_format(capsys, tmp_path):
    yaml = pytest.importorskip("yaml")
    from test_io import KALIBR_EUROC_DS

    camchain = tmp_path / "camchain.yaml"
    camchain.write_text(KALIBR_EUROC_DS)
    assert yaml.safe_load(camchain.read_text())["cam0"]["camera_model"] == "ds"
    ucm = tmp_path / "ucm.json"
    io.save(ucm, unicam.UCM(235.4, 245.1, 186.5, 132.6, 0.65, size=(384, 256)))
    status, out, err = cli(capsys, "info", camchain, ucm)
    assert status == 0, err
    assert f"{camchain}: Kalibr camchain YAML (kalibr), 2 cameras" in out
    assert "  other fields: T_cn_cnm1, cam_overlaps, rostopic" in out  # cam1's own fields
    assert f"{ucm}: unicam JSON (unicam), 1 camera\ncam0: UCM (ucm), 384 x 256" in out


def test_info_reports_every_file_and_then_fails(capsys, tmp_path):
    """Issue 17, defect 3: a bad file among good ones is reported, the good ones too."""
    good = tmp_path / "good.json"
    io.save(good, unicam.UCM(235.4, 245.1, 186.5, 132.6, 0.65, size=(384, 256)))
    bad = tmp_path / "bad.yaml"
    bad.write_text("cam0: {camera_model: pinhole}\n")
    status, out, err = cli(capsys, "info", good, bad, BASALT / "euroc_eucm_calib.json")
    assert status == 2
    assert out.count("cam0: ") == 2 and f"{good}: unicam JSON" in out
    assert "euroc_eucm_calib.json: Basalt calibration JSON (basalt), 2 cameras" in out
    assert err.count("\n") == 1 and err.startswith(f"unicam: error: {bad}: cam0")
    status, out, err = cli(capsys, "info", bad, tmp_path / "missing.json")
    assert status == 2 and out == "" and err.count("unicam: error: ") == 2


def test_deep_nesting_is_one_line_and_exit_2(tmp_path):
    """Issue 17, defect 1: the reproducer, through a real process."""
    (tmp_path / "d.yaml").write_text("cam0: " + "[" * 1000 + "]" * 1000)
    (tmp_path / "d.json").write_text('{"value0": ' + "[" * 100000 + "]" * 100000 + "}")
    for name in ("d.yaml", "d.json"):
        result = run("info", tmp_path / name)
        assert_one_line_error(result.returncode, result.stderr, "nested too deeply")


# ------------------------------------------------------------------------------------------------
# convert


# one real file of each format unicam reads (tests/data; the COLMAP one and the constructed
# nerfstudio one hold two or three cameras)
SOURCES = {
    "basalt": BASALT / "euroc_eucm_calib.json",
    "kalibr": DATA / "kalibr" / "open_vins__config__tum_vi__kalibr_imucam_chain.yaml",
    "euroc": None,  # written by the test below (EuRoC's sensor.yaml)
    "colmap": DATA / "colmap" / "colmap__doc__format.rst__cameras.txt",
    "camodocal": DATA / "camodocal" / "VINS-Mono__config__euroc__euroc_config.yaml",
    "orbslam3": DATA / "orbslam3" / "ORB_SLAM3__Examples__Stereo__TUM-VI.yaml",
    "ros": DATA / "ros" / "rovio__cfg__p22021_equidist.yaml",
    "nerfstudio": DATA / "nerfstudio" / "constructed_nerfstudio_docs_per_frame.json",
}


@pytest.mark.parametrize("source", [s for s in SOURCES if SOURCES[s] is not None])
def test_convert_any_readable_format_to_any_writable_one(capsys, tmp_path, source):
    """convert without --to: the cameras as they are, in another format; a target that cannot
    hold a camera (DS in COLMAP, two cameras in a ROS camera_info) is refused by name."""
    path = SOURCES[source]
    cameras = io.load(path)
    cameras = cameras if isinstance(cameras, list) else [cameras]
    status, out, err = cli(capsys, "info", path)
    assert status == 0 and f"({source}), {len(cameras)} camera" in out
    for target in io.FORMATS:
        out_path = tmp_path / f"out.{target}"
        status, out, err = cli(capsys, "convert", path, "-o", out_path, "--format", target)
        if status == 0:
            back = io.load(out_path)
            back = back if isinstance(back, list) else [back]
            assert [type(c) for c in back] == [type(c) for c in cameras]
            for a, b in zip(cameras, back, strict=True):
                assert torch.equal(a.params, b.params) and a.size == b.size, (source, target)
            assert f"wrote {out_path}: {io.TITLES[target]}" in out
        else:
            assert_one_line_error(
                status, err, f"cannot write the cameras of {path} as --format {target}: "
            )
            assert re.search(
                r"cannot hold|no camera_type|holds? one camera|one Camera.type|one camera_model",
                err,
            )
            assert not out_path.exists()
    # rectify takes any of them too
    status, out, err = cli(capsys, "rectify", path, "-o", tmp_path / "maps.npz", "--fov", "80")
    assert status == 0, err
    assert np.load(tmp_path / "maps.npz")["map_x"].shape == tuple(reversed(cameras[0].size))


def test_convert_a_basalt_file_with_a_fit(tmp_path):
    out = tmp_path / "eucm_calib.json"
    result = run(
        "convert", EUROC_DS, "--to", "EUCM", "--format", "basalt", "-o", out, "--step", "16"
    )
    assert result.returncode == 0, result.stderr
    assert "cam0: DS -> EUCM" in result.stdout and "cam1: DS -> EUCM" in result.stdout
    fits = reports(result.stdout)
    assert len(fits) == 2
    for rms, worst, coverage, mapping in fits:
        assert rms < 0.01 and worst < 0.1 and coverage == 100.0 and mapping < 0.01
    assert f"wrote {out}: Basalt calibration JSON, 2 cameras" in result.stdout
    # It loads back, with the source's extrinsics, IMU and vignette kept (same format), and the
    # fitted cameras are Basalt's own EUCM calibration of the same cameras to a few 0.01 px.
    cameras, metadata = io.load(out, with_metadata=True)
    _, source = io.load(EUROC_DS, with_metadata=True)
    assert metadata == source
    for fitted, reference in zip(cameras, io.load(BASALT / "euroc_eucm_calib.json"), strict=True):
        assert isinstance(fitted, unicam.EUCM) and fitted.size == (752, 480)
        assert float(mapping_error(fitted, reference, step=16)) < 0.05


def test_convert_a_euroc_sensor_yaml_to_ds(tmp_path):
    """The issue's case: EuRoC's own mav0/cam0/sensor.yaml (RadTan) to Double Sphere."""
    pytest.importorskip("yaml")
    assert "radtan" in unicam.MODELS, "a EuRoC sensor.yaml is pinhole + radial-tangential"
    from test_io import EUROC_CAM0

    (tmp_path / "cam0").mkdir()
    sensor = tmp_path / "cam0" / "sensor.yaml"
    sensor.write_text(EUROC_CAM0)
    out = tmp_path / "ds.json"
    result = run("convert", sensor, "--to", "ds", "-o", out, "--step", "16")
    assert result.returncode == 0, result.stderr
    assert "cam0: RadTan -> DS" in result.stdout
    ((rms, worst, coverage, mapping),) = reports(result.stdout)
    # DS and the radial-tangential polynomial part ways in the corners of EuRoC's image (a
    # stand-in RadTan fits to 0.2 px within 45 degrees of the axis, about 1 px overall).
    assert rms < 2 and worst < 30 and coverage > 95
    assert f"wrote {out}: unicam JSON, 1 camera" in result.stdout
    assert (
        "note: the euroc file's other fields (sensor_type, comment, T_BS, rate_hz)" in result.stdout
    )
    ds = io.load(out)
    assert isinstance(ds, unicam.DS) and ds.size == (752, 480)
    # the written camera is the one reported on
    assert abs(float(mapping_error(io.load(sensor), ds, step=16)) - mapping) < 1e-3


def test_radtan_is_refused_as_basalt_before_any_fit(capsys, tmp_path):
    pytest.importorskip("yaml")
    assert "radtan" in unicam.MODELS
    from test_io import EUROC_CAM0

    sensor = tmp_path / "sensor.yaml"
    sensor.write_text(EUROC_CAM0)
    status, out, err = cli(
        capsys, "convert", sensor, "--to", "radtan", "--format", "basalt", "-o", tmp_path / "b.json"
    )
    assert_one_line_error(status, err, r"cannot write RadTan cameras as --format basalt: .*Basalt")
    assert out == "" and not (tmp_path / "b.json").exists()


def test_convert_exactly(capsys, tmp_path):
    source = tmp_path / "ucm.json"
    ucm = unicam.UCM(235.4, 245.1, 186.5, 132.6, 0.65, size=(384, 256), dtype=torch.float64)
    io.save(source, [ucm, ucm.flip()])
    out = tmp_path / "ds.json"
    status, stdout, err = cli(capsys, "convert", source, "--to", "ds", "-o", out)
    assert status == 0, err
    assert stdout.count("exact: the same pixel for every ray, no fit") == 2
    assert reports(stdout) == []
    for ds, original in zip(io.load(out), [ucm, ucm.flip()], strict=True):
        assert isinstance(ds, unicam.DS) and ds.xi.item() == 0.0
        assert ds.params[[0, 1, 2, 3, 5]].tolist() == original.params.tolist()


def test_convert_keeps_kalibr_metadata_in_kalibr(capsys, tmp_path):
    pytest.importorskip("yaml")
    from test_io import KALIBR_EUROC_DS

    source = tmp_path / "camchain.yaml"
    source.write_text(KALIBR_EUROC_DS)
    kept, dropped = tmp_path / "kept.yaml", tmp_path / "dropped.json"
    status, out, err = cli(
        capsys, "convert", source, "--to", "ds", "--format", "kalibr", "-o", kept
    )
    assert status == 0, err
    assert "kept the file's other fields: cam_overlaps, rostopic, T_cn_cnm1" in out
    assert io.load(kept, with_metadata=True)[1] == io.load(source, with_metadata=True)[1]
    status, out, err = cli(capsys, "convert", source, "--to", "ds", "-o", dropped)
    assert status == 0, err
    assert "use --format kalibr to keep them" in out
    meta = io.load(dropped, with_metadata=True)[1]
    assert meta.file == {} and not any(meta.cameras)


# ------------------------------------------------------------------------------------------------
# rectify and undistort


def test_rectify_writes_maps_cv2_remap_takes(tmp_path):
    cv2 = pytest.importorskip("cv2")
    out = tmp_path / "maps.npz"
    result = run("rectify", EUROC_DS, "-o", out, "--camera", "1", "--size", "376x240")
    assert result.returncode == 0, result.stderr
    camera = io.load(EUROC_DS)[1]
    expected = pinhole_for(camera, (376, 240), balance=0.0)  # the default, for this camera
    assert "default: the widest view with no black border, --balance 0" in result.stdout
    assert f"fx = fy = {expected.fx.item():.6g}" in result.stdout
    assert "valid:         100.0 % of the destination pixels" in result.stdout
    with np.load(out) as maps:
        assert sorted(maps.files) == ["K", "map_x", "map_y", "size", "valid"]
        map_x, map_y, valid = maps["map_x"], maps["map_y"], maps["valid"]
        assert map_x.dtype == map_y.dtype == np.float32 and map_x.shape == (240, 376)
        assert valid.dtype == bool and valid.all()
        np.testing.assert_allclose(maps["K"], expected.K.numpy(), rtol=1e-12)
        assert maps["size"].tolist() == [376, 240]
    reference = remap_maps(camera, expected)
    np.testing.assert_array_equal(map_x, reference[0])
    np.testing.assert_array_equal(map_y, reference[1])
    image = np.random.default_rng(0).integers(0, 256, (480, 752), dtype=np.uint8)
    assert cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR).shape == (240, 376)


def test_undistort_writes_the_rectified_image(tmp_path):
    cv2 = pytest.importorskip("cv2")
    calibration, photo = DSCAMERA / "calibration.json", DSCAMERA / "sample.jpg"
    out = tmp_path / "pinhole.png"
    result = run("undistort", calibration, photo, "-o", out, "--size", "320x240")
    assert result.returncode == 0, result.stderr
    # A camera that sees past 180 degrees: --balance 0 is unbounded, so the default is 90 degrees.
    assert "so --fov 90" in result.stdout
    assert f"wrote {out}: 320 x 240" in result.stdout
    written = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    camera = io.load(calibration)
    map_x, map_y, _ = remap_maps(camera, pinhole_for(camera, (320, 240), fov=90.0))
    image = cv2.imread(str(photo), cv2.IMREAD_UNCHANGED)
    expected = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    assert written.shape == (240, 320, 3) and written.dtype == np.uint8
    np.testing.assert_array_equal(written, expected)  # PNG is lossless
    assert written.mean() > 20  # the photograph, not a black frame


def test_undistort_without_opencv_says_how_to_install_it(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 raises ImportError
    status, out, err = cli(
        capsys,
        "undistort",
        DSCAMERA / "calibration.json",
        DSCAMERA / "sample.jpg",
        "-o",
        tmp_path / "o.png",
    )
    assert_one_line_error(status, err, r"pip install opencv-python-headless")
    assert out == ""


# ------------------------------------------------------------------------------------------------
# errors: exit status 2 and one line, never a traceback


def test_errors_through_a_real_process(tmp_path):
    broken = tmp_path / "calib.json"
    document = json.loads(EUROC_DS.read_text())
    del document["value0"]["intrinsics"][1]["intrinsics"]["alpha"]
    broken.write_text(json.dumps(document))
    result = run("info", broken)
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr == (
        f"unicam: error: {broken}: value0.intrinsics[1].intrinsics: missing 'alpha' for "
        "camera_type 'ds'\n"
    )


@pytest.fixture
def files(tmp_path) -> dict[str, Path]:
    """Small files for the error cases."""
    paths = {
        "bad.json": '{"value0": {"intrinsics": [{"camera_type": "ds", "intrinsics": '
        '{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "xi": 0}}], "resolution": [[10, 10]]}}',
        "alpha.json": '{"value0": {"intrinsics": [{"camera_type": "ds", "intrinsics": '
        '{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "xi": 0, "alpha": 1.5}}], "resolution": [[10, 10]]}}',
        "bal.json": '{"value0": {"intrinsics": [{"camera_type": "bal", "intrinsics": '
        '{"f": 1, "k1": 0, "k2": 0}}], "resolution": [[10, 10]]}}',
        "bad.yaml": "cam0: [1, 2\n",
        "empty.json": "",
        "text.txt": "not a calibration\n",
        "binary.json": b"\xff\xfe\x00\x01",
        "nosize.json": '{"format": "unicam", "version": 1, "cameras": [{"model": "eucm", "params": '
        '{"fx": 460.0, "fy": 459.0, "cx": 365.0, "cy": 249.0, "alpha": 0.59, "beta": 1.1}, '
        '"size": null}]}',
        "ucm1.json": '{"format": "unicam", "version": 1, "cameras": [{"model": "ucm", "params": '
        '{"fx": 460.0, "fy": 459.0, "cx": 365.0, "cy": 249.0, "alpha": 1.0}, "size": [752, 480]}]}',
    }
    result = {}
    for name, content in paths.items():
        path = tmp_path / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        result[name] = path
    result["dir"] = tmp_path
    result["missing"] = tmp_path / "missing.json"
    result["out"] = tmp_path / "out.json"
    result["nofolder"] = tmp_path / "no" / "out.json"
    return result


ERRORS = [
    # (arguments, with {name} for the files above, a pattern the message must match)
    ("", r"required: COMMAND \(see 'unicam --help'\)"),
    ("calibrat x.json", r"invalid choice: 'calibrat'"),
    ("calibrate x.json", r"required: --model, --out \(see 'unicam calibrate --help'\)"),
    ("calibrate x.json --model sphere --out o", r"argument --model: invalid choice: 'sphere'"),
    ("info", r"required: CALIB \(see 'unicam info --help'\)"),
    ("info {missing}", r"cannot read .*missing\.json: No such file or directory"),
    ("info {dir}", r"cannot read .*: Is a directory"),
    ("info {bad.json}", r"bad\.json: value0\.intrinsics\[0\]\.intrinsics: missing 'alpha'"),
    ("info {alpha.json}", r"alpha\.json: .*DS parameter alpha must be in \[0, 1\], got 1\.5"),
    ("info {bal.json}", r"bal\.json: .*'bal' is Basalt's, but not modelled by unicam"),
    ("info {bad.yaml}", r"bad\.yaml: not valid YAML: .*\(line 2, column 1\)"),
    ("info {empty.json}", r"empty\.json: the file is empty"),
    ("info {text.txt}", r"text\.txt: expected a calibration"),
    ("info {binary.json}", r"binary\.json: not a text file"),
    ("info --json {bad.json}", r"unrecognized arguments: --json"),
    (
        "convert {nosize.json} -o {out} --format kalibr",
        r"cannot write the cameras of .*nosize\.json as --format kalibr: camera 0 has no image size",
    ),
    ("convert {nosize.json} --to ds", r"required: -o/--output"),
    (
        "convert {nosize.json} --to sphere -o {out}",
        r"argument --to: invalid choice: 'sphere' \(choose from .*'ds'",
    ),
    (
        "convert {nosize.json} --to ds -o {out} --format euroc",
        r"argument --format: invalid choice: 'euroc'",
    ),
    (
        "convert {nosize.json} --to ds -o {out} --step 0",
        r"argument --step: .*integer >= 1, got '0'",
    ),
    ("convert {nosize.json} --to ds -o {out} --step two", r"argument --step: .*got 'two'"),
    (
        "convert {nosize.json} --to ds -o {out} --max-angle nan",
        r"argument --max-angle: .*in \(0, 180\], got 'nan'",
    ),
    ("convert {nosize.json} --to ds -o {out} --max-angle 0", r"argument --max-angle"),
    (
        "convert {nosize.json} --to ds -o {out}",
        r"cam0 of .*nosize\.json has no image size, which a fit to DS needs",
    ),
    (
        "convert {nosize.json} --to eucm -o {out} --format basalt",
        r"cannot write EUCM cameras as --format basalt: camera 0 has no image size",
    ),
    (
        "convert {ucm1.json} --to ucm -o {out} --format kalibr",
        r"UCM alpha = 1 has no Kalibr omni form",
    ),
    (
        "convert {nosize.json} --to eucm -o {nofolder}",
        r"cannot write .*out\.json: the folder .* does not exist",
    ),
    ("convert {nosize.json} --to eucm -o {dir}", r"cannot write .*: it is a folder"),
    (
        "rectify {euroc} -o {out} --size 640",
        r"argument --size: expected WIDTHxHEIGHT, two positive integers such as 640x480, got '640'",
    ),
    ("rectify {euroc} -o {out} --size 0x480", r"argument --size: .*got '0x480'"),
    ("rectify {euroc} -o {out} --size 640x480x3", r"argument --size: .*got '640x480x3'"),
    ("rectify {euroc} -o {out} --size -640x480", r"argument --size"),
    ("rectify {euroc} -o {out} --size 40000x480", r"argument --size: 40000x480 is too large"),
    ("rectify {euroc} -o {out} --fov 180", r"argument --fov: .*in \(0, 180\), got '180'"),
    ("rectify {euroc} -o {out} --fov inf", r"argument --fov"),
    ("rectify {euroc} -o {out} --balance 1.5", r"argument --balance: .*in \[0, 1\], got '1.5'"),
    (
        "rectify {euroc} -o {out} --balance 0.5 --fov 90",
        r"argument --fov: not allowed with argument --balance",
    ),
    (
        "rectify {euroc} -o {out} --camera 2",
        r"--camera 2: .*euroc_ds_calib\.json holds 2 cameras \(0 to 1\)",
    ),
    ("rectify {euroc} -o {out} --camera -1", r"argument --camera: .*integer >= 0, got '-1'"),
    (
        "rectify {nosize.json} -o {out} --size 64x48",
        r"cam0 of .*nosize\.json has no image size, which rectification needs",
    ),
    ("rectify {euroc} -o {nofolder}", r"cannot write .*out\.json: the folder .* does not exist"),
    ("rectify {euroc}", r"required: -o/--output"),
    ("undistort {photo_calib} -o {out}.png", r"required: IMAGE"),
    (
        "undistort {photo_calib} {missing} -o {out}.png",
        r"cannot read .*missing\.json: no such file",
    ),
    (
        "undistort {photo_calib} {bad.json} -o {out}.png",
        r"cannot read .*bad\.json: not an image OpenCV can read",
    ),
    (
        "undistort {euroc} {photo} -o {out}.png",
        r"sample\.jpg is 640 x 480 but cam0 of .*euroc_ds_calib\.json is calibrated for 752 x 480",
    ),
    (
        "undistort {photo_calib} {photo} -o {out}.unknown",
        r"OpenCV has no image writer for that file name",
    ),
    ("undistort {photo_calib} {photo} -o {nofolder}.png", r"the folder .* does not exist"),
    (
        "undistort {photo_calib} {photo} -o {out}.png --camera 1",
        r"--camera 1: .* holds 1 camera \(--camera 0\)",
    ),
]


@pytest.mark.parametrize(("arguments", "match"), ERRORS, ids=[a or "nothing" for a, _ in ERRORS])
def test_errors_exit_2_with_one_line(capsys, files, arguments, match):
    if "undistort" in arguments:
        pytest.importorskip("cv2")
    if ".yaml" in arguments:
        pytest.importorskip("yaml")
    names = {
        **{key: str(path) for key, path in files.items()},
        "euroc": str(EUROC_DS),
        "photo": str(DSCAMERA / "sample.jpg"),
        "photo_calib": str(DSCAMERA / "calibration.json"),
    }
    argv = [re.sub(r"\{([^}]+)\}", lambda m: names[m[1]], part) for part in arguments.split()]
    status = main(argv)
    captured = capsys.readouterr()
    assert_one_line_error(status, captured.err, match)
    assert not files["out"].exists() and not files["nofolder"].parent.exists()
