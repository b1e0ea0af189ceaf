"""The SPH benchmark runs end to end on tiny workloads (figures are not checked, the set-up is)."""

import argparse
import json

import numpy as np

from warpskin.benchmarks import sph


def test_benchmark_smoke(wp, capsys):
    p = argparse.ArgumentParser()
    sph.add_arguments(p)
    args = p.parse_args(["--cases", "neighbours,bolus", "--sizes", "2000", "--repeat", "1",
                         "--bolus-time", "0.0001", "--json"])
    assert sph.main(args) == 0
    rows = {r["case"]: r for r in json.loads(capsys.readouterr().out)["results"]}
    bolus = rows["bolus"]
    # the paper's bolus: 5213 particles of 5 mL (Δx = (5 mL / 5213)^⅓), none lost, CFL sub-steps taken
    assert bolus["n"] == 5213 and bolus["leaks"] == 0 and bolus["substeps"] >= 1
    assert np.isclose(bolus["dx_mm"], 1e3 * (5e-6 / 5213) ** (1 / 3))
    # the hash-grid counts equal cKDTree's on a lattice of about 2000 points
    assert rows["neighbours"]["count_mismatch"] == 0 and 1000 < rows["neighbours"]["n"] < 4000


def test_bolus_solver_fills_its_sphere(wp):
    s = sph.bolus_solver("cpu")
    x = s.positions()
    # 5213 particles of mass ρ0 Δx³ inside the sphere of radius (3·5213/4π)^⅓ Δx + Δx
    R = (3 * 5213 / (4 * np.pi)) ** (1 / 3) * sph.BOLUS_DX + sph.BOLUS_DX
    assert len(x) == 5213 and np.linalg.norm(x, axis=1).max() < R
    assert s.count_leaks() == 0
