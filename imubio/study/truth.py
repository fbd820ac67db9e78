"""The digital twin's ground truth as a study holds it: the parameters and where each trial's
true time series is, so that validation takes this value rather than the whole study."""

from __future__ import annotations

from pathlib import Path

from imubio.errors import StudyError


class TwinTruth(dict):
    """The twin's true parameters, as its manifest holds them (a dict: ``truth["delay_gyro_s"]``),
    with :attr:`series_paths`: each sit-to-stand trial's true time series (CSV), by trial name,
    None where the twin wrote none."""

    def __init__(self, params: dict, series_paths: dict[str, Path | None]):
        super().__init__(params)
        self.series_paths = dict(series_paths)

    def series_path(self, trial: str) -> Path | None:
        """The true time series of sit-to-stand trial ``trial`` (a ``StudyError`` lists the names
        if the study has no such trial)."""
        if trial not in self.series_paths:
            raise StudyError(f"no sit-to-stand trial {trial!r} in the study; it has "
                             f"{', '.join(self.series_paths)}")
        return self.series_paths[trial]
