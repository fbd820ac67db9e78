"""``imubio inspect`` on every kind of file a study may name: what it holds and how to read it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imubio.__main__ import main as cli_main
from imubio.files.imu_files import read_imu_csv
from imubio.files.tables import TableLayout
from imubio.study.inspect_files import InspectError, inspect_any

DATA = Path(__file__).resolve().parents[1] / "data"


def _movella_dot(path: Path, rows: int = 200) -> Path:
    # a Movella DOT export's layout: sep= line, device preamble, PacketCounter and a µs clock
    rng = np.random.default_rng(11)
    head = ["sep=,", "DeviceTag:,D422CD0045AB", "FirmwareVersion:,2.0.0", "StartTime: ,2023-01-01 10:00:00",
            "PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z"]
    body = [",".join([str(k + 1), str(1_000_000 + 16_667 * k)] + [f"{v:.4f}" for v in rng.normal(size=6)])
            for k in range(rows)]
    path.write_text("\n".join(head + body) + "\n")
    return path


def test_inspect_a_vendor_table_names_its_layout_clock_rate_and_the_imu_lines(tmp_path):
    text = inspect_any(_movella_dot(tmp_path / "dot.csv"))
    assert 'Kind: Movella DOT export (.csv) (imu.source = "xsens_dot")' in text
    # 16667 µs steps: 1e6 / 16667 Hz
    assert "Clock: SampleTimeFine (1 µs ticks, unwrapped); 200 samples at 59.9988 Hz" in text
    assert "Channels read: Acc_X, Acc_Y, Acc_Z, Gyr_X, Gyr_Y, Gyr_Z" in text
    assert '  [imu]\n  source = "xsens_dot"\n' in text and 'imu = "dot.csv"' in text


def test_inspect_a_table_of_no_vendor_names_its_preamble_clock_and_rate(tmp_path):
    path = _movella_dot(tmp_path / "logger.csv")
    path.write_text(path.read_text().replace("PacketCounter,SampleTimeFine", "count,t_us"))
    text = inspect_any(path)
    assert "Delimiter: ',' (from its sep= line)" in text and "Preamble (4 line(s)" in text
    assert "DeviceTag:,D422CD0045AB" in text
    assert "Time column: 't_us', steps of 16667 us → 59.9988 Hz" in text
    assert 'time_unit = "us"' in text and "skip_rows = 3" in text


def test_inspect_suggests_the_layout_that_reads_a_vendor_table(tmp_path):
    path = _movella_dot(tmp_path / "dot.csv")
    time, values = read_imu_csv(path, channels=["Gyr_Z"], layout=TableLayout(
        skip_rows=3, time_column="SampleTimeFine", time_unit="us"))
    np.testing.assert_allclose(np.diff(time), 0.016667, rtol=1e-9)


def test_inspect_two_header_rows_gives_the_layout_that_reads_the_file():
    text = inspect_any(DATA / "real" / "gaitmap" / "imu.csv")
    assert "Header rows: 2" in text and "left_sensor/acc_x" in text
    assert 'index_column = "sensor/axis"' in text
    # what it suggests reads the file (with the rate the study gives)
    time, values = read_imu_csv(DATA / "real" / "gaitmap" / "imu.csv", channels=["left_sensor/acc_x"],
                                layout=TableLayout(header_rows=2, time_column=None, index_column="sensor/axis",
                                                   rate_hz=204.8))
    assert len(time) == len(values) > 100


def test_inspect_names_a_text_column_of_section_labels():
    text = inspect_any(DATA / "real" / "imucal" / "annotated_session.csv")
    assert "Text columns: part" in text and "characterisation.part_column" in text
    assert 'index_column = "samples"' in text


def test_inspect_hdf5_lists_datasets_and_the_rate_attribute():
    text = inspect_any(DATA / "real" / "broad" / "07_undisturbed_fast_rotation_B_imu.h5")
    assert "/imu_gyr: dataset (8571, 3) float64" in text and "Rate-like attributes: /@sampling_rate" in text


def test_inspect_a_study_checks_it_as_run_would():
    text = inspect_any(DATA / "study.toml")
    assert "Kind: study file" in text and "poses 5, sit_to_stand 4" in text


def test_inspect_refuses_a_folder_and_an_unknown_binary(tmp_path, capsys):
    with pytest.raises(InspectError, match="is a folder; give one file"):
        inspect_any(DATA)
    (tmp_path / "x.bin").write_bytes(b"\x00\x01\x02" * 100)
    with pytest.raises(InspectError, match="binary file of a kind imubio does not read"):
        inspect_any(tmp_path / "x.bin")
    assert cli_main(["inspect", str(DATA)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert cli_main(["inspect", str(DATA / "pose_1.c3d")]) == 0
    assert capsys.readouterr().out.startswith("File:")


def test_inspect_json_gives_the_vendor_and_the_imu_lines_that_read_the_file(tmp_path, capsys):
    import json

    from imubio.files.vendor_files import read_vendor

    path = _movella_dot(tmp_path / "dot.csv")
    assert cli_main(["inspect", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["vendor"] == "xsens_dot" and doc["samples"] == 200
    assert doc["imu_lines"] == ["[imu]", 'source = "xsens_dot"']
    # the lines it prints read the file
    assert len(read_vendor(path, doc["imu_lines"][1].split('"')[1]).time) == 200
    assert json.loads(json.dumps(doc))["report"].startswith("File: ")
