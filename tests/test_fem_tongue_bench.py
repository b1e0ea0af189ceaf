"""`warpskin bench fem`'s tongue-step rows: the default solver's step of the ArtiSynth tongue, and the
reused-factorisation (kkt_reuse) step, agree with the SciPy SuperLU reference stepped in the same process (tiny budgets; skipped without the airway data),
and the rows skip cleanly, as JSON, without the data."""

import json

import numpy as np

from warpskin.benchmarks._fem_tongue import PHASES, tongue_step_rows


def test_tongue_rows_skip_without_data(wp, capsys, tmp_path):
    from warpskin.cli import build_parser

    args = build_parser().parse_args(["bench", "fem", "--json", "--skip", "elements,direct,step,tongue-size",
                                      "--tongue-steps", "1", "--data", str(tmp_path / "absent")])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["case"] for r in out["results"]] == ["tongue-step", "tongue-step-contact"]
    assert all("no airway data" in r["skipped"] for r in out["results"])


def test_tongue_step_agrees_with_the_superlu_reference(wp, airway_data):
    rows = {r["case"]: r for r in tongue_step_rows(airway_data, 2)}
    ref, fast = rows["tongue-step-reference"], rows["tongue-step-fast"]
    assert ref["backend"] == "superlu" and fast["backend"] in ("pardiso", "superlu")
    # same step to the KKT solve's tolerance (1e-9 relative) over the 3 steps, against the displacement
    assert fast["agree"] and fast["max_rel_diff"] < 1e-6
    for r in (ref, fast):
        assert r["steps"] == 2 and r["ms"] > 0
        assert 0 < sum(r[f"{ph}_ms"] for ph in PHASES) <= r["ms_mean"] * 1.001
    if fast["backend"] == "pardiso":
        assert fast["kkt_analyses"] == 1  # the pattern is analysed once, then only refactorised
    # kkt_reuse: GMRES with the first step's factorisation as preconditioner, same answer to the tolerance
    reuse = rows["tongue-step-reuse"]
    assert reuse["kkt_reuse"] > 1 and reuse["agree"] and reuse["max_rel_diff"] < 1e-6
    assert reuse["kkt_gmres_solves"] >= 1 and reuse["kkt_factorisations"] < reuse["steps"]
    assert 0 < sum(reuse[f"{ph}_ms"] for ph in PHASES) <= reuse["ms_mean"] * 1.001


def test_tongue_step_with_maxilla_contact_agrees(wp, airway_data):
    rows = {r["case"]: r for r in tongue_step_rows(airway_data, 1, contact=True)}
    fast = rows["tongue-step-contact-fast"]
    assert fast["max_contacts"] > 0  # the tongue touches the maxilla within the 4 mm margin from the start
    assert fast["agree"] and np.isfinite(fast["ms"])


def test_contact_prefilter_finds_the_same_contacts(wp, airway_data, monkeypatch):
    """Contact detection queries only the maxilla points near the tongue's bounding box: the contacts (vertex,
    face, gap, normal) and rows N equal those of querying every point, on the tongue pressed up by GGP."""
    import warpskin.coupling as coupling
    from warpskin.benchmarks._fem_tongue import _solver
    from warpskin.dynamics.tongue import build_tongue

    m = build_tongue(airway_data, scalar="float64").model
    sv = _solver(m, airway_data, True, "auto")
    s, c = m.state(), m.control()
    c.exciter_activation[list(m.exciter_names).index("GGP")] = 0.5
    for _ in range(3):
        sv.step(s, s, c, 0.005)
    fast, N = sv.detect_contacts(s.node_q, s.body_q)
    monkeypatch.setattr(coupling, "_AABB_GROW", np.inf)
    full, N_full = sv.detect_contacts(s.node_q, s.body_q)
    assert len(fast["gap"]) > 0
    for k in ("vertex", "face", "gap", "normal"):
        assert np.array_equal(fast[k], full[k]), k
    assert (N != N_full).nnz == 0
