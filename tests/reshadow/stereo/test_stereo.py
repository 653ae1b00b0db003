"""Stereo import: calibration files, conventions, matching, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from _tolerances import atol, rtol

from reshadow.stereo import (
    StereoCalib,
    StereoError,
    calib_from_q,
    depth_from_disparity,
    disparity_from_depth,
    import_stereo,
    match_stereo,
    read_calib,
    read_middlebury_calib,
    read_q_matrix,
    srgb_to_linear,
)

cv2 = pytest.importorskip("cv2")

#: The calibration scikit-image gives for its (quarter-size) Motorcycle pair.
MOTORCYCLE_CALIB = """\
cam0=[994.978 0 311.193; 0 994.978 254.877; 0 0 1]
cam1=[994.978 0 342.279; 0 994.978 254.877; 0 0 1]
doffs=31.086
baseline=193.001
width=741
height=500
ndisp=64
isint=0
"""


@pytest.fixture
def calib_file(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text(MOTORCYCLE_CALIB)
    return path


@pytest.fixture
def calib(calib_file) -> StereoCalib:
    return read_middlebury_calib(calib_file)


@pytest.fixture(scope="module")
def motorcycle_half():
    """Motorcycle at half size: left, right, ground-truth disparity, calib."""
    data = pytest.importorskip("skimage.data")
    left, right, disp = data.stereo_motorcycle()
    size = (left.shape[1] // 2, left.shape[0] // 2)
    shrink = [cv2.resize(x, size, interpolation=cv2.INTER_AREA) for x in (left, right)]
    # Ground truth: nearest sample (keeps inf = no ground truth), halved
    gt = cv2.resize(disp, size, interpolation=cv2.INTER_NEAREST) / 2
    full = StereoCalib(
        np.array([[994.978, 0, 311.193], [0, 994.978, 254.877], [0, 0, 1]]),
        np.array([[994.978, 0, 342.279], [0, 994.978, 254.877], [0, 0, 1]]),
        31.086,
        193.001,
        741,
        500,
        ndisp=64,
    )
    half = full.scaled(size[0] / 741)
    half = StereoCalib(
        half.cam0, half.cam1, half.doffs, half.baseline, size[0], size[1], ndisp=32
    )
    return shrink[0], shrink[1], gt, half


def _textured_pair(disparity=8, shape=(64, 120), seed=7):
    """A fronto-parallel textured plane at a known integer disparity."""
    rng = np.random.RandomState(seed)
    h, w = shape
    base = rng.randint(0, 256, (h, w + disparity, 3)).astype(np.uint8)
    base = cv2.GaussianBlur(base, (3, 3), 0)
    # Left column x shows base[x]; right column x - d shows the same
    return base[:, :w].copy(), base[:, disparity:].copy()


def _bad(disp, gt, threshold):
    """Middlebury bad-x over all ground-truth pixels; missing = bad."""
    has = np.isfinite(gt)
    err = np.where(np.isfinite(disp), np.abs(disp - gt), np.inf)[has]
    return float(np.mean(~(err <= threshold)))


# --------------------------------------------------------------------------
# Calibration files


def test_read_middlebury_calib(calib):
    assert calib.fx == calib.fy == 994.978
    assert (calib.cx, calib.cy) == (311.193, 254.877)
    assert calib.doffs == 31.086
    assert calib.baseline == 193.001
    assert (calib.width, calib.height, calib.ndisp) == (741, 500, 64)
    assert calib.cam1[0, 2] == 342.279
    assert calib.extra == {"isint": "0"}


def test_missing_doffs_comes_from_the_matrices(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text(MOTORCYCLE_CALIB.replace("doffs=31.086\n", ""))
    assert read_middlebury_calib(path).doffs == pytest.approx(31.086, abs=1e-9)


def test_inconsistent_doffs_warns(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text(MOTORCYCLE_CALIB.replace("doffs=31.086", "doffs=40"))
    with pytest.warns(UserWarning, match="differs from cam1.cx - cam0.cx"):
        assert read_middlebury_calib(path).doffs == 40


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("cam0=[994.978 0 311.193; 0 994.978 254.877; 0 0 1]\n", ""), "missing 'cam0"),
        (("baseline=193.001\n", ""), "missing 'baseline="),
        (("baseline=193.001", "baseline=-1"), "baseline` must be a positive"),
        (("baseline=193.001", "baseline=abc"), "'baseline' must be a number"),
        (("width=741", "width=74.5"), "'width' must be an integer"),
        (("0 0 1]\ncam1", "0 1]\ncam1"), "'cam0' must be 3x3"),
        (("994.978 0 311.193", "994.978 x 311.193"), "not numbers"),
        (("cam0=[994.978", "cam0=994.978"), "matrix in brackets"),
        (("cam0=[994.978", "cam0=[-994.978"), "focal lengths must be positive"),
        (("isint=0", "isint"), "line 8: expected key=value"),
    ],
)
def test_bad_calib_files(tmp_path, edit, match):
    path = tmp_path / "calib.txt"
    path.write_text(MOTORCYCLE_CALIB.replace(*edit))
    with pytest.raises(StereoError, match=match) as info:
        read_middlebury_calib(path)
    assert str(path) in str(info.value)


def test_missing_calib_file(tmp_path):
    with pytest.raises(StereoError, match="no such calibration file"):
        read_middlebury_calib(tmp_path / "nope.txt")


# --------------------------------------------------------------------------
# OpenCV's Q matrix


def test_q_matrix_import_equals_middlebury_import(calib):
    q = calib.q_matrix()
    from_q = calib_from_q(q, width=741, height=500)
    np.testing.assert_allclose(from_q.cam0, calib.cam0, rtol=1e-12)
    np.testing.assert_allclose(from_q.cam1, calib.cam1, rtol=1e-12)
    assert from_q.doffs == pytest.approx(calib.doffs, rel=1e-12)
    assert from_q.baseline == pytest.approx(calib.baseline, rel=1e-12)
    # Q is homogeneous: a multiple of it is the same calibration
    assert calib_from_q(-3 * q).baseline == pytest.approx(calib.baseline, rel=1e-12)
    d = np.array([[0.0, 10.0, 55.5]])
    np.testing.assert_array_equal(
        depth_from_disparity(d, from_q), depth_from_disparity(d, calib)
    )


def test_q_matrix_of_cv2_stereo_rectify_matches_reproject(tmp_path):
    # A real cv2.stereoRectify Q: its depths and 3-D points (OpenCV frame,
    # +y down) must be the importer's (contract frame, +y up)
    k0 = np.array([[500.0, 0, 159.5], [0, 500.0, 119.5], [0, 0, 1]])
    k1 = k0.copy()
    k1[0, 2] = 175.0  # principal points 15.5 px apart: doffs = 15.5
    w, h = 320, 240
    no_distortion = np.zeros(5)
    _, _, _, _, q, _, _ = cv2.stereoRectify(
        k0,
        no_distortion,
        k1,
        no_distortion,
        (w, h),
        np.eye(3),
        np.array([[-120.0], [0.0], [0.0]]),
        flags=0,
        alpha=-1,
    )
    calib = calib_from_q(q, width=w, height=h, units="mm")
    assert calib.doffs == pytest.approx(15.5, rel=1e-9)
    assert calib.baseline == pytest.approx(120.0, rel=1e-9)
    assert calib.cam1[0, 2] == pytest.approx(175.0, rel=1e-9)
    disp = np.full((h, w), 20.0, np.float32)
    disp[100:140, 100:200] = 35.25
    xyz = cv2.reprojectImageTo3D(disp, q)  # OpenCV frame, mm
    z = depth_from_disparity(disp, calib, units="mm")
    np.testing.assert_allclose(z, xyz[..., 2], rtol=rtol(np.float32))
    pts = calib.camera().points(z)
    expected = xyz.astype(np.float64) * [1, -1, 1]
    np.testing.assert_allclose(pts, expected, rtol=1e-5, atol=1e-3)
    # ... and the same Q read from an OpenCV YAML file
    path = tmp_path / "stereo.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("Q", q)
    fs.write("width", w)
    fs.write("height", h)
    fs.release()
    again = read_q_matrix(path)
    assert (again.width, again.height) == (w, h)
    np.testing.assert_allclose(again.cam0, calib.cam0, rtol=1e-12)
    assert read_calib(path).baseline == pytest.approx(calib.baseline)


def test_q_matrix_units_and_errors(tmp_path, calib):
    q = calib.q_matrix()
    q_m = q.copy()
    q_m[3] *= 1000  # the same calibration with Tx in metres
    assert calib_from_q(q_m, units="m").baseline == pytest.approx(calib.baseline)
    swapped = q.copy()
    swapped[3, 2] *= -1
    with pytest.raises(StereoError, match="swapped"):
        calib_from_q(swapped)
    rotated = q.copy()
    rotated[0, 1] = 0.3
    with pytest.raises(StereoError, match="rectified pair"):
        calib_from_q(rotated)
    with pytest.raises(StereoError, match="4x4"):
        calib_from_q(np.eye(3))
    path = tmp_path / "s.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("K", np.eye(3))
    fs.release()
    with pytest.raises(StereoError, match="no node 'Q' \\(nodes: K\\)"):
        read_q_matrix(path)


# --------------------------------------------------------------------------
# Conventions


def test_pixel_centre_convention(calib):
    # A point in OpenCV's frame (+y down) lands at u = f X / Z + cx (pixel
    # centres on integers); the contract's camera has +y up and NDC (i+.5)/W
    cam = calib.camera()
    xyz_cv = np.array([[0.4, -0.3, 5.0], [-1.2, 0.8, 2.5], [0.0, 0.0, 1.0]])
    u = calib.fx * xyz_cv[:, 0] / xyz_cv[:, 2] + calib.cx
    v = calib.fy * xyz_cv[:, 1] / xyz_cv[:, 2] + calib.cy
    cam_pts = xyz_cv * [1, -1, 1]
    pix = cam.ndc_to_pixel(cam.project(cam_pts))
    np.testing.assert_allclose(pix, np.stack([u, v], -1), rtol=1e-12, atol=1e-9)
    # ... and back: the ray of that pixel through its depth is the point
    ndc = np.stack([(u + 0.5) / cam.width, (v + 0.5) / cam.height], -1)
    o, d = cam.ndc_rays(ndc)
    back = o + d * (cam_pts[:, 2] / d[:, 2])[:, None]
    np.testing.assert_allclose(back, cam_pts, rtol=1e-12, atol=1e-12)
    # The camera is the contract's: identity worldToCamera
    np.testing.assert_array_equal(cam.world_to_camera, np.eye(4))


def test_depth_formula(calib):
    d = np.array([10.0, 0.0, -31.086, np.nan, -40.0])
    z = depth_from_disparity(d, calib)
    assert z.dtype == np.float32
    expected = 193.001 * 994.978 / (10.0 + 31.086) / 1000
    assert z[0] == pytest.approx(expected, rel=rtol(np.float32))
    assert z[1] == pytest.approx(193.001 * 994.978 / 31.086 / 1000, rel=1e-6)
    assert np.all(np.isposinf(z[2:]))  # at or beyond infinity, or none
    mm = depth_from_disparity(d[:1], calib, units="mm")
    assert mm[0] == pytest.approx(1000 * expected, rel=rtol(np.float32))
    back = disparity_from_depth(z, calib)
    assert back[0] == pytest.approx(10.0, rel=1e-5)
    assert np.all(np.isnan(back[2:]))
    with pytest.raises(ValueError, match="`units` must be one of 'm', 'mm'"):
        depth_from_disparity(d, calib, units="cm")


def test_scaled_calibration_keeps_pixel_centres(calib):
    half = calib.scaled(0.5)
    # The principal point is the same place in the picture: the same NDC
    assert half.camera(width=370, height=250).principal_point() == pytest.approx(
        calib.camera().principal_point(), rel=2e-3
    )
    assert half.cx == pytest.approx((311.193 + 0.5) / 2 - 0.5)
    assert half.doffs == pytest.approx(31.086 / 2)


def test_srgb_to_linear_known_values():
    np.testing.assert_allclose(
        srgb_to_linear([0.0, 0.04045, 0.5, 1.0]),
        [0.0, 0.04045 / 12.92, 0.21404114, 1.0],
        rtol=rtol(np.float32),
        atol=atol(np.float32),
    )


# --------------------------------------------------------------------------
# Matching and import


def test_textured_plane_depth_and_channels():
    left, right = _textured_pair(disparity=8)
    calib = StereoCalib.uncalibrated(120, 64, fov=50.0, baseline=100.0)
    img = import_stereo(left, right, calib, num_disparities=32, disparity_channel=True)
    inner = np.s_[4:-4, 40:-4]  # away from the left band and the borders
    np.testing.assert_allclose(img.channels["disparity"][inner], 8.0, atol=0.1)
    np.testing.assert_allclose(img.z[inner], 100 * calib.fx / 8.0 / 1000, rtol=0.01)
    # Confidence present; alpha is exactly "confidence above the threshold"
    conf = img.channels["Z.confidence"]
    assert conf.dtype == np.float32
    assert 0 <= conf.min() and conf.max() <= 1
    np.testing.assert_array_equal(img.rgba[..., 3], (conf > 0.5).astype(np.float32))
    assert img.rgba[..., 3][inner].mean() > 0.95
    # Colour: the left image, sRGB-decoded, premultiplied
    a = img.rgba[..., 3:4]
    np.testing.assert_allclose(
        img.rgba[..., :3], srgb_to_linear(left / 255.0) * a, rtol=1e-6, atol=1e-7
    )
    assert np.all(np.isfinite(img.z))  # 100 % density
    np.testing.assert_array_equal(img.camera.world_to_camera, np.eye(4))
    # Opaque alpha: 1 wherever there is depth
    opaque = import_stereo(left, right, calib, num_disparities=32, alpha="opaque")
    np.testing.assert_array_equal(opaque.rgba[..., 3], 1.0)
    np.testing.assert_array_equal(opaque.z, img.z)


def test_left_band_is_recovered():
    # A plain StereoSGBM call leaves the first numDisparities columns empty;
    # padding gives them a disparity (filled where they had no match)
    left, right = _textured_pair(disparity=6)
    m = match_stereo(left, right, num_disparities=32)
    assert np.all(np.isfinite(m.disparity))
    np.testing.assert_allclose(m.disparity[4:-4, 8:32], 6.0, atol=0.25)


def test_filled_marks_the_sparse_to_dense_step():
    left, right = _textured_pair(disparity=8)
    # An occluder in the left image only: those pixels have no match
    left[20:40, 60:80] = np.random.RandomState(3).randint(0, 256, (20, 20, 3))
    m = match_stereo(left, right, num_disparities=32)
    sparse = match_stereo(left, right, num_disparities=32, fill=False)
    assert m.filled[22:38, 62:78].mean() > 0.5
    assert not m.filled[:, 40:56].any()
    np.testing.assert_array_equal(np.isnan(sparse.disparity), m.filled)
    assert np.all(np.isfinite(m.disparity))
    assert np.all(m.confidence[m.filled] == 0)


def test_scale_and_offset():
    left, right = _textured_pair(disparity=8)
    calib = StereoCalib.uncalibrated(120, 64)
    base = import_stereo(left, right, calib, num_disparities=32)
    moved = import_stereo(
        left, right, calib, num_disparities=32, scale=2.5, offset=0.75
    )
    np.testing.assert_allclose(moved.z, base.z * 2.5 + 0.75, rtol=rtol(np.float32))
    mm = import_stereo(left, right, calib, num_disparities=32, units="mm")
    np.testing.assert_allclose(mm.z, base.z * 1000, rtol=rtol(np.float32))
    with pytest.raises(ValueError, match="`scale` must be a positive number"):
        import_stereo(left, right, calib, scale=0)


def test_identical_images_have_no_depth():
    left, _ = _textured_pair()
    calib = StereoCalib.uncalibrated(120, 64)
    with pytest.warns(UserWarning, match="no depth"):
        img = import_stereo(left, left.copy(), calib, num_disparities=16)
    assert np.all(np.isposinf(img.z))
    np.testing.assert_array_equal(img.rgba, 0.0)
    assert not np.any(np.isnan(img.rgba))
    np.testing.assert_array_equal(img.channels["Z.confidence"], 0.0)


def test_textureless_region_has_low_confidence():
    left, right = _textured_pair(disparity=8, shape=(96, 160))
    left[30:70, 60:110] = 128
    right[30:70, 52:102] = 128
    m = match_stereo(left, right, num_disparities=32)
    assert m.confidence[36:64, 70:100].max() < 0.5
    assert m.confidence[:, 20:50].mean() > 0.9
    assert np.all(np.isfinite(m.disparity))


def test_different_sizes_name_the_files(tmp_path):
    a, b = _textured_pair()
    pa, pb = tmp_path / "im0.png", tmp_path / "im1.png"
    cv2.imwrite(str(pa), a)
    cv2.imwrite(str(pb), b[:, :-2])
    with pytest.raises(StereoError, match="im0.png and .*im1.png differ in size"):
        import_stereo(pa, pb, StereoCalib.uncalibrated(120, 64))


def test_calibration_for_another_size(calib, motorcycle_half):
    left, right, _, _ = motorcycle_half
    with pytest.raises(StereoError, match=r"is for 741x500 .*calib.scaled\(0.49"):
        import_stereo(left, right, calib)


def test_paths_are_read_as_rgb(tmp_path):
    a, b = _textured_pair()
    pa, pb = tmp_path / "im0.png", tmp_path / "im1.png"
    cv2.imwrite(str(pa), a[..., ::-1])  # cv2 writes BGR
    cv2.imwrite(str(pb), b[..., ::-1])
    calib = StereoCalib.uncalibrated(120, 64)
    from_paths = import_stereo(pa, pb, calib, num_disparities=32)
    from_arrays = import_stereo(a, b, calib, num_disparities=32)
    np.testing.assert_array_equal(from_paths.rgba, from_arrays.rgba)
    assert from_paths.source == str(pa)


def test_bad_arguments():
    left, right = _textured_pair()
    with pytest.raises(ValueError, match="`preset` must be one of 'draft'"):
        match_stereo(left, right, preset="best")
    with pytest.raises(ValueError, match="`block_size` must be odd"):
        match_stereo(left, right, block_size=4)
    with pytest.raises(TypeError, match="unknown matcher parameter 'blocksize'"):
        match_stereo(left, right, blocksize=5)
    with pytest.raises(StereoError, match="`left` must be an image"):
        match_stereo(left[..., 0:2], right)


def test_bad_2_below_plain_sgbm(motorcycle_half):
    left, right, gt, calib = motorcycle_half
    nd, bs = 32, 5
    plain = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=nd,
        blockSize=bs,
        P1=8 * 3 * bs * bs,
        P2=32 * 3 * bs * bs,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    ).compute(left, right)
    plain_disp = np.where(plain >= 0, plain / 16.0, np.nan)
    img = import_stereo(left, right, calib, disparity_channel=True, preset="draft")
    ours = img.channels["disparity"]
    # At half size bad-1.0 is the full-size bad-2.0
    bad_plain, bad_ours = _bad(plain_disp, gt, 1.0), _bad(ours, gt, 1.0)
    assert bad_ours < 0.7 * bad_plain, (bad_ours, bad_plain)
    assert np.isfinite(ours).all()


# --------------------------------------------------------------------------
# Command line: reshadow im0.png im1.png --stereo:calib=calib.txt -o set.exr


@pytest.fixture
def pair_files(tmp_path):
    """im0.png, im1.png (a textured plane at disparity 8) and calib.txt."""
    a, b = _textured_pair(disparity=8)
    cv2.imwrite(str(tmp_path / "im0.png"), a)
    cv2.imwrite(str(tmp_path / "im1.png"), b)
    calib = StereoCalib.uncalibrated(120, 64, fov=50.0, baseline=100.0)
    k0, k1 = calib.cam0, calib.cam1

    def mat(k):
        return "[" + "; ".join(" ".join(repr(float(x)) for x in r) for r in k) + "]"

    (tmp_path / "calib.txt").write_text(
        f"cam0={mat(k0)}\ncam1={mat(k1)}\ndoffs=0\nbaseline=100\n"
        "width=120\nheight=64\nndisp=32\n"
    )
    return tmp_path


def test_cli_stereo_command_form(pair_files, capsys):
    main = pytest.importorskip("oiio_plugins.cli").main
    from reshadow.io import read_depth_image

    d = pair_files
    out = d / "set.exr"
    rc = main(
        [str(d / "im0.png"), str(d / "im1.png"), f"--stereo:calib={d / 'calib.txt'}"]
        + ["-o", str(out)]
    )
    assert rc == 0, capsys.readouterr().err
    img = read_depth_image(out)
    assert {"Z.confidence", "Z.filled"} <= set(img.channels)
    np.testing.assert_array_equal(img.camera.world_to_camera, np.eye(4))
    lib = import_stereo(
        d / "im0.png", d / "im1.png", read_middlebury_calib(d / "calib.txt")
    )
    np.testing.assert_array_equal(img.z, lib.z)
    np.testing.assert_array_equal(img.rgba, lib.rgba)


def test_cli_stereo_q_file_and_scale(pair_files, capsys):
    main = pytest.importorskip("oiio_plugins.cli").main
    from reshadow.io import read_depth_image

    d = pair_files
    lib = import_stereo(
        d / "im0.png", d / "im1.png", read_middlebury_calib(d / "calib.txt")
    )
    # The same calibration as an OpenCV Q file, and the depth scale modifiers
    qfile = d / "Q.yml"
    fs = cv2.FileStorage(str(qfile), cv2.FILE_STORAGE_WRITE)
    fs.write("Q", read_middlebury_calib(d / "calib.txt").q_matrix())
    fs.release()
    out_q = d / "q.exr"
    rc = main(
        [str(d / "im0.png"), str(d / "im1.png"), f"--stereo:q={qfile}:scale=2:units=mm"]
        + ["-o", str(out_q)]
    )
    assert rc == 0, capsys.readouterr().err
    np.testing.assert_allclose(
        read_depth_image(out_q).z, 2000 * lib.z, rtol=rtol(np.float32)
    )


def test_cli_stereo_writes_float_depth(pair_files):
    # Regression: 8-bit PNG inputs once made -o write a half-float EXR
    main = pytest.importorskip("oiio_plugins.cli").main
    import OpenImageIO as oiio

    d = pair_files
    out = d / "set.exr"
    rc = main(
        [str(d / "im0.png"), str(d / "im1.png"), f"--stereo:calib={d / 'calib.txt'}"]
        + ["-o", str(out)]
    )
    assert rc == 0
    spec = oiio.ImageInput.open(str(out)).spec()
    formats = list(spec.channelformats) or [spec.format] * spec.nchannels
    z = list(spec.channelnames).index("Z")
    assert formats[z] == oiio.FLOAT


def test_cli_stereo_bad_pairs(pair_files, capsys):
    main = pytest.importorskip("oiio_plugins.cli").main
    from reshadow.io import read_depth_image

    d = pair_files
    small = d / "small.png"
    cv2.imwrite(str(small), cv2.imread(str(d / "im1.png"))[:, :100])
    rc = main([str(d / "im0.png"), str(small), "--stereo", "-o", str(d / "x.exr")])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.startswith("reshadow ERROR: -stereo : ")
    assert "im0.png and " in err and "small.png differ in size" in err
    assert not (d / "x.exr").exists()
    # Identical images: no depth anywhere, said as a warning, not inf garbage
    same = d / "same.exr"
    rc = main(
        [str(d / "im0.png"), str(d / "im0.png"), f"--stereo:calib={d / 'calib.txt'}"]
        + ["-o", str(same)]
    )
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "reshadow WARNING: -stereo : " in err and "no depth" in err
    img = read_depth_image(same)
    assert np.all(np.isposinf(img.z))
    np.testing.assert_array_equal(img.rgba[..., 3], 0.0)
