"""The SPH benchmark runs end to end on tiny workloads (figures are not checked, the set-up is)."""

import argparse
import json

import numpy as np
import pytest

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
    assert bolus["n"] == 5213 and bolus["leaks"] == 0 and bolus["substeps"] >= 1 and bolus["check"] == "ok"
    assert np.isclose(bolus["dx_mm"], 1e3 * (5e-6 / 5213) ** (1 / 3))
    # the grid's counts and pair set equal cKDTree's on a lattice of about 2000 points
    nb = rows["neighbours"]
    assert nb["count_mismatch"] == 0 and nb["pair_mismatch"] == 0 and nb["check"] == "ok" and 1000 < nb["n"] < 4000
    assert nb["hashgrid_count_mismatch"] == 0 and nb["warp_cpu_ms"] > 0


@pytest.mark.parametrize("fault", ["counts", "lists"])
def test_benchmark_fails_on_a_wrong_answer(wp, capsys, monkeypatch, fault):
    """A fast but wrong neighbour search (one count off, or one pair dropped) fails the
    benchmark: exit status 1, the row's check says FAIL, and stdout stays JSON."""
    from warpskin.sph.neighbors import NeighborGrid

    orig = getattr(NeighborGrid, fault)

    def counts(self, queries, out=None):
        out = orig(self, queries, out)
        c = out.numpy()
        c[7] += 1
        out.assign(c)
        return out

    def lists(self, queries):
        offsets, ids = orig(self, queries)
        ids = ids.copy()
        ids[offsets[5]] = ids[offsets[5] + 1]  # one neighbour replaced by a duplicate of another
        return offsets, ids

    monkeypatch.setattr(NeighborGrid, fault, counts if fault == "counts" else lists)
    p = argparse.ArgumentParser()
    sph.add_arguments(p)
    args = p.parse_args(["--cases", "neighbours", "--sizes", "2000", "--repeat", "1", "--json"])
    assert sph.main(args) == 1
    captured = capsys.readouterr()
    row = json.loads(captured.out)["results"][0]
    assert row["check"].startswith("FAIL") and "FAIL" in captured.err


def test_bolus_solver_fills_its_sphere(wp):
    s = sph.bolus_solver("cpu")
    x = s.positions()
    # 5213 particles of mass ρ0 Δx³ inside the sphere of radius (3·5213/4π)^⅓ Δx + Δx
    R = (3 * 5213 / (4 * np.pi)) ** (1 / 3) * sph.BOLUS_DX + sph.BOLUS_DX
    assert len(x) == 5213 and np.linalg.norm(x, axis=1).max() < R
    assert s.count_leaks() == 0
