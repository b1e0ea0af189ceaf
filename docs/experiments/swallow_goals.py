"""Issue 14's goals on a coarse swallow (CPU): run it with recapture off and keep, at every solid-step
end, how many particles are outside the lumen (winding number of the skinned, capped container, or
inside the epiglottis) and the bolus centroid; every ``--frame`` s the masters' nodes, the skin and
the particles go to an .npz, from which ``--analyse`` computes the skin self-crossings (whole skin and
under the palate) for any weights, the velopharyngeal port's area and the mid-sagittal pictures.

    python docs/experiments/swallow_goals.py run OUT.npz [--t 1.0] [--dx 3e-3] [--set key=value ...]
    python docs/experiments/swallow_goals.py analyse OUT.npz [--smoothing 0 0.002 ...]
    python docs/experiments/swallow_goals.py picture OUT.npz OUT.png [--every 0.1]

The skin does not act back on its masters (one-way), so the master motion saved by one run is that
of every weight set: the crossings of other weights are computed by re-skinning the saved nodes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def _params(items):
    out = {}
    for it in items or []:
        k, v = it.split("=", 1)
        out[k] = v
    return out


def run(args):
    from warpskin.geometry import points_inside
    from warpskin.runner import _check_params
    from warpskin.scenes.swallow import SCENE

    params = {"data": args.data, "dx": args.dx, "recapture": False, "contacts": "maxilla,jaw", "max_speed": 0.5}
    params.update(_params(args.set))
    sc = SCENE(**_check_params(SCENE, params))

    class NoRec:  # the scene's recorder calls, discarded
        def __getattr__(self, name):
            return lambda *a, **k: None

    rec = NoRec()
    sc.setup(rec)
    dt = SCENE.dt
    n_steps = int(round(args.t / dt))
    every = max(1, int(round(args.frame / dt)))
    lum = sc.lumen
    steps, frames = [], {"t": [], "node_q": [], "lumen": [], "epi": [], "x": []}

    def outside():
        x = sc.fluid.positions()
        ins = points_inside(sc.state.skin_points["lumen"], lum.container.faces, x)
        if "epiglottis" in sc.state.skin_points:
            ins &= ~points_inside(sc.state.skin_points["epiglottis"], lum.epiglottis.faces, x)
        return int((~ins).sum()), x

    def frame(t):
        x = sc.fluid.positions()
        frames["t"].append(t)
        frames["node_q"].append(sc.state.node_q.astype(np.float32))
        frames["lumen"].append(sc.state.skin_points["lumen"].astype(np.float32))
        frames["epi"].append(sc.state.skin_points.get("epiglottis", np.zeros((0, 3))).astype(np.float32))
        frames["x"].append(x.astype(np.float32))

    def save():
        np.savez_compressed(args.out, steps=np.array(steps), params=json.dumps({k: str(v) for k, v in params.items()}),
                            faces=lum.container.faces, n_main=len(lum.main_vertices),
                            epi_faces=lum.epiglottis.faces if lum.epiglottis is not None else np.zeros((0, 3), int),
                            **{k: np.array(v) for k, v in frames.items()})

    sc.record(rec, 0.0)
    frame(0.0)
    n_out, x = outside()
    steps.append([0.0, n_out, *x.mean(0)])
    t0 = time.time()
    for k in range(1, n_steps + 1):
        sc.step(dt)
        sc.time = k * dt
        n_out, x = outside()
        steps.append([sc.time, n_out, *x.mean(0)])
        if k % every == 0 or k == n_steps:
            sc.record(rec, sc.time)
            frame(sc.time)
            save()
        rows = ""
        if sc.self_contact is not None:  # this step's self-contact rows (vertex–triangle, edge–edge), the LCP's working set
            name = sc.self_contact.name
            rows = (f" self rows {sc.solver.last_self_contacts[name]} vt + {sc.solver.last_edge_contacts[name]} ee,"
                    f" working set {getattr(sc.solver, 'last_contact_rows', 0)}")
        print(f"t={sc.time:.3f} outside={n_out}/{len(x)} centroid=({1e3 * x[:, 0].mean():.1f}, {1e3 * x[:, 2].mean():.1f}) mm"
              f"{rows} wall {time.time() - t0:.0f} s", flush=True)
    save()
    print(json.dumps(sc.summary(), default=str, indent=1))


def _section_segments(P, F, axis=1, value=0.0):
    """(S, 2, 3) segments of the triangles (P (V, 3), F (M, 3)) crossing the plane P[:, axis] = value."""
    T = P[F]
    d = T[:, :, axis] - value
    segs = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        c = (d[:, a] < 0) != (d[:, b] < 0)
        t = np.where(c, d[:, a] / np.where(c, d[:, a] - d[:, b], 1.0), 0.0)
        segs.append((c, T[:, a] + t[:, None] * (T[:, b] - T[:, a])))
    hit = np.stack([c for c, _ in segs], 1)
    two = hit.sum(1) == 2
    pts = np.stack([x for _, x in segs], 1)[two]
    h = hit[two]
    order = np.argsort(~h, axis=1, kind="stable")[:, :2]
    return np.take_along_axis(pts, order[:, :, None], 1)


def _load_upper(data, smoothing):
    from warpskin.airway import build_upper_airway

    return build_upper_airway(data, lumen=True, epiglottis=False, smoothing=smoothing)


def analyse(args):
    from warpskin.airway import skin_crossings
    from warpskin.airway_port import VelarPort
    from warpskin.coupling import ModelSkin

    d = np.load(args.npz)
    t, steps = d["t"], d["steps"]
    faces, n_main = d["faces"], int(d["n_main"])
    own = faces[(faces < n_main).all(1)]
    print("params", str(d["params"]))
    print(f"solid steps {len(steps) - 1}, t_end {steps[-1, 0]:.3f} s; particles outside the lumen at a step end: "
          f"max {int(steps[:, 1].max())} (steps with any: {int((steps[:, 1] > 0).sum())})")
    print("bolus centroid (x, z) mm every 0.05 s:")
    for row in steps[:: 10]:
        print(f"  t {row[0]:.3f}  ({1e3 * row[2]:.1f}, {1e3 * row[4]:.1f})")
    print("particles past x = 120.8 mm, and below z = 95 mm (in the pharynx), every 0.1 s:")
    for k in range(0, len(t), 2):
        x = d["x"][k]
        print(f"  t {t[k]:.2f}  past {(x[:, 0] > 0.1208).sum()} / {len(x)}, in the pharynx {(x[:, 2] < 0.095).sum()}, "
              f"lowest z {1e3 * x[:, 2].min():.1f} mm")
    port = VelarPort(faces, d["lumen"].shape[1])
    sig = [float(x) for x in args.smoothing]
    ups = {s: _load_upper(args.data, s) for s in sig}
    ua = ups[sig[0]]
    rigid = ua.frames
    identity = np.array([0, 0, 0, 0, 0, 0, 1.0])
    old = ModelSkin(ua.model, ua.lumen.container, fems=[ua.model.fems[0]], max_influences=4,
                    static_frames=[(identity, rigid["jaw"].mesh), (identity, rigid["maxilla"].mesh)], name="old")
    body_q = ua.model.state().body_q
    cols = ["old"] + [f"σ = {1e3 * s:g} mm" for s in sig]
    print("| t (s) | port area run (mm²) | " + " | ".join(cols) + " |")
    print("|---|---:|" + "---:|" * len(cols))
    rows = []
    for k, tk in enumerate(t):
        q = d["node_q"][k].astype(np.float64)
        skins = [old] + [u.skins["lumen"] for u in ups.values()]
        cr = [skin_crossings(sk.positions(q, body_q), own) for sk in skins]
        a = port.area(d["lumen"][k].astype(np.float64)).area
        rows.append([tk, a] + [c for pair in cr for c in pair])
        print(f"| {tk:.2f} | {1e6 * a:.1f} | " + " | ".join(f"{w} ({u})" for w, u in cr) + " |", flush=True)
    np.save(args.npz.replace(".npz", "_crossings.npy"), np.array(rows))


def picture(args):
    """Mid-sagittal (y = 0) sections every ``--every`` s: skin, tongue, soft palate, maxilla, pharynx
    wall, and the bolus particles within ``--band`` of y = 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    d = np.load(args.npz)
    ua = _load_upper(args.data, 0.0)
    t = d["t"]
    faces, n_main = d["faces"], int(d["n_main"])
    own = faces[(faces < n_main).all(1)]
    sel = [int(np.argmin(np.abs(t - x))) for x in np.arange(0, t[-1] + 1e-9, args.every)]
    n = len(sel)
    ncol = 4
    nrow = int(np.ceil(n / ncol))
    fig, axs = plt.subplots(nrow, ncol, figsize=(2.3 * ncol, 2.3 * nrow), sharex=True, sharey=True)
    tf = ua.tongue_faces
    pf = ua.palate_faces
    static = [(_section_segments(r.mesh.points, r.mesh.faces), c)
              for r, c in ((ua.frames["maxilla"], "#2a8a2a"), (ua.frames["palate"], "#a040a0"))]
    for ax in axs.flat[n:]:
        ax.axis("off")
    for ax, k in zip(axs.flat, sel):
        q = d["node_q"][k].astype(np.float64)
        for segs, c, lw in [(_section_segments(d["lumen"][k].astype(np.float64), own), "k", 0.6),
                            (_section_segments(q, tf), "#c03030", 0.8), (_section_segments(q, pf), "#3060d0", 0.8)] + \
                [(s, c, 0.6) for s, c in static]:
            ax.add_collection(LineCollection(1e3 * segs[:, :, [0, 2]], colors=c, linewidths=lw))
        x = d["x"][k]
        near = np.abs(x[:, 1]) < args.band
        ax.plot(1e3 * x[near, 0], 1e3 * x[near, 2], "o", ms=1.6, color="#1f77b4")
        ax.set_title(f"t = {t[k]:.2f} s", fontsize=8, pad=2)
        ax.set_aspect("equal")
        ax.set_xlim(55, 150)
        ax.set_ylim(40, 130)
        ax.tick_params(labelsize=6)
    fig.suptitle("mid-sagittal section (y = 0, mm): skin (black), tongue (red), soft palate (blue), maxilla, "
                 "pharynx wall; bolus |y| < %.1f mm" % (1e3 * args.band), fontsize=7)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(args.png, dpi=args.dpi)
    print(args.png)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("out")
    r.add_argument("--t", type=float, default=1.0)
    r.add_argument("--dx", type=float, default=3.0e-3)
    r.add_argument("--frame", type=float, default=0.05)
    r.add_argument("--set", nargs="*")
    data = str(ROOT.parent / "shared/data/artisynth-airway")
    r.add_argument("--data", default=data)
    an = sub.add_parser("analyse")
    an.add_argument("npz")
    an.add_argument("--smoothing", nargs="*", default=["0", "0.002", "0.004"])
    an.add_argument("--data", default=data)
    pi = sub.add_parser("picture")
    pi.add_argument("npz")
    pi.add_argument("png")
    pi.add_argument("--every", type=float, default=0.1)
    pi.add_argument("--band", type=float, default=3.0e-3)
    pi.add_argument("--dpi", type=float, default=80)
    pi.add_argument("--data", default=data)
    a = ap.parse_args(argv)
    {"run": run, "analyse": analyse, "picture": picture}[a.cmd](a)


if __name__ == "__main__":
    main()
