"""Tests of imubio.files.c3d.writer: write_c3d read back by ezc3d, the c3d package and read_c3d.

Tolerances: see ``ATOL_M`` in tests/c3d_forge.py; analog values are float32 (rtol 1e-7).
"""

from __future__ import annotations

import struct

import ezc3d
import numpy as np
import pytest

from imubio.errors import C3DError
from imubio.files.c3d import Trial, read_c3d, write_c3d
from tests.c3d_forge import ATOL_M, c3d_read, ezc3d_read, make_trial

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


def test_write_trial_without_frames_raises(tmp_path):
    empty = Trial(np.zeros((0, 2, 3)), ["A", "B"], 100.0, np.zeros((0, 1)), ["X"], ["V"], 500.0)
    with pytest.raises(C3DError, match="no frames"):
        write_c3d(tmp_path / "e.c3d", empty)
    assert not (tmp_path / "e.c3d").exists()


def test_write_rate_whose_float32_ratio_is_not_exact(tmp_path):
    # c3d.Writer asserts float32 ANALOG:RATE / POINT:RATE == 5, false for 59.94 Hz x 5
    ntsc = make_trial(np.random.default_rng(35), point_rate=59.94)
    path = write_c3d(tmp_path / "ntsc.c3d", ntsc)
    back = read_c3d(path)
    np.testing.assert_allclose(back.points, ntsc.points, atol=ATOL_M)
    np.testing.assert_allclose(ezc3d_read(path, 1e-3)[0], ntsc.points, atol=ATOL_M)
    assert back.point_rate == pytest.approx(59.94) and back.analog_rate == pytest.approx(299.7)


def test_write_11000_frames_is_deterministic(tmp_path):
    rng = np.random.default_rng(36)
    trial = make_trial(rng, n=11_000, m=20, c=6, apf=5, gap=0.05)
    a = write_c3d(tmp_path / "a.c3d", trial).read_bytes()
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
