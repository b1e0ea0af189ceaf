"""Model building: :class:`ModelBuilder` collects FEMs, rigid bodies, joints, attachments, springs,
muscles, fibre bundles and exciters as NumPy data; :meth:`ModelBuilder.finalize` checks everything and
returns a :class:`Model` with static arrays (element data on a Warp device). ``model.state()`` gives a
:class:`State` (positions/velocities, float64 host arrays) and ``model.control()`` a :class:`Control`
(activations).

Generalised velocity layout: FEM node velocities (3 per node) then rigid-body twists (6 per body:
v of the body origin, ω, both world). A body's frame origin is its centre of mass.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from . import fem as femgeo
from .materials import material_row
from .rigid import KinematicPath, mesh_mass_properties, quat_normalize, quat_to_matrix

BODY_DYNAMIC, BODY_KINEMATIC, BODY_FIXED = "dynamic", "kinematic", "fixed"
JOINT_KINDS = ("fixed", "spherical", "revolute", "planar")


@dataclass
class FemHandle:
    """What :meth:`ModelBuilder.add_fem` returns: global node ids and (kind, index) of each element."""

    name: str
    node_offset: int
    node_count: int
    kind: str  # "tet" or "hex"
    element_offset: int  # into the model's tet or hex list
    element_count: int

    def nodes(self, local=None) -> np.ndarray:
        local = np.arange(self.node_count) if local is None else np.asarray(local, dtype=np.int64)
        if local.size and (local.min() < 0 or local.max() >= self.node_count):
            raise InputError(f"FEM {self.name!r}: node ids out of range 0..{self.node_count - 1}")
        return local + self.node_offset


@dataclass
class _Body:
    name: str
    mass: float
    inertia: np.ndarray
    position: np.ndarray
    quat: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    kind: str
    path: KinematicPath | None
    linear_damping: float
    angular_damping: float
    mesh_local: np.ndarray | None = None  # mesh points in the body frame (for output)


@dataclass
class _Point:
    """A point on a node ("node", i), on a body ("body", b, local (3,)) or fixed in the world ("world", p)."""

    kind: str
    index: int
    local: np.ndarray


@dataclass
class Model:
    """Static description of a simulation (see module docstring). Built by :class:`ModelBuilder`."""

    device: object
    scalar: str
    gravity: np.ndarray
    # FEM
    node_rest: np.ndarray  # (n, 3) m
    node_mass: np.ndarray  # (n,) kg lumped
    node_alpha: np.ndarray  # (n,) Rayleigh mass coefficient (1/s)
    consistent_mass: object  # scipy CSR (3n, 3n) or None (lumped)
    element_sets: list  # ElementSet per kind present
    element_beta: list  # per set (m,) Rayleigh stiffness coefficient (s)
    fems: list
    fibre_sets: list  # ElementSet (fibre only) per bundle
    bundle_names: list
    exciter_names: list
    exciter_gains: np.ndarray  # (n_bundles, n_exciters)
    # rigid bodies
    bodies: list
    joints: list
    # attachments: node -> ("world",) / ("body", b, local) / ("element", set, e, N (nn,))
    attachments: dict
    springs: list
    muscles: list
    muscle_exciter_gains: np.ndarray = None  # (n_muscles, n_exciters)
    #: optional callable(model, control) -> bool, run before each step; True when it changed the element
    #: materials (the solver then refactorises a frozen matrix)
    stiffening: object = None
    #: per element set (m,) int8 hard-incompressibility method (0 off, 1 element, 2 nodal)
    element_incomp: list = None

    @property
    def node_count(self) -> int:
        return len(self.node_rest)

    @property
    def body_count(self) -> int:
        return len(self.bodies)

    @property
    def dof_count(self) -> int:
        return 3 * self.node_count + 6 * self.body_count

    def state(self) -> "State":
        nb = self.body_count
        s = State(
            node_q=self.node_rest.copy(), node_qd=np.zeros_like(self.node_rest),
            body_q=np.zeros((nb, 7)), body_qd=np.zeros((nb, 6)))
        for i, b in enumerate(self.bodies):
            s.body_q[i, :3] = b.position
            s.body_q[i, 3:] = b.quat
            s.body_qd[i, :3] = b.velocity
            s.body_qd[i, 3:] = b.omega
        return s

    def control(self) -> "Control":
        return Control(muscle_activation=np.zeros(len(self.muscles)),
                       bundle_activation=np.zeros(len(self.fibre_sets)),
                       exciter_activation=np.zeros(len(self.exciter_names)))

    def bundle(self, name: str) -> int:
        if name not in self.bundle_names:
            raise InputError(f"no muscle bundle named {name!r} (have {', '.join(self.bundle_names)})")
        return self.bundle_names.index(name)

    def exciter(self, name: str) -> int:
        if name not in self.exciter_names:
            raise InputError(f"no exciter named {name!r} (have {', '.join(self.exciter_names)})")
        return self.exciter_names.index(name)


@dataclass
class State:
    """Positions and velocities (float64 host arrays). ``node_q``/``node_qd`` (n, 3) m, m/s;
    ``body_q`` (nb, 7) = position (m) + quaternion (x, y, z, w); ``body_qd`` (nb, 6) = (v, ω) world."""

    node_q: np.ndarray
    node_qd: np.ndarray
    body_q: np.ndarray
    body_qd: np.ndarray
    time: float = 0.0
    step: int = 0

    def copy(self) -> "State":
        return State(self.node_q.copy(), self.node_qd.copy(), self.body_q.copy(), self.body_qd.copy(), self.time,
                     self.step)

    def body_rotation(self, b: int) -> np.ndarray:
        return quat_to_matrix(self.body_q[b, 3:])

    def body_point(self, b: int, local) -> np.ndarray:
        """World position (m) of a point given in body b's frame."""
        return self.body_q[b, :3] + self.body_rotation(b) @ np.asarray(local, dtype=np.float64)


@dataclass
class Control:
    """The inputs of a step. Activations in [0, 1]: ``muscle_activation`` (muscles,), point-to-point
    muscles; ``bundle_activation`` (bundles,), FEM bundles, direct; ``exciter_activation`` (exciters,),
    each drives its muscles and bundles with gains. Loads: ``generalized_forces`` (ndof,) N for node
    dofs and N / N·m for body twists (linear first), added to the step's forces (``None``: none);
    ``skin_forces`` {skin name: (V, 3) N} and ``marker_forces`` {skin name: (k, 3) N}, forces on skin
    vertices and markers (used by :class:`~warpskin.coupling.CoupledSolver`). ``extra``: a dict for
    anything else a caller wants to carry.

    Setting any other attribute raises :class:`InputError` (a misspelt ``generalised_forces`` would
    otherwise be ignored silently)."""

    muscle_activation: np.ndarray
    bundle_activation: np.ndarray
    exciter_activation: np.ndarray
    extra: dict = field(default_factory=dict)
    generalized_forces: np.ndarray | None = None
    skin_forces: dict | None = None
    marker_forces: dict | None = None

    def __setattr__(self, name, value):
        if name not in type(self).__dataclass_fields__:
            import difflib

            known = list(type(self).__dataclass_fields__)
            close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise InputError(f"Control has no attribute {name!r}{hint} (known: {', '.join(known)})")
        object.__setattr__(self, name, value)


class ModelBuilder:
    """Collects a model as NumPy data. All positions in metres, SI units throughout."""

    def __init__(self, *, gravity=(0.0, 0.0, -9.81)):
        self.gravity = np.asarray(gravity, dtype=np.float64).reshape(3)
        self._nodes = []  # list of (n,3) arrays
        self._node_count = 0
        self._mass_mode = []
        self._fems: list[FemHandle] = []
        self._elements = {"tet": [], "hex": []}  # lists of dict(elements, material rows, density, beta)
        self._elem_count = {"tet": 0, "hex": 0}
        self._alpha = []
        self._bodies: list[_Body] = []
        self._joints = []
        self._attach = {}
        self._springs = []
        self._muscles = []
        self._bundles = []
        self._exciters = []

    # ---------------- FEM ----------------
    def add_fem(self, nodes, elements, material, *, density: float, rayleigh=(0.0, 0.0), mass: str = "lumped",
                name: str | None = None, incompressibility: str = "off") -> FemHandle:
        """Add an FEM: ``nodes`` (n, 3) m, ``elements`` (m, 4) tets or (m, 8) VTK hexes (0-based, local),
        ``material`` one material or a list per element, ``density`` kg/m³, Rayleigh (α 1/s, β s),
        ``mass`` "lumped" (row sums of the consistent mass), "equal" (each node ρ V_e / nn of every element,
        ArtiSynth's lumping) or "consistent", ``incompressibility`` hard volume constraints "off" (default),
        "element" (hexes), "nodal" (tets) or "auto" (ArtiSynth's choice by element type; see
        :mod:`warpskin.dynamics.incompressibility`). Refuses inverted/degenerate elements, naming them."""
        from .incompressibility import resolve_method

        name = name or f"fem{len(self._fems)}"
        nodes, elements = femgeo.check_elements(nodes, elements, f"FEM {name!r}")
        incomp = resolve_method(incompressibility, "tet" if elements.shape[1] == 4 else "hex", f"FEM {name!r}")
        try:
            density = float(density)
        except (TypeError, ValueError):
            raise InputError(f"FEM {name!r}: density must be a number (kg/m^3), got {density!r}") from None
        if not (np.isfinite(density) and density > 0):
            raise InputError(f"FEM {name!r}: density must be finite and > 0 kg/m^3, got {density}")
        if mass not in ("lumped", "equal", "consistent"):
            raise InputError(f"FEM {name!r}: mass must be 'lumped', 'equal' or 'consistent', got {mass!r}")
        alpha, beta = (float(v) for v in rayleigh)
        if not (np.isfinite(alpha) and np.isfinite(beta)) or alpha < 0 or beta < 0:
            raise InputError(f"FEM {name!r}: Rayleigh coefficients must be >= 0, got {rayleigh}")
        grad, wdet, shape = femgeo.element_quadrature(nodes, elements, f"FEM {name!r}")
        m = len(elements)
        if isinstance(material, (list, tuple)):
            if len(material) != m:
                raise InputError(f"FEM {name!r}: {len(material)} materials for {m} elements")
            rows = np.stack([material_row(mt) for mt in material])
        else:
            rows = np.repeat(material_row(material)[None], m, axis=0)
        kind = "tet" if elements.shape[1] == 4 else "hex"
        h = FemHandle(name, self._node_count, len(nodes), kind, self._elem_count[kind], m)
        self._elements[kind].append(dict(elements=elements + self._node_count, grad=grad, wdet=wdet, shape=shape,
                                         mat=rows, density=float(density), beta=beta, mass=mass, fem=len(self._fems),
                                         incomp=incomp))
        self._nodes.append(nodes)
        self._alpha.append(np.full(len(nodes), alpha))
        self._node_count += len(nodes)
        self._elem_count[kind] += m
        self._fems.append(h)
        return h

    def add_kinematic_nodes(self, nodes, *, name: str | None = None) -> FemHandle:
        """Add nodes (n, 3) m whose motion is prescribed, not simulated (ArtiSynth's non-dynamic FEM
        nodes, e.g. the kinematic soft palate): no elements, no mass, eliminated from the system like
        fixed nodes. A :class:`~warpskin.coupling.PrescribedNodes` given to the
        :class:`~warpskin.coupling.CoupledSolver` moves them and gives them their velocities (ū), so
        they act as moving masters of skins and contacts; without one they stay at rest."""
        name = name or f"fem{len(self._fems)}"
        X = np.asarray(nodes, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 3 or not np.isfinite(X).all():
            raise InputError(f"kinematic nodes {name!r}: expected a finite (n, 3) array, got shape {X.shape}")
        h = FemHandle(name, self._node_count, len(X), "tet", self._elem_count["tet"], 0)
        self._nodes.append(X.copy())
        self._alpha.append(np.zeros(len(X)))
        self._node_count += len(X)
        self._fems.append(h)
        self.fix_nodes(h.nodes())
        return h

    # ---------------- rigid bodies ----------------
    def add_body(self, *, mass=None, inertia=None, mesh=None, density=None, position=None, orientation=(0, 0, 0, 1),
                 velocity=(0, 0, 0), angular_velocity=(0, 0, 0), kind: str = BODY_DYNAMIC, path=None,
                 linear_damping: float = 0.0, angular_damping: float = 0.0, name: str | None = None) -> int:
        """Add a rigid body; returns its index. Either ``mesh`` (closed TriMesh in world coordinates at the
        initial pose) + ``density`` (kg/m³), or ``mass`` (kg) + ``inertia`` (3, 3) about the COM in the
        body frame (kg m²) + ``position`` (COM, m). ``kind``: "dynamic", "kinematic" (``path``: a
        :class:`KinematicPath` or a function t -> (p, q)) or "fixed". Damping coefficients in 1/s."""
        name = name or f"body{len(self._bodies)}"
        if kind not in (BODY_DYNAMIC, BODY_KINEMATIC, BODY_FIXED):
            raise InputError(f"body {name!r}: kind must be dynamic, kinematic or fixed, got {kind!r}")
        q = quat_normalize(orientation)
        mesh_local = None
        if mesh is not None:
            if density is None:
                raise InputError(f"body {name!r}: a mesh needs a density (kg/m^3)")
            mass, com, I_world = mesh_mass_properties(mesh, density)
            R = quat_to_matrix(q)
            inertia = R.T @ I_world @ R
            if position is None:
                position = com
            elif np.linalg.norm(np.asarray(position) - com) > 1e-9 * max(1.0, np.abs(com).max()):
                raise InputError(f"body {name!r}: position must be the mesh's centre of mass {com.tolist()} (or omitted)")
            mesh_local = (mesh.points - com) @ R
        if mass is None or inertia is None:
            if kind == BODY_DYNAMIC:
                raise InputError(f"body {name!r}: give mesh+density or mass+inertia")
            mass, inertia = 1.0, np.eye(3)
        inertia = np.asarray(inertia, dtype=np.float64)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if not (np.isfinite(mass) and mass > 0) or inertia.shape != (3, 3) or not np.isfinite(inertia).all():
            raise InputError(f"body {name!r}: mass must be finite and > 0 (got {mass}) and inertia finite"
                             + (f" (density {density})" if density is not None else ""))
        if mass <= 0 or inertia.shape != (3, 3) or np.any(np.linalg.eigvalsh(0.5 * (inertia + inertia.T)) <= 0):
            raise InputError(f"body {name!r}: mass must be > 0 and inertia a positive definite 3x3 matrix")
        if kind == BODY_KINEMATIC:
            if path is None:
                raise InputError(f"kinematic body {name!r} needs a path (KinematicPath or function t -> (p, q))")
            if not isinstance(path, KinematicPath):
                path = KinematicPath(path)
        if kind == BODY_KINEMATIC and position is None and mesh is None:
            # a kinematic body starts where its path says, not at the origin
            p0, q0 = path.pose(0.0)
            position = np.asarray(p0, dtype=np.float64)
            q = quat_normalize(q0)
        pos = np.zeros(3) if position is None else np.asarray(position, dtype=np.float64).reshape(3)
        self._bodies.append(_Body(name, float(mass), inertia, pos, q, np.asarray(velocity, float).reshape(3),
                                  np.asarray(angular_velocity, float).reshape(3), kind, path,
                                  float(linear_damping), float(angular_damping), mesh_local))
        return len(self._bodies) - 1

    def _check_body(self, b, what, allow_world=True):
        if allow_world and b in (-1, None):
            return -1
        if not (0 <= int(b) < len(self._bodies)):
            raise InputError(f"{what}: unknown body index {b} ({len(self._bodies)} bodies)")
        return int(b)

    def add_joint(self, kind: str, body_a: int, body_b: int = -1, *, anchor, axis=(0, 0, 1), limits=None) -> int:
        """Joint between ``body_a`` and ``body_b`` (-1 = world) at the world point ``anchor`` (m).
        ``axis``: hinge axis (revolute) or plane normal (planar), world, at the current pose.
        ``limits``: (lower, upper) revolute angle (rad) about the axis, 0 at the current pose."""
        if limits is not None:
            if kind != "revolute":
                raise InputError(f"{kind} joint: only revolute joints take limits")
            lo, hi = (float(v) for v in limits)
            if not lo <= 0.0 <= hi:
                raise InputError(f"revolute limits {limits} must satisfy lower <= 0 <= upper (0 = current pose)")
            limits = (lo, hi)
        if kind not in JOINT_KINDS:
            raise InputError(f"joint kind must be one of {JOINT_KINDS}, got {kind!r}")
        a = self._check_body(body_a, f"{kind} joint", allow_world=False)
        b = self._check_body(body_b, f"{kind} joint")
        axis = np.asarray(axis, dtype=np.float64).reshape(3)
        if np.linalg.norm(axis) == 0:
            raise InputError(f"{kind} joint: axis must be non-zero")
        self._joints.append(dict(kind=kind, a=a, b=b, anchor=np.asarray(anchor, float).reshape(3),
                                 axis=axis / np.linalg.norm(axis), limits=limits))
        return len(self._joints) - 1

    # ---------------- attachments ----------------
    def _check_nodes(self, nodes, what):
        nodes = np.atleast_1d(np.asarray(nodes, dtype=np.int64))
        if nodes.size and (nodes.min() < 0 or nodes.max() >= self._node_count):
            bad = nodes[(nodes < 0) | (nodes >= self._node_count)][0]
            raise InputError(f"{what}: unknown node id {bad} ({self._node_count} nodes)")
        for n in nodes:
            if int(n) in self._attach:
                raise InputError(f"{what}: node {n} is already attached ({self._attach[int(n)][0]})")
        return nodes

    def fix_nodes(self, nodes):
        """Fix nodes (global ids) in space (attached to the world)."""
        for n in self._check_nodes(nodes, "fix_nodes"):
            self._attach[int(n)] = ("world",)

    def attach_nodes_to_body(self, nodes, body: int):
        """Attach nodes rigidly to a body at their current positions (eliminated, not penalised)."""
        b = self._check_body(body, "attach_nodes_to_body", allow_world=False)
        for n in self._check_nodes(nodes, "attach_nodes_to_body"):
            self._attach[int(n)] = ("body", b)

    def attach_nodes_to_fem(self, nodes, fem: FemHandle):
        """Embed nodes in the elements of another FEM that contain them (natural coordinates at rest)."""
        self._attach_embedded = getattr(self, "_attach_embedded", [])
        for n in self._check_nodes(nodes, "attach_nodes_to_fem"):
            if fem.node_offset <= n < fem.node_offset + fem.node_count:
                raise InputError(f"attach_nodes_to_fem: node {n} belongs to FEM {fem.name!r} itself")
            self._attach[int(n)] = ("element", fem)

    # ---------------- springs and muscles ----------------
    def point(self, kind: str, index: int = -1, local=(0, 0, 0)) -> _Point:
        """A spring/muscle end: point("node", i), point("body", b, local offset (m)), point("world", p=local)."""
        if kind == "node":
            if not 0 <= index < self._node_count:
                raise InputError(f"point: unknown node id {index}")
        elif kind == "body":
            self._check_body(index, "point", allow_world=False)
        elif kind != "world":
            raise InputError(f"point kind must be node, body or world, got {kind!r}")
        return _Point(kind, int(index), np.asarray(local, dtype=np.float64).reshape(3))

    def add_spring(self, a: _Point, b: _Point, *, stiffness: float, rest_length: float | None = None,
                   damping: float = 0.0) -> int:
        """Axial spring T = k (l − l0) + c l̇ (N; k N/m, c N s/m); l0 defaults to the initial length."""
        if stiffness < 0 or damping < 0:
            raise InputError("spring stiffness and damping must be >= 0")
        self._springs.append(dict(a=a, b=b, k=float(stiffness), rest=rest_length, c=float(damping)))
        return len(self._springs) - 1

    def add_muscle(self, a: _Point, b: _Point, *, max_force: float, optimal_length: float | None = None,
                   damping: float = 0.0, law: str = "hill", name: str | None = None) -> int:
        """Hill-type point-to-point muscle: T = F_max (a f_L(l/l_opt) + f_P(l/l_opt)) + c l̇, with
        f_L = exp(−((l̃−1)/0.45)²), f_P = (exp(4(l̃−1)/0.6) − 1)/(e⁴ − 1) for l̃ > 1. Returns the index
        into ``control.muscle_activation``. ``law="constant"``: T = F_max a (ArtiSynth ConstantAxialMuscle)."""
        if max_force <= 0:
            raise InputError(f"muscle {name!r}: max_force must be > 0 N")
        if law not in ("hill", "constant"):
            raise InputError(f"muscle {name!r}: law must be 'hill' or 'constant', got {law!r}")
        self._muscles.append(dict(a=a, b=b, fmax=float(max_force), lopt=optimal_length, c=float(damping),
                                  law=0 if law == "hill" else 1, name=name or f"muscle{len(self._muscles)}"))
        return len(self._muscles) - 1

    def add_bundle(self, fem: FemHandle, elements, directions, *, max_stress: float = 3.0e5,
                   passive=(0.05, 6.6, 1.4), name: str | None = None) -> int:
        """FEM muscle bundle: ``elements`` (k,) local element ids of ``fem``, fibre ``directions`` (k, 3)
        (or (3,)) in the rest configuration. Active nominal stress a σ_max f_L(λ) plus passive
        σ_max P1 (exp(P2 (λ−1)) − 1) for 1 < λ < λ* (linear beyond). Returns the bundle index."""
        el = np.atleast_1d(np.asarray(elements, dtype=np.int64))
        name = name or f"bundle{len(self._bundles)}"
        if el.size == 0 or el.min() < 0 or el.max() >= fem.element_count:
            raise InputError(f"bundle {name!r}: element ids must be in 0..{fem.element_count - 1}")
        d = np.asarray(directions, dtype=np.float64)
        d = np.broadcast_to(d, (len(el), 3)).copy()
        nrm = np.linalg.norm(d, axis=1)
        if np.any(nrm == 0):
            raise InputError(f"bundle {name!r}: element {el[np.argmax(nrm == 0)]} has a zero fibre direction")
        self._bundles.append(dict(fem=fem, elements=el, dirs=d / nrm[:, None], smax=float(max_stress),
                                  passive=tuple(float(v) for v in passive), name=name))
        return len(self._bundles) - 1

    def add_exciter(self, name: str, bundles=(), gains=None, *, muscles=(), muscle_gains=None) -> int:
        """An exciter drives several bundles (indices) with gains (default 1), and optionally point
        muscles (indices) with ``muscle_gains``, from one control value; net activations are clamped to [0, 1]."""
        bundles = [int(b) for b in bundles]
        muscles = [int(k) for k in muscles]
        for k in muscles:
            if not 0 <= k < len(self._muscles):
                raise InputError(f"exciter {name!r}: unknown muscle {k}")
        mg = np.ones(len(muscles)) if muscle_gains is None else np.asarray(muscle_gains, dtype=np.float64)
        for b in bundles:
            if not 0 <= b < len(self._bundles):
                raise InputError(f"exciter {name!r}: unknown bundle {b}")
        gains = np.ones(len(bundles)) if gains is None else np.asarray(gains, dtype=np.float64)
        self._exciters.append(dict(name=name, bundles=bundles, gains=gains, muscles=muscles, muscle_gains=mg))
        return len(self._exciters) - 1

    # ---------------- finalize ----------------
    def finalize(self, device="cpu", *, scalar: str = "float32") -> Model:
        from ..device import resolve_device
        from .fem import ElementSet

        dev = resolve_device(device)
        nodes = np.concatenate(self._nodes) if self._nodes else np.zeros((0, 3))
        n = len(nodes)
        node_mass = np.zeros(n)
        sets, betas, incomp = [], [], []
        cm_rows, cm_cols, cm_vals = [], [], []
        kind_data = {}
        for kind in ("tet", "hex"):
            parts = self._elements[kind]
            if not parts:
                continue
            el = np.concatenate([p["elements"] for p in parts])
            grad = np.concatenate([p["grad"] for p in parts])
            wdet = np.concatenate([p["wdet"] for p in parts])
            mat = np.concatenate([p["mat"] for p in parts])
            shape = parts[0]["shape"]
            rho = np.concatenate([np.full(len(p["elements"]), p["density"]) for p in parts])
            beta = np.concatenate([np.full(len(p["elements"]), p["beta"]) for p in parts])
            equal = np.concatenate([np.full(len(p["elements"]), p["mass"] == "equal") for p in parts])
            node_mass += femgeo.lumped_mass(el, wdet, shape, rho, n, equal=equal)
            cons = np.concatenate([np.full(len(p["elements"]), p["mass"] == "consistent") for p in parts])
            if cons.any():
                Me = femgeo.consistent_mass_blocks(el[cons], wdet[cons], shape, rho[cons])
                ec = el[cons]
                nn = ec.shape[1]
                for i in range(3):
                    cm_rows.append((3 * np.repeat(ec, nn, axis=1) + i).ravel())
                    cm_cols.append((3 * np.tile(ec, (1, nn)) + i).ravel())
                    cm_vals.append(Me.reshape(len(ec), -1).ravel())
            sets.append(ElementSet(el, grad, wdet, mat, device=dev, scalar=scalar))
            betas.append(beta)
            incomp.append(np.concatenate([np.full(len(p["elements"]), p["incomp"], np.int8) for p in parts]))
            kind_data[kind] = (el, grad, wdet, shape)
        consistent = None
        if cm_rows:
            import scipy.sparse as sp

            consistent = sp.coo_matrix((np.concatenate(cm_vals), (np.concatenate(cm_rows), np.concatenate(cm_cols))),
                                       shape=(3 * n, 3 * n)).tocsr()
            # nodes of lumped FEMs keep their lumped mass on the diagonal
            lumped_nodes = np.ones(n, bool)
            for kind, parts in self._elements.items():
                for p in parts:
                    if p["mass"] == "consistent":
                        lumped_nodes[np.unique(p["elements"])] = False
            dm = np.repeat(np.where(lumped_nodes, node_mass, 0.0), 3)
            consistent = (consistent + sp.diags(dm)).tocsr()
        massless = np.flatnonzero(node_mass <= 0)
        massless = [int(k) for k in massless if int(k) not in self._attach]
        if massless:
            raise InputError(f"node {massless[0]} belongs to no element (zero mass); remove it or attach it")
        # bundles: one fibre-only element set each
        fibre_sets, bnames = [], []
        for bd in self._bundles:
            fem = bd["fem"]
            el, grad, wdet, _ = kind_data[fem.kind]
            idx = fem.element_offset + bd["elements"]
            par = np.tile(np.array([bd["smax"], *bd["passive"]]), (len(idx), 1))
            fs = ElementSet(el[idx], grad[idx], wdet[idx], np.zeros((len(idx), 8)), bd["dirs"], par, device=dev,
                            scalar=scalar)
            fs.elastic = False
            fs.global_index = idx
            fibre_sets.append(fs)
            bnames.append(bd["name"])
        gains = np.zeros((len(self._bundles), len(self._exciters)))
        for j, ex in enumerate(self._exciters):
            for b, g in zip(ex["bundles"], ex["gains"]):
                gains[b, j] += g
        mgains = np.zeros((len(self._muscles), len(self._exciters)))
        for j, ex in enumerate(self._exciters):
            np.add.at(mgains[:, j], np.asarray(ex["muscles"], dtype=np.int64), ex["muscle_gains"])
        # attachments: resolve bodies' local offsets and embedded natural coordinates
        attachments = {}
        for nd, spec in self._attach.items():
            if spec[0] == "body":
                b = self._bodies[spec[1]]
                local = quat_to_matrix(b.quat).T @ (nodes[nd] - b.position)
                attachments[nd] = ("body", spec[1], local)
            elif spec[0] == "element":
                attachments[nd] = self._embed(nd, nodes[nd], spec[1], kind_data)
            else:
                attachments[nd] = ("world",)
        for nd, spec in attachments.items():
            if spec[0] == "element" and any(attachments.get(int(m), ("",))[0] == "element" for m in spec[2]):
                raise InputError(f"node {nd} is embedded in an element whose nodes are themselves attached "
                                 f"(chained attachments are not supported)")
        springs = [self._resolve_spring(s, nodes) for s in self._springs]
        muscles = [self._resolve_spring(m, nodes) for m in self._muscles]
        for m in muscles:
            if m["lopt"] is None:
                m["lopt"] = m["l_init"]
        for s in springs:
            if s["rest"] is None:
                s["rest"] = s["l_init"]
        return Model(
            device=dev, scalar=scalar, gravity=self.gravity.copy(), node_rest=nodes, node_mass=node_mass,
            node_alpha=np.concatenate(self._alpha) if self._alpha else np.zeros(0), consistent_mass=consistent,
            element_sets=sets, element_beta=betas, fems=list(self._fems), fibre_sets=fibre_sets, bundle_names=bnames,
            exciter_names=[e["name"] for e in self._exciters], exciter_gains=gains, bodies=list(self._bodies),
            joints=self._resolve_joints(), attachments=attachments, springs=springs, muscles=muscles,
            muscle_exciter_gains=mgains, element_incomp=incomp)

    def _point_world(self, p: _Point, nodes):
        if p.kind == "node":
            return nodes[p.index]
        if p.kind == "body":
            b = self._bodies[p.index]
            return b.position + quat_to_matrix(b.quat) @ p.local
        return p.local

    def _resolve_spring(self, s, nodes):
        s = dict(s)
        s["l_init"] = float(np.linalg.norm(self._point_world(s["a"], nodes) - self._point_world(s["b"], nodes)))
        if s["l_init"] == 0 and s.get("rest") is None:
            raise InputError("spring/muscle ends coincide: give a rest/optimal length")
        return s

    def _resolve_joints(self):
        out = []
        for j in self._joints:
            a, b = j["a"], j["b"]
            Ba = self._bodies[a]
            Ra = quat_to_matrix(Ba.quat)
            ja = dict(kind=j["kind"], a=a, b=b, limits=j["limits"])
            ja["ra"] = Ra.T @ (j["anchor"] - Ba.position)
            ja["axis_a"] = Ra.T @ j["axis"]
            if b >= 0:
                Bb = self._bodies[b]
                Rb = quat_to_matrix(Bb.quat)
                ja["rb"] = Rb.T @ (j["anchor"] - Bb.position)
                ja["axis_b"] = Rb.T @ j["axis"]
                ja["qrel"] = _quat_rel(Ba.quat, Bb.quat)
            else:
                ja["rb"] = j["anchor"].copy()
                ja["axis_b"] = j["axis"].copy()
                ja["qrel"] = _quat_rel(Ba.quat, np.array([0, 0, 0, 1.0]))
            out.append(ja)
        return out

    def _embed(self, nd, x, fem: FemHandle, kind_data):
        el, _, _, _ = kind_data[fem.kind]
        sub = el[fem.element_offset: fem.element_offset + fem.element_count]
        nodes_all = np.concatenate(self._nodes)
        # the containing element by the embedding's point-in-element search (not only the nearest centroids)
        from ..skinning.embedding import embed_points

        ee, NN, dist = embed_points(np.asarray(x, np.float64)[None], nodes_all, sub)
        e, N = fem.element_offset + int(ee[0]), NN[0]
        if dist[0] > 1e-8:
            raise InputError(f"node {nd} at {x.tolist()} lies outside FEM {fem.name!r} (nearest element "
                             f"{e - fem.element_offset}, {dist[0]:.3g} m away)")
        return ("element", fem.kind, el[e].copy(), N)


def _quat_rel(qa, qb):
    from .rigid import quat_mul

    return quat_mul(qa * np.array([-1, -1, -1, 1.0]), qb)  # qa⁻¹ qb

