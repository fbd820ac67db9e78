"""``python -m imubio cohort``: many studies on Dask workers, one table, notebook 06 on it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from imubio.run import cohort
from tests._small_study import small_study


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    root = tmp_path_factory.mktemp("cohort_in")
    # two natural rises each, so that one subject alone still has a Bland–Altman (≥ 2 unclipped trials)
    return [small_study(root / f"subject_{i}", seed=seed, natural_rise_s=(1.8, 1.6))
            for i, seed in ((1, 5150), (2, 4242))]


@pytest.mark.slow
def test_cohort_table_rows_are_subjects_times_trials(studies, tmp_path):
    out = cohort.run_cohort([s.parent for s in studies], tmp_path / "cohort", workers=2,
                            notebooks=False, progress=False)
    table = pd.read_csv(out / "cohort.csv")
    assert list(dict.fromkeys(table["subject"])) == ["subject_1", "subject_2"]
    assert len(table) == 2 * 3  # two natural and one fast trial each
    assert set(table["trial"]) == {"sts_natural_1", "sts_natural_2", "sts_fast_1"}
    for s in ("subject_1", "subject_2"):
        assert (out / s / "results.json").is_file()
    nb = out / "06_cohort.ipynb"
    assert nb.is_file() and (out / "06_cohort.html").is_file()
    assert (out / "figures" / "fig_cohort_bland_altman.png").is_file()


@pytest.mark.slow
def test_cohort_on_one_and_two_workers_gives_the_same_results(studies, tmp_path):
    # where a subject runs (one process or another, in whichever order) changes no number
    from imubio.run import reproducibility

    outs = [cohort.run_cohort([s.parent for s in studies], tmp_path / f"w{n}", workers=n,
                              notebooks=False, progress=False) for n in (1, 2)]
    for s in ("subject_1", "subject_2"):
        same, lines = reproducibility.compare_results(outs[0] / s, outs[1] / s)
        assert same, "\n".join(lines)
    assert (outs[0] / "cohort.csv").read_bytes() == (outs[1] / "cohort.csv").read_bytes()


@pytest.mark.slow
def test_cohort_failed_subject_fails_whole_or_is_left_out(studies, tmp_path):
    bad = studies[1].with_name("bad.toml")
    bad.write_text(studies[1].read_text().replace('"RTC4"', '"RTC_4"'))
    with pytest.raises(cohort.RunError, match="subject_2.*RTC_4"):
        cohort.run_cohort([studies[0], bad], tmp_path / "c1", workers=1, notebooks=False, progress=False)
    assert not (tmp_path / "c1").exists()
    out = cohort.run_cohort([studies[0], bad], tmp_path / "c2", workers=1, notebooks=False,
                            progress=False, keep_going=True)
    assert set(pd.read_csv(out / "cohort.csv")["subject"]) == {"subject_1"}
    assert "RTC_4" in (out / "failed.json").read_text()


def test_cohort_bland_altman_equals_numpy():
    table = cohort.read_table()
    clean = table[table["saturated_samples"] == 0]
    assert 0 < len(clean) < len(table)  # the fast rises clip and sit out
    d = clean["omega_B_peak_imu_deg_s"] - clean["omega_B_peak_markers_deg_s"]
    ba = cohort.bland_altman_peaks(table)
    assert ba["bias [°/s]"] == pytest.approx(d.mean())
    assert ba["upper 95 % [°/s]"] == pytest.approx(d.mean() + 1.96 * d.std(ddof=1))


def test_cohort_outliers_flags_an_injected_one():
    table = cohort.read_table().copy()
    assert cohort.outliers(table).query("figure == 'f_com_B_rmse_m_s2'").empty
    table.loc[5, "f_com_B_rmse_m_s2"] = 10 * table["f_com_B_rmse_m_s2"].median()
    hit = cohort.outliers(table).query("figure == 'f_com_B_rmse_m_s2'")
    assert hit["trial"].tolist() == [table.loc[5, "trial"]]
    assert np.isfinite(hit["threshold"]).all()


def test_cohort_expand_studies_refuses_what_is_not_a_study(tmp_path):
    with pytest.raises(cohort.ImubioError, match="neither a study file"):
        cohort.expand_studies([tmp_path])


def test_cohort_keeps_the_sensors_of_a_session_apart():
    """A subject recorded as a session of two sensors is summarised per sensor: each unit's own
    R_B_S error, delay and worst trial, not the first sensor's under the subject's name."""
    one = cohort.read_table()
    first = one[one["subject"] == one["subject"].iloc[0]]
    thigh = first.assign(subject="lab", sensor="thigh")
    shank = first.assign(subject="lab", sensor="shank", R_B_S_error_deg=first["R_B_S_error_deg"] + 1.0,
                         delay_gyro_s=first["delay_gyro_s"] + 0.002,
                         omega_B_rmse_deg_s=first["omega_B_rmse_deg_s"] * 3)
    table = pd.concat([thigh, shank, one], ignore_index=True)
    subjects = cohort.per_subject(table)
    assert subjects.index[:2].tolist() == ["lab · thigh", "lab · shank"]
    assert len(subjects) == 2 + one["subject"].nunique()
    for name, part in (("lab · thigh", thigh), ("lab · shank", shank)):
        row = subjects.loc[name]
        assert row["R_B_S_error_deg"] == part["R_B_S_error_deg"].iloc[0]
        assert row["delay_gyro_s"] == part["delay_gyro_s"].iloc[0]
        assert row["omega_B_rmse_deg_s"] == part["omega_B_rmse_deg_s"].max()
    pd.testing.assert_frame_equal(subjects.iloc[2:], cohort.per_subject(one))  # one-sensor subjects as before
    table.loc[len(thigh), "omega_B_rmse_deg_s"] = 50 * table["omega_B_rmse_deg_s"].median()
    hit = cohort.outliers(table).query("figure == 'omega_B_rmse_deg_s'")
    assert "lab · shank" in hit["subject"].tolist()


def test_cohort_says_which_subjects_have_no_trials_and_refuses_when_none_has():
    # a study of the sensor alone among the subjects: its results.json has no trials, so no row;
    # said by name (it was dropped without a word), and a cohort of such subjects only is refused
    from pathlib import Path

    from imubio.run.cohort import without_trials
    from imubio.run.runner import RunError

    docs = {"s1": {"trials": {"t": {}}}, "unit": {"trials": {}, "calibration_files": ["calibration.json"]}}
    note = without_trials(docs, {"s1": "s1/study.toml", "unit": "unit/study.toml"}, Path("co"))
    assert "subject unit (unit/study.toml) has no trials" in note and "calibration.json" in note
    assert "no row in the cohort table" in note and "s1" not in note.replace("unit", "")
    assert without_trials({"s1": docs["s1"]}, {}, Path("co")) is None
    with pytest.raises(RunError, match="none has any"):
        without_trials({"unit": docs["unit"]}, {"unit": "u.toml"}, Path("co"))
