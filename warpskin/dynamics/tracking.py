"""Inverse tracking: the excitations that make points of a model follow target trajectories (after
ArtiSynth's ``TrackingController``; Stavness, Lloyd & Fels 2012, J. Biomech. 45:2841).

Per step of length h, from t0 to t1 = t0 + h, the excitations a ∈ [0, 1]^m of the controlled exciters
minimise (a bounded least-squares problem)

    ½ ‖W_t (v̄ − H a)‖²  +  ½ w_a Σ_j r_j a_j²  +  ½ w_d Σ_j r_j (a_j − a_prev,j)²

* **H** (R × m, m/s per unit excitation): the tracked points' velocities after the implicit step per
  unit excitation, **through the step itself**; R = Σ of the targets' ``dim`` rows (3 per point; 1 per
  :class:`~warpskin.dynamics.area_targets.AreaTarget`, a section area's rate in m²/s, or 1/s for ln A). The controller is called by the solver's
  ``step_hook`` once the step's system A is assembled and factorised; column j is
  H_j = J P (solve(Pᵀ h F_j) − solve(0)) — one back-substitution per exciter with the step's own
  factorisation — where F_j = ∂f/∂a_j (ndof,) N is the generalised force of exciter j at the step's
  configuration (point muscles: ∂T/∂a (J_aᵀ − J_bᵀ) n for each muscle it drives; FEM fibre bundles:
  the bundle's nodal forces at activation 1 minus 0) and J (3T × ndof) the targets' velocity
  Jacobians. With frictionless contacts (:class:`~warpskin.coupling.CoupledSolver`) the step is
  piecewise affine in a: on an active set S (contacts with a positive impulse held closed,
  δλ_S = −D_SS⁻¹ N_S δu) H_S = J P (U + Y_S δλ_S). The controller starts from the active set of the
  step at a_prev, re-solves the step's contact problem at the new a and moves to the piece of the
  active set found there until the set no longer changes (``active_set_iterations``), so the
  excitations are optimal on the piece the step actually lands on (ArtiSynth holds the set of the
  previous step's prefactored KKT system).
* **The matrix's dependence on a.** At fixed positions the muscle forces are affine in activation,
  but the system matrix also depends on it: the tension's geometric stiffness (T/l)(I − n nᵀ) and the
  tongue's activation stiffener (C10, C20, κ × (1 + 9 a_e)). Like ArtiSynth — whose
  ``BadinJawHyoidTongue.advance`` updates the stiffener from the previous step's excitations before
  the controller and the step run, and whose ``ExcitationResponse`` solves every H column with one
  prefactored system — the matrix (and the stiffened elastic forces) of the controlled step are
  evaluated at the previous step's excitations a_prev, the muscle forces at the new a. That step is
  affine in a (up to the clamping of net activations to [0, 1]), so H is its exact Jacobian and the
  final solve reuses the factorisation the H columns were computed with.
* **v̄** (m/s) = v* − v0 with v0 = J u(a = 0) the targets' velocities with all controlled
  excitations at zero (extrapolated along H from the solve at a_prev) and the chase velocity
  v* = ṗ_target + (p_target(t0) − p(t0)) / T_chase, ṗ_target = (p_target(t1) − p_target(t0)) / h
  (feed-forward of the target's velocity, feedback on the error now): after the linearised step the
  error is (1 − h/T_chase) times the error before it, for a target moving at any constant velocity,
  and with T_chase = h (the default) each point lands exactly on p_target(t1).
  ``position_error_at="t1"`` is ArtiSynth's MotionTargetTerm under a position probe instead:
  v* = (p_target(t1) − p(t0)) / T_chase (RootModel applies the input probes at the step's end time
  before the controllers, and a TargetPoint's velocity, which the position probe does not set, is 0);
  for T_chase > h it lags a target moving at speed V by V (T_chase − h). (Adding ṗ_target to that
  form counts the target's motion over the step twice: the point then leads the target by V h.)
  With the θ-method (trapezoidal θ = ½) the points move by h (θ v(t1) + (1 − θ) v(t0)), and the
  end-of-step velocity aimed at is (v* − (1 − θ) J u(t0)) / θ.
* **W_t**: per-target weights w_i ≥ 0 (dimensionless; rows of a target × w_i). With ``normalize``
  (ArtiSynth's ``normalizeCostTerms``/``normalizeH``, on in StaticJawHyoidTongue) H and v̄ are first
  divided by ‖H‖_F and r_j by Σ_k r_k (as ArtiSynth's L2RegularizationTerm and DampingTerm divide
  their weight by the trace of the exciter weights), so the motion term is dimensionless
  (excitation²) and w_a, w_d are dimensionless ratios; without it w_a and w_d have units (m/s)² per
  excitation².
* **w_a** ≥ 0: L2 regularisation (ArtiSynth's StaticJawHyoidTongue: 0.01), with per-exciter weights
  r_j ≥ 0 (default 1); **w_d** ≥ 0: damping of the change from the previous step; ``max_jump``:
  optional bound |a_j − a_prev,j| ≤ max_jump (StaticJawHyoidTongue: 0.1).

The bounded least-squares problem is solved by SciPy's ``lsq_linear(method="bvls")``: BVLS is an
active-set method that terminates at the exact minimiser of a small dense bounded problem (like
ArtiSynth's Dantzig QP), m is small (26 for the tongue), and it needs no tuning. An unreachable
target gets the best bounded solution; its predicted miss is reported (``last["miss"]``), never NaN.

Units: SI; excitations dimensionless in [0, 1].
"""

from __future__ import annotations

import time as _time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import SuperLU

from ..errors import InputError, SimulationError
from .targets import Target


class TrackingController:
    """Computes the excitations of ``exciters`` (names; default all of the model's) each step so that
    ``targets`` (:class:`~warpskin.dynamics.targets.Target` objects) follow their trajectories.

    ``controller.step(state_in, state_out, control, dt)`` replaces ``solver.step``: it runs the
    solver's step with the controller inside it and leaves the new excitations in
    ``control.exciter_activation``. Exciters not controlled keep the values the caller sets.

    Args:
        solver: an :class:`~warpskin.dynamics.solver.ImplicitEulerSolver` (or CoupledSolver) with
            ``newton_iterations=1``; contacts must be frictionless.
        targets: tracked points with trajectories and weights.
        exciters: controlled exciter names (default: all, in model order).
        w_a: L2 regularisation weight (≥ 0; dimensionless with ``normalize``, else (m/s)²).
        exciter_weights: r_j (m,) ≥ 0 weighting the L2 and damping terms per exciter (default ones).
        w_d: damping weight on a − a_prev (≥ 0, same units as w_a).
        max_jump: largest change of an excitation per step (> 0) or None.
        chase_time: T_chase (s, > 0) or None for the step length h.
        position_error_at: "t0": v* = ṗ_target + (p_target(t0) − p(t0)) / T_chase (feed-forward and
            feedback; with T_chase = h the point lands on its target at t1) or "t1": ArtiSynth's
            v* = (p_target(t1) − p(t0)) / T_chase (no feed-forward; lags moving targets for T_chase > h).
        normalize: divide H and v̄ by ‖H‖_F (ArtiSynth's normalizeH).
        bounds: (lower, upper) excitation bounds, default (0, 1).
        initial: excitations (m,) before the first step (default zeros).
        active_set_iterations: with contacts, the most active sets tried per step (≥ 1; 1: the
            previous step's set, held).
    """

    def __init__(self, solver, targets, *, exciters=None, w_a: float = 0.01, exciter_weights=None, w_d: float = 0.0,
                 max_jump=None, chase_time=None, position_error_at: str = "t0", normalize: bool = True,
                 bounds=(0.0, 1.0), initial=None, active_set_iterations: int = 4):
        model = solver.model
        self.solver, self.model = solver, model
        if getattr(solver, "newton_iterations", 1) != 1:
            raise InputError(f"tracking: the solver must take one Newton iteration per step (newton_iterations=1, "
                             f"got {solver.newton_iterations}); H is the Jacobian of that linear step")
        if getattr(solver, "friction", 0.0) > 0:
            raise InputError("tracking: frictional contact is not supported (its response is not linearised); "
                             "use friction=0")
        if getattr(solver, "assembly", "host") == "device":
            raise InputError("tracking: the solver's assembly='device' step has no hook; use assembly='host'")
        if not len(model.exciter_names):
            raise InputError("tracking: the model has no exciters")
        names = list(model.exciter_names) if exciters is None else [str(e) for e in exciters]
        if not names:
            raise InputError("tracking: the exciter list is empty")
        for n in names:
            if n not in model.exciter_names:
                raise InputError(f"tracking: no exciter named {n!r} in the model (have {', '.join(model.exciter_names)})")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"tracking: exciter {dup[0]!r} is listed twice")
        self.exciter_names = names
        self.ex = np.array([model.exciter_names.index(n) for n in names], dtype=np.int64)
        m = len(names)
        targets = list(targets)
        if not targets:
            raise InputError("tracking: no targets")
        skins = getattr(solver, "skins", {})
        for i, t in enumerate(targets):
            if not isinstance(t, Target):
                raise InputError(f"tracking: target {i} is a {type(t).__name__}, not a warpskin Target")
            t.check(model, skins)
        self.targets = targets
        self.w_a = self._weight(w_a, "w_a")
        self.w_d = self._weight(w_d, "w_d")
        r = np.ones(m) if exciter_weights is None else np.asarray(exciter_weights, dtype=np.float64).reshape(-1)
        if r.shape != (m,):
            raise InputError(f"tracking: {r.size} exciter weights for {m} exciters")
        if not (np.isfinite(r).all() and (r >= 0).all()):
            raise InputError("tracking: exciter weights must be finite numbers >= 0")
        self.exciter_weights = r
        if max_jump is not None and not (np.isfinite(max_jump) and max_jump > 0):
            raise InputError(f"tracking: max_jump must be > 0 (or None), got {max_jump}")
        self.max_jump = None if max_jump is None else float(max_jump)
        if chase_time is not None and not (np.isfinite(chase_time) and chase_time > 0):
            raise InputError(f"tracking: chase_time must be > 0 s (or None for the step length), got {chase_time}")
        self.chase_time = None if chase_time is None else float(chase_time)
        if position_error_at not in ("t0", "t1"):
            raise InputError(f"tracking: position_error_at must be 't0' or 't1', got {position_error_at!r}")
        self.position_error_at = position_error_at
        lo, hi = (float(v) for v in bounds)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise InputError(f"tracking: bounds must be finite with lower < upper, got {bounds}")
        self.bounds = (lo, hi)
        self.normalize = bool(normalize)
        if int(active_set_iterations) != active_set_iterations or active_set_iterations < 1:
            raise InputError(f"tracking: active_set_iterations must be an integer >= 1, got {active_set_iterations}")
        self.active_set_iterations = int(active_set_iterations)
        a0 = np.zeros(m) if initial is None else np.asarray(initial, dtype=np.float64).reshape(-1)
        if a0.shape != (m,) or not np.isfinite(a0).all() or (a0 < lo).any() or (a0 > hi).any():
            raise InputError(f"tracking: initial excitations must be {m} numbers within {self.bounds}")
        self.excitations = a0.copy()
        self._initial = a0.copy()
        # point muscles (n_mus, m) and fibre bundles (n_bundles, m) driven by the controlled exciters
        self._Gm = (model.muscle_exciter_gains[:, self.ex] if model.muscles and model.muscle_exciter_gains is not None
                    else np.zeros((len(model.muscles), m)))
        self._Gb = model.exciter_gains[:, self.ex] if model.fibre_sets else np.zeros((0, m))
        #: per step: t1 (s), excitations (m,), position errors |p − p_target| (T,) m, predicted misses (T,) m
        self.times, self.history, self.errors, self.misses = [], [], [], []
        self.timings = {"controller": [], "step": []}
        self.last = {}
        self._ctx = None

    @staticmethod
    def _weight(w, name):
        w = float(w)
        if not (w >= 0) or np.isnan(w):
            raise InputError(f"tracking: {name} must be >= 0, got {w}")
        return w

    # ------------------------------------------------------------------ stepping
    def step(self, state_in, state_out, control, dt: float, *, excitations=None) -> np.ndarray:
        """One step with tracking; returns the excitations (m,) used over it. ``excitations`` (m,):
        take the controlled step with these instead of optimising (for checks of H)."""
        h = float(dt)
        if not h > 0:
            raise InputError(f"time step must be > 0 s, got {dt}")
        ea = np.asarray(control.exciter_activation, dtype=np.float64)
        if ea.shape != (len(self.model.exciter_names),):
            raise InputError(f"control.exciter_activation has {ea.size} entries; the model has "
                             f"{len(self.model.exciter_names)} exciters")
        control.exciter_activation = ea
        ea[self.ex] = self.excitations  # matrix and stiffener at a_prev (see the module docstring)
        forced = None
        if excitations is not None:
            forced = np.asarray(excitations, dtype=np.float64).reshape(-1)
            if forced.shape != (len(self.ex),) or not np.isfinite(forced).all():
                raise InputError(f"tracking: excitations must be {len(self.ex)} finite numbers")
        u_n = np.concatenate([np.asarray(state_in.node_qd, np.float64).ravel(),
                              np.asarray(state_in.body_qd, np.float64).ravel()])
        self._ctx = dict(t0=float(state_in.time), h=h, forced=forced, u_n=u_n)
        solver = self.solver
        if solver.step_hook is not None:
            raise InputError("tracking: the solver already has a step_hook")
        solver.step_hook = self._hook
        t = _time.perf_counter()
        try:
            solver.step(state_in, state_out, control, h)
        finally:
            solver.step_hook = None
        total = _time.perf_counter() - t
        if "a" not in self._ctx:
            raise SimulationError("tracking: the solver's step did not call its step_hook")
        a = self._ctx["a"]
        self.timings["controller"].append(self._ctx["time"])
        self.timings["step"].append(total - self._ctx["time"])
        self.excitations = a
        control.exciter_activation[self.ex] = a
        t1 = float(state_out.time)
        sk = getattr(state_out, "skin_points", None)
        err = np.array([np.linalg.norm(tg.position(state_out.node_q, state_out.body_q, sk) - tg.trajectory.at(t1))
                        for tg in self.targets])
        if not np.all(np.isfinite(err)):
            raise SimulationError(f"tracking: step {state_in.step}: non-finite tracking error")
        self.times.append(t1)
        self.history.append(a.copy())
        self.errors.append(err)
        self.misses.append(self.last["miss"])
        return a

    def _hook(self, *, solver, solve, A, P, ub, rhs, x, bp, bq, h, force_scale, control, step):
        t_start = _time.perf_counter()
        ctx = self._ctx
        t0 = ctx["t0"]
        body_q = np.hstack([bp, bq]) if self.model.body_count else np.zeros((0, 7))
        ndof = solver.ndof
        skin_points = {}  # only the skins that carry targets
        for name in {tg.skin_name for tg in self.targets if tg.kind == "skin"}:
            ms = solver.skins[name]
            skin_points[name] = solver._skin_points(ms, x, body_q) if hasattr(solver, "_skin_points") else ms.positions(x, body_q)
        J = sp.vstack([tg.jacobian(x, body_q, ndof) for tg in self.targets]).tocsr()
        p_now = np.concatenate([tg.position(x, body_q, skin_points) for tg in self.targets])
        p_t0 = np.concatenate([tg.trajectory.at(t0) for tg in self.targets])
        p_t1 = np.concatenate([tg.trajectory.at(t0 + h) for tg in self.targets])
        T = h if self.chase_time is None else self.chase_time
        if self.position_error_at == "t1":  # ArtiSynth: (p_target(t1) − p(t0)) / T, no feed-forward
            v_star = (p_t1 - p_now) / T
        else:  # feed-forward of the target's velocity plus feedback on the error now
            v_star = (p_t1 - p_t0) / h + (p_t0 - p_now) / T
        # the θ-method moves the points by h (θ v(t1) + (1 − θ) v(t0)): the end-of-step velocity that
        # moves them by h v* (backward Euler, θ = 1: v* itself)
        th = float(getattr(solver, "theta", 1.0))
        if th != 1.0:
            v_star = (v_star - (1.0 - th) * (J @ ctx["u_n"])) / th
        # exciter force columns and the exact force change for a new excitation vector
        B_mus, raw_mus, F_fib, raw_fib = self._force_parts(solver, x, bp, bq, control)
        a_prev = self.excitations
        F = np.zeros((ndof, len(self.ex)))
        if B_mus is not None:
            slope_m = ((raw_mus >= 0.0) & (raw_mus <= 1.0)).astype(np.float64)
            F += np.asarray((B_mus @ sp.csr_matrix(slope_m[:, None] * self._Gm)).todense())
        if F_fib is not None:
            slope_b = ((raw_fib >= 0.0) & (raw_fib <= 1.0)).astype(np.float64)
            F += F_fib @ (slope_b[:, None] * self._Gb)

        def extra(a):
            """The exact change of the muscle forces (ndof,) N from a_prev to a (net activations clamped to [0, 1])."""
            out = np.zeros(ndof)
            if B_mus is not None:
                new_raw = raw_mus + self._Gm @ (a - a_prev)
                out += B_mus @ (np.clip(new_raw, 0.0, 1.0) - np.clip(raw_mus, 0.0, 1.0))
            if F_fib is not None:
                new_raw = raw_fib + self._Gb @ (a - a_prev)
                out += F_fib @ (np.clip(new_raw, 0.0, 1.0) - np.clip(raw_fib, 0.0, 1.0))
            return out

        # responses through the step's own factorisation
        contact = getattr(solve, "contact", None)
        base = contact["base"] if contact is not None else solve
        nred = P.shape[1]
        Fred = P.T @ (force_scale * F)
        rr = P.T @ (rhs - A @ ub)
        lu = getattr(base, "__self__", None)
        forced = ctx.get("forced")
        self.last_active_set_iterations = 0
        if contact is None and isinstance(lu, SuperLU) and J.shape[0] < F.shape[1]:
            # adjoint: Zᵀ = J P A⁻¹ from 3T transposed solves, fewer than the m exciter columns
            JP = (J @ P).toarray()
            Zt = np.stack([lu.solve(np.ascontiguousarray(JP[i]), trans="T") for i in range(JP.shape[0])])
            H = Zt @ Fred
            v_pred = Zt @ rr + J @ ub
            self.last_method = "adjoint"
        else:
            z0 = base(np.zeros(nred))
            Ured = (np.stack([base(Fred[:, j]) - z0 for j in range(F.shape[1])], axis=1) if nred
                    else np.zeros((0, F.shape[1])))
            warm = getattr(solver, "_lam_warm", None)
            u_pred_red = solve(rr)  # the step at a_prev (contacts solved)
            v_pred = J @ (P @ u_pred_red + ub)
            H = np.asarray(J @ (P @ Ured))
            self.last_method = "columns"
            if contact is not None:
                solver._lam_warm = warm  # the step's own contact solve starts where it would without us
                rr_of = lambda a: rr + P.T @ (force_scale * extra(a))  # noqa: E731
                H, v_pred, a = self._contact_active_set(solver, solve, contact, J, P, ub, rr_of, Ured, H,
                                                        v_pred, v_star, a_prev, forced, warm, step)
        if contact is None:
            self._check_finite(H, v_pred, None, step)
            a = self._solve_qp(H, v_star - (v_pred - H @ a_prev), a_prev) if forced is None else forced
        v_new = v_pred + H @ (a - a_prev)  # contacts: the affine piece of the final active set, anchored there
        vbar = v_star - (v_pred - H @ a_prev)
        resid = v_star - v_new
        self.last = dict(H=H, vbar=vbar, v_star=v_star, v0=v_pred - H @ a_prev, v=v_new,
                         miss=th * h * np.array([np.linalg.norm(r) for r in np.split(resid, self._splits())]),
                         at_upper=[self.exciter_names[j] for j in np.flatnonzero(a >= self._hi(a_prev) - 1e-12)],
                         F=F)
        ctx["a"] = a
        ctx["time"] = _time.perf_counter() - t_start
        return extra(a)

    def _check_finite(self, H, v_pred, contact, step):
        if np.all(np.isfinite(H)) and np.all(np.isfinite(v_pred)):
            return
        why = ""
        if contact is not None and np.diag(contact["D"]).size and np.diag(contact["D"]).min() < 0:
            dD = np.diag(contact["D"])
            why = (f": the step's matrix is not positive definite (working-set contact {int(np.argmin(dD))} has "
                   f"N A⁻¹ Nᵀ = {dD.min():.3g} < 0)")
        raise SimulationError(f"tracking: step {step}: the step's response is not finite{why}")

    def _contact_active_set(self, solver, solve, contact, J, P, ub, rr_of, Ured, H_free, v_prev, v_star, a_prev,
                            forced, warm, step):
        """Excitations for a step with frictionless contacts, whose velocities are piecewise affine in a:
        on each active set S (contacts with a positive impulse, held closed: N_S δu = 0, δλ_S =
        −D_SS⁻¹ N_S δu with D = N A⁻¹ Nᵀ) the response is H_S = J P (U + Y_S δλ_S). Starting from the
        active set of the step at a_prev, the bounded problem is solved on the piece, the step's contact
        problem is solved again at the new a (one back-substitution and projected Gauss–Seidel) and, if its
        active set differs, the piece of that set (anchored at that a) is taken, up to
        ``active_set_iterations`` times. Of the candidates the one with the lowest cost evaluated with its
        true (contact-solved) velocities is kept. Returns (H of the piece at a, v_pred such that
        v_pred + H (a − a_prev) are the true velocities at a, a)."""
        Nred = contact["Nred"]
        NU = Nred @ Ured
        # the contact solve keeps response columns only for its working set (ContactLCP.responses computes
        # and caches any others the pieces need); a plain mapping holds them for every row
        responses = getattr(contact, "responses", None)

        def piece(S):
            if not len(S):
                return H_free
            if responses is not None:
                YS = responses(S)
                DSS = np.asarray(Nred[S] @ YS)
            else:
                YS, DSS = contact["Y"][:, S], contact["D"][np.ix_(S, S)]
            dlam = -np.linalg.lstsq(DSS, NU[S], rcond=1e-12)[0]
            return H_free + np.asarray(J @ (P @ YS)) @ dlam

        def active():
            return np.flatnonzero(np.asarray(solver.last_contacts["impulse"], dtype=np.float64) > 0.0)

        S = active()  # the step at a_prev (solved just before)
        anchor_a, anchor_v = a_prev, v_prev
        scale = None
        best = None
        for it in range(1 if forced is not None else self.active_set_iterations):
            H = piece(S)
            self._check_finite(H, anchor_v, contact, step)
            if scale is None:
                fn = float(np.linalg.norm(H))
                scale = 1.0 / fn if (self.normalize and fn > 0) else 1.0
            a = forced if forced is not None else self._solve_qp(H, v_star - (anchor_v - H @ anchor_a), a_prev)
            solver._lam_warm = warm
            u = solve(rr_of(a))
            v = J @ (P @ u + ub)
            S_new = active()
            cost = self._cost(scale, v_star - v, a, a_prev)
            if best is None or cost < best[0]:
                best = (cost, a, v, S_new)
            self.last_active_set_iterations = it + 1
            if np.array_equal(S_new, S):
                break
            S, anchor_a, anchor_v = S_new, a, v
        solver._lam_warm = warm  # the step's own contact solve starts where it would without us
        _, a, v, S = best
        H = piece(S)
        return H, v - H @ (a - a_prev), a

    def _cost(self, s, resid, a, a_prev):
        """The objective ½‖W s (v* − v)‖² + ½ w_a Σ r_j a_j² + ½ w_d Σ r_j (a_j − a_prev,j)²."""
        r = self.exciter_weights
        if self.normalize and r.sum() > 0:
            r = r / r.sum()
        w = self._row_weights()
        c = 0.5 * float(np.sum((w * s * resid) ** 2))
        if self.w_a > 0 and np.isfinite(self.w_a):
            c += 0.5 * self.w_a * float(np.sum(r * a**2))
        if self.w_d > 0 and np.isfinite(self.w_d):
            c += 0.5 * self.w_d * float(np.sum(r * (a - a_prev) ** 2))
        return c

    def _row_weights(self) -> np.ndarray:
        """The weight of every row of H (Σ dim,): each target's ``row_weights()``."""
        return np.concatenate([t.row_weights() for t in self.targets])

    def _splits(self) -> np.ndarray:
        """Row offsets splitting the stacked rows into targets."""
        return np.cumsum([t.dim for t in self.targets])[:-1]

    def _hi(self, a_prev):
        hi = np.full(len(a_prev), self.bounds[1])
        return hi if self.max_jump is None else np.minimum(hi, a_prev + self.max_jump)

    def _solve_qp(self, H, vbar, a_prev):
        """min ½‖W(v̄ − H a)‖² + ½ w_a Σ r_j a_j² + ½ w_d ‖a − a_prev‖², lo ≤ a ≤ hi (BVLS)."""
        from scipy.optimize import lsq_linear

        m = H.shape[1]
        lo = np.full(m, self.bounds[0])
        hi = self._hi(a_prev)
        if self.max_jump is not None:
            lo = np.maximum(lo, a_prev - self.max_jump)
        if np.isinf(self.w_a) or np.isinf(self.w_d):
            return np.clip(a_prev if np.isinf(self.w_d) and not np.isinf(self.w_a) else np.zeros(m), lo, hi)
        s, r = 1.0, self.exciter_weights
        if self.normalize:  # ArtiSynth's normalizeCostTerms: H, v̄ / ‖H‖_F; w_a, w_d / trace of the r_j
            fn = float(np.linalg.norm(H))
            s = 1.0 / fn if fn > 0 else 1.0
            r = r / r.sum() if r.sum() > 0 else r
        w = self._row_weights()
        rows = [w[:, None] * (s * H)]
        rhs = [w * (s * vbar)]
        if self.w_a > 0:
            rows.append(np.diag(np.sqrt(self.w_a * r)))
            rhs.append(np.zeros(m))
        if self.w_d > 0:
            rows.append(np.diag(np.sqrt(self.w_d * r)))
            rhs.append(np.sqrt(self.w_d * r) * a_prev)
        Am, bm = np.vstack(rows), np.concatenate(rhs)
        a = lo.copy()
        free = hi - lo > 1e-15
        if free.any():
            b2 = bm - Am[:, ~free] @ lo[~free]
            res = lsq_linear(Am[:, free], b2, bounds=(lo[free], hi[free]), method="bvls", tol=1e-12,
                             lsmr_tol=None, max_iter=None)
            a[free] = res.x
        a = np.clip(a, lo, hi)
        if not np.all(np.isfinite(a)):
            raise SimulationError("tracking: the excitation problem gave non-finite values")
        return a

    def _force_parts(self, solver, x, bp, bq, control):
        """Point muscles: B (ndof, n_mus) sparse, column k = ∂T_k/∂(net activation) (J_aᵀ − J_bᵀ) n_k,
        and their raw (unclamped) net activations; fibre bundles: F (ndof, n_b) forces at activation
        1 minus 0 and their raw activations."""
        import warp as wp

        from ..kernels import rigid as kr

        m = self.model
        ndof = solver.ndof
        B = raw_m = None
        if m.muscles:
            items = m.muscles
            ka, ia, la, kb, ib, lb = solver._line_ends["muscle"]
            pa, ra = solver._ends(ka, ia, la, x, bp, bq)
            pb, rb = solver._ends(kb, ib, lb, x, bp, bq)
            n = len(items)
            arr = lambda key: wp.array(np.array([float(s[key]) for s in items]), dtype=wp.float64, device="cpu")  # noqa: E731
            xa, xb = wp.array(pa, dtype=wp.vec3d, device="cpu"), wp.array(pb, dtype=wp.vec3d, device="cpu")
            law = wp.array(np.array([s.get("law", 0) for s in items], dtype=np.int32), dtype=wp.int32, device="cpu")
            Ts = []
            for val in (1.0, 0.0):
                T, dT, c = (wp.zeros(n, dtype=wp.float64, device="cpu") for _ in range(3))
                act = wp.array(np.full(n, val), dtype=wp.float64, device="cpu")
                wp.launch(kr.hill_muscle_tension, n, inputs=[xa, xb, arr("fmax"), arr("lopt"), arr("c"), act, law],
                          outputs=[T, dT, c], device="cpu")
                Ts.append(T.numpy())
            dTda = Ts[0] - Ts[1]
            d = pb - pa
            nv = d / np.linalg.norm(d, axis=1)[:, None]
            fl = dTda[:, None] * nv
            rows, cols, vals = [], [], []
            for sign, k_, i_, r_ in ((1.0, ka, ia, ra), (-1.0, kb, ib, rb)):
                nodes = np.flatnonzero(k_ == 0)
                rows.append((3 * i_[nodes][:, None] + np.arange(3)).ravel())
                cols.append(np.repeat(nodes, 3))
                vals.append((sign * fl[nodes]).ravel())
                bodies = np.flatnonzero(k_ == 1)
                if len(bodies):
                    d6 = solver.n3 + 6 * i_[bodies][:, None] + np.arange(6)
                    g = np.hstack([fl[bodies], np.cross(r_[bodies], fl[bodies])])
                    rows.append(d6.ravel())
                    cols.append(np.repeat(bodies, 6))
                    vals.append((sign * g).ravel())
            B = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(ndof, n))
            act0 = np.asarray(control.muscle_activation, dtype=np.float64)
            raw_m = act0 + m.muscle_exciter_gains @ np.asarray(control.exciter_activation, dtype=np.float64)
        F = raw_b = None
        if m.fibre_sets:
            solver._x_dev.assign(x.astype(np.float32 if m.scalar == "float32" else np.float64))
            F = np.zeros((ndof, len(m.fibre_sets)))
            for b, fs in enumerate(m.fibre_sets):
                keep = fs.act.numpy().copy()
                fv = []
                for val in (1.0, 0.0):
                    fs.f_elem.zero_()
                    fs.k_elem.zero_()
                    fs.act.fill_(val)
                    fs.eval_force_stiffness(solver._x_dev, stiffness=False)
                    fe = fs.f_elem.numpy().astype(np.float64).reshape(fs.count, fs.nn, 3)
                    idx = (3 * fs.elements_np[:, :, None] + np.arange(3)).ravel()
                    fv.append(np.bincount(idx, weights=fe.ravel(), minlength=solver.n3))
                fs.act.assign(keep)
                F[: solver.n3, b] = fv[0] - fv[1]
            raw_b = np.asarray(control.bundle_activation, dtype=np.float64) + m.exciter_gains @ np.asarray(
                control.exciter_activation, dtype=np.float64)
        return B, raw_m, F, raw_b

    # ------------------------------------------------------------------ results
    def error_summary(self) -> dict:
        """{target name: (RMS, max) position error in m over the steps so far}."""
        if not self.errors:
            return {}
        E = np.asarray(self.errors)
        return {t.name: (float(np.sqrt(np.mean(E[:, i] ** 2))), float(E[:, i].max())) for i, t in enumerate(self.targets)}

    def peak_excitations(self) -> dict:
        if not self.history:
            return {}
        A = np.asarray(self.history)
        return {n: float(A[:, j].max()) for j, n in enumerate(self.exciter_names)}

    def _table(self, t0=0.0):
        A = np.asarray(self.history).reshape(-1, len(self.exciter_names))
        return np.concatenate([[t0], self.times]), np.vstack([self._initial[None], A])

    def write_probe(self, path, t0: float = 0.0) -> str:
        """The computed excitations as an ArtiSynth numeric-probe file (like ``computedExcitations``:
        ``Linear m explicit``, a knot at t0 and at the end of each step, columns in ``exciter_names`` order)."""
        from .targets import write_probe

        times, vals = self._table(t0)
        return write_probe(path, times, vals)

    def write_csv(self, path, t0: float = 0.0) -> str:
        """The computed excitations as CSV: ``time,<exciter names>``."""
        from .targets import write_csv

        times, vals = self._table(t0)
        return write_csv(path, times, vals, self.exciter_names)

    def record(self, recorder, time: float, path: str = "tracking"):
        """``warpskin:excitations`` (m,) and ``warpskin:target_error_m`` (T,) on prim ``path``."""
        a = self.history[-1] if self.history else self.excitations
        e = self.errors[-1] if self.errors else np.zeros(len(self.targets))
        recorder.set_value(path, "excitations", np.asarray(a, np.float64), time)
        recorder.set_value(path, "target_error_m", np.asarray(e, np.float64), time)
