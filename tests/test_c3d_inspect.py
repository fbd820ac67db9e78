"""Tests of imubio.files.c3d.inspect: the report and the ``inspect`` command."""

from __future__ import annotations

import numpy as np

from imubio.__main__ import main as cli_main
from imubio.files.c3d import Trial, inspect_report, write_c3d
from tests.c3d_forge import make_trial, write_bytes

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
