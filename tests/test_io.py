"""Calibration files: real Basalt files, Kalibr and EuRoC files in their tools' layout, round
trips through every format, metadata kept, and every error naming the file and the field.

Every model of ``unicam.MODELS`` has its cases here; a model or an example missing from this
file fails the tests that need it (never a skip).
"""

from __future__ import annotations

import json
import math
import pickle
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import unicam
from models_spec import ARIA_SLAM_LEFT
from unicam import DS, EUCM, UCM, Pinhole, io

yaml = pytest.importorskip("yaml")

DATA = Path(__file__).parent / "data" / "basalt"
F64 = torch.float64


def model(name: str) -> type[unicam.CameraModel]:
    """The registered model; a test that names a model the registry lacks fails."""
    assert name in unicam.MODELS, f"unicam has no {name!r} model (unicam/models/{name}.py)"
    return unicam.MODELS[name]


# One calibration per model, from design.md and the real Basalt files: (params, size).
EXAMPLES = {
    "pinhole": ((458.654, 457.296, 367.215, 248.375), (752, 480)),
    # The Fang et al. UCM at 384 x 256 (design.md).
    "ucm": ((235.4, 245.1, 186.5, 132.6, 0.650), (384, 256)),
    # EuRoC cam0, design.md (17 significant digits, the same doubles as Basalt's files).
    "eucm": (
        (
            460.76484651566468,
            459.4051018049483,
            365.8937161309615,
            249.33499869752445,
            0.5903365915227143,
            1.127468196965374,
        ),
        (752, 480),
    ),
    "ds": (
        (
            349.7560023050409,
            348.72454229977037,
            365.89440762590149,
            249.32995565708704,
            -0.2409573942178872,
            0.566996899163044,
        ),
        (752, 480),
    ),
    # T265 cam0 (t265_kb4_calib.json).
    "kb4": (
        (
            286.60144163375526,
            286.4617087423328,
            422.2765876951761,
            395.2246466040553,
            -0.006762412326815424,
            0.045170283325720005,
            -0.043515167278210636,
            0.008374959821591333,
        ),
        (848, 800),
    ),
    # EuRoC's own sensor.yaml, cam0.
    "radtan": (
        (458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05),
        (752, 480),
    ),
    # VINS-Fusion's T265 Kalibr omni-radtan cam0 (tests/data/kalibr/whyscience-VINS-Fusion__
    # config__realsense_t265_MEI__cameras_calibration-camchain.yaml)
    "mei": (
        (
            840.3541786270555,
            841.7395501100224,
            426.05865129442844,
            400.00487827975144,
            2.001096742981025,
            0.26251514138713067,
            -0.8542295909903589,
            0.005012383463787277,
            0.0003963320511238702,
        ),
        (848, 800),
    ),
    # ROS camera_calibration_parsers' rational calib8.ini, with thin prism terms added
    "opencv": (
        (
            369.344588,
            367.15433,
            320.739078,
            203.59245,
            0.189544,
            -0.018229,
            -0.00063,
            5.4e-05,
            -0.000212,
            0.543582,
            -0.027892,
            0.0,
            0.0012,
            -0.0003,
            0.0007,
            0.0001,
        ),
        (640, 480),
    ),
    # SVO's ATAN camera (rpg_svo camera_atan.yaml), Kalibr's pinhole-fov
    "fov": ((383.013152, 382.39248, 344.7056, 244.32688, 0.932), (752, 480)),
    # COLMAP's THIN_PRISM_FISHEYE oracle camera (TUM-VI's KB4 with tangential and prism terms)
    "thin_prism_fisheye": (
        (
            190.97847715128717,
            190.9733070521226,
            254.93170605935475,
            256.8974428996504,
            0.0034823894022493434,
            0.0007150348452162257,
            0.0001,
            -0.0002,
            -0.0020532361418706202,
            0.00020293673591811182,
            0.0003,
            -0.0001,
        ),
        (512, 512),
    ),
    # Project Aria's left SLAM camera (projectaria_tools' mps_sample online_calibration.jsonl)
    "rad_tan_thin_prism_fisheye": (
        ARIA_SLAM_LEFT,
        (640, 480),
    ),
    # the panoramic destinations (unicam's own format only)
    "equirectangular": ((81.48733086305042, 81.48733086305042, 255.5, 127.5), (512, 256)),
    "cylindrical": ((100.0, 100.0, 320.0, 240.0), (640, 480)),
}

COLMAP_MODELS = [
    *("pinhole", "radtan", "kb4", "eucm", "opencv", "fov"),
    *("thin_prism_fisheye", "rad_tan_thin_prism_fisheye"),
]
FORMAT_MODELS = {
    "unicam": sorted(set(EXAMPLES) | set(unicam.MODELS)),
    "basalt": ["pinhole", "ucm", "eucm", "ds", "kb4", "fov"],
    "kalibr": ["pinhole", "radtan", "kb4", "ucm", "ds", "eucm", "mei", "fov"],
    "colmap": COLMAP_MODELS,
    "colmap-bin": COLMAP_MODELS,
    "camodocal": ["pinhole", "radtan", "kb4", "mei"],
    "orbslam3": ["pinhole", "radtan", "kb4", "opencv"],
    "ros": ["pinhole", "radtan", "kb4", "opencv"],
    "nerfstudio": ["pinhole", "radtan", "kb4", "opencv"],
}
# the formats that hold one camera a file
SINGLE = ("camodocal", "ros")
ROUND_TRIPS = [(f, m) for f, models in FORMAT_MODELS.items() for m in models]


def example(name: str, flip: bool = False) -> unicam.CameraModel:
    cls = model(name)
    params, size = EXAMPLES.get(name, (None, None))
    assert params is not None, f"no example calibration for {name!r} in test_io.py: add one"
    camera = cls.from_params(torch.tensor(params, dtype=F64), size)
    return camera.flip() if flip else camera


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def same(a: unicam.CameraModel, b: unicam.CameraModel, rtol: float = 0.0) -> None:
    assert type(a) is type(b)
    assert a.size == b.size
    assert b.dtype == F64 and b.batch_shape == ()
    torch.testing.assert_close(b.params, a.params.to(F64), rtol=rtol, atol=0.0)


def holdable(camera, format):
    """``camera`` with the parameters its model's first form in ``format`` fixes set to their
    values (COLMAP's FULL_OPENCV has no thin-prism terms: they must be 0 to be written)."""
    format = format.removesuffix("-bin")
    forms = [form for form in type(camera).files if form.format == format]
    names = type(camera).param_names
    fixed = {n: v for n, v in (forms[0].fixed if forms else {}).items() if n in names}
    if not fixed:
        return camera
    params = camera.params.clone()
    for name, value in fixed.items():
        params[..., names.index(name)] = value
    return type(camera).from_params(params, camera.size)


# ------------------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize(("format", "name"), ROUND_TRIPS, ids=[f"{f}-{m}" for f, m in ROUND_TRIPS])
def test_round_trip(tmp_path, format, name):
    camera = holdable(example(name), format)
    path = tmp_path / "calib.txt"  # the extension says nothing: the content tells the format
    io.save(path, camera, format=format)
    loaded = io.load(path)
    # Exact, except Kalibr's omni form of UCM, which is converted (xi = alpha / (1 - alpha)).
    rtol = 1e-14 if (format, name) == ("kalibr", "ucm") else 0.0
    same(camera, loaded, rtol)

    pair = [camera, holdable(example(name, flip=True), format)]
    if format in SINGLE:
        with pytest.raises(ValueError, match="holds one camera, got 2"):
            io.save(path, pair, format=format)
        return
    io.save(path, pair, format=format)
    loaded = io.load(path)
    assert isinstance(loaded, list) and len(loaded) == 2
    for original, back in zip(pair, loaded, strict=True):
        same(original, back, rtol)


@pytest.mark.parametrize("format", [f for f, models in FORMAT_MODELS.items() if "ds" in models])
def test_float32_camera_saves_its_exact_values(tmp_path, format):
    camera = DS(*EXAMPLES["ds"][0], size=(752, 480))  # float32
    io.save(tmp_path / "calib", camera, format=format)
    loaded = io.load(tmp_path / "calib")
    assert loaded.dtype == F64
    assert torch.equal(loaded.params, camera.params.to(F64))


def test_unicam_layout_is_explicit(tmp_path):
    camera = example("eucm")
    io.save(tmp_path / "cam.json", camera)
    assert json.loads((tmp_path / "cam.json").read_text()) == {
        "format": "unicam",
        "version": 1,
        "cameras": [
            {
                "model": "eucm",
                "params": dict(zip(EUCM.param_names, EXAMPLES["eucm"][0], strict=True)),
                "size": [752, 480],
            }
        ],
    }


def test_unicam_keeps_a_missing_size(tmp_path):
    camera = UCM(300.0, 300.0, 320.0, 240.0, 0.6, dtype=F64)
    io.save(tmp_path / "cam.json", camera)
    assert io.load(tmp_path / "cam.json").size is None
    for format in ("basalt", "kalibr"):
        with pytest.raises(ValueError, match="camera 0 has no image size"):
            io.save(tmp_path / "cam.json", camera, format=format)


# ------------------------------------------------------------------------------------------------
# the real Basalt files


def test_basalt_euroc_ds_matches_the_reference_calibration():
    cams = io.load(DATA / "euroc_ds_calib.json")
    assert isinstance(cams, list) and len(cams) == 2
    cam0, cam1 = cams
    assert isinstance(cam0, DS) and isinstance(cam1, DS)
    assert cam0.size == cam1.size == (752, 480)
    assert cam0.dtype == F64
    # design.md's numbers, digit for digit (design.md prints 17 significant digits).
    assert cam0.params.tolist() == [
        349.7560023050409,
        348.72454229977037,
        365.89440762590149,
        249.32995565708704,
        -0.2409573942178872,
        0.566996899163044,
    ]
    assert cam1.xi.item() == -0.21300835384809327 and cam1.alpha.item() == 0.5767008625037023


def test_basalt_euroc_eucm_matches_the_reference_calibration():
    cam0, cam1 = io.load(DATA / "euroc_eucm_calib.json")
    assert isinstance(cam0, EUCM) and cam0.size == (752, 480)
    assert cam0.params.tolist() == [
        460.76484651566468,
        459.4051018049483,
        365.8937161309615,
        249.33499869752445,
        0.5903365915227143,
        1.127468196965374,
    ]
    assert cam1.beta.item() == 1.0907289821146677


def test_basalt_tumvi_ds():
    cam0, cam1 = io.load(DATA / "tumvi_512_ds_calib.json")
    assert isinstance(cam0, DS) and cam0.size == (512, 512)
    assert cam0.fx.item() == 158.28600034966976 and cam1.alpha.item() == 0.5925543396658507


def test_basalt_t265_kb4():
    kb4 = model("kb4")
    cam0, cam1 = io.load(DATA / "t265_kb4_calib.json")
    assert isinstance(cam0, kb4) and cam0.size == (848, 800)
    assert cam0.params.tolist() == list(EXAMPLES["kb4"][0])
    assert cam1.params[-1].item() == 0.009643678532407407


BASALT_FILES = sorted(p.name for p in DATA.glob("*.json"))


@pytest.mark.parametrize("name", BASALT_FILES)
def test_basalt_file_saved_again_is_identical(tmp_path, name):
    if name.startswith("t265"):
        model("kb4")
    source = DATA / name
    cams, meta = io.load(source, with_metadata=True)
    io.save(tmp_path / name, cams, metadata=meta)  # format from the metadata: basalt
    written = (tmp_path / name).read_text()
    assert json.loads(written) == json.loads(source.read_text())
    # Even the text: Basalt's key order and 4-space layout, repr floats; only the final newline
    # (Basalt writes none) differs.
    assert written == source.read_text() + "\n"


UPSTREAM = sorted((DATA / "upstream").glob("*.json"))


@pytest.mark.parametrize("source", UPSTREAM, ids=[p.name for p in UPSTREAM])
def test_upstream_basalt_file_saved_again_has_the_same_values(tmp_path, source):
    """Issue 17, defect 4: what holds on Basalt's own files. The same document (fields, order,
    every value the same double); text lines differ only by another text of the same number or
    by indentation."""
    cams, meta = io.load(source, with_metadata=True)
    io.save(tmp_path / source.name, cams, metadata=meta)
    written = (tmp_path / source.name).read_text()
    mine, theirs = json.loads(written), json.loads(source.read_text())
    assert mine == theirs
    assert json.dumps(mine) == json.dumps(theirs)  # the key order too
    if source.name != "euroc_ds_calib.json":  # others have lists on one line, by hand
        return
    a, b = source.read_text().splitlines(), written.splitlines()
    assert len(a) == len(b)
    changed = 0
    for old, new in zip(a, b, strict=True):
        if old == new:
            continue
        changed += 1
        left, right = old.strip().rstrip(","), new.strip().rstrip(",")
        if left == right:  # indentation only
            continue
        key_a, _, value_a = left.rpartition(" ")
        key_b, _, value_b = right.rpartition(" ")
        assert key_a == key_b and float(value_a) == float(value_b), (old, new)
    assert (changed, len(a)) == (61, 229)  # the count, as docs/calibration-files.md says


def test_basalt_metadata_is_everything_but_the_cameras():
    cams, meta = io.load(DATA / "euroc_ds_calib.json", with_metadata=True)
    raw = json.loads((DATA / "euroc_ds_calib.json").read_text())["value0"]
    assert meta.format == "basalt"
    assert list(meta.file) == [k for k in raw if k not in ("intrinsics", "resolution")]
    assert meta.file["T_imu_cam"] == raw["T_imu_cam"] and len(meta.file["T_imu_cam"]) == 2
    assert meta.file["vignette"] == raw["vignette"]
    assert meta.file["mocap_to_imu_offset_ns"] == 140763258159875
    assert isinstance(meta.file["cam_time_offset_ns"], int)
    assert meta.cameras == [{}, {}]


def test_basalt_metadata_survives_a_change_of_intrinsics(tmp_path):
    (cam0, cam1), meta = io.load(DATA / "euroc_eucm_calib.json", with_metadata=True)
    io.save(tmp_path / "new.json", [cam0.scale(0.5), cam1], metadata=meta)
    (new0, _), new_meta = io.load(tmp_path / "new.json", with_metadata=True)
    assert new_meta == meta
    assert new0.size == (376, 240)
    assert torch.equal(new0.params, cam0.scale(0.5).params)


# ------------------------------------------------------------------------------------------------
# Kalibr camchain, in Kalibr's layout: PyYAML's sorted keys, lists inline, matrices by rows.
# EuRoC extrinsics from the sensor.yaml T_BS: T_cam_imu = inv(T_BS), T_c1_c0 = inv(T_BS1) T_BS0.

KALIBR_EUROC_RADTAN = """\
cam0:
  T_cam_imu:
  - [0.0148655429818, 0.999557249008, -0.0257744366974, 0.06522290953550845]
  - [-0.999880929698, 0.0149672133247, 0.00375618835797, -0.02070638549270826]
  - [0.00414029679422, 0.025715529948, 0.999660727178, -0.00805460246002837]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
  timeshift_cam_imu: -8.121e-05
cam1:
  T_cam_imu:
  - [0.0125552670891, 0.999598781151, -0.0253898008918, -0.04490198068248875]
  - [-0.999755099723, 0.0130119051815, 0.0179005838253, -0.02056977125891314]
  - [0.0182237714554, 0.0251588363115, 0.999517347078, -0.00863813512603014]
  - [0.0, 0.0, 0.0, 1.0]
  T_cn_cnm1:
  - [0.9999972564774496, 0.00231206719242016, 0.00037600810235099, -0.11007380812713924]
  - [-0.00231713572328462, 0.9998980485065276, 0.01408983584669731, 0.00039912154701446]
  - [-0.00034339312058883, -0.01409066845267035, 0.9999006626381796, -0.00085370250335132]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05]
  distortion_model: radtan
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
  timeshift_cam_imu: -8.121e-05
"""

# The EuRoC DS calibration of Basalt's file, as kalibr_calibrate_cameras writes a DS camchain:
# intrinsics [xi, alpha, fu, fv, pu, pv]. cam1's intrinsics wrap the way PyYAML wraps them.
KALIBR_EUROC_DS = """\
cam0:
  cam_overlaps: [1]
  camera_model: ds
  distortion_coeffs: []
  distortion_model: none
  intrinsics: [-0.2409573942178872, 0.566996899163044, 349.7560023050409, 348.72454229977035, 365.89440762590147, 249.32995565708703]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.9999972564774496, 0.00231206719242016, 0.00037600810235099, -0.11007380812713924]
  - [-0.00231713572328462, 0.9998980485065276, 0.01408983584669731, 0.00039912154701446]
  - [-0.00034339312058883, -0.01409066845267035, 0.9999006626381796, -0.00085370250335132]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: ds
  distortion_coeffs: []
  distortion_model: none
  intrinsics: [-0.21300835384809327, 0.5767008625037023, 361.6713883800533, 360.5856493689301,
    379.40818394080867, 255.9772968522045]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""


def kalibr_single(camera_model: str, intrinsics, distortion="none", coeffs=(), size=(752, 480)):
    """A one-camera camchain in Kalibr's layout."""
    numbers = ", ".join(repr(float(v)) for v in intrinsics)
    coefficients = ", ".join(repr(float(v)) for v in coeffs)
    return (
        "cam0:\n"
        "  cam_overlaps: []\n"
        f"  camera_model: {camera_model}\n"
        f"  distortion_coeffs: [{coefficients}]\n"
        f"  distortion_model: {distortion}\n"
        f"  intrinsics: [{numbers}]\n"
        f"  resolution: [{size[0]}, {size[1]}]\n"
        "  rostopic: /cam0/image_raw\n"
    )


def test_kalibr_ds_camchain_equals_basalt_file(tmp_path):
    cams = io.load(write(tmp_path / "camchain.yaml", KALIBR_EUROC_DS))
    basalt = io.load(DATA / "euroc_ds_calib.json")
    for kalibr_cam, basalt_cam in zip(cams, basalt, strict=True):
        same(basalt_cam, kalibr_cam)


def test_kalibr_eucm_order(tmp_path):
    basalt = io.load(DATA / "euroc_eucm_calib.json")[0]
    fx, fy, cx, cy, alpha, beta = basalt.params.tolist()
    text = kalibr_single("eucm", [alpha, beta, fx, fy, cx, cy])
    same(basalt, io.load(write(tmp_path / "camchain.yaml", text)))


def mei_project(points, xi, gu, gv, pu, pv):
    """Mei's model (Kalibr omni, no distortion), written out independently of unicam."""
    x, y, z = points.unbind(-1)
    d = points.norm(dim=-1)
    return torch.stack((gu * x / (z + xi * d) + pu, gv * y / (z + xi * d) + pv), -1)


def test_kalibr_omni_is_ucm(tmp_path):
    xi, gu, gv, pu, pv = 1.8, 650.0, 655.0, 186.5, 132.6
    cam = io.load(write(tmp_path / "camchain.yaml", kalibr_single("omni", [xi, gu, gv, pu, pv])))
    assert isinstance(cam, UCM)
    # alpha = xi / (1 + xi), f = gamma (1 - alpha) = gamma / (1 + xi); design.md's UCM <-> Mei
    # relation read backwards: xi = alpha / (1 - alpha), gamma = f / (1 - alpha).
    alpha = cam.alpha.item()
    assert math.isclose(alpha, xi / (1 + xi), rel_tol=1e-15)
    assert math.isclose(alpha / (1 - alpha), xi, rel_tol=1e-14)
    assert math.isclose(cam.fx.item() / (1 - alpha), gu, rel_tol=1e-14)
    assert (cam.cx.item(), cam.cy.item()) == (pu, pv)
    # The same pixels as Mei's projection, out to 120 degrees off axis.
    generator = torch.Generator().manual_seed(0)
    theta = torch.rand(500, generator=generator, dtype=F64) * math.radians(120)
    phi = torch.rand(500, generator=generator, dtype=F64) * 2 * math.pi
    s = torch.sin(theta)
    points = torch.stack((s * torch.cos(phi), s * torch.sin(phi), torch.cos(theta)), -1) * 3
    pixels, valid = cam.project(points)
    assert bool(valid.all())
    torch.testing.assert_close(
        pixels, mei_project(points, xi, gu, gv, pu, pv), rtol=1e-12, atol=1e-9
    )


def test_kalibr_omni_matches_opencv_omnidir(tmp_path):
    cv2 = pytest.importorskip("cv2")
    xi, gu, gv, pu, pv = 0.80065662, 833.006, 830.345, 373.850, 253.749  # Kalibr's wiki omni
    cam = io.load(write(tmp_path / "camchain.yaml", kalibr_single("omni", [xi, gu, gv, pu, pv])))
    points = torch.tensor([[0.3, -0.2, 1.0], [-1.0, 0.5, 0.4], [0.7, 0.7, -0.1]], dtype=F64)
    K = np.array([[gu, 0.0, pu], [0.0, gv, pv], [0.0, 0.0, 1.0]])
    expected, _ = cv2.omnidir.projectPoints(
        points.numpy().reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, xi, np.zeros((1, 4))
    )
    pixels, valid = cam.project(points)
    assert bool(valid.all())
    torch.testing.assert_close(
        pixels, torch.from_numpy(expected.reshape(-1, 2)), rtol=1e-12, atol=1e-9
    )


def test_ucm_saved_as_kalibr_omni(tmp_path):
    cam = example("ucm")
    io.save(tmp_path / "camchain.yaml", cam, format="kalibr")
    entry = yaml.safe_load((tmp_path / "camchain.yaml").read_text())["cam0"]
    assert (entry["camera_model"], entry["distortion_model"]) == ("omni", "none")
    xi, gu, gv, pu, pv = entry["intrinsics"]
    assert math.isclose(xi, 0.65 / 0.35, rel_tol=1e-15)
    assert math.isclose(gu, 235.4 / 0.35, rel_tol=1e-15) and (pu, pv) == (186.5, 132.6)
    with pytest.raises(ValueError, match="alpha = 1 has no Kalibr omni form"):
        io.save(tmp_path / "x.yaml", UCM(300.0, 300.0, 320.0, 240.0, 1.0), format="kalibr")


def test_kalibr_omni_radtan_real_file(tmp_path):
    """VINS-Fusion's T265 camchain (Kalibr omni-radtan, a real file copied byte for byte): Mei
    cameras with the file's numbers (Kalibr's [xi, fu, fv, pu, pv] and [k1, k2, r1, r2]) that
    project as cv2.omnidir does with D = [k1, k2, p1, p2], and that come back from a save."""
    cv2 = pytest.importorskip("cv2")
    mei = model("mei")
    source = (
        Path(__file__).parent
        / "data"
        / "kalibr"
        / "whyscience-VINS-Fusion__config__realsense_t265_MEI__cameras_calibration-camchain.yaml"
    )
    cams = io.load(source)
    entries = yaml.safe_load(source.read_text())
    assert len(cams) == 2
    generator = torch.Generator().manual_seed(0)
    points = torch.randn(2000, 3, generator=generator, dtype=F64)
    for cam, key in zip(cams, ("cam0", "cam1"), strict=True):
        entry = entries[key]
        xi, gu, gv, pu, pv = entry["intrinsics"]
        assert isinstance(cam, mei) and cam.size == (848, 800)
        assert cam.params.tolist() == [gu, gv, pu, pv, xi, *entry["distortion_coeffs"]]
        K = np.array([[gu, 0.0, pu], [0.0, gv, pv], [0.0, 0.0, 1.0]])
        D = np.array([entry["distortion_coeffs"]])
        pixels, valid = cam.project(points)
        # cv2.omnidir projects every point, valid or not: compare where unicam's mask says the
        # model is defined (in front of the unified limit and inside the distortion's disk)
        expected, _ = cv2.omnidir.projectPoints(
            points.numpy().reshape(1, -1, 3), np.zeros(3), np.zeros(3), K, xi, D
        )
        expected = torch.from_numpy(expected.reshape(-1, 2))
        assert valid.double().mean() > 0.5
        torch.testing.assert_close(pixels[valid], expected[valid], rtol=1e-12, atol=1e-9)
    io.save(tmp_path / "again.yaml", cams, format="kalibr")
    again = io.load(tmp_path / "again.yaml")
    for a, b in zip(cams, again, strict=True):
        same(a, b)


def test_kalibr_radtan_matches_opencv(tmp_path):
    radtan = model("radtan")
    cv2 = pytest.importorskip("cv2")
    cam0, cam1 = io.load(write(tmp_path / "camchain.yaml", KALIBR_EUROC_RADTAN))
    assert isinstance(cam0, radtan) and cam0.size == (752, 480)
    assert cam0.params.tolist() == list(EXAMPLES["radtan"][0])
    assert cam1.params.tolist() == [
        457.587,
        456.134,
        379.999,
        255.238,
        -0.28368365,
        0.07451284,
        -0.00010473,
        -3.555907e-05,
    ]
    # Kalibr's [k1, k2, r1, r2] are OpenCV's [k1, k2, p1, p2].
    points = torch.tensor([[0.3, -0.2, 1.0], [-0.4, 0.25, 1.0], [0.1, 0.35, 2.0]], dtype=F64)
    K = np.array([[458.654, 0.0, 367.215], [0.0, 457.296, 248.375], [0.0, 0.0, 1.0]])
    D = np.array(EXAMPLES["radtan"][0][4:])
    expected, _ = cv2.projectPoints(points.numpy(), np.zeros(3), np.zeros(3), K, D)
    pixels, _ = cam0.project(points)
    torch.testing.assert_close(
        pixels, torch.from_numpy(expected.reshape(-1, 2)), rtol=1e-9, atol=1e-7
    )


def test_kalibr_equidistant_is_kb4(tmp_path):
    kb4 = model("kb4")
    cv2 = pytest.importorskip("cv2")
    params = EXAMPLES["kb4"][0]
    text = kalibr_single("pinhole", params[:4], "equidistant", params[4:], (848, 800))
    cam = io.load(write(tmp_path / "camchain.yaml", text))
    assert isinstance(cam, kb4) and cam.params.tolist() == list(params)
    points = torch.tensor([[0.3, -0.2, 1.0], [-1.0, 0.5, 0.4], [0.1, 0.35, 2.0]], dtype=F64)
    K = np.array([[params[0], 0.0, params[2]], [0.0, params[1], params[3]], [0.0, 0.0, 1.0]])
    expected, _ = cv2.fisheye.projectPoints(
        points.numpy().reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(params[4:])
    )
    pixels, _ = cam.project(points)
    torch.testing.assert_close(
        pixels, torch.from_numpy(expected.reshape(-1, 2)), rtol=1e-9, atol=1e-7
    )


def test_kalibr_metadata_round_trips_unchanged(tmp_path):
    source = write(tmp_path / "camchain.yaml", KALIBR_EUROC_DS)
    cams, meta = io.load(source, with_metadata=True)
    assert meta.format == "kalibr" and meta.file == {}
    assert meta.cameras[0] == {"cam_overlaps": [1], "rostopic": "/cam0/image_raw"}
    assert list(meta.cameras[1]) == ["T_cn_cnm1", "cam_overlaps", "rostopic"]
    assert meta.cameras[1]["T_cn_cnm1"][0][3] == -0.11007380812713924
    io.save(tmp_path / "again.yaml", cams, metadata=meta)
    again = (tmp_path / "again.yaml").read_text()
    assert yaml.safe_load(again) == yaml.safe_load(KALIBR_EUROC_DS)
    # Kalibr's own layout: sorted keys, inline lists, matrices as rows, no YAML aliases.
    assert again.splitlines()[:4] == [
        "cam0:",
        "  cam_overlaps: [1]",
        "  camera_model: ds",
        "  distortion_coeffs: []",
    ]
    assert "  - [0.0, 0.0, 0.0, 1.0]" in again and "&" not in again
    cams2, meta2 = io.load(tmp_path / "again.yaml", with_metadata=True)
    assert meta2 == meta
    for a, b in zip(cams, cams2, strict=True):
        same(a, b)


def test_kalibr_imu_camchain_metadata(tmp_path):
    model("radtan")
    cams, meta = io.load(
        write(tmp_path / "camchain-imucam.yaml", KALIBR_EUROC_RADTAN), with_metadata=True
    )
    assert len(cams) == 2
    assert meta.cameras[0]["timeshift_cam_imu"] == -8.121e-05
    assert meta.cameras[0]["T_cam_imu"][0] == [
        0.0148655429818,
        0.999557249008,
        -0.0257744366974,
        0.06522290953550845,
    ]
    assert "T_cn_cnm1" in meta.cameras[1] and meta.cameras[1]["cam_overlaps"] == [0]
    io.save(tmp_path / "again.yaml", cams, metadata=meta)
    assert yaml.safe_load((tmp_path / "again.yaml").read_text()) == yaml.safe_load(
        KALIBR_EUROC_RADTAN
    )


def test_kalibr_opencv_header_and_yaml12_floats(tmp_path):
    # "%YAML:1.0" as OpenCV writes it, and exponents without a dot ("-8e-05", which YAML 1.1
    # and so PyYAML would read as a string).
    text = "%YAML:1.0\n" + KALIBR_EUROC_DS.replace(
        "  rostopic: /cam0/image_raw\n",
        "  rostopic: /cam0/image_raw\n  timeshift_cam_imu: -8e-05\n",
    ).replace("[-0.2409573942178872,", "[-2409573942178872e-16,")
    cams, meta = io.load(write(tmp_path / "camchain.yaml", text), with_metadata=True)
    assert meta.cameras[0]["timeshift_cam_imu"] == -8e-05
    assert cams[0].xi.item() == -0.2409573942178872
    assert yaml.safe_load("a: 1e-05")["a"] == "1e-05"  # PyYAML's own loader is left alone


def test_opencv_filestorage_yaml(tmp_path):
    # OpenCV's FileStorage: "%YAML:1.0", a document start, and !!opencv-matrix mappings.
    text = (
        "%YAML:1.0\n---\n"
        + kalibr_single("pinhole", [458.654, 457.296, 367.215, 248.375])
        + "K: !!opencv-matrix\n   rows: 1\n   cols: 2\n   dt: d\n   data: [ 1., 2. ]\n"
    )
    cam, meta = io.load(write(tmp_path / "opencv.yaml", text), with_metadata=True)
    assert isinstance(cam, Pinhole)
    assert meta.file == {"K": {"rows": 1, "cols": 2, "dt": "d", "data": [1.0, 2.0]}}
    broken = write(tmp_path / "broken.yaml", "%YAML:1.0\ncam0: [1, 2\n")
    with pytest.raises(io.CalibrationError, match=r"not valid YAML: .*\(line 3, column 1\)"):
        io.load(broken)  # line numbers still count the header line


def test_kalibr_single_camera_gives_a_camera(tmp_path):
    cam = io.load(
        write(tmp_path / "c.yaml", kalibr_single("pinhole", [500.0, 501.0, 320.0, 240.0]))
    )
    assert isinstance(cam, Pinhole) and cam.size == (752, 480)


# ------------------------------------------------------------------------------------------------
# EuRoC sensor.yaml (mav0/cam0/sensor.yaml, exactly as the dataset ships it)

EUROC_CAM0 = """\
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]

# Camera specific definitions.
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]

"""

EUROC_CAM1 = """\
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam1 (MT9M034)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556,
         0.999598781151, 0.0130119051815, 0.0251588363115, 0.0453689425024,
        -0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038,
         0.0, 0.0, 0.0, 1.0]

# Camera specific definitions.
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [457.587, 456.134, 379.999, 255.238] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05]

"""


@pytest.mark.parametrize("header", ["", "%YAML:1.0\n"], ids=["as-shipped", "opencv-header"])
def test_euroc_sensor_yaml(tmp_path, header):
    radtan = model("radtan")
    (tmp_path / "cam0").mkdir()
    cam, meta = io.load(
        write(tmp_path / "cam0" / "sensor.yaml", header + EUROC_CAM0), with_metadata=True
    )
    assert isinstance(cam, radtan) and cam.size == (752, 480) and cam.dtype == F64
    assert cam.params.tolist() == list(EXAMPLES["radtan"][0])
    assert meta.format == "euroc" and meta.cameras == []
    assert list(meta.file) == ["sensor_type", "comment", "T_BS", "rate_hz"]
    assert meta.file["T_BS"]["data"][3] == -0.0216401454975 and meta.file["rate_hz"] == 20
    cam1 = io.load(write(tmp_path / "sensor.yaml", EUROC_CAM1))
    assert cam1.params[-1].item() == -3.555907e-05


def test_euroc_is_read_only(tmp_path):
    meta = io.Metadata("euroc", file={"rate_hz": 20})
    with pytest.raises(ValueError, match="format 'euroc' is read only"):
        io.save(tmp_path / "s.yaml", example("pinhole"), metadata=meta)
    with pytest.raises(ValueError, match="format 'euroc' is read only"):
        io.save(tmp_path / "s.yaml", example("pinhole"), format="euroc")
    assert not (tmp_path / "s.yaml").exists()


# ------------------------------------------------------------------------------------------------
# metadata


def test_unicam_metadata_round_trips(tmp_path):
    meta = io.Metadata(
        "unicam",
        file={"dataset": "EuRoC MH_01", "note": [1, 2.5, None]},
        cameras=[{"serial": "0042"}, {}],
    )
    cams = [example("ds"), example("eucm")]
    io.save(tmp_path / "cams.json", cams, metadata=meta)
    loaded, again = io.load(tmp_path / "cams.json", with_metadata=True)
    assert again == meta
    for a, b in zip(cams, loaded, strict=True):
        same(a, b)


def test_metadata_without_with_metadata_is_not_returned(tmp_path):
    io.save(tmp_path / "c.json", example("pinhole"))
    assert isinstance(io.load(tmp_path / "c.json"), Pinhole)
    cam, meta = io.load(tmp_path / "c.json", with_metadata=True)
    assert meta == io.Metadata("unicam", {}, [{}])


def test_metadata_must_fit(tmp_path):
    cams, meta = io.load(DATA / "euroc_ds_calib.json", with_metadata=True)
    target = tmp_path / "out.json"
    with pytest.raises(
        ValueError, match=r"metadata holds per-camera fields for 2 cameras; saving 1"
    ):
        io.save(target, cams[0], metadata=meta)
    with pytest.raises(
        ValueError, match=r"'T_imu_cam' holds 2 entries \(one per camera\); saving 1"
    ):
        io.save(target, cams[0], metadata=io.Metadata("basalt", file=meta.file))
    with pytest.raises(ValueError, match="metadata holds per-camera fields for 2 cameras"):
        io.save(target, cams[0], metadata=io.Metadata("basalt", cameras=[{}, {}]))
    with pytest.raises(
        ValueError, match=r"read from a 'basalt' file; .* save with format='basalt'"
    ):
        io.save(target, cams, format="kalibr", metadata=meta)
    with pytest.raises(ValueError, match="sets 'intrinsics', which the cameras themselves write"):
        io.save(target, cams, metadata=io.Metadata("basalt", file={"intrinsics": []}))
    with pytest.raises(ValueError, match="sets 'camera_model'"):
        io.save(target, cams[0], metadata=io.Metadata("kalibr", cameras=[{"camera_model": "x"}]))
    with pytest.raises(ValueError, match="sets 'cam1'"):
        io.save(target, cams[0], metadata=io.Metadata("kalibr", file={"cam1": {}}))
    with pytest.raises(TypeError, match=r"metadata must be a unicam.io.Metadata, got dict"):
        io.save(target, cams, metadata={"format": "basalt"})
    with pytest.raises(ValueError, match="cannot be written as JSON"):
        io.save(target, cams[0], metadata=io.Metadata("unicam", file={"t": torch.zeros(2)}))
    with pytest.raises(ValueError, match="cannot be written as YAML"):
        io.save(target, cams[0], metadata=io.Metadata("kalibr", file={"t": torch.zeros(2)}))
    assert not target.exists()


# ------------------------------------------------------------------------------------------------
# errors name the file and the field


def basalt_doc() -> dict:
    return json.loads((DATA / "euroc_ds_calib.json").read_text())


def intrinsics(doc, index=0):
    return doc["value0"]["intrinsics"][index]["intrinsics"]


def mutate(function):
    def apply(doc):
        function(doc)
        return doc

    return apply


BASALT_ERRORS = [
    (
        "missing-alpha",
        mutate(lambda d: intrinsics(d).pop("alpha")),
        "value0.intrinsics[0].intrinsics: missing 'alpha' for camera_type 'ds'",
    ),
    (
        "extra-beta",
        mutate(lambda d: intrinsics(d).update(beta=1.0)),
        "value0.intrinsics[0].intrinsics: unexpected 'beta' for camera_type 'ds'; expected exactly fx, fy, cx, cy, xi, alpha",
    ),
    (
        "string-number",
        mutate(lambda d: intrinsics(d, 1).update(fx="361.67")),
        "value0.intrinsics[1].intrinsics.fx: expected a number, got str '361.67'",
    ),
    (
        "bool-number",
        mutate(lambda d: intrinsics(d).update(xi=True)),
        "value0.intrinsics[0].intrinsics.xi: expected a number, got bool True",
    ),
    (
        "nan",
        mutate(lambda d: intrinsics(d).update(cx=float("nan"))),
        "value0.intrinsics[0].intrinsics.cx: expected a finite number, got nan",
    ),
    (
        "intrinsics-not-mapping",
        mutate(lambda d: d["value0"]["intrinsics"][0].update(intrinsics=[1, 2, 3])),
        "value0.intrinsics[0].intrinsics: expected a mapping (an object of named fields), got list [1, 2, 3]",
    ),
    (
        "unknown-camera-type",
        mutate(lambda d: d["value0"]["intrinsics"][1].update(camera_type="fisheye")),
        "value0.intrinsics[1].camera_type: camera_type 'fisheye' is unknown; unicam reads pinhole, ucm, eucm, ds, kb4, fov",
    ),
    (
        "unmodelled-camera-type",
        mutate(lambda d: d["value0"]["intrinsics"][0].update(camera_type="pinhole-radtan8")),
        "value0.intrinsics[0].camera_type: camera_type 'pinhole-radtan8' is Basalt's, but not modelled by unicam; unicam reads pinhole, ucm, eucm, ds, kb4, fov",
    ),
    (
        "missing-camera-type",
        mutate(lambda d: d["value0"]["intrinsics"][0].pop("camera_type")),
        "value0.intrinsics[0]: missing 'camera_type'",
    ),
    (
        "resolution-length",
        mutate(lambda d: d["value0"]["resolution"].__setitem__(0, [752])),
        "value0.resolution[0]: expected [width, height], got 1 values",
    ),
    (
        "resolution-float",
        mutate(lambda d: d["value0"]["resolution"].__setitem__(1, [752.5, 480])),
        "value0.resolution[1]: expected [width, height] as two positive integers, got [752.5, 480]",
    ),
    (
        "resolution-count",
        mutate(lambda d: d["value0"]["resolution"].pop()),
        "value0.resolution: expected one [width, height] per camera (2 in value0.intrinsics), got 1",
    ),
    (
        "missing-resolution",
        mutate(lambda d: d["value0"].pop("resolution")),
        "value0: missing 'resolution'",
    ),
    (
        "missing-intrinsics",
        mutate(lambda d: d["value0"].pop("intrinsics")),
        "value0: missing 'intrinsics'",
    ),
    (
        "no-cameras",
        mutate(lambda d: d["value0"].update(intrinsics=[], resolution=[])),
        "value0.intrinsics: expected at least one camera, got an empty list",
    ),
    (
        "value0-not-mapping",
        lambda d: {"value0": [1, 2]},
        "value0: expected a mapping (an object of named fields), got list [1, 2]",
    ),
    (
        "extra-top-level",
        mutate(lambda d: d.update(value1={})),
        "unexpected top-level 'value1'; a Basalt calibration holds only 'value0'",
    ),
    (
        "bound-alpha",
        mutate(lambda d: intrinsics(d, 1).update(alpha=1.5)),
        "value0.intrinsics[1].intrinsics: DS parameter alpha must be in [0, 1], got 1.5",
    ),
    (
        "bound-fx",
        mutate(lambda d: intrinsics(d).update(fx=-349.7)),
        "value0.intrinsics[0].intrinsics: DS parameter fx must be > 0, got -349.7",
    ),
]


@pytest.mark.parametrize(
    ("case", "change", "message"), BASALT_ERRORS, ids=[c[0] for c in BASALT_ERRORS]
)
def test_basalt_errors(tmp_path, case, change, message):
    path = tmp_path / "euroc_ds_calib.json"
    path.write_text(json.dumps(change(basalt_doc()), indent=4))
    with pytest.raises(io.CalibrationError) as info:
        io.load(path)
    assert str(info.value) == f"{path}: {message}"
    assert info.value.path == str(path)
    assert isinstance(info.value, ValueError)


def test_the_brief_example_message(tmp_path):
    # The message the issue asked for, word for word (with the path as it was given).
    shutil.copy(DATA / "euroc_ds_calib.json", tmp_path)
    path = tmp_path / "euroc_ds_calib.json"
    doc = basalt_doc()
    del intrinsics(doc)["alpha"]
    path.write_text(json.dumps(doc))
    with pytest.raises(io.CalibrationError) as info:
        io.load(path)
    assert str(info.value).endswith(
        "euroc_ds_calib.json: value0.intrinsics[0].intrinsics: missing 'alpha' for camera_type 'ds'"
    )
    assert info.value.field == "value0.intrinsics[0].intrinsics"
    assert info.value.message == "missing 'alpha' for camera_type 'ds'"
    copy = pickle.loads(pickle.dumps(info.value))
    assert str(copy) == str(info.value) and copy.field == info.value.field


def test_basalt_duplicate_key(tmp_path):
    text = (DATA / "euroc_ds_calib.json").read_text()
    text = text.replace('"alpha": 0.566996899163044', '"alpha": 0.566996899163044, "alpha": 0.9')
    path = write(tmp_path / "dup.json", text)
    with pytest.raises(io.CalibrationError, match=r"dup.json: .*duplicate key 'alpha'"):
        io.load(path)


def kalibr_doc() -> dict:
    return yaml.safe_load(KALIBR_EUROC_DS)


KALIBR_ERRORS = [
    (
        "missing-intrinsics",
        mutate(lambda d: d["cam0"].pop("intrinsics")),
        "cam0: missing 'intrinsics'",
    ),
    (
        "intrinsics-length",
        mutate(lambda d: d["cam1"]["intrinsics"].pop()),
        "cam1.intrinsics: expected 6 numbers [xi, alpha, fu, fv, pu, pv] for camera_model 'ds', got 5",
    ),
    (
        "intrinsics-type",
        mutate(lambda d: d["cam0"]["intrinsics"].__setitem__(2, "349.7")),
        "cam0.intrinsics[2]: expected a number, got str '349.7'",
    ),
    (
        "intrinsics-not-list",
        mutate(lambda d: d["cam0"].update(intrinsics={"fu": 1.0})),
        "cam0.intrinsics: expected a list, got dict {'fu': 1.0}",
    ),
    (
        "unknown-camera-model",
        mutate(lambda d: d["cam0"].update(camera_model="fisheye")),
        "cam0.camera_model: unknown camera_model 'fisheye'; Kalibr's are pinhole, omni, ds, eucm",
    ),
    (
        "unknown-distortion",
        mutate(lambda d: d["cam0"].update(distortion_model="rational")),
        "cam0.distortion_model: unknown distortion_model 'rational'; Kalibr's are none, radtan, equidistant, fov",
    ),
    (
        "omni-equidistant",
        mutate(
            lambda d: d["cam1"].update(
                camera_model="omni",
                intrinsics=[0.8, 833.0, 830.3, 373.8, 253.7],
                distortion_model="equidistant",
                distortion_coeffs=[-0.3, 0.1, 0.0005, 0.0005],
            )
        ),
        "cam1.distortion_model: camera_model 'omni' with distortion_model 'equidistant' is not a camera unicam models; it reads pinhole+none, pinhole+radtan, pinhole+equidistant, pinhole+fov, omni+none, omni+radtan, ds+none, eucm+none",
    ),
    (
        "ds-radtan",
        mutate(lambda d: d["cam0"].update(distortion_model="radtan", distortion_coeffs=[0.0] * 4)),
        "cam0.distortion_model: camera_model 'ds' with distortion_model 'radtan' is not a camera unicam models",
    ),
    (
        "eucm-equidistant",
        mutate(lambda d: d["cam0"].update(camera_model="eucm", distortion_model="equidistant")),
        "cam0.distortion_model: camera_model 'eucm' with distortion_model 'equidistant' is not a camera unicam models",
    ),
    (
        "omni-fov",
        mutate(
            lambda d: d["cam0"].update(
                camera_model="omni",
                intrinsics=[1.0] * 5,
                distortion_model="fov",
                distortion_coeffs=[0.9],
            )
        ),
        "cam0.distortion_model: camera_model 'omni' with distortion_model 'fov' is not a camera unicam models",
    ),
    (
        "coefficients-for-none",
        mutate(lambda d: d["cam0"].update(distortion_coeffs=[0.1, 0.0, 0.0, 0.0])),
        "cam0.distortion_coeffs: expected 0 numbers [] for distortion_model 'none', got 4",
    ),
    (
        "missing-resolution",
        mutate(lambda d: d["cam1"].pop("resolution")),
        "cam1: missing 'resolution'",
    ),
    (
        "resolution-zero",
        mutate(lambda d: d["cam1"].update(resolution=[0, 480])),
        "cam1.resolution: expected [width, height] as two positive integers, got [0, 480]",
    ),
    (
        "gap",
        lambda d: {"cam0": d["cam0"], "cam2": d["cam1"]},
        "cam2: cameras must be numbered cam0, cam1, ... without gaps: cam1 is missing",
    ),
    (
        "camera-not-mapping",
        mutate(lambda d: d.update(cam1="pinhole")),
        "cam1: expected a mapping (an object of named fields), got str 'pinhole'",
    ),
    (
        "omni-negative-xi",
        lambda d: {
            "cam0": {
                "camera_model": "omni",
                "intrinsics": [-0.2, 600.0, 600.0, 320.0, 240.0],
                "distortion_model": "none",
                "distortion_coeffs": [],
                "resolution": [640, 480],
            }
        },
        "cam0.intrinsics: omni xi must be >= 0 for a UCM camera (alpha = xi / (1 + xi) in [0, 1)), got -0.2",
    ),
    (
        "bound-xi",
        mutate(lambda d: d["cam1"]["intrinsics"].__setitem__(0, 1.5)),
        "cam1.intrinsics: DS parameter xi must be in [-1, 1], got 1.5",
    ),
    (
        "bound-beta",
        lambda d: {
            "cam0": {
                **d["cam0"],
                "camera_model": "eucm",
                "intrinsics": [0.6, -1.0, 460.0, 459.0, 365.0, 249.0],
            }
        },
        "cam0.intrinsics: EUCM parameter beta must be > 0, got -1",
    ),
]


@pytest.mark.parametrize(
    ("case", "change", "message"),
    KALIBR_ERRORS,
    ids=[(c.values if hasattr(c, "values") else c)[0] for c in KALIBR_ERRORS],
)
def test_kalibr_errors(tmp_path, case, change, message):
    path = tmp_path / "camchain.yaml"
    path.write_text(yaml.safe_dump(change(kalibr_doc()), default_flow_style=None))
    with pytest.raises(io.CalibrationError) as info:
        io.load(path)
    assert str(info.value).startswith(f"{path}: {message}")


EUROC_ERRORS = [
    (
        "missing-coefficients",
        lambda t: t.replace(
            "distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]", ""
        ),
        "missing 'distortion_coefficients'",
    ),
    (
        "five-coefficients",
        lambda t: t.replace("1.76187114e-05]", "1.76187114e-05, 0.0]"),
        "distortion_coefficients: expected 4 numbers [k1, k2, p1, p2] for distortion_model 'radial-tangential', got 5",
    ),
    (
        "unknown-distortion",
        lambda t: t.replace("radial-tangential", "fov"),
        "distortion_model: unknown distortion_model 'fov'; unicam reads EuRoC's equidistant, radial-tangential",
    ),
    (
        "intrinsics-length",
        lambda t: t.replace("367.215, 248.375]", "367.215]"),
        "intrinsics: expected 4 numbers [fu, fv, cu, cv] for camera_model 'pinhole', got 3",
    ),
    (
        "resolution-text",
        lambda t: t.replace("resolution: [752, 480]", "resolution: 752x480"),
        "resolution: expected a list, got str '752x480'",
    ),
    (
        "imu-sensor",
        lambda t: t.replace("sensor_type: camera", "sensor_type: imu"),
        "sensor_type: a EuRoC sensor.yaml of a 'imu', not of a 'camera'",
    ),
    (
        "missing-camera-model",
        lambda t: t.replace("camera_model: pinhole", ""),
        "not a calibration format unicam reads",
    ),
]


@pytest.mark.parametrize(
    ("case", "change", "message"), EUROC_ERRORS, ids=[c[0] for c in EUROC_ERRORS]
)
def test_euroc_errors(tmp_path, case, change, message):
    path = tmp_path / "sensor.yaml"
    text = change(EUROC_CAM0)
    assert text != EUROC_CAM0
    path.write_text(text)
    with pytest.raises(io.CalibrationError) as info:
        io.load(path)
    assert str(info.value).startswith(f"{path}: {message}")


UNICAM_ERRORS = [
    ("newer-version", {"version": 2}, "version: this unicam reads version 1 files, got version 2"),
    (
        "unknown-model",
        {"cameras": [{"model": "fisheye", "params": {}}]},
        "cameras[0].model: unknown model 'fisheye'",
    ),
    (
        "missing-params",
        {"cameras": [{"model": "ucm", "size": [640, 480]}]},
        "cameras[0]: missing 'params'",
    ),
    (
        "params-missing-alpha",
        {"cameras": [{"model": "ucm", "params": {"fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0}}]},
        "cameras[0].params: missing 'alpha' for model 'ucm'",
    ),
    (
        "typo-key",
        {
            "cameras": [
                {
                    "model": "pinhole",
                    "params": {"fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0},
                    "szie": [1, 1],
                }
            ]
        },
        "cameras[0]: unexpected 'szie'; expected model, params, size, metadata",
    ),
    ("no-cameras", {"cameras": []}, "cameras: expected at least one camera, got an empty list"),
    ("top-level-typo", {"camera": []}, "unexpected top-level 'camera'"),
]


@pytest.mark.parametrize(
    ("case", "change", "message"), UNICAM_ERRORS, ids=[c[0] for c in UNICAM_ERRORS]
)
def test_unicam_errors(tmp_path, case, change, message):
    io.save(tmp_path / "cam.json", example("ucm"))
    doc = json.loads((tmp_path / "cam.json").read_text())
    doc.update(change)
    path = write(tmp_path / "cam.json", json.dumps(doc))
    with pytest.raises(io.CalibrationError) as info:
        io.load(path)
    assert str(info.value).startswith(f"{path}: {message}")


NOT_CALIBRATIONS = [
    ("empty", b"", "the file is empty; expected a JSON or YAML calibration"),
    ("blank", b"  \n\n\t\n", "the file is empty"),
    (
        "binary",
        b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe",
        "not a text file (not UTF-8 at byte 0)",
    ),
    (
        "plain-text",
        b"hello, world",
        "expected a calibration (a mapping of named fields), got str 'hello, world'",
    ),
    ("comments-only", b"# nothing here\n", "the file holds no data"),
    (
        "broken-json",
        b'{"value0": {"intrinsics": [',
        "not valid JSON: Expecting value (line 1, column 28)",
    ),
    (
        "json-list",
        b"[1, 2, 3]",
        "expected a calibration (a mapping of named fields), got list [1, 2, 3]",
    ),
    ("broken-yaml", b"cam0:\n  intrinsics: [1, 2\n", "not valid YAML:"),
    ("tab-yaml", b"cam0:\n\tintrinsics: [1, 2]\n", "not valid YAML:"),
    ("other-yaml", b"name: value\nlist: [1, 2]\n", "not a calibration format unicam reads"),
    (
        "duplicate-yaml",
        b"cam0: {}\ncam0: {}\n",
        "not valid YAML: found duplicate key 'cam0' (line 2, column 1)",
    ),
]


@pytest.mark.parametrize(
    ("case", "content", "message"), NOT_CALIBRATIONS, ids=[c[0] for c in NOT_CALIBRATIONS]
)
@pytest.mark.parametrize("name", ["calib.json", "camchain.yaml"])
def test_not_a_calibration(tmp_path, case, content, message, name):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(io.CalibrationError) as info:
        io.load(path)
    assert str(info.value).startswith(f"{path}: {message}")


def test_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.json"):
        io.load(tmp_path / "nothing.json")


def test_a_bad_second_camera_loads_nothing(tmp_path):
    # cam0 is fine, cam1 is out of bounds: load raises and hands back no camera at all.
    doc = basalt_doc()
    intrinsics(doc, 1)["xi"] = -3.0
    path = write(tmp_path / "calib.json", json.dumps(doc))
    result = None
    with pytest.raises(io.CalibrationError, match=r"value0.intrinsics\[1\]"):
        result = io.load(path, with_metadata=True)
    assert result is None


def test_a_refused_save_leaves_the_file_alone(tmp_path):
    path = tmp_path / "calib.json"
    io.save(path, example("ds"))
    before = path.read_bytes()
    batch = DS.from_params(torch.tensor([EXAMPLES["ds"][0]] * 3, dtype=F64), (752, 480))
    with pytest.raises(
        ValueError, match=r"camera 1 is a batch of shape \(3,\); only single cameras"
    ):
        io.save(path, [example("ds"), batch])
    with pytest.raises(ValueError, match="camera 1 has no image size, which a Basalt file needs"):
        io.save(path, [example("ds"), DS(*EXAMPLES["ds"][0])], format="basalt")
    assert path.read_bytes() == before


def test_save_refuses(tmp_path):
    path = tmp_path / "out"
    with pytest.raises(
        ValueError, match="unknown format 'yaml'; expected one of unicam, basalt, kalibr"
    ):
        io.save(path, example("pinhole"), format="yaml")
    with pytest.raises(ValueError, match="cameras is empty"):
        io.save(path, [])
    with pytest.raises(TypeError, match="camera 0 is a Tensor, not a unicam camera"):
        io.save(path, [torch.zeros(4)])
    with pytest.raises(
        TypeError, match="cameras must be a camera or a sequence of cameras, got str"
    ):
        io.save(path, "cam")
    assert not path.exists()


def test_radtan_has_no_basalt_form(tmp_path):
    model("radtan")
    with pytest.raises(
        ValueError, match=r"camera 0 is RadTan \('radtan'\), which Basalt has no camera_type for"
    ):
        io.save(tmp_path / "x.json", example("radtan"), format="basalt")


def test_blank_lines_before_the_opencv_directive(tmp_path):
    """Issue 17, defect 2: OpenCV's FileStorage reads a file whose %YAML:1.0 follows blank
    lines; so does unicam. And FileStorage's "key:value" without a space (ORB-SLAM3's
    "Viewer.PointSize:2") in a file with the directive."""
    cv2 = pytest.importorskip("cv2")
    camera = kalibr_single("pinhole", EXAMPLES["pinhole"][0])
    text = "\n\n  \n%YAML:1.0\n" + camera + "Viewer.PointSize:2\n"
    path = write(tmp_path / "camchain.yaml", text)
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert storage.getNode("Viewer.PointSize").real() == 2
    assert storage.getNode("cam0").getNode("intrinsics").at(0).real() == 458.654
    cameras, metadata = io.load(path, with_metadata=True)
    same(example("pinhole"), cameras)
    assert metadata.file["Viewer.PointSize"] == 2
    assert metadata.directive == "%YAML:1.0"
    # the line numbers of messages still count the blank line and the directive
    with pytest.raises(io.CalibrationError, match=r"duplicate key 'a'.*line 4, column 1"):
        io.load(write(tmp_path / "bad.yaml", "\n%YAML:1.0\na: 1\na: 2\n"))


def test_deep_nesting_is_a_calibration_error(tmp_path):
    for name, text in (
        ("d.yaml", "cam0: " + "[" * 1000 + "]" * 1000),
        ("d.json", '{"value0": ' + "[" * 100000 + "]" * 100000 + "}"),
        ("m.yaml", "cam0: " + "{a: " * 1000 + "1" + "}" * 1000),
    ):
        with pytest.raises(io.CalibrationError, match="nested too deeply"):
            io.load(write(tmp_path / name, text))


# ------------------------------------------------------------------------------------------------
# PyYAML is optional


def test_yaml_without_pyyaml(tmp_path, monkeypatch):
    kalibr = write(tmp_path / "camchain.yaml", KALIBR_EUROC_DS)
    monkeypatch.setitem(sys.modules, "yaml", None)  # import yaml now raises ImportError
    monkeypatch.setattr(io._common, "_YAML_LOADER", None)
    with pytest.raises(
        ImportError, match=r"pip install pyyaml \(or pip install \"unicam\[yaml\]\"\)"
    ):
        io.load(kalibr)
    with pytest.raises(ImportError, match="pip install pyyaml"):
        io.save(tmp_path / "out.yaml", example("ds"), format="kalibr")
    # JSON needs no YAML.
    assert len(io.load(DATA / "euroc_ds_calib.json")) == 2
    io.save(tmp_path / "out.json", example("ds"), format="basalt")
