import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the shared data folder beside the checkout (never committed into the project)
AIRWAY_DATA = Path(os.environ.get("WARPSKIN_AIRWAY_DATA", ROOT.parent / "shared" / "data" / "artisynth-airway"))


@pytest.fixture(scope="session")
def wp():
    from warpskin.device import init_warp

    return init_warp()


@pytest.fixture(scope="session")
def airway_data():
    if not (AIRWAY_DATA / "README.md").is_file():
        pytest.skip(f"ArtiSynth airway data not found at {AIRWAY_DATA} (set WARPSKIN_AIRWAY_DATA to its folder)")
    return AIRWAY_DATA
