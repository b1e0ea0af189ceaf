"""The README's Python examples run as written."""

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def example(section: str) -> str:
    text = README.read_text(encoding="utf-8")
    part = text[text.index(f"<!-- section: {section} -->"):]
    return re.search(r"```python\n(.*?)```", part, re.S).group(1)


@pytest.mark.parametrize("section", ["skinning", "dynamics"])
def test_readme_example_runs(wp, section):
    scope = {}
    exec(compile(example(section), f"README.md ({section})", "exec"), scope)
    if section == "skinning":
        G, u, xdot, f, wr, nf = (scope[k] for k in ("G", "u", "xdot", "f", "wrenches", "node_forces"))
        assert np.allclose(xdot.ravel(), G @ u, atol=1e-5 * np.abs(G @ u).max())
        assert np.allclose(np.concatenate([wr.ravel(), nf.ravel()]), G.T @ f.ravel(), atol=1e-6)
