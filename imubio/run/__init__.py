"""Per-study runs: `imubio run` (`runner`), `imubio check` (`study_check`), cohorts, the
results document, time series, reproducibility tolerances and publishing figures.
"""
