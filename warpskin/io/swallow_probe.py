"""ArtiSynth's recorded swallow excitations (``probes/computedExcitations``) mapped onto the tongue's exciters.

The file (data README 5.7 and 9) is an ArtiSynth numeric-probe text: line 1 ``start stop scale``,
line 2 ``Linear 26 explicit``, then 101 knots ``t v1 … v26`` at t = 0, 0.01 … 1.00 s. It is parsed by
:func:`warpskin.io.artisynth_airway.read_numeric_probe` (header, column-count and knot-order errors
name the file and line); :func:`read_swallow_excitations` adds the checks that reader leaves out
(finite values, excitations in [0, 1], linear interpolation) and the column → exciter mapping.

Column mapping (README 9 and 4.7; no Java class references the file, so this is inferred):

* data columns 0–10 are the 11 bilateral exciters in ``HexTongueDemo``'s creation order, which is
  also :func:`warpskin.dynamics.tongue.build_tongue`'s: GGP, GGM, GGA, STY, GH, MH, HG, VERT, TRANS,
  IL, SL (:data:`BILATERAL_COLUMNS`);
* data columns 11–25 are the 15 ``.art`` exciters in ArtiSynth's directory-listing order, which is
  unknown (file-system dependent; build_tongue loads them sorted by name instead). Only columns 16
  and 25 are non-zero, a matched pair; the only file exciters that act on the line-muscle tongue
  are SL_L and SL_R (the other 13 target element descriptors, which carry no active stress), so
  column 16 → SL_L and column 25 → SL_R (:data:`FILE_COLUMNS`; which of the pair is left is a
  guess — their maxima differ by 1 %). The other 13 columns cannot be attributed; they must be zero
  throughout (checked: :class:`InputError` otherwise) and are applied to no exciter.

An exciter of the mapping that the model lacks (e.g. a tongue built with ``exciter_files=False``
has no SL_L/SL_R) is skipped explicitly: it is listed in :attr:`SwallowExcitations.skipped` and the
swallow scene reports it; it is never silently dropped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .artisynth_airway import read_numeric_probe

#: the probe file in the airway data folder
PROBE_FILE = "probes/computedExcitations"
#: data column (0-based, time column not counted) → exciter name, the 11 bilateral exciters
BILATERAL_COLUMNS = {0: "GGP", 1: "GGM", 2: "GGA", 3: "STY", 4: "GH", 5: "MH", 6: "HG", 7: "VERT", 8: "TRANS",
                     9: "IL", 10: "SL"}
#: the two attributable file-exciter columns
FILE_COLUMNS = {16: "SL_L", 25: "SL_R"}
N_COLUMNS = 26
#: excitations this far outside [0, 1] are round-off and clipped
ROUNDOFF = 1e-9


@dataclass
class SwallowExcitations:
    """Excitation schedule of the swallow on a model's exciters.

    times: (k,) knot times (s). values: (k, E) excitations of the model's E exciters (columns in
    ``model.exciter_names`` order; unmapped exciters stay 0). columns: {exciter name: data column}
    applied. skipped: names of mapped exciters the model lacks. unattributed: data columns applied to
    no exciter (all-zero). raw: (k, 26) the file's values × the probe scale. path: the file.
    """

    times: np.ndarray
    values: np.ndarray
    columns: dict
    skipped: list
    unattributed: list
    raw: np.ndarray
    path: str
    start: float = 0.0
    stop: float = 1.0
    exciter_names: list = field(default_factory=list)

    def at(self, t: float) -> np.ndarray:
        """(E,) excitations at time t (s): linear between knots, held at the first/last knot outside
        them (ArtiSynth's probe is inactive outside [start, stop]; holding avoids a jump)."""
        t = float(t)
        return np.array([np.interp(t, self.times, self.values[:, j]) for j in range(self.values.shape[1])])


def _data_lines(path):
    with open(path, "r", encoding="latin-1") as f:
        return [i for i, s in enumerate(f.read().splitlines(), 1) if s.strip()][2:]


def read_swallow_excitations(path, exciter_names) -> SwallowExcitations:
    """Read ``path`` (the ``computedExcitations`` probe) and map its 26 columns onto ``exciter_names``
    (the model's exciters in order, e.g. ``model.exciter_names``). Raises InputError naming the file
    (and line) for a missing or malformed file, a column count other than 26, non-linear
    interpolation, non-finite or out-of-range excitations, or a non-zero unattributable column."""
    path = os.fspath(path)
    probe = read_numeric_probe(path)
    if probe.values.shape[1] != N_COLUMNS:
        raise InputError(f"{path}:2: {probe.values.shape[1]} excitation columns; the swallow probe has {N_COLUMNS}")
    if probe.interpolation.lower() != "linear":
        raise InputError(f"{path}:2: interpolation {probe.interpolation!r} is not supported (only Linear)")
    raw = probe.values * float(probe.scale)
    lines = _data_lines(path)
    bad = ~np.isfinite(raw).all(1) | ~np.isfinite(probe.times)
    if bad.any():
        raise InputError(f"{path}:{lines[int(np.nonzero(bad)[0][0])]}: non-finite value")
    out = (raw < -ROUNDOFF) | (raw > 1.0 + ROUNDOFF)
    if out.any():
        r, c = (int(v[0]) for v in np.nonzero(out))
        raise InputError(f"{path}:{lines[r]}: excitation {raw[r, c]:g} of column {c} is outside [0, 1]")
    raw = np.clip(raw, 0.0, 1.0)  # the file has round-off values such as -8.3e-17
    mapping = {**BILATERAL_COLUMNS, **FILE_COLUMNS}
    unattributed = [c for c in range(N_COLUMNS) if c not in mapping]
    for c in unattributed:
        nz = np.nonzero(raw[:, c] > ROUNDOFF)[0]
        if len(nz):
            raise InputError(f"{path}:{lines[int(nz[0])]}: column {c} is non-zero ({raw[nz[0], c]:g}) but cannot be "
                             "attributed to an exciter (only columns 0–10, 16 and 25 can; see README 9)")
    names = list(exciter_names)
    values = np.zeros((len(probe.times), len(names)))
    columns, skipped = {}, []
    for c, name in mapping.items():
        if name in names:
            values[:, names.index(name)] = raw[:, c]
            columns[name] = c
        else:
            skipped.append(name)
    return SwallowExcitations(probe.times.copy(), values, columns, skipped, unattributed, raw, path,
                              probe.start, probe.stop, names)
