"""Formant estimation: peak picking on a transfer function, and LPC on audio.

Peak picking (``response_formants``) has no harmonic bias and is what the tests use with tight
tolerances. LPC (``lpc_formants``, ``formant_tracks``) works on any sound: resample to ~11 kHz,
pre-emphasise, Hamming frames, autocorrelation + Levinson–Durbin, roots of the predictor. For a
synthesized voice, whose glottal flow is known, closed-phase covariance LPC (``closed_phase_formants``,
``closed_phase_tracks``) reads the tract's own resonances, free of the harmonic sampling, the glottal
spectrum and the open phase's source–tract interaction that autocorrelation LPC folds into F1
(docs/acoustics.md §3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .tube import TubeParams, transfer_function


@dataclass
class Formant:
    """A resonance: centre frequency (Hz), −3 dB bandwidth (Hz, NaN if not resolved) and peak level (dB)."""

    frequency: float
    bandwidth: float
    level_db: float = float("nan")


def response_formants(
    freqs, response, *, fmin: float = 90.0, max_count: int = 8, prominence_db: float = 1.0
) -> list[Formant]:
    """Peaks of |response| on a uniform frequency grid ``freqs`` (F,) Hz, lowest first.

    Each local maximum of the magnitude in dB that stands at least ``prominence_db`` above the
    valleys beside it is refined by a parabola through it and its two neighbours; the bandwidth is
    the width at −3 dB (linear interpolation between grid points).
    """
    from scipy.signal import find_peaks

    f = np.asarray(freqs, dtype=np.float64)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(np.asarray(response)))
    mag = np.where(np.isfinite(mag), mag, 400.0)
    df = f[1] - f[0]
    out = []
    idx, _ = find_peaks(mag, prominence=prominence_db)
    for i in idx:
        if f[i] < fmin:
            continue
        y0, y1, y2 = mag[i - 1], mag[i], mag[i + 1]
        den = y0 - 2 * y1 + y2
        off = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        peak = y1 - 0.25 * (y0 - y2) * off
        fc = f[i] + off * df
        level = peak - 3.0
        lo = i
        while lo > 0 and mag[lo] > level:
            lo -= 1
        hi = i
        while hi < len(f) - 1 and mag[hi] > level:
            hi += 1
        bw = float("nan")
        if mag[lo] <= level and mag[hi] <= level:
            fl = f[lo] + (level - mag[lo]) / (mag[lo + 1] - mag[lo]) * df
            fh = f[hi - 1] + (mag[hi - 1] - level) / (mag[hi - 1] - mag[hi]) * df
            bw = fh - fl
        out.append(Formant(float(fc), float(bw), float(peak)))
        if len(out) >= max_count:
            break
    return out


def tract_formants(
    areas, length, params: TubeParams = TubeParams(), *, fmax: float = 5000.0, df: float = 1.0
) -> list[Formant]:
    """Formants (Hz) of a tract (areas (N,) m² glottis → lips, length m) from its transfer function."""
    # a grid offset by an irrational fraction keeps lossless poles off the grid points
    freqs = np.arange(df * (1 + 1 / np.pi), fmax, df)
    return response_formants(freqs, transfer_function(areas, length, freqs, params))


def lpc_coefficients(frame: np.ndarray, order: int) -> np.ndarray:
    """Predictor polynomial a (order+1,) with a[0] = 1, by autocorrelation and Levinson–Durbin."""
    x = np.asarray(frame, dtype=np.float64)
    n = len(x)
    r = np.array([np.dot(x[: n - k], x[k:]) for k in range(order + 1)])
    if r[0] <= 0:
        return np.r_[1.0, np.zeros(order)]
    r[0] *= 1.0 + 1e-9  # white-noise correction
    a = np.zeros(order + 1)
    a[0] = 1.0
    err = r[0]
    for i in range(1, order + 1):
        k = -np.dot(a[:i], r[i:0:-1]) / err
        a[1 : i + 1] = a[1 : i + 1] + k * a[i - 1 :: -1][:i]
        err *= 1.0 - k * k
        if err <= 0:
            break
    return a


def _resample(x: np.ndarray, fs: float, target: float):
    from fractions import Fraction

    from scipy.signal import resample_poly

    if abs(fs - target) < 1e-9 * fs:
        return x, fs
    q = Fraction(target / fs).limit_denominator(64)
    return resample_poly(x, q.numerator, q.denominator), fs * q.numerator / q.denominator


def _roots_to_formants(a: np.ndarray, fs: float, fmin: float, bmax: float):
    roots = np.roots(a)
    roots = roots[np.imag(roots) > 0]
    f = np.angle(roots) * fs / (2 * np.pi)
    b = -fs / np.pi * np.log(np.abs(roots))
    keep = (f > fmin) & (b < bmax) & (f < fs / 2 - 50)
    order = np.argsort(f[keep])
    return f[keep][order], b[keep][order]


def formant_tracks(
    signal,
    fs: float,
    *,
    n_formants: int = 4,
    frame: float = 0.025,
    hop: float = 0.010,
    target_fs: float = 11025.0,
    order: int | None = None,
    fmin: float = 90.0,
    bmax: float = 400.0,
):
    """LPC formant tracks: times (T,) s at frame centres and F (T, n_formants) Hz (NaN where missing)."""
    x = np.asarray(signal, dtype=np.float64).reshape(-1)
    if fs <= 0:
        raise InputError(f"sample rate must be > 0 Hz, got {fs}")
    if x.size < int(frame * fs):
        raise InputError(f"signal too short for LPC: {x.size} samples < one {frame * 1e3:.0f} ms frame")
    if not np.isfinite(x).all():
        raise InputError("signal has non-finite samples")
    y, fs2 = _resample(x, fs, min(target_fs, fs))
    y = np.append(y[0], y[1:] - 0.97 * y[:-1])
    order = order or int(2 + fs2 / 1000)
    nwin = int(round(frame * fs2))
    step = max(1, int(round(hop * fs2)))
    win = np.hamming(nwin)
    starts = np.arange(0, len(y) - nwin + 1, step)
    times = (starts + nwin / 2) / fs2
    out = np.full((len(starts), n_formants), np.nan)
    for j, s in enumerate(starts):
        seg = y[s : s + nwin] * win
        if not np.any(seg):
            continue
        f, _ = _roots_to_formants(lpc_coefficients(seg, order), fs2, fmin, bmax)
        k = min(n_formants, len(f))
        out[j, :k] = f[:k]
    return times, out


def lpc_formants(signal, fs: float, *, start: float | None = None, stop: float | None = None, **kw) -> np.ndarray:
    """Median LPC formants (n_formants,) Hz of ``signal`` between ``start`` and ``stop`` s (default: all
    but the first and last 10 %)."""
    x = np.asarray(signal, dtype=np.float64).reshape(-1)
    dur = len(x) / fs
    start = 0.1 * dur if start is None else start
    stop = 0.9 * dur if stop is None else stop
    seg = x[int(start * fs) : int(stop * fs)]
    _, tracks = formant_tracks(seg, fs, **kw)
    return np.nanmedian(tracks, axis=0)


def _decimate(x: np.ndarray, factor: int, taps: int = 33) -> np.ndarray:
    """Low-pass (Hamming-windowed sinc, ``taps`` taps, zero phase) and keep every ``factor``-th sample: a
    short filter, so that an excitation smears over only taps//2 input samples."""
    from scipy.signal import firwin

    if factor == 1:
        return x.copy()
    h = firwin(taps, 0.8 / factor)
    return np.convolve(x, h, mode="same")[::factor]


#: lowest formant (Hz) the closed-phase analysis reports. Below ≈ 150 Hz this tube's transfer function has
#: no resonance, only the yielding walls' pole–zero pair (a 2 dB dip at 50–90 Hz on Fant's /i/ and /u/), which an
#: all-pole fit of the closed phases represents by a low, wide pole (75–97 Hz, B 14–200 Hz) that would
#: otherwise be taken for F1; the adult-male F1 ranges start at 200 Hz (``vowels.MALE_F1_F2_BANDS``).
CLOSED_PHASE_FMIN = 150.0


def _closed_phase_setup(signal, glottal_flow, fs, delay, target_fs, order, closed_level):
    """Decimated, pre-emphasised signal y, its rate, the predictor order and the indices n (of y) where the
    source is zero from n − order − reach to n + reach (the rows of the covariance LPC)."""
    x = np.asarray(signal, dtype=np.float64).reshape(-1)
    g = np.asarray(glottal_flow, dtype=np.float64).reshape(-1)
    if x.shape != g.shape:
        raise InputError(f"signal {x.shape} and glottal flow {g.shape} must have the same length")
    if not (np.isfinite(x).all() and np.isfinite(g).all()):
        raise InputError("signal or glottal flow has non-finite samples")
    if not fs > 0:
        raise InputError(f"sample rate must be > 0 Hz, got {fs}")
    factor = max(1, int(round(fs / target_fs)))
    fs2 = fs / factor
    shift = int(round(delay * fs))
    closed = g <= closed_level * max(g.max(), 1e-30)
    closed = np.concatenate([np.zeros(shift, bool), closed[: len(closed) - shift]])  # as seen at the signal
    y = _decimate(x, factor)
    y = np.append(y[0], y[1:] - 0.97 * y[:-1])  # pre-emphasis (one more sample of reach, better conditioning)
    m = closed[::factor][: len(y)]
    order = order or int(2 + fs2 / 800)
    reach = 33 // 2 // factor + 2
    # keep n only where the source is zero at n - order - reach ... n + reach
    bad = np.convolve((~m).astype(float), np.ones(2 * reach + order + 1), mode="full")[reach : reach + len(m)] > 0
    idx = np.nonzero(~bad)[0]
    return y, fs2, factor, order, idx[idx >= order + reach]


def _covariance_lpc(y, idx, order, fs2, n_formants, fmin, bmax):
    cols = np.stack([y[idx - j] for j in range(1, order + 1)], axis=1)
    a, *_ = np.linalg.lstsq(cols, -y[idx], rcond=None)
    roots = np.roots(np.r_[1.0, a])
    out = np.abs(roots) > 1.0
    roots[out] = 1.0 / np.conj(roots[out])  # the covariance method may give unstable poles: reflect them
    f, b = _roots_to_formants(np.poly(roots).real, fs2, fmin, bmax)
    out_f = np.full(n_formants, np.nan)
    out_b = np.full(n_formants, np.nan)
    n = min(n_formants, len(f))
    out_f[:n], out_b[:n] = f[:n], b[:n]
    return out_f, out_b


def closed_phase_formants(
    signal,
    glottal_flow,
    fs: float,
    *,
    delay: float = 0.0,
    start: float | None = None,
    stop: float | None = None,
    target_fs: float = 22050.0,
    order: int | None = None,
    closed_level: float = 0.02,
    n_formants: int = 4,
    fmin: float = CLOSED_PHASE_FMIN,
    bmax: float = 400.0,
):
    """Formants (n_formants,) Hz and bandwidths (n_formants,) Hz of a voice from its glottal closed phases:
    multi-cycle covariance LPC (Wong, Markel & Gray 1979; Yegnanarayana & Veldhuis 1998).

    While the glottis is closed (``glottal_flow`` ≤ ``closed_level`` of its peak) the tract rings freely
    with its glottal end closed — the boundary condition of the transfer function — and the source
    (the flow derivative) is zero, so ``signal`` (the radiated pressure, (n,)) obeys its all-pole
    recursion exactly there: the least-squares predictor over those samples alone has the tract's
    poles, free of the harmonic sampling and the glottal spectrum that bias autocorrelation LPC
    (:func:`lpc_formants`) and of the open phase's source–tract interaction. ``delay`` s: travel
    time from the glottis to the signal (the tract length over c). Both records are decimated by an
    integer factor to about ``target_fs`` with a 33-tap filter and pre-emphasised; closed stretches
    are shrunk by the filter's reach plus the predictor order. ``start``/``stop`` s as in
    :func:`lpc_formants`. The covariance method does not guarantee stable poles (unstable ones are reflected
    into the unit circle, which keeps their frequency): its bandwidths are rough, and on Fant's /u/
    (F1 and F2 close together, F3 with a 6 Hz bandwidth) it misses F1–F2 at F0 ≈ 180 Hz.
    """
    y, fs2, factor, order, idx = _closed_phase_setup(signal, glottal_flow, fs, delay, target_fs, order,
                                                     closed_level)
    dur = len(np.asarray(signal).reshape(-1)) / fs
    i0 = int((0.1 * dur if start is None else start) * fs)
    i1 = int((0.9 * dur if stop is None else stop) * fs)
    idx = idx[(idx >= i0 // factor) & (idx < i1 // factor)]
    if len(idx) < 4 * order:
        raise InputError(
            f"too few closed-phase samples ({len(idx)}) for covariance LPC of order {order}: the glottis must"
            " close for longer than the predictor order plus the filter reach"
        )
    return _covariance_lpc(y, idx, order, fs2, n_formants, fmin, bmax)


def closed_phase_tracks(
    signal,
    glottal_flow,
    fs: float,
    *,
    delay: float = 0.0,
    frame: float = 0.04,
    hop: float = 0.010,
    target_fs: float = 22050.0,
    order: int | None = None,
    closed_level: float = 0.02,
    n_formants: int = 4,
    fmin: float = CLOSED_PHASE_FMIN,
    bmax: float = 400.0,
):
    """Closed-phase formant tracks: times (T,) s at frame centres and F (T, n_formants) Hz (NaN where a
    ``frame`` s window holds fewer than 4 × order closed-phase samples, e.g. silence or a glottis that
    does not close). Each frame is :func:`closed_phase_formants` over the closed phases inside it
    (multi-cycle covariance LPC; 40 ms hold ≈ 4–5 cycles at 110 Hz); the frames follow
    :func:`formant_tracks`'s (centre = start + frame/2, every ``hop`` s)."""
    x = np.asarray(signal, dtype=np.float64).reshape(-1)
    if x.size < int(frame * fs):
        raise InputError(f"signal too short for closed-phase tracks: {x.size} samples < one {frame * 1e3:.0f} ms frame")
    y, fs2, factor, order, idx = _closed_phase_setup(signal, glottal_flow, fs, delay, target_fs, order,
                                                     closed_level)
    nwin = int(round(frame * fs2))
    step = max(1, int(round(hop * fs2)))
    starts = np.arange(0, len(y) - nwin + 1, step)
    out = np.full((len(starts), n_formants), np.nan)
    for j, s0 in enumerate(starts):
        sel = idx[(idx >= s0) & (idx < s0 + nwin)]
        if len(sel) >= 4 * order and np.any(y[sel]):
            out[j] = _covariance_lpc(y, sel, order, fs2, n_formants, fmin, bmax)[0]
    return (starts + nwin / 2) / fs2, out
