"""What a run's reused kernel does between two notebooks (:mod:`imubio.run.runner`'s kernel pool).

A run executes its notebooks in turn in a small pool of kernels instead of starting a kernel
per notebook (a kernel's start and first imports cost 1.5-2.5 s of CPU). Each notebook must
then find the kernel as a fresh one would be, but for the modules already imported:
:func:`snapshot` keeps, once the kernel has started, what a notebook may change beyond its
own names (warnings filters, matplotlib's rcParams, NumPy's print options, the environment,
the working folder), and :func:`restore` puts it back, closes every figure and empties the
namespace, history and execution counter (IPython's ``reset(new_session=True)``) before the
next notebook. Runs in the kernel, never in the runner's process.
"""

from __future__ import annotations

import os
import warnings

_saved: dict = {}


def snapshot() -> None:
    """Keep the state a fresh kernel starts with (called once, right after the kernel starts)."""
    import matplotlib
    import matplotlib.pyplot  # noqa: F401 - pyplot's inline backend sets rcParams on import: after that
    import numpy as np

    _saved.update(filters=list(warnings.filters), rc=dict(matplotlib.rcParams),
                  print_options=np.get_printoptions(), environ=dict(os.environ), cwd=os.getcwd())


def restore(cwd: str | None = None) -> None:
    """Put the kernel back as :func:`snapshot` found it, with an empty namespace, in the
    working folder ``cwd`` (default: the one it started in)."""
    import matplotlib
    import matplotlib.pyplot as plt
    import numpy as np
    from IPython import get_ipython

    plt.close("all")
    # resetwarnings() also makes every module forget which warnings it has shown, so a warning
    # the last notebook showed is shown again in this one, as in a fresh kernel
    warnings.resetwarnings()
    warnings.filters[:] = _saved["filters"]
    warnings.onceregistry.clear()
    dict.update(matplotlib.rcParams, _saved["rc"])  # as matplotlib's rc_context restores them
    np.set_printoptions(**_saved["print_options"])
    os.environ.clear()
    os.environ.update(_saved["environ"])
    os.chdir(cwd or _saved["cwd"])
    get_ipython().reset(new_session=True)  # names, outputs, history; the execution counter back to 1
