"""The ArtiSynth hex tongue (HexTongueDemo / StaticJawHyoidTongue) as a warpskin dynamics model.

``build_tongue(data)`` takes the data folder (or an already parsed :class:`warpskin.io.artisynth.Tongue`)
and builds, in SI units:

* 948 nodes (946 mesh nodes + 2 styloid nodes) at the rest posture, 740 trilinear hexes, Mooney–Rivlin
  C10 = 1037 Pa, C20 = 486 Pa, κ = 10 370 Pa (κ/2 V0 (V/V0 − 1)² per element), hard incompressibility
  (ArtiSynth's AUTO → one volume constraint per element), ρ = 1040 kg/m³, Rayleigh α = 40 1/s,
  β = 0.03 s, gravity −z;
* jaw (59) and hyoid (56) attached nodes and the 2 styloid nodes fixed (the airway demo makes the jaw
  and hyoid non-dynamic);
* the 21 bundles as line muscles (``HexLineMuscles``): every fibre segment is a constant-force axial
  muscle T = F_max · a between two nodes, F_max distributed from ``MuscleMaxForce.txt`` by
  :func:`warpskin.io.artisynth.segment_max_forces`;
* the exciters (11 bilateral + the ``.art`` files): ``control.exciter_activation[model.exciter("GGP")]``;
* activation stiffening: each element's C10, C20, κ × (1 + 9 a), a = clamped sum of the net bundle
  excitations of the bundles listing the element;
* as ArtiSynth's code (``fidelity="artisynth"``): the bulk term on the element's mean dilatation, masses
  ρ V_e / 8 per node, fibre forces distributed on the tongue.node geometry, gravity 9.8 m/s²
  (``stiffening_lag=True``: stiffened with the previous step's excitations, as ArtiSynth's stiffener).

Axes are ArtiSynth's: +x posterior (so anterior motion is −x), +z superior, y lateral.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .materials import MooneyRivlinMaterial
from .model import Model, ModelBuilder


#: ArtiSynth's BadinJawHyoid: Trapezoidal integrator, 5 ms maximum step (data README 4.5)
TONGUE_INTEGRATOR = "trapezoidal"
TONGUE_DT = 0.005


@dataclass
class TongueModel:
    """What :func:`build_tongue` returns: the dynamics ``model``, the parsed ``tongue`` data, the fixed
    nodes, and ``segment_offsets`` (n_bundles + 1,) giving each bundle's range of point muscles."""

    model: Model
    tongue: object
    fixed_nodes: np.ndarray
    segment_offsets: np.ndarray
    jaw_on_body: bool = False

    def artisynth_state(self, jaw_pose: str = "code"):
        """The model's state at ArtiSynth's t = 0 in the airway demos: every node at the rest posture
        except the jaw- and hyoid-attached ones, which sit where ArtiSynth's attachments put them
        (:func:`artisynth_initial_positions`), zero velocities. Only for a tongue whose jaw nodes are
        fixed (``build_tongue(jaw_body=None)``)."""
        if self.jaw_on_body:
            raise InputError("TongueModel.artisynth_state: the jaw nodes are attached to a body here; move the"
                             " body instead (only the fixed-jaw tongue of build_tongue(jaw_body=None) is supported)")
        s = self.model.state()
        n = len(self.tongue.rest_points)
        s.node_q[:n] = artisynth_initial_positions(self.tongue, jaw_pose)
        return s


#: ArtiSynth's gravity (dynjaw JawModel: 9.8 m/s² × 1000 in mm; MechModel's default (0, 0, −9.8))
TONGUE_GRAVITY = (0.0, 0.0, -9.8)


def build_tongue(data, *, device="cpu", scalar: str = "float32", gravity=TONGUE_GRAVITY,
                 stiffening: bool = True, exciter_files: bool = True, incompressibility: str = "auto",
                 jaw_body=None, extend=None, fidelity: str = "artisynth", bulk: str | None = None,
                 stiffening_lag: bool = False) -> TongueModel:
    """Build the tongue model from the airway data folder ``data`` (path) or a parsed ``Tongue``.

    ``incompressibility``: hard volume constraints, ArtiSynth's AUTO by default (element constraints on
    this all-hex mesh, data README 4.5); "off" leaves the penalty bulk term κ/2 (J−1)² alone. ArtiSynth
    steps this model with the trapezoidal integrator at 5 ms (``TONGUE_INTEGRATOR``, ``TONGUE_DT``).
    ``jaw_body``: keyword arguments of :meth:`ModelBuilder.add_body` (e.g. a kinematic jaw with a
    ``path``); the jaw-attached nodes are then attached to that body (body 0) instead of fixed.
    ``extend(builder)``, if given, adds further parts (e.g. the soft palate's kinematic nodes) after
    the tongue, before the model is finalised.

    ``fidelity="artisynth"`` (default) reproduces what ArtiSynth's code does beyond the published
    parameters (docs/dynamics.md, "What ArtiSynth does"): the bulk term on each element's mean dilatation
    (its soft ELEMENT incompressibility: with the hard constraints on, the material is then purely
    deviatoric), nodal masses ρ V_e / 8 per node and the fibres' maximum forces distributed on the
    tongue.node geometry (``setVolumeDepMaxForce`` runs before the rest posture is set).
    ``fidelity="previous"`` gives the model as it was before these (per-Gauss-point bulk, row-sum
    masses, forces on the rest geometry). ``bulk`` ("element" or "gauss") overrides the fidelity's bulk
    term alone (:class:`MooneyRivlinMaterial` ``bulk``).

    ``stiffening_lag=True`` stiffens each step with the excitations of the step before, as ArtiSynth's
    stiffener does (it runs before the step's input probes are applied): use it when the caller sets
    each step's own excitations before the step (a replayed probe). :class:`TrackingController` already
    sets the previous step's excitations before the step (its module docstring), so it needs the
    default False."""
    if fidelity not in ("artisynth", "previous"):
        raise InputError(f"build_tongue: fidelity must be 'artisynth' or 'previous', got {fidelity!r}")
    art_like = fidelity == "artisynth"
    from ..io import artisynth as art

    tongue = art.load_tongue(data, exciter_files=exciter_files) if isinstance(data, (str, os.PathLike)) else data
    mat = tongue.material
    b = ModelBuilder(gravity=gravity)
    fem = b.add_fem(tongue.rest_points, tongue.hexes,
                    MooneyRivlinMaterial(C10=mat.c10, C01=mat.c01, C20=mat.c20, C11=mat.c11, C02=mat.c02,
                                         kappa=mat.kappa, bulk=bulk or ("element" if art_like else "gauss")),
                    density=mat.density, rayleigh=(mat.rayleigh_alpha, mat.rayleigh_beta), name="tongue",
                    incompressibility=incompressibility, mass="equal" if art_like else "lumped")
    on_jaw = [] if jaw_body is None else [tongue.jaw_nodes]
    fixed = np.unique(np.concatenate([tongue.hyoid_nodes, tongue.styloid_nodes]
                                     + ([] if on_jaw else [tongue.jaw_nodes]))).astype(np.int64)
    b.fix_nodes(fem.nodes(fixed))
    if jaw_body is not None:
        b.attach_nodes_to_body(fem.nodes(np.asarray(tongue.jaw_nodes, dtype=np.int64)), b.add_body(**jaw_body))
    forces, _ = art.segment_max_forces(tongue, tongue.node_file_points if art_like else None)
    offsets = [0]
    for bundle, fseg in zip(tongue.bundles, forces):
        for (n0, n1), fmax in zip(bundle.segments, fseg):
            b.add_muscle(b.point("node", int(fem.nodes([n0])[0])), b.point("node", int(fem.nodes([n1])[0])),
                         max_force=float(fmax), law="constant", name=f"{bundle.name}/{n0}-{n1}")
        offsets.append(offsets[-1] + len(bundle.segments))
    mats = art.exciter_matrices(tongue)
    for j, ex in enumerate(tongue.exciters):
        col = mats["fibre"][:, j]
        nz = np.flatnonzero(col)
        b.add_exciter(ex.name, muscles=nz, muscle_gains=col[nz])
    if extend is not None:
        extend(b)
    model = b.finalize(device, scalar=scalar)
    if stiffening:
        model.stiffening = _Stiffener(model, tongue, mats["bundle"], mat.stiffening_gain, lag=stiffening_lag)
    return TongueModel(model, tongue, fixed, np.asarray(offsets), jaw_on_body=jaw_body is not None)


#: ArtiSynth's tongueBackward (BadinJawHyoidTongue.addTongueToJaw): +2 mm in x after the scale to mm
TONGUE_BACKWARD = np.array([2.0e-3, 0.0, 0.0])


def artisynth_initial_positions(tongue, jaw_pose: str = "code") -> np.ndarray:
    """(948, 3) m node positions of ArtiSynth's airway tongue at t = 0, from a parsed ``Tongue``.

    ``BadinJawHyoidTongue.build`` attaches the 59 jaw and 56 hyoid nodes to their bodies in the
    tongue.node geometry (+2 mm in x, :data:`TONGUE_BACKWARD`), with the jaw frame at its mesh's centre
    of mass; ``attach()`` then moves the jaw to ``jawRestPose_symmetric`` and sets every node, attached
    or not, to ``tongue_rest_il01.txt``, resetting the rest positions. The attachments' local positions
    are not updated, so ``MechSystemBase.initialize`` → ``updatePosState`` → ``updateAttachmentPos``
    puts the attached nodes back at their attachment positions: the hyoid (not moved) ones at
    tongue.node + 2 mm, 0.10 mm (mean) / 0.24 mm (max) from the rest file, the jaw ones at R·x + t with
    (R, t) of :func:`warpskin.io.artisynth_airway.jaw_rest_transform` (``jaw_pose`` "code": the
    teeth-smoothed mesh's centre of mass, as the code runs, 0.74 mm from the rest file; "tongue": the
    centre the rest file fits, which reproduces it to 1e-7 m). All other nodes (and the styloid ones)
    stay at the rest posture, so the tongue starts slightly strained against its rest configuration."""
    from ..io.artisynth_airway import jaw_rest_transform

    R, t = jaw_rest_transform(jaw_pose)
    q = np.array(tongue.rest_points, dtype=np.float64, copy=True)
    attached = np.asarray(tongue.node_file_points, dtype=np.float64) + TONGUE_BACKWARD
    hy = np.asarray(tongue.hyoid_nodes, dtype=np.int64)
    jw = np.asarray(tongue.jaw_nodes, dtype=np.int64)
    q[hy] = attached[hy]
    q[jw] = attached[jw] @ R.T + t
    return q


class _Stiffener:
    """ArtiSynth's FemMuscleStiffener: C10, C20, κ of each element × (1 + gain · a_e).

    With ``lag`` the activations a_e are those of the previous call: ArtiSynth's
    ``BadinJawHyoidTongue.advance`` / ``HexTongueDemo.advance`` call ``updateElemStiffnesses`` before
    ``RootModel.advance`` applies the step's input probes and controllers (at t1), so each step is
    stiffened with the excitations of the step before. The first call after construction or
    :meth:`reset` uses its own excitations (the exciters already hold them when the run starts, as when
    they are set before pressing play), or those given to ``reset(initial)``: a probe-driven ArtiSynth run
    starts from the exciters' initial values (probes are applied only at step ends, ``RootModel.initialize``
    applies none), e.g. ``reset(np.zeros(n_exciters))`` for the swallow replay. Call :meth:`reset`
    before a new run from rest on the same model."""

    def __init__(self, model, tongue, bundle_gains, gain, lag=False):
        self.es = model.element_sets[0]
        self.base = self.es.mat_np.copy()
        inc = np.zeros((len(tongue.hexes), len(tongue.bundles)))
        for i, bd in enumerate(tongue.bundles):
            inc[bd.elements, i] = 1.0
        self.incidence, self.bundle_gains, self.gain = inc, bundle_gains, float(gain)
        self.last = None
        self.lag = bool(lag)
        self._pending = None

    def reset(self, initial=None):
        """A new run starts: the first step is stiffened with ``initial`` (n_exciters,) excitations, or with
        its own if None."""
        self._pending = None if initial is None else np.asarray(initial, dtype=np.float64).copy()

    def __call__(self, model, control):
        u = np.asarray(control.exciter_activation, dtype=np.float64).copy()
        if self.lag:
            u, self._pending = (u if self._pending is None else self._pending), u
        net_bundle = np.clip(self.bundle_gains @ u, 0.0, 1.0)
        a = np.clip(self.incidence @ net_bundle, 0.0, 1.0)
        if self.last is not None and np.array_equal(a, self.last):
            return False
        self.last = a
        rows = self.base.copy()
        s = 1.0 + self.gain * a
        rows[:, 1] *= s  # C10
        rows[:, 3] *= s  # C20
        rows[:, 6] *= s  # kappa
        self.es.set_material_rows(rows)
        return True
