"""Time series: filters, derivatives, resampling between rates, lag, residual analysis.

The first dimension of every array is time; the sampling rate ``fs`` is in Hz
and times are in seconds. Functions that cannot work through NaN (the
Butterworth filter) refuse it; the others carry NaN only to the samples whose
computation touches a NaN sample.

One module a job, their public names re-exported here (``from imubio import signals;
signals.lowpass(...)``):

- :mod:`~imubio.signals.filters` — the zero-phase Butterworth low-pass, also across gaps;
- :mod:`~imubio.signals.derivatives` — first and second time derivatives;
- :mod:`~imubio.signals.resampling` — cubic-spline resampling between rates;
- :mod:`~imubio.signals.lag` — the sub-sample lag between two signals, or over several pairs;
- :mod:`~imubio.signals.residuals` — Winter's residual analysis (a cut-off from the data);
- :mod:`~imubio.signals.sampling` — what they share: the rate check, runs of True in a mask.

scipy's ``signal`` and ``interpolate`` are imported where first used (~0.5 s and ~0.2 s CPU
that a kernel reading the shared chain does not pay).
"""

from imubio.signals.derivatives import derivative
from imubio.signals.filters import lowpass, lowpass_runs
from imubio.signals.lag import estimate_lag, estimate_lag_multi
from imubio.signals.resampling import Resampler, resample
from imubio.signals.residuals import residual_analysis
from imubio.signals.sampling import true_runs

__all__ = [
    "lowpass",
    "lowpass_runs",
    "derivative",
    "resample",
    "Resampler",
    "estimate_lag",
    "estimate_lag_multi",
    "residual_analysis",
    "true_runs",
]
