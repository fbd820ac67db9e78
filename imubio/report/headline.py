"""README's headline table, written from the suite's committed ``notebooks/results.json``.

``make reproduce`` executes the notebooks and, in the same run, writes the default study's
``results.json`` (:mod:`imubio.run.results`) beside them; this module turns its ``truth_errors``
and ``goals`` into the Markdown table README shows between :data:`START` and :data:`END`,
so no number on the front page is typed or parsed back from a notebook's printed text.

``python -m imubio.report.headline`` rewrites README's table from ``notebooks/results.json``;
``python -m imubio.report.headline --check`` only says whether README is current (exit 1 if not).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "notebooks" / "results.json"
README = ROOT / "README.md"
START = "<!-- headline table: written by `python -m imubio.report.headline` from notebooks/results.json -->"
END = "<!-- end of headline table -->"

#: (notebook, figure of merit, measured, goal): ``{key}`` fields are ``truth_errors`` keys
#: (their goal is ``{goal[key]}``), ``{doc[key]}`` top-level ``results.json`` keys.
ROWS = [
    ("01", "accelerometer offset / sensitivity error (worst axis)",
     "{accel_offset_mg:.3f} mg / {accel_sensitivity_pct:.4f} %",
     "≤ {goal[accel_offset_mg]:g} mg / ≤ {goal[accel_sensitivity_pct]:g} %"),
    ("01", "gyro bias / sensitivity / axis-misalignment error (worst axis)",
     "{gyro_bias_dps:.4f} °/s / {gyro_sensitivity_pct:.3f} % / {gyro_misalignment_deg:.3f}°",
     "≤ {goal[gyro_bias_dps]:g} °/s / ≤ {goal[gyro_sensitivity_pct]:g} % / ≤ {goal[gyro_misalignment_deg]:g}°"),
    ("01", "noise by Allan deviation (2 h still recording): white density / bias instability against the "
           "truth (worst of six channels); 3σ intervals that miss the truth",
     "{noise_white_density_pct:.1f} % / {noise_bias_instability_pct:.1f} %; {noise_intervals_missing_truth}",
     "within {goal[noise_white_density_pct]:g} % / {goal[noise_bias_instability_pct]:g} %; "
     "{goal[noise_intervals_missing_truth]:g}"),
    ("02", "angle of R_est⁻¹ R_true, lab vertical estimated with R (predicted 1σ "
           "{doc[R_B_S_predicted_error_deg]:.2f}°; notebook 02 shows the paper's fit, the lab's z taken as up, "
           "beside it)",
     "{R_B_S_error_deg:.2f}°", "≤ {goal[R_B_S_error_deg]:g}°"),
    ("03", "marker ω_B vs true, RMSE, worst natural trial",
     "{marker_omega_rmse_dps:.2f} °/s", "≤ {goal[marker_omega_rmse_dps]:g} °/s"),
    ("04", "gyro vs marker ω_B, all axes pooled over the trials whose metrics cover half their movement or "
           "more (the fast trial's clipped gyro leaves less: named, left out): RMSE, r (per axis, r is lower on "
           "the out-of-plane axes, whose few °/s are near the noise: the notebook's table)",
     "{gyro_omega_rmse_dps:.2f} °/s, {gyro_omega_r:.5f}",
     "≤ {goal[gyro_omega_rmse_dps]:g} °/s, ≥ {goal[gyro_omega_r]:g}"),
    ("04", "IMU (eq. 6) vs marker COM specific force, pooled alike: RMSE, r",
     "{com_force_rmse_mps2:.3f} m/s², {com_force_r:.5f}",
     "≤ {goal[com_force_rmse_mps2]:g} m/s², ≥ {goal[com_force_r]:g}"),
    ("04", "gyro delay behind the markers ({delay_gyro_ms:.2f} ms; true {delay_gyro_true_ms:.2f} ms), "
           "estimated once over all trials",
     "error {delay_error_ms:.3f} ms", "within {goal[delay_error_ms]:g} ms"),
    ("04", "fast trial: truly saturated gyro samples flagged / left in the metrics",
     "{saturated_flagged} of {saturated_true_samples} / {saturated_in_metrics_samples}", "all / none"),
    ("07", "thigh inclination from the IMU alone (VQF, 6-D) against the markers, worst natural rise",
     "{outlook_inclination_rmse_deg:.2f}° RMSE", "≤ {goal[outlook_inclination_rmse_deg]:g}° RMSE"),
    ("07", "COM rise from the IMU alone (strapdown, zero velocity at both ends), worst natural rise",
     "{outlook_com_rise_error_m:.4f} m", "within {goal[outlook_com_rise_error_m]:g} m"),
]


class HeadlineError(ValueError):
    """README or results.json cannot give the headline table (names the file and what to do)."""


def table(doc: dict) -> str:
    """The headline table (Markdown, one row a figure of merit) from a ``results.json`` dict.

    ``doc`` must hold ``truth_errors`` and ``goals`` (a study with ground truth: the twin).

    Examples
    --------
    >>> import json
    >>> doc = json.loads(RESULTS.read_text(encoding="utf-8"))
    >>> table(doc).splitlines()[0]
    '| step | figure of merit | measured | goal |'
    """
    if "truth_errors" not in doc or "goals" not in doc:
        raise HeadlineError(f"results of study {doc.get('study')!r} hold no truth_errors/goals: the "
                            "headline table needs a study with ground truth (the twin, data/study.toml)")
    fields = dict(doc["truth_errors"])
    missed = int(fields.get("saturated_missed_samples", 0))
    fields["saturated_flagged"] = int(fields.get("saturated_true_samples", 0)) - missed
    fields["delay_gyro_ms"] = doc["delay_gyro_s"] * 1e3
    fields["delay_gyro_true_ms"] = fields["delay_gyro_true_s"] * 1e3
    lines = ["| step | figure of merit | measured | goal |", "| --- | --- | --- | --- |"]
    for step, what, measured, goal in ROWS:
        cells = [c.format(**fields, goal=doc["goals"], doc=doc) for c in (what, measured, goal)]
        lines.append(f"| {step} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _split(text: str, where: str) -> tuple[str, str, str]:
    if text.count(START) != 1 or text.count(END) != 1 or text.index(START) > text.index(END):
        raise HeadlineError(f"{where}: needs exactly one headline table between the lines\n{START}\n"
                            f"{END}\n(put them back where the table goes)")
    head, rest = text.split(START)
    body, tail = rest.split(END)
    return head, body, tail


def current_block(text: str, where: str = "README") -> str:
    """The table README holds between the markers, without surrounding blank lines."""
    return _split(text, where)[1].strip("\n")


def render(text: str, doc: dict, where: str = "README") -> str:
    """``text`` with the table between the markers replaced by :func:`table` of ``doc``."""
    head, _, tail = _split(text, where)
    return f"{head}{START}\n{table(doc)}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m imubio.report.headline", description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=RESULTS, help="results.json (default: %(default)s)")
    parser.add_argument("--readme", type=Path, default=README, help="README to update (default: %(default)s)")
    parser.add_argument("--check", action="store_true", help="only check that README is current")
    args = parser.parse_args(argv)

    try:
        doc = json.loads(args.results.read_text(encoding="utf-8"))
        text = args.readme.read_text(encoding="utf-8")
        new = render(text, doc, where=str(args.readme))
    except FileNotFoundError as err:
        print(f"imubio.report.headline: {err.filename} not found; `make reproduce` writes notebooks/results.json",
              file=sys.stderr)
        return 2
    except HeadlineError as err:
        print(f"imubio.report.headline: {err}", file=sys.stderr)
        return 2
    if args.check:
        if new != text:
            print(f"{args.readme}'s headline table is not {args.results}'s: run python -m imubio.report.headline",
                  file=sys.stderr)
            return 1
        return 0
    if new != text:
        args.readme.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
