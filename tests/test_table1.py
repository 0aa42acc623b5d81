"""Paper Table I in CI: `gasbench run indoor --trials 10 --seed 0` end to end.

The paper (§VI-A) reports, over 10 indoor runs with 4 leaks each, every leak found, no
false negatives and 6 false positives.  In simulation every number here comes out of
the plume physics and the ray casts; see README ("Table I") for the measured table and
why a few configurations right next to a leak read negative.
"""

from __future__ import annotations

import pandas as pd
import pytest

from gasbench.cli import main


@pytest.fixture(scope="module")
def indoor_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1") / "run"
    assert main(["run", "indoor", "--trials", "10", "--seed", "0", "--out", str(out)]) == 0
    return out


def test_table1_indoor(indoor_run, capsys):
    trials = pd.read_csv(indoor_run / "trials.csv")
    confs = pd.read_csv(indoor_run / "configurations.csv")
    with capsys.disabled():  # CI's log shows the table
        print("\n" + (indoor_run / "table1.md").read_text())
    assert len(trials) == 10 and (trials["status"] == "ok").all()
    assert trials["sources"].sum() == 40
    # each row names its Table I column, in every frame
    assert trials["trial"].tolist() == list(range(1, 11))
    src_trial = pd.read_csv(indoor_run / "sources.csv").set_index("seed")["trial"]
    assert (confs["trial"] == confs["seed"] + 1).all() and (src_trial == src_trial.index + 1).all()
    # the paper found every leak; here the misses must be leaks below the sensor's
    # limit (checked per leak below), not leaks the plan or the sweep looked past
    assert (trials["detected"] + trials["missed"] == trials["sources"]).all()
    # the table's FP/FN are exactly the per-configuration outcomes
    by_trial = confs.groupby("seed")[["false_positive", "false_negative", "positive"]].sum()
    assert by_trial["false_positive"].tolist() == trials["false_positives"].tolist()
    assert by_trial["false_negative"].tolist() == trials["false_negatives"].tolist()
    assert by_trial["positive"].tolist() == trials["positives"].tolist()
    assert (confs["false_positive"] <= confs["positive"]).all()
    assert ((confs["sources_covered"] > 0) | ~confs["false_negative"]).all()
    # mission clock of the executed plan = the plan's mission time
    import json

    plan = json.loads((indoor_run / "plan.json").read_text())
    assert trials["mission_time_s"].round(6).eq(round(plan["totals"]["mission_time_s"], 6)).all()
    table = (indoor_run / "table1.md").read_text()
    for row in ("Gas Sources", "False Positive", "False Negative", "Total", "Detection rate"):
        assert row in table
    # seed 0 is deterministic: the figures README quotes, and the table says them
    totals = tuple(int(trials[k].sum()) for k in ("detected", "false_positives", "false_negatives"))
    assert totals == (38, 42, 2)
    assert "| Detected | 4 | 4 | 4 | 4 | 3 | 4 | 4 | 4 | 3 | 4 | 38 |" in table
    assert "| False Positive | 6 | 6 | 4 | 4 | 3 | 6 | 3 | 3 | 2 | 5 | 42 |" in table
    assert "| False Negative | 0 | 0 | 0 | 0 | 1 | 0 | 0 | 0 | 1 | 0 | 2 |" in table
    assert "Detection rate: 38/40 sources (95.0%)" in table
    # every trial draws its own leaks, wind and stability from the scenario's ranges
    src = pd.read_csv(indoor_run / "sources.csv")
    assert src["rate_g_s"].between(0.1, 0.5).all() and src["rate_g_s"].nunique() == 40
    assert trials["wind_direction_deg"].nunique() == 10 and set(trials["stability"]) == {"A", "B"}
    for name in ("run.json", "plan.json", "grid.yaml", "grid.pgm", "summary.png", "trial_01.png", "trial_10.png"):
        assert (indoor_run / name).exists(), name
    # per leak: the plan covers every one, and any leak it misses is below the sensor's
    # limit (no covering beam holds threshold - background of that leak's own gas)
    src = pd.read_csv(indoor_run / "sources.csv")
    assert len(src) == 40 and (src["covering"] > 0).all()
    assert src.groupby("seed")["detected"].sum().tolist() == trials["detected"].tolist()
    assert (src.loc[~src["detected"], "margin"] < 1).all()
    # the summary figure's third panel plots every covered leak's margin
    import matplotlib

    matplotlib.use("Agg")
    from gasbench.plots import plot_summary

    fig = plot_summary(trials, confs, 1000.0, src)
    points = sum(len(c.get_offsets()) for c in fig.axes[2].collections)
    assert len(fig.axes) == 3 and points == 40


def test_same_seed_same_trials_csv(indoor_run, tmp_path):
    again = tmp_path / "again"
    assert main(["run", "indoor", "--trials", "10", "--seed", "0", "--out", str(again)]) == 0
    assert (again / "trials.csv").read_bytes() == (indoor_run / "trials.csv").read_bytes()
    assert (again / "configurations.csv").read_bytes() == (indoor_run / "configurations.csv").read_bytes()
    assert (again / "sources.csv").read_bytes() == (indoor_run / "sources.csv").read_bytes()


def test_outdoor_single_run(tmp_path):
    out = tmp_path / "outdoor"
    assert main(["run", "outdoor", "--trials", "1", "--out", str(out)]) == 0
    trials = pd.read_csv(out / "trials.csv")
    assert trials["sources"].iloc[0] == 4 and trials["status"].iloc[0] == "ok"
    # paper §VI-B: all four leaks found; no configuration covering one reads negative
    assert trials["detected"].iloc[0] == 4 and trials["false_negatives"].iloc[0] == 0
    confs = pd.read_csv(out / "configurations.csv")
    assert int(confs["false_positive"].sum()) == trials["false_positives"].iloc[0]


@pytest.mark.slow
def test_worker_processes_give_the_same_trials(indoor_run, tmp_path):
    out = tmp_path / "workers"
    assert main(["run", "indoor", "--trials", "10", "--seed", "0", "--workers", "2", "--out", str(out)]) == 0
    assert (out / "trials.csv").read_bytes() == (indoor_run / "trials.csv").read_bytes()
    assert (out / "configurations.csv").read_bytes() == (indoor_run / "configurations.csv").read_bytes()
    assert (out / "sources.csv").read_bytes() == (indoor_run / "sources.csv").read_bytes()
