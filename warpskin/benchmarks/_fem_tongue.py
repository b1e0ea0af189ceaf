"""The ArtiSynth tongue's implicit step (issue 12 item 5): fast path next to the SciPy reference, one process.

The model and step ArtiSynth uses: ``build_tongue(data, scalar="float64")`` (946 nodes, 740 hexes, hard
incompressibility: one volume constraint per element) stepped by the trapezoidal integrator at 5 ms,
driven by ArtiSynth's own swallow excitations (``probes/computedExcitations``), so the activations and the
stiffening change every step. Two solvers step the same controls, interleaved step by step:

* ``reference``: the KKT system ordered and factorised by SciPy SuperLU every step (``kkt_backend="superlu"``);
* ``fast``: the solver's defaults (``kkt_backend="auto"``: MKL PARDISO when installed, its symbolic analysis
  kept, one numeric LDLᵀ per step);
* ``reuse``: ``fast`` with ``kkt_reuse=REUSE``: an earlier step's factorisation preconditions GMRES on each
  step's own KKT system (true relative residual ≤ ``kkt_rtol`` = 1e-9), and an earlier Cholesky of the
  projection's Schur complement preconditions CG there; refactorised when the iterations grow
  (warpskin/dynamics/krylov.py).

``contact`` adds the maxilla contact as the swallow sets it up (:class:`~warpskin.coupling.CoupledSolver`,
the maxilla a world collidable sampled every 2 mm, margin 4 mm; docs/experiments/tongue_replay.py
--contact). The answer check: the two paths' node positions after every step agree to ``max_rel_diff``
(max |x_fast − x_ref| / max |x_ref − X₀|); ``agree`` is that ≤ 1e-6. Rows skip (``skipped``) without the
airway data.
"""

from __future__ import annotations

import time

import numpy as np

DT = 0.005
#: the ``reuse`` path's kkt_reuse (most steps a factorisation serves)
REUSE = 20
PHASES = ("forces", "assembly", "factor", "solve", "projection")


def find_data(path: str = ""):
    """The airway data folder, or None (the bench then skips)."""
    from ..errors import InputError
    from ..scenes.airway import find_airway_data

    try:
        return find_airway_data(path)
    except InputError:
        return None


def _solver(m, data, contact, backend, kkt_reuse=1):
    from ..dynamics.solver import ImplicitEulerSolver
    from ..dynamics.tongue import TONGUE_INTEGRATOR

    kw = dict(integrator=TONGUE_INTEGRATOR, kkt_backend=backend, kkt_reuse=kkt_reuse)
    if not contact:
        return ImplicitEulerSolver(m, **kw)
    from ..coupling import CoupledSolver, fem_collidable, world_collidable
    from ..io.artisynth import load_rigid_meshes

    maxilla = world_collidable(load_rigid_meshes(data, ["maxilla"])["maxilla"].mesh, "maxilla", spacing=2e-3)
    return CoupledSolver(m, contact_pairs=[(maxilla, fem_collidable(m, m.fems[0], name="tongue"))], margin=4e-3, **kw)


def tongue_step_rows(data, steps: int = 20, *, contact: bool = False, start: float = 0.0) -> list[dict]:
    """Rows ``tongue-step[-contact]-{reference,fast,reuse}``: ms per step (median, mean, min = best of the
    steps; ``cpu_ms`` the process's CPU time per step, which a shared machine inflates less) over ``steps``
    steps of the swallow from ``start`` (s; reached by the fast path alone, then all go on from that state)
    after one untimed step, each path's phase breakdown (ms per step), the speed-up over the reference and
    the answer check against it; ``reuse`` also reports its factorisations and GMRES / CG iterations.
    ``data`` None → one row with ``skipped``."""
    case = "tongue-step-contact" if contact else "tongue-step"
    if data is None:
        return [dict(case=case, skipped="no airway data (../shared/data/artisynth-airway or $WARPSKIN_AIRWAY_DATA)")]
    from ..dynamics.tongue import build_tongue
    from ..io.swallow_probe import PROBE_FILE, read_swallow_excitations

    m = build_tongue(data, scalar="float64").model
    sched = read_swallow_excitations(data / PROBE_FILE, m.exciter_names)
    names = ("reference", "fast", "reuse")
    solvers = {"reference": _solver(m, data, contact, "superlu"), "fast": _solver(m, data, contact, "auto"),
               "reuse": _solver(m, data, contact, "auto", kkt_reuse=REUSE)}
    c = m.control()
    s0 = m.state()
    if start > 0:  # the fast path alone replays the swallow up to ``start``; both then go on from that state
        warm = _solver(m, data, contact, "auto")
        while s0.time < start - 0.5 * DT:
            c.exciter_activation[:] = sched.at(s0.time + DT)
            warm.step(s0, s0, c, DT)
    states = {k: s0.copy() for k in names}
    times = {k: [] for k in names}
    cpu = {k: 0.0 for k in names}
    diff = dict.fromkeys(names, 0.0)
    scale, contacts = 0.0, 0
    for i in range(steps + 1):
        c.exciter_activation[:] = sched.at(states["reference"].time + DT)
        if i == 1:  # the first step (Warp kernels loaded, patterns analysed) is not timed
            for sv in solvers.values():
                sv.phase_times = dict.fromkeys(PHASES, 0.0)
                for key in ("kkt_factorisations", "kkt_gmres_iterations", "kkt_gmres_solves",
                            "projection_factorisations", "projection_pcg_iterations"):
                    setattr(sv, key, 0)
        for k in names:
            t0, c0 = time.perf_counter(), time.process_time()
            solvers[k].step(states[k], states[k], c, DT)
            if i:
                times[k].append(time.perf_counter() - t0)
                cpu[k] += time.process_time() - c0
        xr = states["reference"].node_q
        for k in names[1:]:
            diff[k] = max(diff[k], float(np.abs(states[k].node_q - xr).max()))
        scale = max(scale, float(np.abs(xr - m.node_rest).max()))
        if contact:
            contacts = max(contacts, len(solvers["fast"].last_contacts.get("gap", ())))
    rows = []
    for k in names:
        sv, t = solvers[k], np.array(times[k])
        rel = diff[k] / max(scale, 1e-300)
        row = dict(case=f"{case}-{k}", steps=len(t), backend=sv._kkt_backend(), kkt_reuse=sv.kkt_reuse,
                   ms=float(np.median(t) * 1e3), ms_mean=float(t.mean() * 1e3), ms_min=float(t.min() * 1e3),
                   cpu_ms=cpu[k] * 1e3 / max(len(t), 1), real_time_factor=DT / float(np.median(t)))
        row.update({f"{p}_ms": sv.phase_times[p] * 1e3 / max(len(t), 1) for p in PHASES})
        row["other_ms"] = row["ms_mean"] - sum(row[f"{p}_ms"] for p in PHASES)
        row.update(speedup=float(np.median(times["reference"]) / np.median(t)), max_rel_diff=rel, agree=rel <= 1e-6,
                   kkt_analyses=sv.kkt_analyses, max_contacts=contacts if contact else 0)
        if k == "reuse":
            row.update({key: getattr(sv, key, 0) for key in (
                "kkt_factorisations", "kkt_gmres_iterations", "kkt_gmres_solves", "projection_factorisations",
                "projection_pcg_iterations")})
        rows.append(row)
    return rows
