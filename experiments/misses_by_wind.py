"""Which leaks a run missed, split by whether the wind blew their plume into a wall.

Usage: ``python experiments/misses_by_wind.py RUN_DIR [--reach M]``, with RUN_DIR a
folder written by ``gasbench run`` (it reads ``run.json``, ``trials.csv`` and
``sources.csv``).  A leak's plume "meets a wall" when a point 0.5, 1.0, ... up to
``--reach`` metres (default 1.5) straight downwind of it lies in a cell that is not free.
Those are the leaks whose reading depends most on what the plume model does at walls:
with ``gas.reflect_walls: false`` the gas that reaches the wall is lost; by default the
leak's own wall turns a wind into it along the wall and reflects the gas (see
``gasbench/gas.py``).  Compare two runs that differ only in that key.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from gasbench.gas import Wind
from gasbench.scenario import scenario_from_dict


def meets_wall(grid, x: float, y: float, wind: Wind, reach: float) -> bool:
    """Whether a point up to ``reach`` [m] downwind of (x, y) [m] is off the grid or not free."""
    ux, uy = wind.unit
    dist = np.arange(0.5, reach + 1e-9, 0.5)
    rows, cols = grid.world_to_cell(x + ux * dist, y + uy * dist)
    inside = grid.contains(rows, cols)
    return bool((~inside).any() or (~grid.free[rows[inside], cols[inside]]).any())


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--reach", type=float, default=1.5, help="how far downwind to look [m] (default 1.5)")
    args = ap.parse_args(argv)
    run = json.loads((args.run_dir / "run.json").read_text())
    grid = scenario_from_dict(run["scenario"], where=str(args.run_dir / "run.json")).load_grid()
    trials = pd.read_csv(args.run_dir / "trials.csv").set_index("seed")
    sources = pd.read_csv(args.run_dir / "sources.csv")
    sources = sources[sources["covering"] > 0]
    wall = [meets_wall(grid, r.x, r.y, Wind.from_meteorological(trials.loc[r.seed, "wind_speed_m_s"],
                                                                trials.loc[r.seed, "wind_direction_deg"]), args.reach)
            for r in sources.itertuples()]
    sources = sources.assign(plume_meets_wall=wall)
    for meets, group in sources.groupby("plume_meets_wall"):
        missed = int((~group["detected"].astype(bool)).sum())
        print(f"plume {'meets a wall' if meets else 'clear of walls'} within {args.reach:g} m: "
              f"{len(group)} covered leaks, {missed} missed ({missed / len(group):.0%}), "
              f"median margin {group['margin'].median():.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
