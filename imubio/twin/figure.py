"""The figure of the twin's sit-to-stand trials (ground truth), written beside the data."""

from __future__ import annotations

import numpy as np

from imubio.twin.body import subject_frame
from imubio.twin.protocol import sts_sagittal
from imubio.twin.sensors import lab_frame


def sts_figure(config, geo, recs, out):
    """Thigh angle, angular velocity and COM trajectory of the sit-to-stand trials."""
    import matplotlib  # matplotlib only when the twin draws its figure
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    try:
        from imubio.report import figures  # with matplotlib, only when the twin draws
        figures.apply_style()
    except ImportError:  # pragma: no cover
        figures = None
    sts = [r for r in recs if r.kind == "sts"]
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.2), sharex=True)
    for k, rec in enumerate(sts):
        p = rec.params
        t = rec.truth_rows[:, 0] - rec.meta["movement_onset_s"]
        fast = rec.name.startswith("sts_fast")
        style = dict(color="#c0392b" if fast else "#1f4e79", alpha=1.0 if k in (0, len(sts) - 1) else 0.45,
                     label=rec.name)
        tt = rec.truth_rows[:, 0] - (config.first_frame - 1) / config.point_rate
        _, _, theta, _ = sts_sagittal(p, geo, tt)
        axes[0].plot(t, 90.0 - np.degrees(theta), **style)
        w = np.degrees(np.linalg.norm(rec.truth_rows[:, 1:4], axis=1))
        axes[1].plot(t, w, **style)
        tp = rec.pose_rows[:, 0] - rec.meta["movement_onset_s"]
        R_W_D = subject_frame(config)
        com = rec.pose_rows[:, 5:8] @ lab_frame(config).T
        fwd = (com - com[0]) @ R_W_D[:, 0]
        up = (com - com[0]) @ R_W_D[:, 1]
        axes[2].plot(tp, 100 * fwd, ls="-", **style)
        axes[2].plot(tp, 100 * up, ls="--", **{**style, "label": None})
    ref = sts[0]
    p = ref.params
    edges = [-p.t_on, 0.0, p.seat_off - p.t_on, p.rise, ref.duration - p.t_on]
    names = ["quiet sitting", "flexion\nmomentum", "extension\n(after seat-off)", "quiet standing"]
    for ax in axes:
        for i in range(4):
            ax.axvspan(edges[i], edges[i + 1], color=["#f2f2f2", "#e3ecf5", "#f5e9e3", "#f2f2f2"][i], lw=0)
        ax.axvline(p.seat_off - p.t_on, color="k", lw=0.6, ls=":")
    for i in range(4):
        axes[0].text(0.5 * (edges[i] + edges[i + 1]), 1.03 + 0.13 * (i % 2), names[i].replace("\n", " "),
                     ha="center", va="bottom", fontsize=7, transform=axes[0].get_xaxis_transform())
    axes[1].axhline(150, color="k", lw=0.6, ls="--")
    axes[1].text(edges[0] + 0.1, 153, "gyro range ±150 °/s", fontsize=7)
    axes[0].set_ylabel("thigh elevation\nabove horizontal [°]")
    axes[1].set_ylabel("|ω_B| [°/s]")
    axes[2].set_ylabel("thigh COM from start [cm]\n(— forward, - - up)")
    axes[2].set_xlabel(f"time from movement onset [s] (phases of {ref.name})")
    axes[0].set_ylim(-5, 105)
    axes[1].legend(loc="upper right", ncol=2)
    fig.suptitle(f"Digital twin: simulated sit-to-stand of the {config.side} thigh (ground truth)")
    if figures is not None:
        return figures.save(fig, "sts_motion", folder=out, formats=("png",))[0]
    path = out / "sts_motion.png"  # pragma: no cover
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)
    return path


