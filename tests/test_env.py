"""The Gymnasium environment gasbench/Inspection-v0: API, determinism, plans, bad input."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import rooms_scenario
from gymnasium.utils.env_checker import check_env

import gasbench  # noqa: F401  (registers the env)
from gasbench.envs import ENV_IDS
from gasbench.envs.inspection import InspectionEnv
from gasbench.errors import GasbenchError
from gasbench.evaluate import run_trial, world_of
from gasbench.pipeline import load_problem, plan_scenario
from gasbench.scenario import apply_overrides

ENV_ID = "gasbench/Inspection-v0"

@pytest.fixture(scope="module")
def rooms():
    s = rooms_scenario(sweep_step_deg=3.0)
    return s, load_problem(s)


def make(rooms, **kw):
    _, problem = rooms
    return gym.make(ENV_ID, problem=problem, **kw)


def test_registered_on_import_without_pybullet():
    assert set(ENV_IDS) <= set(gym.registry)
    code = ("import sys, gasbench, gymnasium; assert 'gasbench/Inspection-v0' in gymnasium.registry; "
            "assert 'pybullet' not in sys.modules; assert 'gasbench.envs.inspection' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("sim", [False, True], ids=["geometric", "sim"])
def test_check_env(rooms, sim):
    env = make(rooms, sim=sim, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_make_by_scenario_name():
    env = gym.make(ENV_ID, scenario="random-8")
    obs, info = env.reset(seed=1)
    assert obs["coverage"].shape == (8, 8)
    assert env.action_space.n == env.unwrapped.problem.cands.n
    assert info["coverage"] == 0.0 and info["action_mask"].dtype == np.int8
    env.close()


def test_make_by_scenario_path():
    from gasbench.scenario import SCENARIO_DIR

    env = gym.make(ENV_ID, scenario=SCENARIO_DIR / "random.yaml")  # a pathlib.Path
    assert env.unwrapped.problem.cands.n > 0
    env.close()


def _rollout(env, seed, n_steps=6):
    obs, info = env.reset(seed=seed)
    env.action_space.seed(int(seed))  # the action space takes Python ints only
    out = [(obs, info)]
    for _ in range(n_steps):
        a = env.action_space.sample(mask=info["action_mask"])
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("sim", [False, True], ids=["geometric", "sim"])
def test_same_seed_same_rollout(rooms, sim):
    from gymnasium.utils.env_checker import data_equivalence

    a, b = make(rooms, sim=sim), make(rooms, sim=sim)
    ra, rb = _rollout(a, 7), _rollout(b, 7)
    assert data_equivalence(ra, rb, exact=True)
    assert len(ra) > 2
    # a reset leaves nothing of the episode before (positives, counts, coverage)
    _rollout(b, 3, n_steps=20)
    assert data_equivalence(_rollout(b, 7), ra, exact=True)
    a.close()
    b.close()


def test_plan_rollout_returns_minus_mission_time(rooms):
    scenario, problem = rooms
    plan = plan_scenario(scenario, problem=problem).plan
    env = make(rooms)
    env.reset(seed=0)
    ret, terminated = 0.0, False
    for i, c in enumerate(plan.candidates):
        assert not terminated
        _, r, terminated, truncated, info = env.step(int(c))
        assert not truncated and not info["masked"]
        terms = info["reward_terms"]
        assert r == pytest.approx(sum(terms.values()))
        assert -terms["travel"] == pytest.approx(plan.steps[i].travel_time_s)
        ret += r
    assert terminated and info["coverage"] == 1.0
    assert -info["reward_terms"]["return"] == pytest.approx(plan.return_time_s)
    assert ret == pytest.approx(-plan.mission_time_s, rel=1e-12)
    assert info["mission_time_s"] == pytest.approx(plan.mission_time_s, rel=1e-12)
    with pytest.raises(GasbenchError, match="terminated"):
        env.step(0)
    env.close()


def test_an_episode_replayed_as_a_plan_is_the_episode(rooms, tmp_path):
    """plan_from_order(env.visited): the plan visits the episode's configurations in its
    order, with its mission time, and run_trial scores it as the env did."""
    from gasbench.pipeline import plan_from_order
    from gasbench.plan import Plan

    scenario, problem = rooms
    env = make(rooms, sim=True)
    _, info = env.reset(seed=1)
    terminated = False
    while not terminated:  # nearest useful configuration first: not a tour any planner makes
        gain = env.unwrapped.gains()
        times = np.where(gain > 0, env.unwrapped.travel_times(), np.inf)
        _, _, terminated, _, info = env.step(int(np.argmin(times)))
    visited = env.unwrapped.visited
    env.close()
    res = plan_from_order(scenario, visited, problem=problem, planner="nearest-first")
    plan = res.plan
    assert [int(c) for c in plan.candidates] == visited and res.tour.method == "given"
    assert plan.mission_time_s == pytest.approx(info["mission_time_s"], rel=1e-12)
    assert Plan.load(plan.save(tmp_path / "plan.json")).candidates.tolist() == visited
    with world_of(scenario, problem.grid) as world:
        row = run_trial(scenario, plan, problem.cands, world, 1).row
    assert (row["planner"], row["sources"], row["detected"]) == ("nearest-first", info["sources"], info["detections"])
    assert (row["false_positives"], row["false_negatives"]) == (info["false_positives"], info["false_negatives"])
    # an order that is no cover is refused as a planner's would be
    with pytest.raises(GasbenchError, match="more than once"):
        plan_from_order(scenario, [*visited, visited[0]], problem=problem)
    with pytest.raises(GasbenchError, match="free cells unseen"):
        plan_from_order(scenario, visited[:1], problem=problem)
    with pytest.raises(GasbenchError, match="integer"):
        plan_from_order(scenario, [float(c) for c in visited], problem=problem)


@pytest.mark.parametrize("scan", ["one row", "aimed raster"])
def test_sim_rollout_matches_gasbench_run(rooms, scan):
    """Trial seed S of the env reproduces trial S of run_trial: same leaks, readings, counts,
    with the paper's single sweep and with aimed raster rows."""
    scenario, problem = rooms
    if scan == "aimed raster":
        scenario = apply_overrides(scenario, {"sensing.ground_ranges_m": [2.0, 6.0], "sensing.aim_height_m": 0.5})
        problem = load_problem(scenario)
    plan = plan_scenario(scenario, problem=problem).plan
    for seed in (0, 1):
        with world_of(scenario, problem.grid) as world:
            trial = run_trial(scenario, plan, problem.cands, world, seed)
        row = trial.row
        env = make((scenario, problem), sim=True)
        _, info = env.reset(seed=seed)
        readings = []
        for c in plan.candidates:
            _, _, _, _, info = env.step(int(c))
            readings.append(info["max_reading_ppm_m"])
        env.close()
        np.testing.assert_allclose(readings, trial.configurations["max_reading"].to_numpy(), rtol=1e-12)
        assert info["sources"] == row["sources"]
        assert info["detections"] == row["detected"]
        assert info["false_positives"] == row["false_positives"]
        assert info["false_negatives"] == row["false_negatives"]


def test_sim_observes_positives(rooms):
    env = make(rooms, sim=True)
    found = False
    for seed in range(4):
        _, info = env.reset(seed=seed)
        term = False
        while not term:
            c = int(np.flatnonzero(info["action_mask"])[0])
            obs, _, term, _, info = env.step(c)
            if info["positive"]:
                assert obs["positives"].any()
                found = True
        assert info["max_reading_ppm_m"] > 0
    assert found, "a 0.3 g/s leak in a small room should read positive at least once"
    env.close()


def test_time_limit_truncates(rooms):
    env = make(rooms, max_episode_steps=2)
    _, info = env.reset(seed=0)
    c = int(np.flatnonzero(info["action_mask"])[0])
    _, _, term, trunc, _ = env.step(c)
    assert not trunc
    _, _, term, trunc, _ = env.step(c)  # masked now: no new cells
    assert trunc and not term
    env.close()


def test_masked_action_is_charged_but_covers_nothing(rooms):
    env = make(rooms)
    _, info = env.reset(seed=0)
    c = int(np.flatnonzero(info["action_mask"])[0])
    _, _, _, _, info = env.step(c)
    assert info["new_cells"] > 0 and not info["masked"]
    cov = info["coverage"]
    masked = np.flatnonzero(info["action_mask"] == 0)
    assert c in masked
    _, r, term, _, info = env.step(c)  # same configuration again
    assert info["masked"] and info["new_cells"] == 0 and info["coverage"] == cov and not term
    assert r == pytest.approx(-rooms[1].cost[c])  # no travel, the sweep is paid
    env.close()


def test_bad_input(rooms):
    env = make(rooms).unwrapped
    with pytest.raises(GasbenchError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    n = env.action_space.n
    for bad in (n, -1, 1.5, "3"):
        with pytest.raises(GasbenchError, match="candidate index"):
            env.step(bad)
    with pytest.raises(GasbenchError, match="unknown reset option"):
        env.reset(options={"bogus": 1})
    with pytest.raises(GasbenchError, match="unknown scenario"):
        gym.make(ENV_ID, scenario="indoorr")
    with pytest.raises(GasbenchError, match="render_mode"):
        InspectionEnv(problem=rooms[1], render_mode="human")
    env.close()


def test_render_rgb_array(rooms):
    env = make(rooms, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(3)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 0
    env.close()


def test_reset_start_option_and_observation_layers(rooms):
    env = make(rooms).unwrapped
    obs, _ = env.reset(seed=0, options={"start": 5})
    r, c, h = env.problem.graph.pose(5)
    assert obs["pose"].tolist() == [r, c, h]
    occ = obs["occupancy"]
    assert (occ[env.problem.grid.occupied] == 1).all() and (occ[env.problem.grid.free] == 0).all()
    obs, _, _, _, _ = env.step(5)
    seen = env.problem.cands.cells[env.problem.cands.seen_by(5)]
    assert obs["coverage"][seen[:, 0], seen[:, 1]].all()
    assert obs["coverage"].sum() == len(seen)
    assert math.isclose(env.coverage, len(seen) / env.problem.cands.n_free)


def test_sim_must_be_a_bool(rooms):
    with pytest.raises(GasbenchError, match=r"sim must be True or False, got 'no'"):
        make(rooms, sim="no")
    with pytest.raises(GasbenchError, match=r"sim must be True or False, got 1"):
        InspectionEnv(problem=rooms[1], sim=1)
    assert InspectionEnv(problem=rooms[1], sim=np.bool_(False)).sim is False


def test_step_takes_only_integer_scalars(rooms):
    env = make(rooms).unwrapped
    env.reset(seed=0)
    n = env.action_space.n
    for bad in (True, False, np.bool_(True), [1], np.array([1]), np.array([1, 2]), np.array(1.0), None):
        with pytest.raises(GasbenchError, match=rf"integer candidate index in 0\.\.{n - 1} .*not a bool.*got"):
            env.step(bad)
    assert env.visited == []  # nothing was run as action 1
    for good in (1, np.int64(1), np.uint8(1), np.array(1)):  # what Discrete(n).contains accepts
        assert env.action_space.contains(good)
        env.reset(seed=0)
        env.step(good)
        assert env.visited == [1]
    env.close()


def test_reset_options_must_be_a_dict_with_an_integer_start(rooms):
    env = make(rooms).unwrapped
    n = env.problem.graph.n_nodes
    for bad in (True, np.bool_(False), 1.0, "2", n, -1):  # n: one past the last node
        with pytest.raises(GasbenchError, match=rf"reset option start .*not a bool.* in 0\.\.{n - 1}, got"):
            env.reset(options={"start": bad})
    for bad in ([1], "start", 3):
        with pytest.raises(GasbenchError, match=r"reset options must be a dict .* or None, got"):
            env.reset(options=bad)
    _, info = env.reset(seed=0, options={"start": np.int64(5)})
    assert env.pose_node == 5 and info["steps"] == 0
    env.reset(seed=0, options={})
    assert env.pose_node == env.problem.start
    env.close()


def test_a_numpy_integer_seed_is_the_same_seed(rooms):
    """A seed drawn with numpy (``np.int64``) passes the env's check and gives the same
    rollout as the Python int."""
    from gymnasium.utils.env_checker import data_equivalence

    a, b = make(rooms), make(rooms)
    assert data_equivalence(_rollout(a, np.int64(3)), _rollout(b, 3), exact=True)
    a.close()
    b.close()


@pytest.mark.parametrize("seed", [-1, "7", 1.5, True])
def test_reset_seed_must_be_a_whole_number(seed):
    env = InspectionEnv(scenario="random-6", sim=False)
    with pytest.raises(GasbenchError, match="reset seed must be None or a whole number >= 0"):
        env.reset(seed=seed)


def test_the_env_reads_v_as_the_planners_do(rooms):
    # a hand-made problem whose V stores a zero: the env's gains and coverage agree with the
    # planners', for which a stored zero is no visibility
    import dataclasses

    from gasbench.planners.reduce import visibility_matrix

    _, problem = rooms
    VT = problem.cands.VT.copy()
    VT.data[VT.indptr[0]] = False  # candidate 0 no longer sees its first cell
    odd = dataclasses.replace(problem, cands=dataclasses.replace(problem.cands, VT=VT))
    env = gym.make(ENV_ID, problem=odd)
    env.reset(seed=0)
    seen = np.diff(visibility_matrix(odd.cands.V).tocsc().indptr)
    assert env.unwrapped.gains().tolist() == seen.tolist()
    env.step(0)
    assert env.unwrapped.covered.sum() == seen[0]
    env.close()


def test_policy_helpers_before_reset_say_so(rooms):
    env = make(rooms).unwrapped
    for name in ("action_masks", "gains", "travel_times"):
        with pytest.raises(GasbenchError, match=rf"call reset\(\) before {name}"):
            getattr(env, name)()
    with pytest.raises(GasbenchError, match="call reset"):
        env.route_to(0)
    for name in ("pose_node", "visited", "covered", "coverage", "mission_time_s"):
        with pytest.raises(GasbenchError, match=f"call reset\\(\\) before {name}"):
            getattr(env, name)
    env.reset(seed=0)
    assert env.action_masks().dtype == np.int8 and env.visited == [] and env.coverage == 0.0
    env.close()


def test_detections_of_earlier_sweeps_stay_detected(rooms):
    """Two leaks: a later positive sweep that sees neither (a false positive) or only the
    other one leaves the earlier detections counted, as run_trial counts them."""
    scenario = apply_overrides(rooms[0], {"gas.sources.count": 2, "gas.sources.min_spacing_m": 3.0})
    problem = load_problem(scenario)
    plan = plan_scenario(scenario, problem=problem).plan
    env = make((scenario, problem), sim=True)
    with world_of(scenario, problem.grid) as world:
        for seed in (0, 2):  # seed 0: both found, then a false positive; 2: a false positive, then a leak a sweep
            _, info = env.reset(seed=seed)
            counts = []
            for c in plan.candidates:
                _, _, _, _, info = env.step(int(c))
                counts.append(info["detections"])
            row = run_trial(scenario, plan, problem.cands, world, seed).row
            assert counts == sorted(counts) and counts[-1] == row["detected"] == 2
            assert info["false_positives"] == row["false_positives"] == 1
            assert info["detection_rate"] == 1.0
    env.close()


def test_unknown_cells_are_2_in_the_occupancy_layer():
    from gasbench.scenario import scenario_from_dict

    ascii_map = "#######\n#..?..#\n#.....#\n#######\n"
    scenario = scenario_from_dict({"name": "fog", "map": {"ascii": ascii_map, "cell_size_m": 1.0},
                                   "sensing": {"headings": 4, "radius_m": 3.0, "fov_deg": 90.0},
                                   "motion": {"start": [1.5, 1.5, 0.0]}}, where="test")
    env = InspectionEnv(scenario=scenario)
    obs, _ = env.reset(seed=0)
    occ = obs["occupancy"]
    assert occ[2, 3] == 2 and (occ == 2).sum() == 1  # row 0 is the southern row: '?' is in row 2
    assert (occ == 1).sum() == 7 + 7 + 2 + 2 and (occ == 0).sum() == 9
    assert env.observation_space["occupancy"].contains(occ)
    env.close()
