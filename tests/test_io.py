"""Tests of imubio.io: C3D read/write against ezc3d and c3d, quirks, fuzzing, inspect.

Tolerances: files store float32. A coordinate x [m] written in mm and read back
differs from x by at most float32 rounding of x*1000 (relative 2**-24) plus the
float64 rounding of the conversion, so atol = 1e-6 m (|x| < 10 m) is a bound
that a wrong unit, a wrong frame or a shifted channel would exceed by orders of
magnitude. Comparisons with ezc3d / c3d of the same file are exact or within
their float32 arithmetic (relative 1e-6).
"""

from __future__ import annotations

import struct
import time
import warnings

import c3d
import ezc3d
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imubio.__main__ import main as cli_main
from imubio.errors import C3DError, C3DWarning, CSVError, LabelError
from imubio.io import (
    PROCESSOR_DEC,
    PROCESSOR_MIPS,
    Trial,
    _encode_c3d,
    inspect_report,
    read_c3d,
    read_imu_csv,
    write_c3d,
)

ATOL_M = 1e-6


def make_trial(rng, n=60, m=4, c=3, apf=5, gap=0.1, first_frame=1, point_rate=100.0):
    points = rng.uniform(-2.0, 2.0, size=(n, m, 3))
    points[rng.random((n, m)) < gap] = np.nan
    analogs = rng.uniform(0.0, 5.0, size=(n * apf, c))
    return Trial(points, [f"MARKER_{i}_LONGLABEL" for i in range(m)], point_rate, analogs,
                 [f"IMU_CH{i}" for i in range(c)], ["V"] * c, point_rate * apf,
                 first_frame=first_frame, events=[("Right Foot Strike", 0.25), ("Rise", 0.1)],
                 manufacturer="imubio test")


def ezc3d_read(path, unit_m):
    e = ezc3d.c3d(str(path))
    pts = e["data"]["points"][:3].transpose(2, 1, 0) * unit_m
    res = e["data"]["meta_points"]["residuals"][0].T
    return pts, res, e["data"]["analogs"][0].T, e


def c3d_read(path, unit_m):
    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d.Reader(fh)
        frames = list(reader.read_frames())
    pts = np.stack([p for _, p, _ in frames]).astype(np.float64)
    xyz = np.where(pts[:, :, 3:4] >= 0, pts[:, :, :3], np.nan) * unit_m
    if reader.analog_used:
        an = np.concatenate([a.T for _, _, a in frames])
    else:
        an = np.zeros((0, 0))
    return xyz, an, reader


def write_bytes(tmp_path, blob, name="f.c3d"):
    path = tmp_path / name
    path.write_bytes(blob)
    return path


def read_quiet(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", C3DWarning)
        return read_c3d(path)


# ----------------------------------------------------------------- round trips


@pytest.mark.parametrize("units, unit_m", [("mm", 1e-3), ("m", 1.0)])
@pytest.mark.parametrize("seed", [0, 1])
def test_roundtrip_random_trial_read_back_by_ezc3d_and_c3d(tmp_path, units, unit_m, seed):
    rng = np.random.default_rng(seed)
    trial = make_trial(rng, first_frame=int(rng.integers(1, 500)))
    path = write_c3d(tmp_path / "t.c3d", trial, units=units)

    back = read_c3d(path)
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M, rtol=0)
    assert np.array_equal(np.isnan(back.points), np.isnan(trial.points))
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7, atol=0)
    assert back.point_labels == trial.point_labels
    assert back.analog_labels == trial.analog_labels and back.analog_units == ["V"] * 3
    assert (back.point_rate, back.analog_rate, back.first_frame) == (100.0, 500.0, trial.first_frame)
    assert [lab for lab, _ in back.events] == ["Rise", "Right Foot Strike"]
    np.testing.assert_allclose([t for _, t in back.events], [0.1, 0.25], rtol=1e-7)
    assert back.manufacturer == "imubio test"

    ez_pts, ez_res, ez_an, e = ezc3d_read(path, unit_m)
    np.testing.assert_allclose(ez_pts, trial.points, atol=ATOL_M, rtol=0)
    assert np.array_equal(np.isnan(ez_pts[..., 0]), ez_res < 0)
    np.testing.assert_allclose(ez_an, trial.analogs, rtol=1e-7, atol=0)
    assert e["header"]["points"]["first_frame"] == trial.first_frame - 1  # ezc3d is 0-based

    c_pts, c_an, reader = c3d_read(path, unit_m)
    np.testing.assert_allclose(c_pts, trial.points, atol=ATOL_M, rtol=0)
    np.testing.assert_allclose(c_an, trial.analogs, rtol=1e-7, atol=0)
    assert reader.first_frame == trial.first_frame


def test_roundtrip_zero_points_analog_only(tmp_path):
    rng = np.random.default_rng(2)
    trial = make_trial(rng, m=0, c=2)
    path = write_c3d(tmp_path / "a.c3d", trial)
    back = read_c3d(path)
    assert back.points.shape == (60, 0, 3)
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)
    _, _, ez_an, _ = ezc3d_read(path, 1e-3)
    np.testing.assert_allclose(ez_an, trial.analogs, rtol=1e-7)
    _, c_an, _ = c3d_read(path, 1e-3)
    np.testing.assert_allclose(c_an, trial.analogs, rtol=1e-7)


def test_roundtrip_zero_analog_channels(tmp_path):
    rng = np.random.default_rng(3)
    trial = make_trial(rng, c=0)
    path = write_c3d(tmp_path / "p.c3d", trial)
    back = read_c3d(path)
    assert back.analogs.shape == (300, 0) and back.analog_rate == 500.0
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    ez_pts, _, ez_an, _ = ezc3d_read(path, 1e-3)
    assert ez_an.size == 0
    np.testing.assert_allclose(ez_pts, trial.points, atol=ATOL_M)
    c_pts, _, _ = c3d_read(path, 1e-3)
    np.testing.assert_allclose(c_pts, trial.points, atol=ATOL_M)


def test_roundtrip_more_than_65535_frames(tmp_path):
    rng = np.random.default_rng(4)
    trial = make_trial(rng, n=70_000, m=1, c=1, apf=1)
    path = write_c3d(tmp_path / "long.c3d", trial)
    back = read_c3d(path)
    assert back.points.shape == (70_000, 1, 3)
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    ez_pts, _, ez_an, _ = ezc3d_read(path, 1e-3)
    assert ez_pts.shape == trial.points.shape
    np.testing.assert_allclose(ez_pts, trial.points, atol=ATOL_M)
    c_pts, _, _ = c3d_read(path, 1e-3)
    np.testing.assert_allclose(c_pts, trial.points, atol=ATOL_M)


def test_write_is_deterministic_bytes(tmp_path):
    trial = make_trial(np.random.default_rng(5))
    a = write_c3d(tmp_path / "a.c3d", trial).read_bytes()
    b = write_c3d(tmp_path / "b.c3d", trial).read_bytes()
    assert a == b and len(a) % 512 == 0


def test_written_analog_scale_offset_one_per_channel_in_ezc3d(tmp_path):
    # c3d.Writer left to itself writes empty ANALOG:SCALE / OFFSET, which ezc3d cannot read
    trial = make_trial(np.random.default_rng(30), c=6)
    e = ezc3d.c3d(str(write_c3d(tmp_path / "s.c3d", trial)))
    an = e["parameters"]["ANALOG"]
    assert np.array_equal(an["SCALE"]["value"], np.ones(6))
    assert np.array_equal(an["OFFSET"]["value"], np.zeros(6))
    assert np.array_equal(an["GEN_SCALE"]["value"], [1.0])
    assert [u.strip() for u in an["UNITS"]["value"]] == ["V"] * 6
    assert [u.strip() for u in an["LABELS"]["value"]] == trial.analog_labels


def test_write_invalid_points_stored_as_residual_minus_one_and_zero(tmp_path):
    # c3d.Writer reuses one point buffer: an invalid marker would keep the previous frame's xyz
    trial = make_trial(np.random.default_rng(31), n=20, m=2, c=1, gap=0.0)
    trial.points[5:9, 1] = np.nan
    blob = write_c3d(tmp_path / "g.c3d", trial).read_bytes()
    start = (struct.unpack_from("<H", blob, 16)[0] - 1) * 512
    words = np.frombuffer(blob, "<f4", count=20 * (8 + 5), offset=start).reshape(20, 13)
    np.testing.assert_array_equal(words[5:9, 4:8], np.tile([0.0, 0.0, 0.0, -1.0], (4, 1)))
    assert (words[:5, 7] == 0).all() and (words[9:, 7] == 0).all()


def test_write_point_and_analog_blocks_of_equal_shape(tmp_path):
    # 4 markers x 5 words and 4 channels x 5 samples: c3d.Writer.add_frames would merge
    # a list of (points, analog) pairs into one array and reject it
    trial = make_trial(np.random.default_rng(32), m=4, c=4, apf=5)
    path = write_c3d(tmp_path / "q.c3d", trial)
    np.testing.assert_allclose(read_c3d(path).analogs, trial.analogs, rtol=1e-7)
    np.testing.assert_allclose(ezc3d_read(path, 1e-3)[2], trial.analogs, rtol=1e-7)


def test_write_first_frame_beyond_16_bits_and_unicode_labels(tmp_path):
    trial = make_trial(np.random.default_rng(33), first_frame=70_000)
    trial.point_labels = ["Épaule", "Hüfte", "膝", "MARKER_3_LONGLABEL"]
    path = write_c3d(tmp_path / "f.c3d", trial)
    back = read_c3d(path)
    assert back.first_frame == 70_000 and back.point_labels == trial.point_labels
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    ez_pts, _, _, e = ezc3d_read(path, 1e-3)
    np.testing.assert_allclose(ez_pts, trial.points, atol=ATOL_M)
    assert [s.strip() for s in e["parameters"]["POINT"]["LABELS"]["value"]] == trial.point_labels


def test_write_exactly_65535_frames_read_by_ezc3d(tmp_path):
    trial = make_trial(np.random.default_rng(34), n=65_535, m=1, c=1, apf=1)
    path = write_c3d(tmp_path / "n.c3d", trial)
    assert read_c3d(path).points.shape == (65_535, 1, 3)
    ez_pts, _, ez_an, _ = ezc3d_read(path, 1e-3)  # ezc3d counts to the end: no padding frame
    assert ez_pts.shape == trial.points.shape and ez_an.shape == trial.analogs.shape


def test_write_trials_c3d_writer_cannot_write(tmp_path):
    # no frames, and a rate whose float32 ANALOG:RATE / POINT:RATE is not exactly 5
    empty = Trial(np.zeros((0, 2, 3)), ["A", "B"], 100.0, np.zeros((0, 1)), ["X"], ["V"], 500.0)
    back = read_c3d(write_c3d(tmp_path / "e.c3d", empty))
    assert back.points.shape == (0, 2, 3) and back.analogs.shape == (0, 1)
    ntsc = make_trial(np.random.default_rng(35), point_rate=59.94)
    path = write_c3d(tmp_path / "ntsc.c3d", ntsc)
    back = read_c3d(path)
    np.testing.assert_allclose(back.points, ntsc.points, atol=ATOL_M)
    np.testing.assert_allclose(ezc3d_read(path, 1e-3)[0], ntsc.points, atol=ATOL_M)
    assert back.point_rate == pytest.approx(59.94) and back.analog_rate == pytest.approx(299.7)


def test_write_11000_frames_is_fast_and_deterministic(tmp_path):
    rng = np.random.default_rng(36)
    trial = make_trial(rng, n=11_000, m=20, c=6, apf=5, gap=0.05)
    t0 = time.perf_counter()
    a = write_c3d(tmp_path / "a.c3d", trial).read_bytes()
    assert time.perf_counter() - t0 < 3.0
    assert a == write_c3d(tmp_path / "b.c3d", trial).read_bytes()


def test_write_refuses_overwrite(tmp_path):
    trial = make_trial(np.random.default_rng(6))
    path = write_c3d(tmp_path / "x.c3d", trial)
    before = path.read_bytes()
    with pytest.raises(C3DError, match="overwrite=True"):
        write_c3d(path, make_trial(np.random.default_rng(7)))
    assert path.read_bytes() == before
    write_c3d(path, make_trial(np.random.default_rng(7)), overwrite=True)
    assert path.read_bytes() != before


def test_write_rate_not_integer_multiple_raises(tmp_path):
    rng = np.random.default_rng(8)
    t = make_trial(rng)
    bad = Trial(t.points, t.point_labels, 100.0, np.zeros((150, 1)), ["A"], ["V"], 250.0)
    with pytest.raises(C3DError, match="integer multiple"):
        write_c3d(tmp_path / "r.c3d", bad)
    assert not (tmp_path / "r.c3d").exists()


def test_write_analog_sample_count_mismatch_raises(tmp_path):
    t = make_trial(np.random.default_rng(9))
    bad = Trial(t.points, t.point_labels, 100.0, np.zeros((299, 1)), ["A"], ["V"], 500.0)
    with pytest.raises(C3DError, match="299 samples"):
        write_c3d(tmp_path / "r.c3d", bad)


# ----------------------------------------------------------- processor formats


@pytest.mark.parametrize("processor", [PROCESSOR_DEC, PROCESSOR_MIPS])
def test_processor_formats_float_match_independent_readers(tmp_path, processor):
    trial = make_trial(np.random.default_rng(10))
    path = write_bytes(tmp_path, _encode_c3d(trial, processor=processor))
    back = read_c3d(path)
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)
    c_pts, c_an, reader = c3d_read(path, 1e-3)
    assert reader.proc_type == {PROCESSOR_DEC: "DEC", PROCESSOR_MIPS: "MIPS"}[processor]
    np.testing.assert_allclose(back.points, c_pts, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(back.analogs, c_an, rtol=1e-6)
    if processor == PROCESSOR_DEC:  # ezc3d 1.7 does not read SGI/MIPS files
        ez_pts, _, ez_an, _ = ezc3d_read(path, 1e-3)
        np.testing.assert_allclose(back.points, ez_pts, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(back.analogs, ez_an, rtol=1e-6)


@pytest.mark.parametrize("processor", [84, PROCESSOR_DEC, PROCESSOR_MIPS])
def test_integer_storage_matches_independent_readers(tmp_path, processor):
    rng = np.random.default_rng(11)
    trial = make_trial(rng)
    # 0.1 mm per count; ADC 12 bit over 0-5 V with offset 2048 (analog coded to 1.2 mV)
    blob = _encode_c3d(trial, processor=processor, integer_scale=0.1,
                       analog_scale=np.full(3, 5.0 / 4096), analog_offset=np.full(3, 2048))
    path = write_bytes(tmp_path, blob)
    back = read_c3d(path)
    # quantisation: half a count, 0.05 mm and 5/8192 V
    np.testing.assert_allclose(back.points, trial.points, atol=0.05e-3 + 1e-9)
    np.testing.assert_allclose(back.analogs, trial.analogs, atol=5 / 8192 + 1e-9)
    c_pts, c_an, _ = c3d_read(path, 1e-3)
    np.testing.assert_allclose(back.points, c_pts, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(back.analogs, c_an, rtol=1e-6)
    if processor != PROCESSOR_MIPS:
        ez_pts, ez_res, ez_an, _ = ezc3d_read(path, 1e-3)
        np.testing.assert_allclose(back.points, ez_pts, rtol=1e-6, atol=1e-9)
        assert np.array_equal(np.isnan(back.points[..., 0]), ez_res < 0)
        np.testing.assert_allclose(back.analogs, ez_an, rtol=1e-6)


def test_analog_format_unsigned(tmp_path):
    rng = np.random.default_rng(12)
    trial = make_trial(rng)
    # offset 32768 with 1 mV counts puts the codes in 32768..37768, beyond int16
    blob = _encode_c3d(trial, integer_scale=0.1, analog_scale=np.full(3, 1e-3),
                       analog_offset=np.full(3, 32768), analog_unsigned=True)
    back = read_c3d(write_bytes(tmp_path, blob))
    np.testing.assert_allclose(back.analogs, trial.analogs, atol=0.5e-3 + 1e-9)


# ------------------------------------------------------------------ real files


def test_real_files_agree_with_ezc3d(real_c3d_dir):
    files = sorted(real_c3d_dir.glob("*.c3d"))
    for path in files:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the public samples read without defects
            trial = read_c3d(path)
        e = ezc3d.c3d(str(path))
        unit = e["parameters"]["POINT"]["UNITS"]["value"][0].strip()
        unit_m = {"mm": 1e-3, "m": 1.0}[unit]
        ez = e["data"]["points"][:3].transpose(2, 1, 0)
        res = e["data"]["meta_points"]["residuals"][0].T
        assert trial.points.shape == ez.shape, path.name
        # invalid = negative residual, or NaN stored as the coordinate (the Optotrak file)
        invalid = (res < 0) | np.isnan(ez).any(axis=2)
        assert np.array_equal(np.isnan(trial.points).any(axis=2), invalid), path.name
        assert np.array_equal(np.isnan(trial.points).all(axis=2), invalid), path.name
        valid = ~invalid
        # ezc3d works in float32 for integer files: agree within 2 float32 ulps of its value
        tol = 2 * np.spacing(np.abs(ez[valid]).astype(np.float32)).astype(np.float64) * unit_m
        assert np.all(np.abs(trial.points[valid] - ez[valid] * unit_m) <= tol + 1e-15), path.name
        ez_an = e["data"]["analogs"][0].T
        assert trial.analogs.shape == ez_an.shape, path.name
        np.testing.assert_allclose(trial.analogs, ez_an, rtol=1e-12, atol=0, err_msg=path.name)
        labels = [s.strip() for s in e["parameters"]["POINT"]["LABELS"]["value"]]
        assert trial.point_labels == labels[: len(trial.point_labels)], path.name
        assert trial.point_rate == pytest.approx(e["header"]["points"]["frame_rate"])


def test_real_dec_float_file_equals_pc_integer_file(real_c3d_dir):
    pc = read_c3d(real_c3d_dir / "c3d-org_sample01_Eb015pi.c3d")
    dec = read_c3d(real_c3d_dir / "c3d-org_sample01_Eb015vr.c3d")
    assert np.array_equal(np.isnan(pc.points), np.isnan(dec.points))
    # the integer file is quantised to POINT:SCALE = 0.0833 mm; half a count apart at most
    np.testing.assert_allclose(dec.points, pc.points, atol=0.5 * 0.08333334e-3 + 1e-9, equal_nan=True)
    np.testing.assert_allclose(dec.analogs, pc.analogs, rtol=1e-6)
    assert pc.events == dec.events and [lab for lab, _ in pc.events][:3] == ["RIC", "RHS", "RTO"]


def test_real_optotrak_file_scalar_analog_scale_and_gaps(real_c3d_dir):
    path = real_c3d_dir / "ktk_optotrak_racing_static.c3d"
    with open(path, "rb") as fh, pytest.raises(AssertionError), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        c3d.Reader(fh).get_analog_transform()  # scalar ANALOG:SCALE defeats c3d 0.6.0
    trial = read_c3d(path)
    assert trial.points.shape == (700, 41, 3) and trial.analogs.shape[1] == 0
    gaps = np.isnan(trial.points[..., 0]).mean(axis=0)
    assert gaps.max() == 1.0 and gaps.min() == 0.0


# ---------------------------------------------------------------- quirks


def _replace(w, group, name, param):
    for gname, _, items in w.groups:
        if gname == group:
            for i, (pname, _) in enumerate(items):
                if pname == name:
                    items[i] = (pname, param)
                    return
            items.append((name, param))


def _drop(w, group, name=None):
    for k, (gname, desc, items) in enumerate(w.groups):
        if gname == group:
            if name is None:
                del w.groups[k]
            else:
                items[:] = [(n, p) for n, p in items if n != name]
            return


def test_scalar_analog_scale_applies_to_every_channel(tmp_path):
    trial = make_trial(np.random.default_rng(13))
    blob = _encode_c3d(trial, params_hook=lambda w: _replace(w, "ANALOG", "SCALE", w.floats(0.5, True)))
    back = read_c3d(write_bytes(tmp_path, blob))
    # stored words are the physical float32 values; the file now says scale 0.5
    np.testing.assert_allclose(back.analogs, 0.5 * trial.analogs.astype(np.float32), rtol=1e-12)


def test_short_analog_scale_pads_with_one_and_warns(tmp_path):
    trial = make_trial(np.random.default_rng(14))
    blob = _encode_c3d(trial, params_hook=lambda w: _replace(w, "ANALOG", "SCALE", w.floats([2.0, 3.0])))
    with pytest.warns(C3DWarning, match="ANALOG:SCALE has 2 values for 3 channels"):
        back = read_c3d(write_bytes(tmp_path, blob))
    expect = trial.analogs.astype(np.float32) * np.array([2.0, 3.0, 1.0])
    np.testing.assert_allclose(back.analogs, expect, rtol=1e-12)


def test_gen_scale_and_offset_applied(tmp_path):
    trial = make_trial(np.random.default_rng(15))

    def hook(w):
        _replace(w, "ANALOG", "GEN_SCALE", w.floats(2.0, True))
        _replace(w, "ANALOG", "OFFSET", w.ints([1, 2, 3]))

    path = write_bytes(tmp_path, _encode_c3d(trial, params_hook=hook))
    back = read_c3d(path)
    expect = (trial.analogs.astype(np.float32) - np.array([1, 2, 3])) * 2.0
    np.testing.assert_allclose(back.analogs, expect, rtol=1e-12)
    # ezc3d subtracts the offset in float32: agreement to float32 precision
    np.testing.assert_allclose(back.analogs, ezc3d_read(path, 1e-3)[2], rtol=2e-7, atol=1e-7)


def test_truncated_data_reads_stored_frames_and_warns(tmp_path):
    trial = make_trial(np.random.default_rng(16), n=50)
    blob = _encode_c3d(trial)
    data_start = (struct.unpack_from("<H", blob, 16)[0] - 1) * 512
    frame_bytes = (4 * 4 + 3 * 5) * 4
    cut = blob[: data_start + 30 * frame_bytes + 7]  # 30 whole frames and a piece
    with pytest.warns(C3DWarning, match="claim 50 frames but the data section holds 30"):
        back = read_c3d(write_bytes(tmp_path, cut))
    np.testing.assert_allclose(back.points, trial.points[:30], atol=ATOL_M)
    np.testing.assert_allclose(back.analogs, trial.analogs[:150], rtol=1e-7)


def test_header_claiming_more_frames_than_stored(tmp_path):
    trial = make_trial(np.random.default_rng(17), n=50)
    blob = bytearray(_encode_c3d(trial))
    struct.pack_into("<H", blob, 8, 50 + 400)  # header last frame
    with pytest.warns(C3DWarning, match="claim 450 frames"):
        back = read_c3d(write_bytes(tmp_path, bytes(blob)))
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)


def test_absurd_frame_count_neither_allocates_nor_hangs(tmp_path):
    trial = make_trial(np.random.default_rng(18), n=20)
    blob = _encode_c3d(trial, params_hook=lambda w: _replace(w, "POINT", "LONG_FRAMES", w.floats(1e9, True)))
    t0 = time.perf_counter()
    back = read_quiet(write_bytes(tmp_path, blob))
    assert time.perf_counter() - t0 < 1.0 and back.points.shape[0] == 20


def test_header_zero_frames_data_claims_fail_cleanly(tmp_path):
    trial = make_trial(np.random.default_rng(19), n=20)
    blob = bytearray(_encode_c3d(trial))
    struct.pack_into("<H", blob, 2, 60000)  # POINT:USED kept, header point count absurd
    back = read_quiet(write_bytes(tmp_path, bytes(blob)))  # POINT:USED wins
    assert back.points.shape == (20, 4, 3)


def test_duplicated_parameter_last_wins_and_warns(tmp_path):
    trial = make_trial(np.random.default_rng(20))

    def hook(w):
        for gname, _, items in w.groups:
            if gname == "POINT":
                items.append(("UNITS", w.string("m")))  # a second POINT:UNITS

    with pytest.warns(C3DWarning, match="POINT:UNITS appears twice"):
        back = read_c3d(write_bytes(tmp_path, _encode_c3d(trial, units="mm", params_hook=hook)))
    np.testing.assert_allclose(back.points, trial.points * 1000, rtol=1e-6)  # read as metres


def test_missing_optional_parameters(tmp_path):
    trial = make_trial(np.random.default_rng(21))

    def hook(w):
        for name in ("SCALE", "OFFSET", "GEN_SCALE", "LABELS", "DESCRIPTIONS", "UNITS"):
            _drop(w, "ANALOG", name)
        for name in ("UNITS", "LABELS", "DESCRIPTIONS", "DATA_START"):
            _drop(w, "POINT", name)
        for group in ("TRIAL", "EVENT", "MANUFACTURER"):
            _drop(w, group)

    with pytest.warns(C3DWarning, match="POINT:UNITS is missing"):
        back = read_c3d(write_bytes(tmp_path, _encode_c3d(trial, params_hook=hook)))
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)  # mm assumed: right here
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)
    assert back.point_labels == ["POINT01", "POINT02", "POINT03", "POINT04"]
    assert back.analog_labels == ["ANALOG01", "ANALOG02", "ANALOG03"] and back.analog_units == [""] * 3
    assert back.events == [] and back.manufacturer == ""


def test_analog_count_not_dividing_recovers_from_rate(tmp_path):
    trial = make_trial(np.random.default_rng(22))
    blob = bytearray(_encode_c3d(trial))
    struct.pack_into("<H", blob, 4, 16)  # header analog words per frame: 16, not 3 x 5
    with pytest.warns(C3DWarning, match="not a multiple of ANALOG:USED"):
        back = read_c3d(write_bytes(tmp_path, bytes(blob)))
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)


def test_analog_layout_unrecoverable_raises(tmp_path):
    trial = make_trial(np.random.default_rng(23))
    blob = bytearray(_encode_c3d(trial, params_hook=lambda w: _replace(w, "ANALOG", "RATE", w.floats(333.0, True))))
    struct.pack_into("<H", blob, 4, 16)
    path = write_bytes(tmp_path, bytes(blob))
    with pytest.raises(C3DError, match=r"f\.c3d.*do not divide"):
        read_c3d(path)


def test_not_a_c3d_file_and_missing_file(tmp_path):
    txt = tmp_path / "notes.c3d"
    txt.write_text("time,x\n" * 200)
    with pytest.raises(C3DError, match="not a C3D file"):
        read_c3d(txt)
    with pytest.raises(C3DError, match="no such file"):
        read_c3d(tmp_path / "absent.c3d")
    with pytest.raises(C3DError, match="shorter than the 512-byte"):
        read_c3d(write_bytes(tmp_path, b"\x02\x50", "tiny.c3d"))


def test_unknown_point_units_raise(tmp_path):
    trial = make_trial(np.random.default_rng(24))
    blob = _encode_c3d(trial, params_hook=lambda w: _replace(w, "POINT", "UNITS", w.string("px")))
    with pytest.raises(C3DError, match="POINT:UNITS is 'px'"):
        read_c3d(write_bytes(tmp_path, blob))


# ------------------------------------------------------------------- fuzzing


_FUZZ_TRIAL = make_trial(np.random.default_rng(25), n=12, m=2, c=2, apf=2)
_FUZZ_BLOBS = {
    "intel_float": _encode_c3d(_FUZZ_TRIAL),
    "dec_int": _encode_c3d(_FUZZ_TRIAL, processor=PROCESSOR_DEC, integer_scale=0.1,
                           analog_scale=np.full(2, 0.01), analog_offset=np.zeros(2, int)),
    "mips_float": _encode_c3d(_FUZZ_TRIAL, processor=PROCESSOR_MIPS),
}


def _read_only_c3derror(path):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", C3DWarning)
            warnings.simplefilter("error", RuntimeWarning)  # no silent numpy overflow either
            trial = read_c3d(path)
    except C3DError as err:
        assert str(path) in str(err)
        return
    assert trial.points.ndim == 3 and trial.analogs.ndim == 2


_FUZZ = settings(max_examples=200, deadline=1000, derandomize=True,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])


@_FUZZ
@given(kind=st.sampled_from(sorted(_FUZZ_BLOBS)), frac=st.floats(0.0, 1.0))
def test_fuzz_truncated_files_raise_only_c3derror(tmp_path, kind, frac):
    blob = _FUZZ_BLOBS[kind]
    _read_only_c3derror(write_bytes(tmp_path, blob[: int(frac * len(blob))], "trunc.c3d"))


@_FUZZ
@given(kind=st.sampled_from(sorted(_FUZZ_BLOBS)),
       edits=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=8),
       header_bias=st.booleans())
def test_fuzz_mutated_bytes_raise_only_c3derror(tmp_path, kind, edits, header_bias):
    blob = bytearray(_FUZZ_BLOBS[kind])
    span = 1536 if header_bias else len(blob)  # header + parameters are where parsing can go wrong
    for where, value in edits:
        blob[min(int(where * span), len(blob) - 1)] = value
    _read_only_c3derror(write_bytes(tmp_path, bytes(blob), "mut.c3d"))


@settings(max_examples=100, deadline=1000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.integers(0, 5631), st.integers(0, 255)), min_size=1, max_size=8),
       cut=st.one_of(st.none(), st.integers(0, 307_712)))
def test_fuzz_real_dec_file_raises_only_c3derror(real_c3d_dir, tmp_path, edits, cut):
    blob = bytearray((real_c3d_dir / "c3d-org_sample01_Eb015vr.c3d").read_bytes())
    for where, value in edits:  # the header and parameter blocks (11 blocks)
        blob[where] = value
    _read_only_c3derror(write_bytes(tmp_path, bytes(blob[:cut]), "real_mut.c3d"))


# -------------------------------------------------------------- Trial & labels


def test_marker_missing_label_lists_available(tmp_path):
    trial = make_trial(np.random.default_rng(26), m=3)
    with pytest.raises(LabelError) as info:
        trial.marker("RTH5")
    msg = str(info.value)
    assert "'RTH5'" in msg and all(lab in msg for lab in trial.point_labels)
    with pytest.raises(LabelError, match="IMU_CH0, IMU_CH1, IMU_CH2"):
        trial.analog("IMU_GX")
    with pytest.raises(LabelError, match="did you mean 'IMU_CH1'"):
        trial.analogs_of(["imu_ch1"])


def test_trial_selectors_and_time_vectors():
    rng = np.random.default_rng(27)
    trial = make_trial(rng, n=10, m=3, c=2, apf=4, first_frame=11, point_rate=50.0)
    np.testing.assert_array_equal(trial.markers(["MARKER_2_LONGLABEL", "MARKER_0_LONGLABEL"]),
                                  trial.points[:, [2, 0]])
    np.testing.assert_array_equal(trial.analogs_of(["IMU_CH1"]), trial.analogs[:, [1]])
    np.testing.assert_allclose(trial.point_time, 0.2 + np.arange(10) * 0.02)
    np.testing.assert_allclose(trial.analog_time, 0.2 + np.arange(40) * 0.005)


def test_trial_rejects_bad_shapes():
    with pytest.raises(C3DError, match=r"expected \(N, M, 3\)"):
        Trial(np.zeros((5, 3)), ["A"], 100.0, np.zeros((5, 0)), [], [], 100.0)
    with pytest.raises(LabelError, match="1 point labels for 2 markers"):
        Trial(np.zeros((5, 2, 3)), ["A"], 100.0, np.zeros((5, 0)), [], [], 100.0)


# ------------------------------------------------------------------- inspect


def test_inspect_report_lists_markers_gaps_channels_events(tmp_path):
    rng = np.random.default_rng(28)
    pts = rng.normal(size=(200, 2, 3))
    pts[50:80, 1] = np.nan  # 30 of 200 frames = 15.0 %, longest gap 0.300 s at 100 Hz
    pts[100:110, 1] = np.nan  # +10 frames -> 20.0 %
    an = np.column_stack([np.linspace(0.5, 4.5, 1000), np.full(1000, 2.5)])
    trial = Trial(pts, ["RTC1", "RTC2"], 100.0, an, ["IMU_AX", "IMU_GX"], ["V", "V"], 500.0,
                  events=[("Seat off", 0.75)], manufacturer="Lab X")
    path = write_c3d(tmp_path / "r.c3d", trial)
    text = inspect_report(path)
    assert text == inspect_report(path)
    lines = text.splitlines()
    assert "System:      Lab X" in lines
    assert any("200 (first frame 1), duration 2.000 s" in ln for ln in lines)
    row = next(ln for ln in lines if ln.strip().startswith("RTC2"))
    assert row.split()[1:] == ["20.0", "%", "0.300", "s"]
    row = next(ln for ln in lines if ln.strip().startswith("IMU_AX"))
    assert row.split()[1:] == ["V", "0.5", "4.5"]
    assert any("0.750 s  Seat off" in ln for ln in lines)


def test_cli_inspect_prints_report_and_errors_cleanly(tmp_path, capsys):
    path = write_c3d(tmp_path / "c.c3d", make_trial(np.random.default_rng(29)))
    assert cli_main(["inspect", str(path)]) == 0
    assert "Markers (4):" in capsys.readouterr().out
    bad = write_bytes(tmp_path, b"\x00" * 600, "bad.c3d")
    assert cli_main(["inspect", str(bad)]) == 2
    assert "bad.c3d" in capsys.readouterr().err


# -------------------------------------------------------------------- IMU CSV


def test_read_imu_csv_columns_in_order(tmp_path):
    p = tmp_path / "imu.csv"
    p.write_text("time_s, gx, ax\n0.000, 2.4, 2.5\n0.002, 2.41,\n0.004, 2.42, 2.7\n")
    t, v = read_imu_csv(p, "time_s", ["ax", "gx"])
    np.testing.assert_array_equal(t, [0.0, 0.002, 0.004])
    np.testing.assert_array_equal(v, [[2.5, 2.4], [np.nan, 2.41], [2.7, 2.42]])


def test_read_imu_csv_errors(tmp_path):
    p = tmp_path / "imu.csv"
    p.write_text("time_s,ax\n0.0,1\n0.0,2\n")
    with pytest.raises(LabelError, match="it has time_s, ax"):
        read_imu_csv(p, "time_s", ["gx"])
    with pytest.raises(CSVError, match="not strictly increasing"):
        read_imu_csv(p, "time_s", ["ax"])
    p.write_text("time_s,ax\n0.0,1\n0.1,volt\n")
    with pytest.raises(CSVError, match="non-numeric value 'volt' on line 3"):
        read_imu_csv(p, "time_s", ["ax"])
