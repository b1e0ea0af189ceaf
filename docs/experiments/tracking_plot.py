"""Plot the excitations computed by inverse tracking beside ArtiSynth's ``probes/computedExcitations``
and the tracking error per target (docs/images/tracking.png in docs/tracking.md).

    python docs/experiments/tracking_plot.py DATA RUN_excitations.csv RUN_errors.csv OUT.png

The CSVs are those ``tracking_goal.py`` writes beside its JSON. The 11 bilateral exciters and SL_L /
SL_R (the exciters ArtiSynth's file drives) get a panel each; the error panel shows |p − p_target| (mm).
A stand-alone tool for development, not part of the package or the tests.
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from warpskin.io.artisynth_airway import read_numeric_probe  # noqa: E402
from warpskin.io.swallow_probe import BILATERAL_COLUMNS, FILE_COLUMNS, PROBE_FILE  # noqa: E402


def main():
    data, ex_csv, err_csv, out = sys.argv[1:5]
    ex = np.genfromtxt(ex_csv, delimiter=",", names=True)
    er = np.genfromtxt(err_csv, delimiter=",", names=True)
    pr = read_numeric_probe(f"{data}/{PROBE_FILE}")
    cols = {**BILATERAL_COLUMNS, **FILE_COLUMNS}
    fig, axes = plt.subplots(5, 3, figsize=(9, 9), sharex=True)
    for ax, (col, name) in zip(axes.flat, cols.items()):
        ax.plot(pr.times, pr.values[:, col] * pr.scale, color="0.5", lw=1.2, label="ArtiSynth")
        ax.plot(ex["time"], ex[name], color="C3", lw=1.0, label="warpskin")
        ax.set_title(name, fontsize=8, pad=2)
        ax.set_ylim(-0.05, 1.05)
        ax.tick_params(labelsize=7)
    ax = axes.flat[len(cols)]
    for name in er.dtype.names[1:]:
        ax.plot(er["time"], 1e3 * er[name], lw=1.0, label=name.replace("_", " "))
    ax.set_title("tracking error (mm)", fontsize=8, pad=2)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, frameon=False)
    for ax in axes.flat[len(cols) + 1:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=6, frameon=False)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)", fontsize=7)
    fig.suptitle("excitations: inverse tracking of probes/invTargetPos (red) and ArtiSynth's computedExcitations (grey)",
                 fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(out, dpi=80)
    print(out)


if __name__ == "__main__":
    main()
