"""Shared fixtures: the real ROS maps from ../shared/maps and small grids."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: The real maps: ``../shared/maps`` beside the checkout, or the folder $GASBENCH_SHARED_MAPS
#: names (a clone elsewhere); their tests are skipped, saying where they looked, without them.
SHARED_MAPS = Path(os.environ.get("GASBENCH_SHARED_MAPS") or Path(__file__).resolve().parents[2] / "shared" / "maps")


@pytest.fixture(scope="session")
def shared_maps() -> Path:
    if not (SHARED_MAPS / "warehouse.yaml").exists():
        pytest.skip(f"real maps not found at {SHARED_MAPS}")
    return SHARED_MAPS


ROOMS = """
##########
#........#
#........#
#....#...#
#....#...#
#....#...#
##########
"""


def rooms_scenario(sweep_step_deg: float = 2.0, **overrides):
    """8 x 5 free cells of 1 m split by a wall stub; one strong leak near a wall."""
    from gasbench.scenario import apply_overrides, scenario_from_dict

    s = scenario_from_dict({
        "name": "rooms",
        "map": {"ascii": ROOMS, "cell_size_m": 1.0, "obstacle_height_m": 2.5},
        "sensing": {"headings": 4, "radius_m": 6.0, "fov_deg": 90.0, "sweep_step_deg": sweep_step_deg},
        "motion": {"start": [1.5, 1.5, 0.0]},
        "gas": {"sources": {"count": 1, "placement": "near_walls", "min_spacing_m": 1.0, "height_m": 0.5,
                            "rate_g_s": [0.3, 0.3]},
                "wind": {"speed_m_s": [0.3, 0.3], "stability": ["B"]}, "sigma0_m": 0.3},
    }, where="test")
    return apply_overrides(s, overrides) if overrides else s
