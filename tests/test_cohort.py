"""``python -m imubio cohort``: many studies on Dask workers, one table, notebook 06 on it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from imubio import cohort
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
