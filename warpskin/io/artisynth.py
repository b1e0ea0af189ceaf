"""Loader for the ArtiSynth upper-airway data folder (see its README), in SI units (m, kg, s, N, Pa).

``load_tongue(folder)`` builds the hex tongue: rest geometry from ``tongue/tongue_rest_il01.txt``
(mm → m, 948 nodes: 946 mesh nodes + 2 fixed styloid nodes), hexes from ``tongue/tongue.elem`` in
VTK order, the 21 muscle bundles (element lists from ``CreateMuscles.mac`` and fascicles from
``Fibers.mac``), maximum forces, the 11 bilateral exciters plus the 15 ``.art`` exciters, the jaw
and hyoid attachment node lists and the material constants. The rest of the folder (rigid meshes,
airway skin, soft palate, probes) is read by the other ``load_*``/``read_*`` functions here.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .ansys import read_ansys
from .apdl import read_create_muscles, read_fibers
from .volume import hex_volumes, hex_volumes_trilinear

#: ANSYS nodes that stand for the two styloid points in Fibers.mac → ArtiSynth node index
STYLOID_FIBRE_NODES = {4042: 946, 4037: 947}
#: the two styloid nodes appended to the 946 mesh nodes (index 946 at y > 0, 947 at y < 0), metres,
#: in the tongue.node frame (before the +2 mm x shift)
STYLOID_POINTS = np.array([[0.14984029, 0.035891287, 0.125], [0.14984029, -0.035891287, 0.125]])
#: ArtiSynth's "tongueBackward" translation of the node-file geometry, metres
TONGUE_NODE_SHIFT = np.array([0.002, 0.0, 0.0])
#: order of the 11 bilateral exciters and the bundle indices each drives (HexTongueDemo)
BILATERAL_EXCITERS = [
    ("GGP", (0, 1)), ("GGM", (2, 3)), ("GGA", (4, 5)), ("STY", (6, 7)), ("GH", (8, 9)), ("MH", (10, 11)),
    ("HG", (12, 13)), ("VERT", (14, 15)), ("TRANS", (16, 17)), ("IL", (18, 19)), ("SL", (20,)),
]
#: nodes named in HexTongueDemo
NAMED_NODES = {"tip": 919, "top": 869, "base": 927}
#: midsagittal surface nodes of the (disabled) tracking controller, front to back
MIDSAGITTAL_NODES = np.array([926, 919, 912, 873, 869, 908, 859, 927, 928, 846, 847])


@dataclass
class TongueMaterial:
    """Tongue material of ``HexTongueDemo.setTongueProperties`` (documented defaults, SI units).

    Mooney–Rivlin W = C10 (I1 − 3) + C20 (I1 − 3)² (+ C01, C11, C02 terms, all zero) with a bulk term
    κ/2 (J − 1)²; Rayleigh damping C = α M + β K; activation stiffening multiplies C10, C20 and κ by
    1 + ``stiffening_gain`` · a with a the clamped sum of bundle excitations of the element.
    """

    c10: float = 1037.0  # Pa
    c20: float = 486.0  # Pa
    c01: float = 0.0  # Pa
    c11: float = 0.0  # Pa
    c02: float = 0.0  # Pa
    kappa: float = 10370.0  # Pa (10 · C10)
    density: float = 1040.0  # kg/m³
    rayleigh_alpha: float = 40.0  # 1/s (mass term)
    rayleigh_beta: float = 0.03  # s (stiffness term)
    stiffening_gain: float = 9.0  # s = 1 + 9 a
    max_step: float = 0.01  # s, ArtiSynth's maximum step for the tongue


@dataclass
class MuscleBundle:
    """One muscle bundle.

    ``elements`` (k,) int32: 0-based hex indices in ``CreateMuscles.mac`` expansion order (the
    element descriptors ``b/<i>/e/<k>``); ``fascicles``: list of (m_j,) int32 node-index polylines;
    ``segments`` (s, 2) int32: consecutive node pairs, fascicle by fascicle (the fibres
    ``b/<i>/f/<k>``); ``segment_fascicle`` (s,) int32; ``max_force`` in N: this bundle's share of
    ``MuscleMaxForce.txt`` (half of the muscle value for an ``_L``/``_R`` bundle).
    """

    name: str
    elements: np.ndarray
    fascicles: list
    max_force: float = 0.0
    segments: np.ndarray = field(init=False)
    segment_fascicle: np.ndarray = field(init=False)

    def __post_init__(self):
        self.elements = np.asarray(self.elements, dtype=np.int32)
        self.fascicles = [np.asarray(f, dtype=np.int32) for f in self.fascicles]
        segs = [np.stack([f[:-1], f[1:]], axis=1) for f in self.fascicles]
        self.segments = (np.concatenate(segs) if segs else np.zeros((0, 2))).astype(np.int32)
        self.segment_fascicle = np.concatenate(
            [np.full(len(f) - 1, j, np.int32) for j, f in enumerate(self.fascicles)]
        ) if self.fascicles else np.zeros(0, np.int32)

    @property
    def muscle(self) -> str:
        """Muscle name without the side suffix (``GGP_L`` → ``GGP``)."""
        return re.sub(r"_[LR]$", "", self.name)


@dataclass
class ExciterTarget:
    """One exciter target: a whole bundle (``kind="bundle"``, ``index=-1``), the ``index``-th element
    descriptor (``"element"``) or the ``index``-th fibre segment (``"fibre"``) of bundle ``bundle``."""

    bundle: int
    kind: str = "bundle"
    index: int = -1
    gain: float = 1.0


@dataclass
class Exciter:
    """A muscle exciter: one control value in [0, 1] drives all ``targets``; ``source`` is
    ``"bilateral"`` or the ``.art`` file it came from."""

    name: str
    targets: list
    source: str = "bilateral"


@dataclass
class Tongue:
    """The ArtiSynth hex tongue in SI units.

    ``rest_points`` (948, 3) m from the rest file (world frame; rows 946, 947 are the styloid nodes);
    ``node_file_points`` (948, 3) m from ``tongue.node`` plus the styloid points, in the node-file
    frame (ArtiSynth shifts these by ``TONGUE_NODE_SHIFT`` before replacing them with the rest file);
    ``hexes`` (740, 8) int32, VTK order, positive volume at rest; ``element_ids`` (740,) ANSYS ids;
    ``styloid_nodes`` (2,) fixed in space; ``jaw_nodes`` (59,), ``hyoid_nodes`` (56,) int32 nodes
    attached to those bodies; ``bundles`` (21); ``exciters`` (11 bilateral then the ``.art`` files in
    sorted file-name order); ``material``; ``named_nodes`` {tip, top, base}.
    """

    rest_points: np.ndarray
    node_file_points: np.ndarray
    hexes: np.ndarray
    element_ids: np.ndarray
    styloid_nodes: np.ndarray
    jaw_nodes: np.ndarray
    hyoid_nodes: np.ndarray
    bundles: list
    exciters: list
    material: TongueMaterial = field(default_factory=TongueMaterial)
    named_nodes: dict = field(default_factory=lambda: dict(NAMED_NODES))
    folder: str = ""

    @property
    def n_nodes(self) -> int:
        return len(self.rest_points)

    @property
    def n_mesh_nodes(self) -> int:
        """Nodes used by the hexes (946); the styloid nodes follow them."""
        return self.n_nodes - len(self.styloid_nodes)

    @property
    def fixed_nodes(self) -> np.ndarray:
        """Nodes fixed in space: the styloid nodes."""
        return self.styloid_nodes

    @property
    def attached_nodes(self) -> np.ndarray:
        """Jaw, hyoid and styloid nodes (sorted): all nodes held in the airway demo (117)."""
        return np.unique(np.concatenate([self.jaw_nodes, self.hyoid_nodes, self.styloid_nodes]))

    def bundle_index(self, name: str) -> int:
        for i, b in enumerate(self.bundles):
            if b.name == name:
                return i
        raise InputError(f"no tongue bundle named {name!r}; bundles are {[b.name for b in self.bundles]}")

    def exciter(self, name: str) -> Exciter:
        for e in self.exciters:
            if e.name == name:
                return e
        raise InputError(f"no tongue exciter named {name!r}; exciters are {[e.name for e in self.exciters]}")

    def hex_volumes(self, points: np.ndarray | None = None, method: str = "tets") -> np.ndarray:
        """Signed hex volumes (740,) in m³ at ``points`` (default: rest): ``method="tets"`` the 6-tet
        decomposition about the 0–6 diagonal (the README's figures), ``"trilinear"`` the exact volume
        of the trilinear element (what FEM quadrature integrates; differs by up to 21 % per element
        here because many hexes are warped, 0.006 % in total)."""
        p = self.rest_points if points is None else points
        if method == "tets":
            return hex_volumes(p, self.hexes)
        if method == "trilinear":
            return hex_volumes_trilinear(p, self.hexes)
        raise InputError(f"volume method must be 'tets' or 'trilinear', got {method!r}")


# --- small text files ----------------------------------------------------------------------------

def _need_file(path):
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    return path


def read_point_list(path, *, scale: float = 1.0, count: int | None = None) -> np.ndarray:
    """Rows of ``x y z`` (n, 3) float64 × ``scale``; InputError naming file and line if malformed."""
    path = _need_file(path)
    pts = []
    with open(path, "r", encoding="latin-1") as f:
        for lineno, line in enumerate(f, 1):
            s = line.split()
            if not s:
                continue
            if len(s) != 3:
                raise InputError(f"{path}:{lineno}: expected 3 numbers (x y z), got {len(s)}")
            try:
                pts.append([float(v) for v in s])
            except ValueError:
                raise InputError(f"{path}:{lineno}: non-numeric value in {line.strip()!r}") from None
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 3) * scale
    if count is not None and len(p) != count:
        raise InputError(f"{path}: {len(p)} points; expected {count}")
    if not np.isfinite(p).all():
        raise InputError(f"{path}: non-finite coordinates")
    return p


def read_int_list(path, *, n_max: int | None = None) -> np.ndarray:
    """Whitespace-separated integers (k,) int32; each must lie in [0, n_max) if given."""
    path = _need_file(path)
    out = []
    with open(path, "r", encoding="latin-1") as f:
        for lineno, line in enumerate(f, 1):
            for tok in line.split():
                try:
                    v = int(tok)
                except ValueError:
                    raise InputError(f"{path}:{lineno}: {tok!r} is not an integer") from None
                if v < 0 or (n_max is not None and v >= n_max):
                    raise InputError(f"{path}:{lineno}: node index {v} outside 0..{(n_max or 1) - 1}")
                out.append(v)
    if not out:
        raise InputError(f"{path}: no integers")
    a = np.asarray(out, dtype=np.int32)
    if len(np.unique(a)) != len(a):
        raise InputError(f"{path}: node index {int(a[np.nonzero(np.bincount(a) > 1)[0][0]])} is listed twice")
    return a


def read_max_forces(path) -> dict:
    """``MuscleMaxForce.txt``: lines ``NAME value``; returns {muscle name: force in N}."""
    path = _need_file(path)
    out = {}
    with open(path, "r", encoding="latin-1") as f:
        for lineno, line in enumerate(f, 1):
            s = line.split()
            if not s:
                continue
            if len(s) != 2:
                raise InputError(f"{path}:{lineno}: expected 'NAME value', got {line.strip()!r}")
            try:
                v = float(s[1])
            except ValueError:
                raise InputError(f"{path}:{lineno}: force {s[1]!r} is not a number") from None
            if not np.isfinite(v) or v < 0:
                raise InputError(f"{path}:{lineno}: force {v} must be finite and non-negative")
            if s[0] in out:
                raise InputError(f"{path}:{lineno}: muscle {s[0]} listed twice")
            out[s[0]] = v
    return out


_TARGET = re.compile(r"^b/(\d+)(?:/([ef])/(\d+))?$")


def read_exciter_file(path) -> Exciter:
    """An ArtiSynth ``MuscleExciter`` ``.art`` file: ``[ targets=[ b/<i>/e/<k> | b/<i>/f/<k> | b/<i> ... ]
    [gains=[...]] name="..." ]``. Indices are 0-based as written (checked by :func:`load_tongue`)."""
    path = _need_file(path)
    with open(path, "r", encoding="latin-1") as f:
        lines = f.read().splitlines()
    if not lines or "MuscleExciter" not in lines[0]:
        raise InputError(f"{path}:1: expected the class name artisynth.core.mechmodels.MuscleExciter")
    targets, gains, name = [], None, None
    mode = None
    for lineno, line in enumerate(lines[1:], 2):
        s = line.strip()
        m = re.search(r'name\s*=\s*"([^"]*)"', s)
        if m:
            name = m.group(1)
            s = s[: m.start()] + s[m.end():]
        if "targets=[" in s.replace(" ", ""):
            mode = "t"
            s = re.sub(r".*targets\s*=\s*\[", "", s)
        elif "gains=[" in s.replace(" ", ""):
            mode = "g"
            gains = []
            s = re.sub(r".*gains\s*=\s*\[", "", s)
        for tok in s.replace("[", " ").split():
            if tok == "]":
                mode = None
                continue
            closing = tok.endswith("]")
            tok = tok.rstrip("]")
            if tok:
                if mode == "t":
                    mt = _TARGET.match(tok)
                    if not mt:
                        raise InputError(f"{path}:{lineno}: target {tok!r} is not b/<i>, b/<i>/e/<k> or b/<i>/f/<k>")
                    kind = {"e": "element", "f": "fibre", None: "bundle"}[mt.group(2)]
                    targets.append(ExciterTarget(int(mt.group(1)), kind, int(mt.group(3)) if mt.group(3) else -1))
                elif mode == "g":
                    try:
                        gains.append(float(tok))
                    except ValueError:
                        raise InputError(f"{path}:{lineno}: gain {tok!r} is not a number") from None
                else:
                    raise InputError(f"{path}:{lineno}: unexpected token {tok!r}")
            if closing:
                mode = None
    if not targets:
        raise InputError(f"{path}: no targets")
    if gains is not None:
        if len(gains) != len(targets):
            raise InputError(f"{path}: {len(gains)} gains for {len(targets)} targets")
        for t, g in zip(targets, gains):
            t.gain = g
    if name is None:
        name = os.path.splitext(os.path.basename(path))[0]
    return Exciter(name, targets, source=path)


# --- the tongue ------------------------------------------------------------------------------------

def _fibre_node(k: int, n_mesh: int, path: str, where: str) -> int:
    if k in STYLOID_FIBRE_NODES:
        return STYLOID_FIBRE_NODES[k]
    if not 1 <= k <= n_mesh:
        raise InputError(f"{path}: {where} uses unknown node id {k} (mesh ids are 1..{n_mesh}, styloid 4037/4042)")
    return k - 1


def load_tongue(folder, *, exciter_files: bool = True) -> Tongue:
    """Build the ArtiSynth hex tongue from the airway data ``folder`` (SI units; see :class:`Tongue`).

    Raises :class:`InputError` naming the file (and line) for missing or malformed files, element
    ids that are not hexes of ``tongue.elem``, fibre nodes that are not mesh or styloid nodes,
    exciter targets outside their bundle and attachment nodes outside the mesh.
    """
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: ArtiSynth airway data folder not found")
    td = os.path.join(folder, "tongue")
    node_path = os.path.join(td, "tongue.node")
    mesh = read_ansys(node_path, os.path.join(td, "tongue.elem"), scale=1.0, orient=False, name="tongue")
    n_mesh = len(mesh.points)
    if set(mesh.cells) != {"hexahedron"}:
        raise InputError(f"{td}/tongue.elem: expected hexahedra only, got {sorted(mesh.cells)}")
    if not np.array_equal(mesh.node_ids, np.arange(1, n_mesh + 1)):
        raise InputError(f"{node_path}: node ids must run 1..{n_mesh} without gaps (ArtiSynth index = id - 1)")
    hexes = mesh.hexes
    eids = mesh.cell_ids["hexahedron"]
    order = np.argsort(eids, kind="stable")
    hexes, eids = hexes[order], eids[order]
    if not np.array_equal(eids, np.arange(1, len(eids) + 1)):
        raise InputError(f"{td}/tongue.elem: element ids must run 1..{len(eids)} without gaps")
    node_file = np.vstack([mesh.points, STYLOID_POINTS])
    n = len(node_file)
    rest = read_point_list(os.path.join(td, "tongue_rest_il01.txt"), scale=1e-3, count=n)
    vol = hex_volumes(rest, hexes)
    if (vol <= 0).any():
        i = int(np.nonzero(vol <= 0)[0][0])
        raise InputError(f"{td}/tongue_rest_il01.txt: hex element {i + 1} has non-positive rest volume {vol[i]:.3g} m^3")

    cm_path = os.path.join(td, "CreateMuscles.mac")
    comps = read_create_muscles(cm_path)
    fib_path = os.path.join(td, "Fibers.mac")
    fibres = read_fibers(fib_path, n_muscles=len(comps))
    forces = read_max_forces(os.path.join(td, "MuscleMaxForce.txt"))
    names = [c[0] for c in comps]
    bundles = []
    for m, ((name, elist, lineno), fasc) in enumerate(zip(comps, fibres)):
        bad = [e for e in elist if not 1 <= e <= len(eids)]
        if bad:
            raise InputError(f"{cm_path}:{lineno}: component {name} lists element id {bad[0]}, not in tongue.elem")
        fl = [[_fibre_node(k, n_mesh, fib_path, f"FIBER(*,{f + 1},{m + 1})") for k in ids] for f, ids in enumerate(fasc)]
        muscle = re.sub(r"_[LR]$", "", name)
        if muscle not in forces:
            raise InputError(f"{td}/MuscleMaxForce.txt: no maximum force for muscle {muscle} (bundle {name})")
        paired = muscle != name and (muscle + "_L" in names and muscle + "_R" in names)
        bundles.append(MuscleBundle(name, np.asarray(elist) - 1, fl, forces[muscle] * (0.5 if paired else 1.0)))

    exciters = []
    for ename, idx in BILATERAL_EXCITERS:
        if max(idx) >= len(bundles):
            raise InputError(f"{cm_path}: exciter {ename} needs bundle {max(idx)}, only {len(bundles)} bundles")
        exciters.append(Exciter(ename, [ExciterTarget(i) for i in idx]))
    ex_dir = os.path.join(td, "exciters")
    if exciter_files and os.path.isdir(ex_dir):
        for fn in sorted(os.listdir(ex_dir)):
            if not fn.endswith(".art"):
                continue
            ex = read_exciter_file(os.path.join(ex_dir, fn))
            for t in ex.targets:
                if not 0 <= t.bundle < len(bundles):
                    raise InputError(f"{ex.source}: target bundle {t.bundle} does not exist ({len(bundles)} bundles)")
                b = bundles[t.bundle]
                size = {"element": len(b.elements), "fibre": len(b.segments), "bundle": 1}[t.kind]
                if t.kind != "bundle" and not 0 <= t.index < size:
                    raise InputError(f"{ex.source}: target b/{t.bundle}/{t.kind[0]}/{t.index} outside bundle"
                                     f" {b.name} ({size} {t.kind}s)")
            exciters.append(ex)

    jaw = read_int_list(os.path.join(td, "jawAttachmentsStephanie.txt"), n_max=n_mesh)
    hyoid = read_int_list(os.path.join(td, "hyoidAttachmentsPartial.txt"), n_max=n_mesh)
    both = np.intersect1d(jaw, hyoid)
    if len(both):
        raise InputError(f"{td}: node {int(both[0])} is attached to both the jaw and the hyoid")
    return Tongue(
        rest_points=rest, node_file_points=node_file, hexes=np.ascontiguousarray(hexes, np.int32),
        element_ids=eids, styloid_nodes=np.array([n_mesh, n_mesh + 1], np.int32), jaw_nodes=jaw,
        hyoid_nodes=hyoid, bundles=bundles, exciters=exciters, folder=folder,
    )


def segment_max_forces(tongue: Tongue, points: np.ndarray | None = None, volume_method: str = "trilinear"):
    """Maximum force (N) of every fibre segment, distributed as ArtiSynth's ``setVolumeDepMaxForce``
    with scaleByFascicle (README 4.6).

    For each segment, V is the total volume of the bundle's elements that contain both end nodes,
    or, if there are none, the mean volume of the bundle's elements that contain the first node;
    forces ∝ V are then scaled so that the sum over fascicles of each fascicle's largest segment
    force equals the bundle's ``max_force``. Element volumes are taken at ``points`` (default rest)
    with ``volume_method`` ("trilinear": exact element volumes as FEM quadrature gives them, the
    default; "tets": 6-tet decomposition). Returns (list of (s_b,) float64 arrays in N, list of
    (s_b,) bool "used the fallback").
    """
    vol = tongue.hex_volumes(points, method=volume_method)
    forces, fallback = [], []
    for b in tongue.bundles:
        elems = tongue.hexes[b.elements]  # (k, 8)
        f = np.empty(len(b.segments))
        fb = np.zeros(len(b.segments), bool)
        for s, (n0, n1) in enumerate(b.segments):
            has0 = (elems == n0).any(1)
            both = has0 & (elems == n1).any(1)
            if both.any():
                f[s] = vol[b.elements[both]].sum()
            elif has0.any():
                f[s] = vol[b.elements[has0]].mean()
                fb[s] = True
            else:
                raise InputError(f"bundle {b.name}: fibre segment {s} (nodes {n0}, {n1}) touches none of"
                                 " the bundle's elements; cannot distribute its maximum force")
        peak = sum(f[b.segment_fascicle == j].max() for j in range(len(b.fascicles)))
        forces.append(f * (b.max_force / peak))
        fallback.append(fb)
    return forces, fallback


def exciter_matrices(tongue: Tongue):
    """Linear maps from exciter values u (n_exciters,) to what they drive, as dense float64 arrays.

    Returns a dict with ``"bundle"`` (n_bundles, n_exciters): gain of each exciter on each whole
    bundle; ``"fibre"`` (n_segments, n_exciters): gain on each fibre segment, with segments of all
    bundles stacked in bundle order (offsets in ``"segment_offsets"`` (n_bundles + 1,)), counting
    both direct fibre targets and whole-bundle targets; ``"element"`` (n_descriptors, n_exciters):
    gain on each element descriptor, stacked likewise (offsets ``"element_offsets"``), counting
    direct and whole-bundle targets. How excitations combine (ArtiSynth sums them and clamps the
    net excitation to [0, 1]) is the simulator's business.
    """
    nb, ne = len(tongue.bundles), len(tongue.exciters)
    so = np.concatenate([[0], np.cumsum([len(b.segments) for b in tongue.bundles])])
    eo = np.concatenate([[0], np.cumsum([len(b.elements) for b in tongue.bundles])])
    B = np.zeros((nb, ne))
    F = np.zeros((so[-1], ne))
    E = np.zeros((eo[-1], ne))
    for j, ex in enumerate(tongue.exciters):
        for t in ex.targets:
            if t.kind == "bundle":
                B[t.bundle, j] += t.gain
                F[so[t.bundle]:so[t.bundle + 1], j] += t.gain
                E[eo[t.bundle]:eo[t.bundle + 1], j] += t.gain
            elif t.kind == "fibre":
                F[so[t.bundle] + t.index, j] += t.gain
            else:
                E[eo[t.bundle] + t.index, j] += t.gain
    return {"bundle": B, "fibre": F, "element": E, "segment_offsets": so, "element_offsets": eo}


@dataclass
class AirwayData:
    """Everything the airway skinning demos load, in SI units: the tongue, the rigid bodies
    ({name: RigidMesh}), the airway skin, the soft palate (None if not requested), the 11-point
    centreline (11, 3) m and the list of skin masters in the demo's order."""

    tongue: Tongue
    rigid: dict
    skin: object
    soft_palate: object
    centreline: np.ndarray
    skin_masters: list


def load_airway(folder, *, demo: str = "skin", jaw_pose: str = "tongue") -> AirwayData:
    """Load the airway data folder for ``demo`` "skin" (AirwaySkinDemo: soft palate, pharynx as
    the palate body) or "xsection" (AirwayXsectionDemo: no soft palate, badinpalate_morphed)."""
    if demo not in ("skin", "xsection"):
        raise InputError(f"demo must be 'skin' or 'xsection', got {demo!r}")
    masters = SKIN_DEMO_MASTERS if demo == "skin" else XSECTION_DEMO_MASTERS
    rigid = load_rigid_meshes(folder, [m for m in masters if m in RIGID_MESH_FILES] + ["hyoid"], jaw_pose=jaw_pose)
    return AirwayData(
        tongue=load_tongue(folder), rigid=rigid, skin=load_airway_skin(folder),
        soft_palate=load_soft_palate(folder) if demo == "skin" else None,
        centreline=airway_centreline(), skin_masters=list(masters),
    )


# the rest of the data folder (rigid meshes, skin, centreline, soft palate, probes)
from .artisynth_airway import (  # noqa: E402,F401
    CENTRELINE_ANGLES_DEG, JAW_REST_ROTATION, JAW_REST_TRANSLATION, RIGID_MESH_FILES, SKIN_DEMO_MASTERS,
    XSECTION_DEMO_MASTERS, NumericProbe, RigidMesh, SoftPalate, SoftPalateMaterial, airway_centreline,
    centreline_planes, jaw_rest_transform, load_airway_skin, load_rigid_meshes, load_soft_palate,
    read_numeric_probe, read_posture_bin,
)
