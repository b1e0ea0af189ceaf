"""Published vowel area functions and formant reference values.

Fant (1960), *Acoustic Theory of Speech Production*, Russian vowels from x-ray tracings, as tabulated
in ArtiSynth's ``tubesounds/VTNTDemo.java`` (``fantData_*``): cm², lips → glottis, one sample every
0.5 cm, so a tract of N samples is (N−1)·0.5 cm long. :func:`fant_vowel` returns them in warpskin's
convention (m², glottis → lips). Reference formants: Fant's Table 2.31-1 (calculated on BESK and
measured), and the adult-male ranges of Peterson & Barney (1952) / Hillenbrand et al. (1995).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

#: cm², lips -> glottis, 0.5 cm spacing
FANT_CM2_LIPS_FIRST = {
    "a": [5, 5, 5, 5, 6.5, 8, 8, 8, 8, 8, 8, 8, 8, 6.5, 5, 4, 3.2, 1.6, 2.6, 2.6, 2, 1.6, 1.3, 1, 0.65, 0.65,
          0.65, 1, 1.6, 2.6, 4, 1, 1.3, 1.6, 2.6],
    "u": [0.65, 0.65, 0.32, 0.32, 2, 5, 10.5, 13, 13, 13, 13, 10.5, 8, 6.5, 5, 3.2, 2.6, 2, 2, 2, 1.6, 1.3, 2,
          1.6, 1, 1, 1, 1.3, 1.6, 3.2, 5, 8, 8, 10.5, 10.5, 10.5, 2, 2, 2.6, 2.6],
    "i": [4, 4, 3.2, 1.6, 1.3, 1, 0.65, 0.65, 0.65, 0.65, 0.65, 0.65, 0.65, 1.3, 2.6, 4, 6.5, 8, 8, 10.5, 10.5,
          10.5, 10.5, 10.5, 10.5, 10.5, 10.5, 10.5, 8, 8, 2, 2, 2.6, 3.2],
}  # fmt: skip

#: Fant Table 2.31-1, Hz: (F1, F2, F3) calculated (BESK) and measured
FANT_FORMANTS_CALC = {"u": (231, 615, 2375), "a": (616, 1072, 2470), "i": (222, 2244, 3140)}
FANT_FORMANTS_MEAS = {"u": (300, 625, 2500), "a": (700, 1080, 2600), "i": (240, 2250, 3200)}

#: typical adult-male pass bands (Hz), the envelope of Peterson & Barney and Hillenbrand means ±≈15 %
MALE_F1_F2_BANDS = {"i": ((200, 400), (1900, 2600)), "a": ((600, 900), (900, 1500)), "u": ((230, 430), (550, 1150))}

#: mean adult-male (F1, F2) Hz: Peterson & Barney 1952 and Hillenbrand et al. 1995
MALE_MEANS = {
    "i": [(270, 2290), (342, 2322)],
    "a": [(730, 1090), (768, 1333)],
    "u": [(300, 870), (378, 997)],
}


def fant_vowel(name: str) -> tuple[np.ndarray, float]:
    """Fant's area function for vowel 'a', 'i' or 'u': (areas (N,) m² glottis → lips, length m)."""
    if name not in FANT_CM2_LIPS_FIRST:
        raise InputError(f"unknown Fant vowel {name!r}; known: {', '.join(sorted(FANT_CM2_LIPS_FIRST))}")
    a = np.array(FANT_CM2_LIPS_FIRST[name][::-1], dtype=np.float64) * 1e-4
    return a, (len(a) - 1) * 0.005
