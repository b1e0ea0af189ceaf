"""SPH liquid: neighbour search, kernels, hydrostatics, boundaries and bad input (Warp CPU device)."""

import math

import numpy as np
import pytest

from warpskin.errors import InputError, MeshError
from warpskin.io.trimesh import TriMesh
from warpskin.sph import (
    DFSPHSolver, FluidParams, MeshBoundary, NeighborGrid, WCSPHSolver, box_mesh, seed_box, seed_mesh, sphere_mesh,
)


def cubic_w_ref(r, H):
    """Cubic spline in support-radius form, written out independently (Monaghan 1992, 3-D)."""
    h = H / 2.0
    q = r / h  # q in [0, 2]
    sigma = 1.0 / (math.pi * h**3)
    w = np.where(q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2.0, 0.25 * (2.0 - q) ** 3, 0.0))
    return sigma * w


def brute_pairs(q, p, radius, period=None):
    d = q[:, None, :] - p[None, :, :]
    if period is not None:
        L = np.asarray(period, float)
        per = L > 0
        d[..., per] -= L[per] * np.round(d[..., per] / L[per])
    r = np.linalg.norm(d, axis=2)
    return r


def tank_case(dx):
    """A 6 × 8 × 4 cm closed box and a block of liquid filling its lower 5 cm (cell centres)."""
    return seed_box((dx / 2,) * 3, (0.06 - dx / 2, 0.05, 0.04 - dx / 2), dx), box_mesh((0, 0, 0), (0.06, 0.08, 0.04), spacing=dx)


@pytest.mark.parametrize("period", [None, (0.06, 0.0, 0.05)])
def test_hashgrid_neighbours_equal_brute_force(wp, period):
    rng = np.random.default_rng(1)
    if period is None:
        pts = rng.uniform(-0.05, 0.03, (700, 3))  # mostly negative coordinates (warp#1256)
    else:
        pts = rng.uniform(0.0, 1.0, (700, 3)) * np.array([0.06, 0.08, 0.05]) - np.array([0.0, 0.04, 0.0])
    qs = np.concatenate([pts[:200], rng.uniform(-0.06, 0.04, (100, 3))])
    if period is not None:  # periodic queries must lie in the periodic box (the solver wraps positions)
        qs[:, 0] = np.mod(qs[:, 0], 0.06)
        qs[:, 2] = np.mod(qs[:, 2], 0.05)
    radius = 0.011
    P = wp.array(pts.astype(np.float32), dtype=wp.vec3)
    Q = wp.array(qs.astype(np.float32), dtype=wp.vec3)
    grid = NeighborGrid(P, radius, period=period)
    grid.build()
    offsets, ids = grid.lists(Q)
    r = brute_pairs(qs.astype(np.float32).astype(np.float64), pts.astype(np.float32).astype(np.float64), radius, period)
    checked = 0
    for i in range(len(qs)):
        got = set(ids[offsets[i]:offsets[i + 1]].tolist())
        want = set(np.nonzero(r[i] < radius)[0].tolist())
        ambiguous = set(np.nonzero(np.abs(r[i] - radius) < 1e-6)[0].tolist())  # float32 ties
        assert got - ambiguous == want - ambiguous, f"query {i}"
        assert len(got) == offsets[i + 1] - offsets[i], "duplicates in a neighbour list"
        checked += len(want)
    assert checked > 1000  # the test exercised many pairs


def test_density_matches_float64_reference(wp):
    """Warp summation density (fluid + periodic images) against a float64 NumPy sum of the cubic spline."""
    rng = np.random.default_rng(2)
    dx, L = 0.01, 0.06
    x = seed_box((0, 0, 0), (L, L, L), dx) + rng.normal(0, 0.15 * dx, (216, 3))
    x = np.mod(x, L)
    p = FluidParams(dx=dx, gravity=(0, 0, 0))
    s = WCSPHSolver(p, x, period=(L, L, L), domain_lo=(0, 0, 0))
    xf = s.positions()
    r = brute_pairs(xf, xf, p.H, (L, L, L))
    ref = p.mass * cubic_w_ref(r, p.H).sum(1)
    np.testing.assert_allclose(s.densities(), ref, rtol=2e-5)
    # the particle mass makes a perfect lattice sit at the rest density
    lat = seed_box((0, 0, 0), (L, L, L), dx)
    s2 = WCSPHSolver(p, lat, period=(L, L, L), domain_lo=(0, 0, 0))
    np.testing.assert_allclose(s2.densities(), p.rho0, rtol=1e-5)


def test_hydrostatic_tank_pressure_and_rest(wp):
    """Tank 0.1 × 0.1 × 0.05 m, water column D = 0.1 m: p = ρ g (H − y), no spurious motion."""
    dx, D, W, Z, g = 0.01, 0.1, 0.1, 0.05, 9.81
    p = FluidParams(dx=dx, viscosity=1.0, max_speed=math.sqrt(2 * g * D), gravity=(0, -g, 0))
    x = seed_box((dx / 2, dx / 2, dx / 2), (W - dx / 2, D + dx / 2, Z - dx / 2), dx)
    tank = box_mesh((0, 0, 0), (W, 1.5 * D, Z), spacing=dx)
    wall = MeshBoundary(tank, spacing=dx, two_way=True)
    s = WCSPHSolver(p, x, boundaries=[wall])
    s.damping = 100.0  # settle the seeded lattice (gravity ramped in over 0.1 s) ...
    for f in range(30):
        s.gravity = (0.0, -g * min(1.0, (f + 1) / 10), 0.0)
        s.advance(0.01)
    s.damping = 0.0  # ... then let it go: nothing may start to move
    x_free = s.positions()
    yy = np.linspace(0.25 * D, 0.75 * D, 6)
    probes = np.array([[px, y, pz] for y in yy for px in (0.035, 0.05, 0.065) for pz in (0.02, 0.03)])
    pr, wall_force = [], []
    for _ in range(5):
        s.advance(0.01)
        pr.append(s.probe_pressures(probes))
        fv = s.wall_vertex_forces(wall)
        assert fv.shape == tank.points.shape
        wall_force.append(fv.sum(0))
    # two-way coupling: the liquid at rest presses on the tank with its weight (momentum balance)
    weight = np.array([0.0, -s.n * s.mass * g, 0.0])
    f_wall = np.mean(wall_force, axis=0)
    print("two-way: wall force", f_wall, "weight", weight)
    assert np.abs(f_wall - weight).max() < 0.05 * abs(weight[1])
    pr = np.mean(pr, axis=0).reshape(len(yy), -1).mean(1)
    y = s.positions()[:, 1]
    surface = y[y > y.max() - 0.5 * dx].mean() + 0.5 * dx  # free surface half a spacing above the top layer
    ref = p.rho0 * g * (surface - yy)
    err = np.abs(pr - ref) / (p.rho0 * g * D)
    assert err.max() < 0.06, (pr, ref)
    # no flow: the column as a whole stays put, and what moves is the slow re-packing of the seeded
    # cubic lattice near the walls (measured ≈ 3 % of √(gD), a known WCSPH/Akinci artefact at 10
    # particles per depth) — it neither grows nor carries any particle half a spacing in 0.05 s
    disp = np.linalg.norm(s.positions() - x_free, axis=1)
    u_net = np.sqrt((disp**2).mean()) / 0.05
    print("hydrostatic: max probe error %.3f ρgD, rms net velocity %.4f m/s, max displacement %.3f dx"
          % (err.max(), u_net, disp.max() / dx))
    assert u_net < 0.05 * math.sqrt(g * D)
    assert disp.max() < 0.5 * dx
    assert np.linalg.norm(s.velocities().mean(0)) < 0.005 * math.sqrt(g * D)  # no bulk motion
    assert s.count_leaks() == 0


def test_seed_mesh_fills_closed_mesh(wp):
    R, dx = 0.02, 0.004
    sphere = sphere_mesh((0.01, -0.02, 0.0), R, subdivisions=3)
    assert sphere.volume() > 0
    x = seed_mesh(sphere, dx)
    r = np.linalg.norm(x - np.array([0.01, -0.02, 0.0]), axis=1)
    assert r.max() <= R - dx * 0.99
    # the lattice points of the ball of radius R − dx: volume/dx³ within lattice-counting noise
    expect = 4 / 3 * math.pi * (R - dx) ** 3 / dx**3
    assert abs(len(x) - expect) < 0.1 * expect


def test_bad_input_errors(wp):
    dx = 0.01
    box = box_mesh((0, 0, 0), (0.1, 0.1, 0.1), spacing=dx)
    open_mesh = TriMesh(box.points, box.faces[:-2], name="lidless")
    with pytest.raises(MeshError, match="lidless.*closed"):
        MeshBoundary(open_mesh, spacing=dx)
    with pytest.raises(MeshError, match="closed"):
        seed_mesh(open_mesh, dx)
    with pytest.raises(MeshError, match="guard"):
        MeshBoundary(open_mesh, spacing=dx, require_closed=False)  # an open wall cannot be guarded
    p = FluidParams(dx=dx)
    x = seed_box((0.01, 0.01, 0.01), (0.09, 0.09, 0.09), dx)
    x_out = np.concatenate([x, [[0.15, 0.05, 0.05]]])
    with pytest.raises(InputError, match=r"outside boundary 'box'.*particle %d" % len(x)):
        WCSPHSolver(p, x_out, boundaries=[MeshBoundary(box, spacing=dx)])
    s = WCSPHSolver(p, x, boundaries=[MeshBoundary(box, spacing=dx)])
    limit = p.dt_limit(0.0)
    with pytest.raises(InputError, match="above the CFL limit"):
        s.step(2.0 * limit)
    s.step(0.9 * limit)  # below the limit it runs
    wall = s.boundaries[0]
    wall.set_target(box.points + [0.0, 0.0, 1e-3])  # the wall moving at 1 mm per sub-step ...
    with pytest.raises(InputError, match="CFL limit.*fastest particle/wall"):  # ... enters the CFL limit
        s.advance(0.9 * limit, substeps=1)
    with pytest.raises(InputError, match="viscosity"):
        FluidParams(dx=dx, viscosity=-1.0)
    with pytest.raises(InputError, match="kernel"):
        FluidParams(dx=dx, kernel="gauss")


@pytest.mark.parametrize("solver", [WCSPHSolver, DFSPHSolver])
def test_bolus_in_squeezed_closed_mesh_does_not_leak(wp, solver):
    """A bolus in a closed box whose lid is pushed down to half the height and back (0.4 s) loses no
    particle: checked with the mesh leak counter and, independently, against the analytic box."""
    dx = 0.005
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.05, 0.04, 0.03])
    box = box_mesh(lo, hi, spacing=dx, name="mouth")
    x0 = seed_box(lo + 0.5 * dx, np.array([hi[0], 0.45 * hi[1], hi[2]]) - 0.5 * dx, dx)
    p = FluidParams(dx=dx, viscosity=0.05, max_speed=0.5, gravity=(0, -9.81, 0))
    wall = MeshBoundary(box, spacing=dx)
    s = solver(p, x0, boundaries=[wall])
    n_frames, T = 20, 0.4
    lowest = 1.0
    for f in range(n_frames):
        t = (f + 1) * T / n_frames
        height = 1.0 - 0.5 * math.sin(math.pi * t / T)  # 1 → 0.5 → 1
        target = box.points.copy()
        target[:, 1] *= height
        wall.set_target(target)
        s.advance(T / n_frames)
        lowest = min(lowest, height)
        x = s.positions()
        top = hi[1] * height
        inside = (x[:, 0] > lo[0]) & (x[:, 0] < hi[0]) & (x[:, 1] > 0) & (x[:, 1] < top) & (x[:, 2] > lo[2]) & (x[:, 2] < hi[2])
        assert inside.all(), f"frame {f}: {int((~inside).sum())} particles outside the box"
        assert s.count_leaks() == 0, f"frame {f}"
        if f == n_frames // 2 - 1:
            assert x[:, 1].max() < 0.5 * hi[1] + 1e-9  # the bolus really was squeezed flat
            # the boundary particles moved with the mesh (barycentric binding, NumPy reference)
            xb = s.xb.numpy()[: wall.particle_count]
            ref = np.einsum("kc,kcd->kd", wall.bary, target[box.faces[wall.face]])
            np.testing.assert_allclose(xb, ref, atol=1e-6)
    assert lowest == pytest.approx(0.5, abs=1e-9)
    assert s.n == len(x0) and np.isfinite(s.positions()).all()


def plates_mesh(Lx, Lz, L, dx):
    """Two plates y = 0 and y = L over [0, Lx] × [0, Lz], normals out of the channel."""
    nx, nz = int(round(Lx / dx)), int(round(Lz / dx))
    gx, gz = np.linspace(0, Lx, nx + 1), np.linspace(0, Lz, nz + 1)
    X, Zg = np.meshgrid(gx, gz, indexing="ij")
    pts, faces = [], []
    for k, (y, flip) in enumerate([(0.0, False), (L, True)]):
        pts.append(np.stack([X.ravel(), np.full(X.size, y), Zg.ravel()], 1))
        v = np.arange(X.size).reshape(nx + 1, nz + 1) + k * X.size
        a, b, c, d = v[:-1, :-1], v[1:, :-1], v[:-1, 1:], v[1:, 1:]
        f = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
        faces.append(f[:, [0, 2, 1]] if flip else f)
    return TriMesh(np.concatenate(pts), np.concatenate(faces), name="plates")


def poiseuille_series(y, t, F, nu, L, terms=50):
    """Morris et al. 1997 eq. 21: start-up plane Poiseuille flow between no-slip plates 0 and L."""
    u = F / (2 * nu) * y * (L - y)
    for n in range(terms):
        k = 2 * n + 1
        u -= 4 * F * L**2 / (nu * math.pi**3 * k**3) * np.sin(k * math.pi * y / L) * math.exp(-(k**2) * math.pi**2 * nu * t / L**2)
    return u


def test_poiseuille_channel_flow_profile(wp):
    """Plane Poiseuille flow (Morris 1997: ν = 1e-6 m²/s, L = 1 mm, F = 2e-4 m/s²), periodic in x, z:
    the profile at t = 0.5 s (≈ steady) within 5 % of the analytic u_max = FL²/(8ν) = 25 µm/s."""
    L, nu, F = 1e-3, 1e-6, 2e-4
    dx = L / 20
    Lx, Lz = 8 * dx, 5 * dx
    p = FluidParams(dx=dx, rho0=1000.0, viscosity=nu * 1000.0, sound_speed=0.04, gravity=(F, 0, 0),
                    clamp_pressure=False)
    x0 = seed_box((0, 0.5 * dx, 0), (Lx, L - 0.5 * dx, Lz), dx)
    wall = MeshBoundary(plates_mesh(Lx, Lz, L, dx), spacing=dx, require_closed=False, guard=False)
    xb = wall.sample_positions()
    wall.keep_samples((xb[:, 0] < Lx - 1e-9) & (xb[:, 2] < Lz - 1e-9))  # periodic duplicates
    s = WCSPHSolver(p, x0, boundaries=[wall], period=(Lx, 0, Lz), domain_lo=(0, 0, 0))
    s.advance(0.5)
    x, v = s.positions(), s.velocities()
    ref = poiseuille_series(x[:, 1], s.time, F, nu, L)
    umax = F * L**2 / (8 * nu)
    # layer averages (each layer of 40 particles) against the analytic profile at the layer height
    ys = np.round(x0[:, 1] / dx).astype(int)
    err = max(abs(v[ys == k, 0].mean() - ref[ys == k].mean()) for k in np.unique(ys)) / umax
    print("poiseuille: max layer error %.3f u_max after %d sub-steps" % (err, s.step_count))
    assert err < 0.05
    assert np.abs(v[:, 1:]).max() < 0.05 * umax  # no cross-flow


def test_dfsph_tank_is_incompressible(wp):
    """DFSPH in the hydrostatic tank: mean density error ≤ 0.1 % (summation density of the
    particles with a full neighbourhood) and pressure ρ g (H − y) within 5 % of ρgD."""
    dx, D, W, Z, g = 0.01, 0.1, 0.1, 0.05, 9.81
    p = FluidParams(dx=dx, viscosity=1.0, max_speed=math.sqrt(2 * g * D), gravity=(0, -g, 0))
    x = seed_box((dx / 2, dx / 2, dx / 2), (W - dx / 2, D + dx / 2, Z - dx / 2), dx)
    wall = MeshBoundary(box_mesh((0, 0, 0), (W, 1.5 * D, Z), spacing=dx), spacing=dx, two_way=True)
    s = DFSPHSolver(p, x, boundaries=[wall])
    for _ in range(30):
        s.advance(0.01)
    s.advance(0.005)
    f_wall = s.wall_vertex_forces(wall).sum(0)  # the liquid's weight, as in the WCSPH tank
    weight = s.n * s.mass * g
    assert abs(f_wall[1] + weight) < 0.05 * weight and np.abs(f_wall[[0, 2]]).max() < 0.01 * weight
    y = s.positions()[:, 1]
    surface = y[y > y.max() - 0.5 * dx].mean() + 0.5 * dx
    deep = y < surface - p.H - 0.5 * dx  # particles whose kernel support is inside the liquid
    rho_err = np.abs(s.densities()[deep] - p.rho0).mean() / p.rho0
    yy = np.linspace(0.25 * D, 0.75 * D, 6)
    probes = np.array([[px, yv, pz] for yv in yy for px in (0.035, 0.05, 0.065) for pz in (0.02, 0.03)])
    pr = s.probe_pressures(probes).reshape(len(yy), -1).mean(1)
    perr = np.abs(pr - p.rho0 * g * (surface - yy)).max() / (p.rho0 * g * D)
    print("dfsph: mean density error %.2e, max pressure error %.3f ρgD, iterations %s, wall force %.4f N vs weight %.4f N"
          % (rho_err, perr, s.last_iterations, -f_wall[1], weight))
    assert rho_err <= 1e-3
    assert perr < 0.05
    assert s.count_leaks() == 0


def test_dfsph_stored_gradients_match_recomputing_kernels(wp):
    """The CPU's DFSPH projections (pair gradients and wall sums stored once per sub-step) against the
    kernels that recompute them every iteration (CUDA's): the same motion up to float rounding
    amplified by the tolerance-stopped iterations (positions within 1e-3 dx, iterations equal)."""
    dx = 0.01
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.0)
    x, box = tank_case(dx)
    out = []
    for stored in (False, True):
        s = DFSPHSolver(p, x, boundaries=[MeshBoundary(box, spacing=dx)], stored_gradients=stored)
        its = []
        for _ in range(4):
            s.advance(0.01)
            its.append(s.last_iterations)
        out.append((s.positions(), s.velocities(), its))
    assert out[0][2] == out[1][2]
    np.testing.assert_allclose(out[1][0], out[0][0], rtol=0, atol=1e-3 * dx)
    scale = max(1e-3, float(np.abs(out[0][1]).max()))
    np.testing.assert_allclose(out[1][1], out[0][1], rtol=0, atol=1e-2 * scale)


@pytest.mark.parametrize("stored", [False, True])
def test_dfsph_host_loop_equals_device_loop(wp, stored):
    """The CPU's host-side projection loop (its decisions in float32 on the host, the iteration
    launches recorded once) makes the same decisions as the device-side loop control
    (dfsph_convergence, kept for CUDA graphs): bit-identical particles, equal iteration counts
    and density errors."""
    dx = 0.01
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.0)
    x, box = tank_case(dx)
    out = []
    for host in (False, True):
        s = DFSPHSolver(p, x, boundaries=[MeshBoundary(box, spacing=dx)], stored_gradients=stored, host_loop=host)
        assert s.host_loop == host
        its = []
        for _ in range(3):
            s.advance(0.01)
            its.append((s.last_iterations, s.last_density_error))
        out.append((s.positions(), s.velocities(), its))
    assert out[0][2] == out[1][2] and sum(i[0][1] for i in out[0][2]) >= 3  # the density loop iterated
    np.testing.assert_array_equal(out[1][0], out[0][0])
    np.testing.assert_array_equal(out[1][1], out[0][1])


def test_graph_captured_substeps_match_plain_stepping(wp):
    """The captured sub-step sequence (used on CUDA; Warp ≥ 1.16 can also capture on the CPU with
    static walls) gives bit-identical particles to plain launches."""
    dx = 0.01
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.0, xsph=0.1)
    x, box = tank_case(dx)
    out = []
    for use_graph in (False, True):
        s = WCSPHSolver(p, x, boundaries=[MeshBoundary(box, spacing=dx)], use_graph=use_graph)
        for _ in range(3):
            s.advance(0.005)
        assert s.use_graph == use_graph and s.graph_error is None
        assert (len(s._graphs) > 0) == use_graph
        out.append(s.positions())
    np.testing.assert_array_equal(out[0], out[1])


def test_dfsph_graph_with_device_side_convergence_matches_plain_stepping(wp):
    """DFSPH's projections loop on the device (conditional graph nodes): captured sub-steps give
    bit-identical particles, iteration counts and density error to plain launches, and the
    constant-density projection converges below its tolerance."""
    dx = 0.01
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.0)
    x, box = tank_case(dx)
    out = []
    for use_graph in (False, True):
        s = DFSPHSolver(p, x, boundaries=[MeshBoundary(box, spacing=dx)], use_graph=use_graph)
        for _ in range(3):
            s.advance(0.01)
        assert s.graph_error is None and (len(s._graphs) > 0) == use_graph
        assert s.last_iterations[1] >= 1 and s.last_density_error <= s.density_tolerance
        out.append((s.positions(), s.pressures(), s.last_iterations, s.last_density_error))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert out[0][2:] == out[1][2:]
    assert np.abs(out[0][1]).max() > 0


def test_substep_graphs_are_reused_for_any_substep_count(wp):
    """Sub-steps run as graphs of 1, 2, 4 … 64 steps whose schedule lives on the device: outer steps
    of 5, 6 and 7 sub-steps need only the graphs of 1, 2 and 4 steps, and give bit-identical
    particles to plain launches."""
    from warpskin.sph.wcsph import _chunks

    assert _chunks(214) == [64, 64, 64, 16, 4, 2] and _chunks(1) == [1] and _chunks(64) == [64]
    for n in range(1, 300):
        c = _chunks(n)
        assert sum(c) == n and len(set(c)) == len(c) - c.count(64) + min(1, c.count(64))
    dx = 0.01
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.0)
    x, box = tank_case(dx)
    out = []
    for use_graph in (False, True):
        s = WCSPHSolver(p, x, boundaries=[MeshBoundary(box, spacing=dx)], use_graph=use_graph)
        dt = 0.9 * p.dt_limit(0.0)
        for k in (5, 6, 7):
            s.advance(k * dt, substeps=k)
        assert s.graph_error is None and s.step_count == 18
        if use_graph:
            assert sorted(key[0] for key in s._graphs) == [1, 2, 4]
        assert int(s.substep_index.numpy()[0]) == 7  # the last outer step's count
        out.append(s.positions())
    np.testing.assert_array_equal(out[0], out[1])


def test_liquid_flows_around_an_obstacle_mesh(wp):
    """A column falls onto a closed sphere (an obstacle, liquid outside) in a closed tank: no particle
    ever enters the sphere (analytic check) or leaves the tank; a particle seeded in it is refused."""
    dx = 0.005
    tank = box_mesh((0, 0, 0), (0.06, 0.1, 0.04), spacing=dx)
    c, R = np.array([0.03, 0.025, 0.02]), 0.012
    ball = sphere_mesh(c, R, subdivisions=3, name="ball")
    x0 = seed_box((0.0125, 0.05, 0.0075), (0.0475, 0.08, 0.0325), dx)
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.5, gravity=(0, -9.81, 0), xsph=0.1)
    walls = [MeshBoundary(tank, spacing=dx), MeshBoundary(ball, spacing=0.75 * dx, container=False, no_slip=False)]
    with pytest.raises(InputError, match="inside boundary 'ball'"):
        WCSPHSolver(p, np.concatenate([x0, [c]]), boundaries=[MeshBoundary(tank, spacing=dx),
                                                               MeshBoundary(ball, spacing=dx, container=False)])
    s = WCSPHSolver(p, x0, boundaries=walls)
    for f in range(12):
        s.advance(0.01)
        r = np.linalg.norm(s.positions() - c, axis=1)
        assert r.min() > R, f"frame {f}: a particle is {R - r.min():.2e} m inside the ball"
        assert s.count_leaks() == 0
    assert s.positions()[:, 1].min() < c[1]  # the liquid got past the ball's equator


def tube_mesh(R, Lz, n_theta, n_z):
    """Open cylinder x² + y² = R², 0 ≤ z ≤ Lz (normals outward)."""
    th = np.arange(n_theta) * 2 * np.pi / n_theta
    z = np.linspace(0, Lz, n_z + 1)
    T, Zg = np.meshgrid(th, z, indexing="ij")
    pts = np.stack([R * np.cos(T).ravel(), R * np.sin(T).ravel(), Zg.ravel()], 1)
    v = np.arange(T.size).reshape(n_theta, n_z + 1)
    vn = np.roll(v, -1, axis=0)
    a, b, c, d = v[:, :-1], vn[:, :-1], v[:, 1:], vn[:, 1:]
    f = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return TriMesh(pts, f, name="pipe")


def hagen_poiseuille_series(r, t, g, nu, R, terms=30):
    """Start-up pipe flow from rest under body force g (the SPH notes, §8): Bessel series."""
    from scipy.special import j0, j1, jn_zeros

    u = g / (4 * nu) * (R**2 - r**2)
    for lam in jn_zeros(0, terms):
        u -= 2 * g * R**2 / nu * j0(lam * r / R) / (lam**3 * j1(lam)) * math.exp(-(lam**2) * nu * t / R**2)
    return u


def test_hagen_poiseuille_pipe_profile(wp):
    """Ho et al. 2014's viscosity check: pipe R = 8Δx (0.8 mm), ν = 1e-6 m²/s, periodic along z, liquid
    seeded in rings one Δx apart (conforming to the wall): the radial profile at t = R²/ν within 5 %
    of u_max = gR²/(4ν) of the Bessel-series solution."""
    dx, nu, g = 1e-4, 1e-6, 1e-3
    R, Lz = 8 * dx, 6 * dx
    p = FluidParams(dx=dx, viscosity=nu * 1000, sound_speed=0.02, gravity=(0, 0, g), clamp_pressure=False)
    ring = [np.zeros((1, 2))]
    for k in range(1, 8):
        m = int(round(2 * np.pi * k))
        th = np.arange(m) * 2 * np.pi / m + 0.3 * k
        ring.append(k * dx * np.stack([np.cos(th), np.sin(th)], 1))
    ring = np.concatenate(ring)
    x0 = np.concatenate([np.column_stack([ring, np.full(len(ring), (j + 0.5) * dx)]) for j in range(6)])
    wall = MeshBoundary(tube_mesh(R, Lz, 50, 6), spacing=dx, require_closed=False, guard=False)
    wall.keep_samples(wall.sample_positions()[:, 2] < Lz - 1e-9)
    s = WCSPHSolver(p, x0, boundaries=[wall], period=(0, 0, Lz), domain_lo=(0, 0, 0))
    s.advance(R**2 / nu)
    x, v = s.positions(), s.velocities()
    r = np.hypot(x[:, 0], x[:, 1])
    ref = hagen_poiseuille_series(r, s.time, g, nu, R)
    umax = g * R**2 / (4 * nu)
    bins = np.digitize(r, np.linspace(0, R, 9))
    err = max(abs(v[bins == k, 2].mean() - ref[bins == k].mean()) for k in np.unique(bins)) / umax
    print("hagen-poiseuille: max radial-bin error %.3f u_max" % err)
    assert err < 0.05


def test_sliver_faces_get_samples_in_proportion_to_their_area():
    """A fan of long thin triangles (like a capped hole): the k² lattice of the longest edge would put
    ~52 000 boundary particles on a 625-spacing² disk sector; row sampling keeps the count within a
    few times area/spacing², every sample on its face, and the sector's outline covered."""
    from scipy.spatial import cKDTree

    from warpskin.io.trimesh import TriMesh
    from warpskin.sph import sample_surface

    L, n, s = 0.05, 40, 1.0e-3
    t = np.linspace(0.0, 0.5, n)
    P = np.vstack([[0.0, 0.0, 0.0], np.stack([L * np.cos(t), L * np.sin(t), np.zeros(n)], 1)])
    F = np.array([[0, i, i + 1] for i in range(1, n)])
    face, bary = sample_surface(TriMesh(P, F, name="fan"), s)
    area = 0.5 * L * L * 0.5
    assert area / s**2 <= len(face) <= 4 * area / s**2
    assert (bary >= -1e-12).all() and np.allclose(bary.sum(1), 1.0)
    pos = np.einsum("kc,kcd->kd", bary, P[F[face]])
    # every point of the sector is within one spacing of a sample (no holes in the wall)
    rng = np.random.default_rng(0)
    r, a = L * np.sqrt(rng.uniform(0, 1, 2000)), rng.uniform(0, 0.5, 2000)
    probe = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r)], 1)
    assert cKDTree(pos).query(probe)[0].max() < s


@pytest.mark.parametrize("no_slip_wall", [True, False])
def test_fused_pressure_viscosity_kernel_equals_the_two_terms(wp, no_slip_wall):
    """The one-pass pressure + viscosity kernel gives bit for bit its inviscid result plus the
    separate viscosity kernel's (moving liquid, walls, with and without wall viscosity)."""
    from warpskin.sph import terms as T

    dx = 0.01
    kw = {} if no_slip_wall else {"wall_viscosity": 0.0}
    p = FluidParams(dx=dx, viscosity=0.05, max_speed=1.0, gravity=(0, -9.81, 0), **kw)
    x = seed_box((dx / 2,) * 3, (0.06 - dx / 2, 0.05, 0.04 - dx / 2), dx)
    s = WCSPHSolver(p, x, boundaries=[MeshBoundary(box_mesh((0, 0, 0), (0.06, 0.08, 0.04), spacing=dx), spacing=dx)])
    s.advance(0.01)  # some motion
    T.neighbor_lists(wp, s)
    T.density(wp, s, p)
    T.pressure(wp, s, p)
    T.pressure_viscous_acceleration(wp, s, FluidParams(dx=dx, viscosity=0.0, wall_viscosity=0.0, max_speed=1.0))
    inviscid = s.a.numpy().copy()
    T.viscous_acceleration(wp, s, p)
    separate = s.a.numpy().copy()
    assert np.abs(separate - inviscid).max() > 0  # the viscous part is there
    s.a.zero_()
    T.pressure_viscous_acceleration(wp, s, p)
    np.testing.assert_array_equal(s.a.numpy(), separate)
    assert np.abs(separate).max() > 0


def test_moving_wall_volumes_only_where_the_liquid_reaches(wp, monkeypatch):
    """While a wall moves, only the boundary particles within H of the liquid get new volumes ψ
    (the others are read by no term): those are exactly the ones cKDTree finds, and a squeezed box
    steps bit-identically to recomputing every volume every sub-step."""
    from scipy.spatial import cKDTree

    from warpskin.sph import terms as T

    dx = 0.005
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.05, 0.04, 0.03])
    box = box_mesh(lo, hi, spacing=dx, name="mouth")
    x0 = seed_box(lo + 0.5 * dx, np.array([hi[0], 0.45 * hi[1], hi[2]]) - 0.5 * dx, dx)
    p = FluidParams(dx=dx, viscosity=0.05, max_speed=0.5, gravity=(0, -9.81, 0))

    s = WCSPHSolver(p, x0, boundaries=[MeshBoundary(box, spacing=dx)])
    s.fgrid.build()
    s.psi.zero_()
    s._boundary_volumes(only_near_fluid=True)
    xb = s.xb.numpy()[: s.nb]
    near = cKDTree(s.positions()).query(xb, distance_upper_bound=p.H)[0] < p.H
    updated = s.psi.numpy()[: s.nb] > 0
    assert near.any() and (~near).any()
    np.testing.assert_array_equal(updated, near)

    def run(full):
        if full:
            original = T.boundary_volumes
            monkeypatch.setattr(T, "boundary_volumes", lambda wp_, s_, p_, only_near_fluid=False: original(wp_, s_, p_))
        wall = MeshBoundary(box, spacing=dx)
        sol = WCSPHSolver(p, x0, boundaries=[wall])
        for f in range(4):
            target = box.points.copy()
            target[:, 1] *= 1.0 - 0.1 * (f + 1)
            wall.set_target(target)
            sol.advance(0.01)
        monkeypatch.undo()
        return sol.positions(), sol.psi.numpy()

    (xa, pa), (xf, pf) = run(False), run(True)
    np.testing.assert_array_equal(xa, xf)
    np.testing.assert_array_equal(pa, pf)  # all volumes fresh after each outer step


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("layout", ["cpu", "cpu_full_shell", "cuda"])
def test_solver_neighbour_lists_equal_brute_force(wp, periodic, layout):
    """The per-sub-step lists every fluid term reads hold exactly the fluid particles (self
    excluded) and the wall particles nearer than H, against float64 brute force (minimum image on
    periodic axes), as the CPU builds them (a thread per row, row-major) and as CUDA does (a block
    per row, column by column, slot-major; run here in blocks of one lane), and as the CPU's
    half-shell build writes them (non-periodic: each pair found once, written into both rows); and
    they grow."""
    from warpskin.sph import terms as T
    from warpskin.sph.neighbors import NeighborLists

    rng = np.random.default_rng(4)
    dx = 0.01
    if periodic:
        L = (0.06, 0.0, 0.05)
        x = seed_box((0, 0.01, 0), (0.06, 0.05, 0.05), dx)
        x = x + rng.normal(0, 0.2 * dx, x.shape)
        x[:, 0] = np.mod(x[:, 0], 0.06)
        x[:, 2] = np.mod(x[:, 2], 0.05)
        walls = [MeshBoundary(plates_mesh(0.06, 0.05, 0.06, dx), spacing=dx, require_closed=False, guard=False)]
        s = WCSPHSolver(FluidParams(dx=dx), x, boundaries=walls, period=L, domain_lo=(0, 0, 0))
    else:
        L = None
        x = seed_box((dx / 2,) * 3, (0.06 - dx / 2, 0.05, 0.04 - dx / 2), dx)
        x = x + rng.normal(0, 0.1 * dx, x.shape)
        box = box_mesh((-0.002, -0.002, -0.002), (0.062, 0.08, 0.042), spacing=dx)
        s = WCSPHSolver(FluidParams(dx=dx), x, boundaries=[MeshBoundary(box, spacing=dx)])
    p = s.params
    R = s.nlists.radius  # H (1 + skin), the grids' cell width
    assert R == pytest.approx(1.1 * p.H)
    cuda_layout = layout == "cuda"
    lists = NeighborLists(s.fgrid, s.bgrid, s.n, R, period=L, slot_major=cuda_layout, tiled=cuda_layout,
                          half_shell=None if layout == "cpu" else False)
    assert lists.half_shell == (layout == "cpu" and not periodic)
    s.nlists = lists
    T.neighbor_lists(wp, s)
    assert lists.overflow() is not None  # capacity 0 only counts
    assert lists.grow_if_needed() and min(lists.capacity) >= lists.MIN_CAPACITY
    T.neighbor_lists(wp, s)
    assert lists.overflow() is None
    xf = s.positions()
    xb = s.xb.numpy()[: s.nb].astype(np.float64)
    rf = brute_pairs(xf, xf, p.H, L)
    rb = brute_pairs(xf, xb, p.H, L)
    pairs = 0
    for which, r in (("fluid", rf), ("wall", rb)):
        offsets, ids = lists.csr(which)
        for i in range(s.n):
            got = ids[offsets[i]:offsets[i + 1]].tolist()
            want = set(np.nonzero(r[i] < R)[0].tolist()) - ({i} if which == "fluid" else set())
            ambiguous = set(np.nonzero(np.abs(r[i] - R) < 1e-6)[0].tolist())
            assert len(got) == len(set(got)), f"duplicate {which} neighbour of particle {i}"
            assert set(got) - ambiguous == want - ambiguous, f"{which} neighbours of particle {i}"
            pairs += len(want)
    assert pairs > 20 * s.n and (offsets[1:] > offsets[:-1]).any()  # walls seen too
    # growth: a largest count near the capacity re-allocates with head-room; the new lists are complete
    f, w = lists.capacity
    lists.peak.assign(np.array([f, w - 1], np.int32))
    assert lists.grow_if_needed() and lists.capacity[0] >= 1.5 * f and lists.capacity[1] >= 1.5 * (w - 1)
    lists.reset_peaks()
    T.neighbor_lists(wp, s)
    offsets, ids = lists.csr("fluid")
    assert sum(len(set(ids[offsets[i]:offsets[i + 1]])) for i in range(s.n)) == (rf < R).sum() - s.n


def test_neighbour_list_overflow_is_an_error(wp):
    """Fixed capacities below the real neighbour counts stop with a SimulationError naming the
    counts (never a truncated sum); bad capacities are an InputError."""
    from warpskin.errors import SimulationError

    dx = 0.01
    x = seed_box((0, 0, 0), (0.05, 0.05, 0.05), dx)
    with pytest.raises(SimulationError, match=r"fluid: a particle had \d+ neighbours, capacity 10"):
        WCSPHSolver(FluidParams(dx=dx), x, max_neighbors=(10, 10))
    with pytest.raises(InputError, match="max_neighbors"):
        WCSPHSolver(FluidParams(dx=dx), x, max_neighbors=(10,))
    s = WCSPHSolver(FluidParams(dx=dx), x, max_neighbors=(40, 1))
    assert s.nlists.capacity == (40, 1)


def test_skinned_lists_cover_every_pair_within_H_while_walls_move(wp):
    """Lists of radius H (1 + skin) are rebuilt only when a pair could have come within H: while a
    box squeezes the liquid they are rebuilt far less often than every sub-step, yet at the start of
    every outer step they hold every fluid and wall pair nearer than H (float64 brute force), and
    the motion equals rebuilding every sub-step up to float rounding."""
    from warpskin.sph import terms as T

    dx = 0.005
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.05, 0.04, 0.03])
    box = box_mesh(lo, hi, spacing=dx, name="mouth")
    x0 = seed_box(lo + 0.5 * dx, np.array([hi[0], 0.45 * hi[1], hi[2]]) - 0.5 * dx, dx)
    p = FluidParams(dx=dx, viscosity=0.05, max_speed=0.5, gravity=(0, -9.81, 0))
    runs = {}
    for skin in (0.0, 0.1):
        wall = MeshBoundary(box, spacing=dx)
        s = WCSPHSolver(p, x0, boundaries=[wall], neighbor_skin=skin)
        for f in range(3):
            target = box.points.copy()
            target[:, 1] *= 1.0 - 0.1 * (f + 1)
            wall.set_target(target)
            s.advance(0.01)
            s.advance(0.01)  # walls at rest: only the liquid's moves are tested
            if skin > 0:
                T.refresh_neighbor_lists(wp, s, False)
                xf, xb = s.positions(), s.xb.numpy()[: s.nb].astype(np.float64)
                for which, r in (("fluid", brute_pairs(xf, xf, p.H)), ("wall", brute_pairs(xf, xb, p.H))):
                    offsets, ids = s.nlists.csr(which)
                    for i in range(s.n):
                        want = set(np.nonzero(r[i] < p.H * (1 - 1e-6))[0].tolist()) - ({i} if which == "fluid" else set())
                        assert want <= set(ids[offsets[i]:offsets[i + 1]].tolist()), f"{which} pair of {i} missing"
        runs[skin] = (s.positions(), s.neighbor_list_builds, s.step_count)
    (x_every, b_every, n_every), (x_skin, b_skin, n_skin) = runs[0.0], runs[0.1]
    assert b_every == n_every + 2  # the seeded state (a count, then the sized lists), then every sub-step
    assert b_skin < 0.5 * n_skin
    print("sub-steps %d, list builds %d (skin 0.1 H) vs %d, max position difference %.2e m"
          % (n_skin, b_skin, b_every, np.abs(x_skin - x_every).max()))
    np.testing.assert_allclose(x_skin, x_every, rtol=0, atol=1e-6)


def test_recapture_puts_escaped_particles_back_inside(wp):
    """A particle far outside a closed container (beyond the guard's reach) stays out and counts as
    a leak; with recapture=True it is put back guard_margin inside at its closest point (the mesh's
    own signed distance) at the end of the outer step, counted in ``recaptured``."""
    from warpskin.sph import signed_distances

    dx = 0.004
    sphere = sphere_mesh((0.0, 0.0, 0.0), 0.02, subdivisions=3)
    x0 = seed_mesh(sphere, dx)
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=0.5)
    escaped = np.array([0.0, 0.0, 0.02 + 5 * dx])
    for recapture in (False, True):
        wall = MeshBoundary(sphere, spacing=dx, recapture=recapture)
        s = WCSPHSolver(p, x0, boundaries=[wall])
        x = s.positions()
        x[7] = escaped
        s.x.assign(x.astype(np.float32))
        s.advance(0.002)
        d = signed_distances(sphere, s.positions())
        if not recapture:
            assert s.count_leaks() == 1 and s.leaked[7] and d[7] > 4 * dx
            assert wall.recaptured == 0 and wall.recaptured_particles is None
        else:
            assert wall.recaptured == 1 and s.count_leaks() == 0
            assert np.nonzero(wall.recaptured_particles)[0].tolist() == [7]
            # margin along the closest face's normal: at most the margin deep (less near a vertex)
            assert -0.25 * dx * (1 + 1e-3) < d[7] < -0.2 * dx
            np.testing.assert_allclose(s.velocities()[7], 0.0)
            assert (d < 0).all()
    with pytest.raises(MeshError):
        MeshBoundary(plates_mesh(0.06, 0.05, 0.06, 0.01), spacing=0.01, require_closed=False, guard=False, recapture=True)
