"""The F1-F2 chart of the area-target postures (docs/vowels.md, "Area targets"): each vowel run alone from
rest by ``warpskin speech postures --targets area --contact --hold 0.1 --glide 0.1 --sequence V --json``
(its summary saved to a file), with the node-target postures of the same docs page for comparison.

    python docs/experiments/vowels_area_chart.py i.json a.json [...] --out docs/images/vowels-chart-area.png
"""

import argparse
import json

from warpskin.acoustics.plots import plot_f1_f2


def _summary(path):
    txt = open(path, encoding="utf-8").read()
    return json.loads(txt[txt.index("{"): txt.rindex("}") + 1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", help="saved --json summaries of area-target runs")
    ap.add_argument("--nodes", help="a saved --json summary of the node-target postures (optional)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    pts = {}
    for path, label in [(p, "area targets") for p in a.runs] + ([(a.nodes, "node targets")] if a.nodes else []):
        s = _summary(path)
        for key, f in s.items():
            if key.endswith("F1-F3 transfer function (Hz)"):
                v = key.split("/")[1]
                pts[f"/{v}/ {label} (TF)"] = f[:2]
                cp = s.get(f"/{v}/ F1-F3 closed-phase LPC of the sound (Hz)")
                if cp and None not in cp[:2]:
                    pts[f"/{v}/ {label} (closed-phase LPC)"] = cp[:2]
    plot_f1_f2(a.out, pts, title="Area-target postures (warpskin) vs adult-male ranges")


if __name__ == "__main__":
    main()
