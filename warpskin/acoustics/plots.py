"""PNG pictures of the acoustics (optional: needs matplotlib, the ``plot`` extra).

matplotlib is imported lazily, with the non-interactive Agg backend; without it every function
raises :class:`InputError` saying how to install it. Files are written atomically.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..io.atomic import atomic_path
from .vowels import MALE_F1_F2_BANDS, MALE_MEANS


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("plotting needs matplotlib: pip install 'warpskin[plot]' (or pip install matplotlib)") from None
    return plt


def _save(fig, path):
    plt = _pyplot()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def plot_area_function(path, areas, length, *, times=None, title="Area function"):
    """Areas (N,) or (T, N) m² glottis → lips of a tract ``length`` m, as cm² against distance (cm)."""
    plt = _pyplot()
    a = np.atleast_2d(np.asarray(areas, dtype=np.float64))
    n = a.shape[1]
    x = (np.arange(n + 1) / n) * length * 100
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for k, row in enumerate(a):
        label = f"t = {times[k]:.3f} s" if times is not None and len(a) > 1 else None
        ax.stairs(row * 1e4, x, label=label)
    ax.set_xlabel("distance from the glottis (cm)")
    ax.set_ylabel("area (cm²)")
    ax.set_title(title)
    if times is not None and 1 < len(a) <= 12:
        ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def plot_f1_f2(path, points, *, title="F1–F2 chart"):
    """F1–F2 chart: ``points`` {label: (F1, F2) Hz or arrays of them (a track)} over the adult-male
    pass bands (boxes) and the Peterson & Barney / Hillenbrand means (crosses)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for v, ((f1a, f1b), (f2a, f2b)) in MALE_F1_F2_BANDS.items():
        ax.add_patch(plt.Rectangle((f2a, f1a), f2b - f2a, f1b - f1a, fill=False, ls="--", color="grey"))
        ax.annotate(f"/{v}/", (f2b, f1a), fontsize=9, color="grey")
        for m in MALE_MEANS[v]:
            ax.plot(m[1], m[0], "x", color="grey")
    for label, pt in points.items():
        f = np.asarray(pt, dtype=np.float64).reshape(-1, 2)
        if len(f) > 1:
            ax.plot(f[:, 1], f[:, 0], "-", lw=1, label=label)
        else:
            ax.plot(f[:, 1], f[:, 0], "o", label=label)
    ax.set_xlim(3000, 400)  # phonetic convention: F2 decreasing to the right, F1 increasing downwards
    ax.set_ylim(1000, 100)
    ax.set_xlabel("F2 (Hz)")
    ax.set_ylabel("F1 (Hz)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def plot_spectrogram(path, signal, fs, *, tracks=None, fmax=5000.0, title="Spectrogram"):
    """Spectrogram (dB) of ``signal`` (n,) at ``fs`` Hz; optional formant ``tracks`` (times (T,), F (T, k))."""
    from scipy.signal import spectrogram

    plt = _pyplot()
    x = np.asarray(signal, dtype=np.float64)
    nper = int(0.02 * fs)
    f, t, s = spectrogram(x, fs, nperseg=nper, noverlap=nper * 3 // 4, window="hann")
    keep = f <= fmax
    fig, ax = plt.subplots(figsize=(7, 4))
    db = 10 * np.log10(s[keep] + 1e-30)
    ax.pcolormesh(t, f[keep], db, shading="auto", vmin=db.max() - 70, vmax=db.max(), cmap="magma")
    if tracks is not None:
        tt, ff = tracks
        for k in range(ff.shape[1]):
            ax.plot(tt, ff[:, k], ".", ms=2, color="cyan")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(title)
    fig.tight_layout()
    _save(fig, path)
