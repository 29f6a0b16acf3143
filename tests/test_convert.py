"""Conversions: exact embeddings, fits that reach the least-squares optimum, the mapping error."""

import math

import numpy as np
import pytest
import torch

from unicam import DS, EUCM, FOV, KB4, MODELS, UCM, Mei, OpenCV, Pinhole, RadTan, ThinPrismFisheye
from unicam.convert import (
    EMBEDDINGS,
    convert,
    embed,
    fit,
    from_omnidir,
    mapping_error,
    so3_exp,
    to_omnidir,
)

F64 = torch.float64
SIZE = (752, 480)
EUROC_DS = DS(349.7560023050409, 348.72454229977037, 365.89440762590149, 249.32995565708704,
              -0.2409573942178872, 0.566996899163044, size=SIZE, dtype=F64)  # fmt: skip
EUROC_EUCM = EUCM(460.76484651566468, 459.4051018049483, 365.8937161309615, 249.33499869752445,
                  0.5903365915227143, 1.127468196965374, size=SIZE, dtype=F64)  # fmt: skip

SOURCES = {
    "pinhole": Pinhole(458.654, 457.296, 367.215, 248.375, size=SIZE, dtype=F64),
    "ucm": UCM(460.0, 459.0, 365.9, 249.3, 0.65, size=SIZE, dtype=F64),
    "eucm": EUCM(460.0, 459.0, 365.9, 249.3, 0.65, 1.0, size=SIZE, dtype=F64),
    "ds": DS(460.0, 459.0, 365.9, 249.3, 0.0, 0.65, size=SIZE, dtype=F64),
    # zero distortion: the only RadTan that is a pinhole
    "radtan": RadTan(458.654, 457.296, 367.215, 248.375, 0.0, 0.0, 0.0, 0.0, size=SIZE, dtype=F64),
    # xi = 0: the Mei cameras that are RadTan (EuRoC's distortion)
    "mei": Mei(
        458.654,
        457.296,
        367.215,
        248.375,
        0.0,
        -0.28340811,
        0.07395907,
        0.00019359,
        1.76187114e-05,
        size=SIZE,
        dtype=F64,
    ),  # fmt: skip
    # no rational and prism terms: the OpenCV cameras that are RadTan (EuRoC's distortion)
    "opencv": OpenCV(
        458.654,
        457.296,
        367.215,
        248.375,
        -0.28340811,
        0.07395907,
        0.00019359,
        1.76187114e-05,
        *[0.0] * 8,
        size=SIZE,
        dtype=F64,
    ),  # fmt: skip
    "fov": FOV(458.654, 457.296, 367.215, 248.375, 0.0, size=SIZE, dtype=F64),
    "kb4": KB4(
        286.6, 286.46, 422.28, 395.22, -0.00676, 0.04517, -0.04352, 0.00837, size=SIZE, dtype=F64
    ),  # fmt: skip
    # no tangential and prism terms: the T265's KB4
    "thin_prism_fisheye": ThinPrismFisheye(
        286.6,
        286.46,
        422.28,
        395.22,
        -0.00676,
        0.04517,
        0.0,
        0.0,
        -0.04352,
        0.00837,
        0.0,
        0.0,
        size=SIZE,
        dtype=F64,
    ),  # fmt: skip
}


def embedding_cases():
    for source, target in EMBEDDINGS:
        # every embedding is tested: a model without a source camera here fails, never skips
        assert source in SOURCES and target in MODELS, (source, target)
        yield pytest.param(source, target, id=f"{source}-to-{target}")


@pytest.mark.parametrize(("source", "target"), list(embedding_cases()))
def test_exact_embeddings_give_the_same_pixels(source, target):
    src = SOURCES[source]
    if source == "ucm" and target == "pinhole":
        src = UCM(460.0, 459.0, 365.9, 249.3, 0.0, size=SIZE, dtype=F64)
    if source in ("eucm", "ds") and target == "pinhole":
        src = type(src).from_params(
            torch.tensor(
                [460.0, 459.0, 365.9, 249.3, 0.0, 1.0 if source == "eucm" else 0.0], dtype=F64
            ),
            SIZE,
        )
    converted, report = convert(src, target)
    assert report.exact and float(report.rms) == 0 and float(report.coverage) == 1
    assert converted.name == target and converted.size == SIZE
    points = torch.randn(2000, 3, dtype=F64, generator=torch.Generator().manual_seed(0))
    a, va = src.project(points)
    b, vb = converted.project(points)
    assert torch.equal(va, vb)
    # Mei's xi = 0 is RadTan's formula in another order (through UCM's reciprocal of z): the
    # roundings differ by an ulp, which the quintic term carries to pixels 1e16 px out
    rtol = 1e-14 if {"mei", "opencv", "thin_prism_fisheye"} & {source, target} else 0.0
    torch.testing.assert_close(a[va], b[vb], rtol=rtol, atol=1e-9)


def test_embeddings_that_do_not_exist_are_refused_by_name():
    assert embed(EUROC_DS, UCM) is None
    assert embed(EUROC_EUCM, UCM) is None  # beta != 1
    assert embed(DS(300.0, 300.0, 320.0, 240.0, 0.3, 0.0), Pinhole) is None  # Mei, not a pinhole
    assert embed(DS(300.0, 300.0, 320.0, 240.0, 0.0, 0.0), Pinhole) is not None
    with pytest.raises(ValueError, match="no exact conversion from DS to UCM: pass allow_fit=True"):
        convert(EUROC_DS, "ucm")
    with pytest.raises(ValueError, match="unknown camera model 'fisheye'"):
        convert(EUROC_DS, "fisheye")


@pytest.mark.parametrize("model", [UCM, EUCM, DS])
def test_fit_to_an_exact_embedding_of_itself_recovers_it(model):
    """UCM embedded in DS (xi = 0) and fitted back with UCM is the same UCM; EUCM and DS fitted
    to themselves from their neutral parameters come back too. DS's xi, alpha and focal length
    are only separable over a wide field of view, so its camera is the 190-degree dscamera lens."""
    truth = {
        UCM: UCM(235.4, 245.1, 186.5, 132.6, 0.65, size=(384, 256), dtype=F64),
        EUCM: EUCM(235.6, 245.4, 186.4, 132.7, 0.597, 1.112, size=(384, 256), dtype=F64),
        DS: DS(122.553, 121.793, 318.861, 235.743, -0.02236, 0.56286, size=(640, 480), dtype=F64),
    }[model]
    wider = embed(truth, DS) if model is UCM else truth
    fitted, report = fit(wider, model, step=4)
    assert fitted.allclose(truth, rtol=1e-6, atol=1e-7), fitted
    assert report.rms < 1e-6 and report.mapping_error < 1e-6 and report.coverage == 1


def reprojection_rms(src, camera):
    """RMS over every pixel of the image: the quantity the fit minimises, computed here."""
    v, u = torch.meshgrid(torch.arange(480, dtype=F64), torch.arange(752, dtype=F64), indexing="ij")
    pixels = torch.stack((u, v), -1).reshape(-1, 2)
    rays, _ = src.unproject(pixels)
    projected, _ = camera.project(rays)
    return float(((projected - pixels) ** 2).sum(-1).mean().sqrt())


@pytest.mark.parametrize(("model", "optimum"), [(UCM, 0.1015), (EUCM, 0.003)])
def test_fits_to_the_euroc_ds_reach_the_least_squares_optimum(model, optimum):
    """Measured independently (issue 3): 0.1015 px RMS for UCM, 0.003 px for EUCM, over the
    whole 752 x 480 image."""
    fitted, report = fit(EUROC_DS, model, step=1)
    assert report.points == 752 * 480 and report.coverage == 1
    assert float(report.rms) == pytest.approx(optimum, rel=0.02)
    best = reprojection_rms(EUROC_DS, fitted)
    assert best == pytest.approx(float(report.rms), rel=1e-9)
    # an optimum: nudging any parameter either way does not lower the error
    for index in range(fitted.params.shape[-1]):
        for sign in (-1, 1):
            nudged = fitted.params.clone()
            nudged[index] += sign * 1e-4 * max(1.0, abs(float(nudged[index])))
            assert reprojection_rms(EUROC_DS, model.from_params(nudged)) >= best


def test_fit_reports_coverage_when_the_target_sees_less():
    """A pinhole cannot see the rays of a fisheye past 90 degrees."""
    wide = UCM(200.0, 200.0, 375.5, 239.5, 0.75, size=SIZE, dtype=F64)
    pinhole, report = fit(wide, Pinhole, step=8)
    assert 0 < float(report.coverage) < 1
    assert report.rms > 1 and report.max >= report.rms
    limited, limited_report = fit(wide, Pinhole, step=8, max_angle=30.0)
    assert limited_report.rms < report.rms
    assert "coverage" in str(report) and "mapping error" in str(report)


def test_fits_are_batched():
    params = torch.stack(
        (
            EUROC_DS.params,
            EUROC_DS.scale(1.0).params * torch.tensor([1.05, 1.05, 1, 1, 1, 1], dtype=F64),
        )
    )
    cameras = DS.from_params(params, SIZE)
    fitted, report = fit(cameras, EUCM, step=8)
    assert fitted.batch_shape == (2,) and report.rms.shape == (2,)
    for i in range(2):
        single, single_report = fit(cameras[i], EUCM, step=8)
        torch.testing.assert_close(fitted.params[i], single.params, rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(report.rms[i], single_report.rms, rtol=1e-4, atol=1e-7)


def test_mapping_error_of_a_camera_with_itself_is_zero():
    for camera in (EUROC_DS, EUROC_EUCM, SOURCES["pinhole"]):
        assert float(mapping_error(camera, camera, step=8)) < 1e-9


def test_mapping_error_compensates_rotations():
    """Rotating one camera's rays changes nothing: the compensating rotation absorbs it."""
    R = so3_exp(torch.tensor([0.02, -0.03, 0.05], dtype=F64))
    assert float(mapping_error(EUROC_EUCM, EUROC_EUCM, R=R, step=8)) < 1e-7
    fitted, _ = fit(EUROC_DS, UCM, step=8)
    plain = mapping_error(EUROC_DS, fitted, step=8)
    rotated = mapping_error(EUROC_DS, fitted, R=R, step=8)
    assert float(plain) > 0.05
    torch.testing.assert_close(rotated, plain, rtol=1e-4, atol=1e-6)


def test_mapping_error_of_a_focal_length_change_matches_the_closed_form():
    """Pinholes f and f (1 + e) with the same centre: no rotation helps, and the error of the
    pixel p is e |p - c| to first order, so the RMS over the grid is known in closed form."""
    a = Pinhole(400.0, 400.0, 375.5, 239.5, size=SIZE, dtype=F64)
    b = Pinhole(400.0 * 1.001, 400.0 * 1.001, 375.5, 239.5, size=SIZE, dtype=F64)
    u, v = np.meshgrid(np.arange(0, 752, 4.0), np.arange(0, 480, 4.0))
    expected = 0.001 * math.sqrt(np.mean((u - 375.5) ** 2 + (v - 239.5) ** 2))
    assert float(mapping_error(a, b, step=4)) == pytest.approx(expected, rel=1e-3)


def test_mapping_error_is_small_for_a_principal_point_shift():
    """A small shift of the principal point is nearly a rotation: most of it is compensated."""
    a = Pinhole(458.654, 457.296, 367.215, 248.375, size=SIZE, dtype=F64)
    b = Pinhole(458.654, 457.296, 372.215, 248.375, size=SIZE, dtype=F64)
    error = float(mapping_error(a, b, step=4))
    assert 0 < error < 0.25 * 5.0  # the raw shift is 5 px everywhere


def test_omnidir_round_trip_and_oracle():
    cv2 = pytest.importorskip("cv2")
    ucm = UCM(235.4, 245.1, 186.5, 132.6, 0.65, dtype=F64)
    K, xi = to_omnidir(ucm)
    assert from_omnidir(K, xi).allclose(ucm, rtol=1e-12)
    points = torch.randn(100, 3, dtype=F64, generator=torch.Generator().manual_seed(1))
    pixels, valid = ucm.project(points)
    cv_pixels, _ = cv2.omnidir.projectPoints(
        points.numpy()[:, None], np.zeros(3), np.zeros(3), K, xi, np.zeros((1, 4))
    )
    np.testing.assert_allclose(pixels[valid].numpy(), cv_pixels[:, 0][valid.numpy()], atol=1e-8)
    with pytest.raises(ValueError, match="distortion D is not zero"):
        from_omnidir(K, xi, D=np.array([0.1, 0, 0, 0]))
    with pytest.raises(ValueError, match="takes a single UCM"):
        to_omnidir(EUROC_DS)
