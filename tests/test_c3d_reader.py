"""Tests of imubio.files.c3d.reader: read_c3d against ezc3d and the c3d package on real
files and on forged variants of the kinds met in the wild, and fuzzing.

Tolerances: see ``ATOL_M`` in tests/c3d_forge.py. Comparisons with ezc3d / c3d
of the same file are exact or within their float32 arithmetic (relative 1e-6).
"""

from __future__ import annotations

import struct
import warnings

import c3d
import ezc3d
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imubio.errors import C3DError, C3DWarning
from imubio.files.c3d import PROCESSOR_DEC, PROCESSOR_MIPS, Trial, read_c3d
from tests.c3d_forge import (
    ATOL_M,
    c3d_read,
    drop_param,
    ezc3d_read,
    forge_c3d,
    make_trial,
    read_quiet,
    replace_param,
    write_bytes,
)

# ----------------------------------------------------------- processor formats


@pytest.mark.parametrize("processor", [PROCESSOR_DEC, PROCESSOR_MIPS])
def test_processor_formats_float_match_independent_readers(tmp_path, processor):
    trial = make_trial(np.random.default_rng(10))
    path = write_bytes(tmp_path, forge_c3d(trial, processor=processor))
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
    blob = forge_c3d(trial, processor=processor, integer_scale=0.1,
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
    blob = forge_c3d(trial, integer_scale=0.1, analog_scale=np.full(3, 1e-3),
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


def test_scalar_analog_scale_applies_to_every_channel(tmp_path):
    trial = make_trial(np.random.default_rng(13))
    blob = forge_c3d(trial, params_hook=lambda w: replace_param(w, "ANALOG", "SCALE", w.floats(0.5, True)))
    back = read_c3d(write_bytes(tmp_path, blob))
    # stored words are the physical float32 values; the file now says scale 0.5
    np.testing.assert_allclose(back.analogs, 0.5 * trial.analogs.astype(np.float32), rtol=1e-12)


def test_short_analog_scale_pads_with_one_and_warns(tmp_path):
    trial = make_trial(np.random.default_rng(14))
    blob = forge_c3d(trial, params_hook=lambda w: replace_param(w, "ANALOG", "SCALE", w.floats([2.0, 3.0])))
    with pytest.warns(C3DWarning, match="ANALOG:SCALE has 2 values for 3 channels"):
        back = read_c3d(write_bytes(tmp_path, blob))
    expect = trial.analogs.astype(np.float32) * np.array([2.0, 3.0, 1.0])
    np.testing.assert_allclose(back.analogs, expect, rtol=1e-12)


def test_gen_scale_and_offset_applied(tmp_path):
    trial = make_trial(np.random.default_rng(15))

    def hook(w):
        replace_param(w, "ANALOG", "GEN_SCALE", w.floats(2.0, True))
        replace_param(w, "ANALOG", "OFFSET", w.ints([1, 2, 3]))

    path = write_bytes(tmp_path, forge_c3d(trial, params_hook=hook))
    back = read_c3d(path)
    expect = (trial.analogs.astype(np.float32) - np.array([1, 2, 3])) * 2.0
    np.testing.assert_allclose(back.analogs, expect, rtol=1e-12)
    # ezc3d subtracts the offset in float32: agreement to float32 precision
    np.testing.assert_allclose(back.analogs, ezc3d_read(path, 1e-3)[2], rtol=2e-7, atol=1e-7)


def test_truncated_data_reads_stored_frames_and_warns(tmp_path):
    trial = make_trial(np.random.default_rng(16), n=50)
    blob = forge_c3d(trial)
    data_start = (struct.unpack_from("<H", blob, 16)[0] - 1) * 512
    frame_bytes = (4 * 4 + 3 * 5) * 4
    cut = blob[: data_start + 30 * frame_bytes + 7]  # 30 whole frames and a piece
    with pytest.warns(C3DWarning, match="claim 50 frames but the data section holds 30"):
        back = read_c3d(write_bytes(tmp_path, cut))
    np.testing.assert_allclose(back.points, trial.points[:30], atol=ATOL_M)
    np.testing.assert_allclose(back.analogs, trial.analogs[:150], rtol=1e-7)


def test_header_claiming_more_frames_than_stored(tmp_path):
    trial = make_trial(np.random.default_rng(17), n=50)
    blob = bytearray(forge_c3d(trial))
    struct.pack_into("<H", blob, 8, 50 + 400)  # header last frame
    with pytest.warns(C3DWarning, match="claim 450 frames"):
        back = read_c3d(write_bytes(tmp_path, bytes(blob)))
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)


def test_absurd_frame_count_reads_stored_frames(tmp_path):
    trial = make_trial(np.random.default_rng(18), n=20)
    blob = forge_c3d(trial, params_hook=lambda w: replace_param(w, "POINT", "LONG_FRAMES", w.floats(1e9, True)))
    back = read_quiet(write_bytes(tmp_path, blob))  # reads the 20 stored frames, no 1e9 allocation
    assert back.points.shape[0] == 20


def test_header_zero_frames_data_claims_fail_cleanly(tmp_path):
    trial = make_trial(np.random.default_rng(19), n=20)
    blob = bytearray(forge_c3d(trial))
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
        back = read_c3d(write_bytes(tmp_path, forge_c3d(trial, units="mm", params_hook=hook)))
    np.testing.assert_allclose(back.points, trial.points * 1000, rtol=1e-6)  # read as metres


def test_missing_optional_parameters(tmp_path):
    trial = make_trial(np.random.default_rng(21))

    def hook(w):
        for name in ("SCALE", "OFFSET", "GEN_SCALE", "LABELS", "DESCRIPTIONS", "UNITS"):
            drop_param(w, "ANALOG", name)
        for name in ("UNITS", "LABELS", "DESCRIPTIONS", "DATA_START"):
            drop_param(w, "POINT", name)
        for group in ("TRIAL", "EVENT", "MANUFACTURER"):
            drop_param(w, group)

    with pytest.warns(C3DWarning, match="POINT:UNITS is missing"):
        back = read_c3d(write_bytes(tmp_path, forge_c3d(trial, params_hook=hook)))
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)  # mm assumed: right here
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)
    assert back.point_labels == ["POINT01", "POINT02", "POINT03", "POINT04"]
    assert back.analog_labels == ["ANALOG01", "ANALOG02", "ANALOG03"] and back.analog_units == [""] * 3
    assert back.events == [] and back.manufacturer == ""


def test_analog_count_not_dividing_recovers_from_rate(tmp_path):
    trial = make_trial(np.random.default_rng(22))
    blob = bytearray(forge_c3d(trial))
    struct.pack_into("<H", blob, 4, 16)  # header analog words per frame: 16, not 3 x 5
    with pytest.warns(C3DWarning, match="not a multiple of ANALOG:USED"):
        back = read_c3d(write_bytes(tmp_path, bytes(blob)))
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)


def test_analog_layout_unrecoverable_raises(tmp_path):
    trial = make_trial(np.random.default_rng(23))
    blob = bytearray(forge_c3d(trial, params_hook=lambda w: replace_param(w, "ANALOG", "RATE", w.floats(333.0, True))))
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
    blob = forge_c3d(trial, params_hook=lambda w: replace_param(w, "POINT", "UNITS", w.string("px")))
    with pytest.raises(C3DError, match="POINT:UNITS is 'px'"):
        read_c3d(write_bytes(tmp_path, blob))


# ------------------------------------------------------------------- fuzzing


_FUZZ_TRIAL = make_trial(np.random.default_rng(25), n=12, m=2, c=2, apf=2)
_FUZZ_BLOBS = {
    "intel_float": forge_c3d(_FUZZ_TRIAL),
    "dec_int": forge_c3d(_FUZZ_TRIAL, processor=PROCESSOR_DEC, integer_scale=0.1,
                           analog_scale=np.full(2, 0.01), analog_offset=np.zeros(2, int)),
    "mips_float": forge_c3d(_FUZZ_TRIAL, processor=PROCESSOR_MIPS),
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


# ------------------------------------------- kinds met in the wild (issue 10)


def _section_start(blob) -> int:
    return (blob[0] - 1) * 512


def test_parameter_section_longer_than_declared_read_up_to_data(tmp_path):
    # 40 long labels fill 4 blocks; byte 3 of the section says 1 (c3d.org dance / golf samples)
    trial = make_trial(np.random.default_rng(40), m=40, c=3)
    blob = bytearray(forge_c3d(trial))
    assert blob[_section_start(blob) + 2] == 4
    blob[_section_start(blob) + 2] = 1
    path = write_bytes(tmp_path, bytes(blob))
    with pytest.warns(C3DWarning, match=r"past the 512 bytes \(1 block\(s\)\) its header declares"):
        back = read_c3d(path)
    assert back.point_labels == trial.point_labels
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)
    ez_pts, _, ez_an, _ = ezc3d_read(path, 1e-3)  # the independent reader that reads these
    np.testing.assert_allclose(back.points, ez_pts, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(back.analogs, ez_an, rtol=1e-6)


def test_parameter_section_declared_length_right_gives_no_warning(tmp_path):
    trial = make_trial(np.random.default_rng(41), m=40, c=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_c3d(write_bytes(tmp_path, forge_c3d(trial)))


def test_parameter_running_past_data_start_raises_naming_it(tmp_path):
    trial = make_trial(np.random.default_rng(42), m=40, c=3)
    blob = bytearray(forge_c3d(trial))
    blob[_section_start(blob) + 2] = 1  # 1 block declared, and the data said to start at
    struct.pack_into("<H", blob, 16, 3)  # block 3: LABELS is cut, whichever is believed
    with pytest.raises(C3DError, match=r"f\.c3d: parameter 'LABELS' declares 760 bytes .* before the data section"):
        read_c3d(write_bytes(tmp_path, bytes(blob)))


def test_point_units_one_per_point(tmp_path):
    # an Optotrak export: POINT:UNITS a string array, one 'mm' per point
    trial = make_trial(np.random.default_rng(43))
    blob = forge_c3d(trial, params_hook=lambda w: replace_param(w, "POINT", "UNITS", w.strings(["mm"] * 4)))
    path = write_bytes(tmp_path, blob)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = read_c3d(path)
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    e = ezc3d.c3d(str(path))
    assert [u.strip() for u in e["parameters"]["POINT"]["UNITS"]["value"]] == ["mm"] * 4
    np.testing.assert_allclose(back.points, ezc3d_read(path, 1e-3)[0], rtol=1e-6, atol=1e-9)


def test_point_units_that_differ_between_points_raise(tmp_path):
    trial = make_trial(np.random.default_rng(44))
    units = ["mm", "mm", "m", "mm"]
    blob = forge_c3d(trial, params_hook=lambda w: replace_param(w, "POINT", "UNITS", w.strings(units)))
    with pytest.raises(C3DError, match=r"f\.c3d: POINT:UNITS gives 4 units that differ \('mm', 'm'\)"):
        read_c3d(write_bytes(tmp_path, blob))


def _motion_monitor_blob(rng, n=60):
    # 4 channels x 7 samples a frame stored, ANALOG:RATE = 7 x POINT:RATE, but the header's
    # analog words per frame = 4 (one sample a frame), as a MotionMonitor export
    trial = make_trial(rng, n=n, c=4, apf=7)
    blob = bytearray(forge_c3d(trial))
    struct.pack_into("<H", blob, 4, 4)
    return trial, blob


def test_header_analog_words_disagreeing_with_rate_read_by_file_size(tmp_path):
    trial, blob = _motion_monitor_blob(np.random.default_rng(45))
    path = write_bytes(tmp_path, bytes(blob))
    with pytest.warns(C3DWarning, match="holds the layout of ANALOG:RATE .* so 7 samples per frame are read, not 1"):
        back = read_c3d(path)
    assert back.analog_rate == 700.0 and back.analogs.shape == (420, 4)
    assert not np.isnan(back.points).sum() > np.isnan(trial.points).sum()
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)
    ez_pts, _, ez_an, _ = ezc3d_read(path, 1e-3)
    np.testing.assert_allclose(back.points, ez_pts, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(back.analogs, ez_an, rtol=1e-6)


def test_analog_rate_disagreeing_with_header_read_by_file_size(tmp_path):
    # the converse: header (3 channels x 5) right, ANALOG:RATE says 7 x POINT:RATE
    trial = make_trial(np.random.default_rng(46))
    blob = forge_c3d(trial, params_hook=lambda w: replace_param(w, "ANALOG", "RATE", w.floats(700.0, True)))
    with pytest.warns(C3DWarning, match="holds the layout of the header's 15 analog words .* so 5 samples"):
        back = read_c3d(write_bytes(tmp_path, blob))
    assert back.analog_rate == 500.0
    np.testing.assert_allclose(back.points, trial.points, atol=ATOL_M)
    np.testing.assert_allclose(back.analogs, trial.analogs, rtol=1e-7)


def test_analog_layouts_disagreeing_and_size_fitting_neither_raise(tmp_path):
    trial, blob = _motion_monitor_blob(np.random.default_rng(47))
    data_start = (struct.unpack_from("<H", blob, 16)[0] - 1) * 512
    frame7 = (4 * 4 + 4 * 7) * 4
    cut = bytes(blob[: data_start + 40 * frame7])  # 40 of 60 frames: neither layout fits
    with pytest.raises(C3DError, match=r"f\.c3d: analog samples per frame are ambiguous.*fit neither"):
        read_c3d(write_bytes(tmp_path, cut))


def test_parser_bugs_are_not_reported_as_bad_files(tmp_path, monkeypatch):
    # TypeError / KeyError / MemoryError come from the code, not the file: they propagate
    import imubio.files.c3d.reader as reader

    path = write_bytes(tmp_path, forge_c3d(make_trial(np.random.default_rng(48))))
    for exc in (TypeError, KeyError, MemoryError):
        def broken(*args, exc=exc, **kwargs):
            raise exc("bug")
        monkeypatch.setattr(reader, "_analogs", broken)
        with pytest.raises(exc):
            read_c3d(path)
    monkeypatch.undo()
    assert read_c3d(path).analogs.shape == (300, 3)


def test_trial_without_frames_read_from_forged_file(tmp_path):
    empty = Trial(np.zeros((0, 2, 3)), ["A", "B"], 100.0, np.zeros((0, 1)), ["X"], ["V"], 500.0)
    back = read_c3d(write_bytes(tmp_path, forge_c3d(empty)))
    assert back.points.shape == (0, 2, 3) and back.analogs.shape == (0, 1)
