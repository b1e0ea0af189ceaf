"""WAV files (16-bit PCM mono) through the standard-library ``wave`` module, written atomically."""

from __future__ import annotations

import os
import wave

import numpy as np

from ..errors import InputError
from ..io.atomic import atomic_path


def write_wav(path, samples, fs: float, *, peak: float = 0.9) -> float:
    """Write ``samples`` (n,) to a 16-bit mono WAV at ``fs`` Hz, scaled so that max |x| = ``peak``
    of full scale (silence stays silent). Returns the scale factor applied (full scale per unit)."""
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    if not np.isfinite(x).all():
        raise InputError(f"{path}: samples contain NaN or inf")
    if not (0 < peak <= 1):
        raise InputError(f"peak must be in (0, 1], got {peak}")
    m = float(np.max(np.abs(x))) if x.size else 0.0
    scale = peak / m if m > 0 else 1.0
    pcm = np.clip(np.round(x * scale * 32767.0), -32768, 32767).astype("<i2")
    with atomic_path(path) as tmp:
        with wave.open(os.fspath(tmp), "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(int(round(fs)))
            w.writeframes(pcm.tobytes())
    return scale


def read_wav(path) -> tuple[np.ndarray, float]:
    """Read a PCM WAV (8/16/32-bit, any channels: the first is used): (samples in [-1, 1], fs Hz)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    try:
        with wave.open(path, "rb") as w:
            n, ch, width, fs = w.getnframes(), w.getnchannels(), w.getsampwidth(), w.getframerate()
            raw = w.readframes(n)
    except (wave.Error, EOFError) as exc:
        raise InputError(f"{path}: not a PCM WAV file ({exc})") from None
    kinds = {1: ("u1", 128.0, 128.0), 2: ("<i2", 0.0, 32768.0), 4: ("<i4", 0.0, 2147483648.0)}
    if width not in kinds:
        raise InputError(f"{path}: unsupported sample width {width} bytes")
    dt, off, full = kinds[width]
    x = (np.frombuffer(raw, dtype=dt).astype(np.float64) - off) / full
    return x.reshape(-1, ch)[:, 0], float(fs)
