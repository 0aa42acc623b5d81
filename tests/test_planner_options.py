"""Planner options: --planner-option on plan/run/compare, sweep specs' planner_options,
their checks before any work, and their record in plan.json, run.json and task ids."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

from gasbench import pipeline
from gasbench.cli import main, parse_planner_options
from gasbench.errors import GasbenchError
from gasbench.pipeline import load_problem, plan_scenario
from gasbench.plan import Plan
from gasbench.planners import zoo
from gasbench.planners.cover import ConvSPPOptions
from gasbench.scenario import load_scenario
from gasbench.sweep import TASK_SCHEMA, _identity, expand, load_spec, run_task, spec_from_dict

CONV_SPP_OPTIONS = tuple(f.name for f in dataclasses.fields(ConvSPPOptions))


@pytest.fixture(scope="module")
def random8():
    return load_problem(load_scenario("random-8"))


# -- which options a planner takes ------------------------------------------------------

def test_each_built_in_planner_lists_the_options_it_takes():
    assert zoo.planner_options("conv-spp") == CONV_SPP_OPTIONS
    assert zoo.planner_options("exact") == ("time_limit", "mip_gap", "warm_start", "threads")
    assert zoo.planner_options("greedy") == ()
    assert zoo.planner_options("random") == ("seed",)
    assert zoo.planner_options("lawnmower") == ("lane_spacing_m", "stop_spacing_m")
    assert zoo.planner_options("next-best-smell") == ("weights",)


def test_unknown_option_names_the_option_the_planner_and_what_it_takes():
    with pytest.raises(GasbenchError) as info:
        zoo.check_options("conv-spp", {"max_iteration": 1})
    assert str(info.value) == ("planner 'conv-spp': unknown option 'max_iteration' (did you mean "
                               f"'max_iterations'?); it takes {', '.join(CONV_SPP_OPTIONS)}")
    with pytest.raises(GasbenchError, match=r"^planner 'greedy': unknown option 'seed'; it takes no options$"):
        zoo.check_options("greedy", {"seed": 1})


def _plugin(tmp_path):
    f = tmp_path / "mine.py"
    f.write_text("from gasbench.planners.zoo import select\n\n"
                 "def anything(problem, **options):\n    return select(problem, 'greedy')\n\n"
                 "def fixed(problem, k=1, *, depth=2):\n    return select(problem, 'greedy')\n")
    return f


def test_a_plug_in_takes_its_keyword_parameters_or_anything_with_kwargs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _plugin(tmp_path)
    before = dict(zoo.PLANNERS)
    try:
        assert zoo.planner_options("mine.py:anything") is None
        assert zoo.check_options("mine.py:anything", {"whatever": [1, 2]}) == {"whatever": [1, 2]}
        assert zoo.planner_options("mine.py:fixed") == ("k", "depth")
        with pytest.raises(GasbenchError, match=r"planner 'mine.py:fixed': unknown option 'dept' \(did you mean "
                                                r"'depth'\?\); it takes k, depth"):
            zoo.check_options("mine.py:fixed", {"dept": 3})
    finally:
        zoo.PLANNERS.clear()
        zoo.PLANNERS.update(before)


@pytest.mark.parametrize(("planner", "options", "says"), [
    ("conv-spp", {"max_iterations": 0}, "conv-spp option max_iterations=0; allowed: an integer >= 1"),
    ("conv-spp", {"tau": float("nan")}, "conv-spp option tau=nan; allowed: a number in (0, 1)"),
    ("conv-spp", {"backend": "higs"}, "conv-spp: unknown LP backend 'higs'"),
    ("exact", {"time_limit": -1.0}, "exact: time_limit must be a finite number of seconds > 0"),
    ("exact", {"mip_gap": float("nan")}, "exact: mip_gap must be a number in [0, 1)"),
    ("exact", {"time_limit": None}, "exact: time_limit must be a finite number of seconds > 0, got None"),  # was a
    # TypeError in the solver, after the problem was built
    ("exact", {"threads": 0}, "exact: threads must be 1, got 0"),       # HiGHS: silently its default
    ("exact", {"threads": 2}, "exact: threads must be 1, got 2"),       # HiGHS: "Not Set", the MIP never ran
    ("exact", {"threads": 2.5}, "exact: threads must be 1, got 2.5"),
    ("exact", {"warm_start": [1.5]}, "exact: warm_start must be a list of candidate indices"),  # was truncated to 1
    ("exact", {"warm_start": [-1]}, "exact: warm_start holds -1, which is no candidate index (>= 0)"),
    ("random", {"seed": -1}, "random: seed must be a whole number >= 0"),
    ("lawnmower", {"stop_spacing_m": float("nan")}, "lawnmower: stop_spacing_m: the spacing must be finite"),
    ("next-best-smell", {"weights": {"travel": -1}}, "next-best-smell: weights must be finite, >= 0"),
])
def test_a_bad_value_gets_the_planners_own_error_before_any_work(planner, options, says, monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("the problem was built before the options were checked")

    monkeypatch.setattr(pipeline, "load_problem", no_work)
    with pytest.raises(GasbenchError) as info:
        plan_scenario(load_scenario("random-8"), planner=planner, cover_options=options)
    assert says in str(info.value)


def test_an_unknown_option_is_refused_before_the_problem_is_built(monkeypatch):
    monkeypatch.setattr(pipeline, "load_problem", lambda *a, **k: pytest.fail("built the problem"))
    with pytest.raises(GasbenchError, match="unknown option 'sed'"):
        plan_scenario(load_scenario("random-8"), planner="random", cover_options={"sed": 3})


def test_a_warm_start_beyond_the_candidates_is_refused(random8):
    with pytest.raises(GasbenchError, match=rf"warm_start holds {random8.cands.n}, which is no candidate index "
                                            rf"\(0..{random8.cands.n - 1}\)"):
        zoo.select(random8, "exact", warm_start=[0, random8.cands.n])


def test_the_cvxpy_back_end_leaves_highs_usable_in_the_process(random8):
    """cvxpy's HiGHS used to size HiGHS's per-process thread scheduler to its default;
    every one-thread HiGHS run after it (the support ILP, the next conv-SPP's LPs) then
    did nothing: the cover came out "repaired", or the LP "did not solve (Not Set)"."""
    for backend in ("cvxpy", "highs"):
        cover = zoo.select(random8, "conv-spp", backend=backend)
        assert cover.status == "optimal" and cover.info["support_ilp_status"] == "Optimal", backend


# -- what the options do, and where they are recorded ------------------------------------

def test_conv_spp_iteration_cap_from_the_command_line_changes_the_plan(random8):
    """``--planner-option max_iterations=1`` reaches Algorithm 1: one LP, a trace of one."""
    default = plan_scenario(random8.scenario, problem=random8)
    assert len(default.cover.trace) > 1
    options = parse_planner_options(["max_iterations=1"], ["conv-spp"])
    assert options == {"conv-spp": {"max_iterations": 1}}
    capped = plan_scenario(random8.scenario, problem=random8, cover_options=options["conv-spp"])
    assert len(capped.cover.trace) == 1 and capped.cover.info["iterations"] == 1
    assert capped.plan.planner_options == {"max_iterations": 1} and default.plan.planner_options == {}


def test_plan_cli_records_the_options_and_plan_json_round_trips(tmp_path, capsys):
    out = tmp_path / "p"
    assert main(["plan", "random-8", "--planner-option", "max_iterations=1", "--planner-option",
                 "ilp_node_limit=null", "--planner-option", "backend=highs-full", "--out", str(out)]) == 0
    assert 'planner options backend="highs-full", ilp_node_limit=null, max_iterations=1' in capsys.readouterr().out
    data = json.loads((out / "plan.json").read_text())
    assert data["planner_options"] == {"max_iterations": 1, "ilp_node_limit": None, "backend": "highs-full"}
    plan = Plan.load(out / "plan.json")
    assert plan.planner_options == data["planner_options"]
    assert Plan.from_dict(plan.to_dict()) == plan


def test_plan_json_holds_options_as_json_values_and_checks_them(random8, tmp_path):
    res = plan_scenario(random8.scenario, planner="exact", problem=random8, time_limit=5.0,
                        cover_options={"warm_start": np.array([0, 1]), "threads": np.int64(1)})
    assert res.plan.planner_options == {"warm_start": [0, 1], "threads": 1, "time_limit": 5.0}
    back = Plan.load(res.plan.save(tmp_path / "plan.json"))
    assert back == res.plan
    data = res.plan.to_dict()
    del data["planner_options"]  # plans from before the options: none
    assert Plan.from_dict(data).planner_options == {}
    data["planner_options"] = [1]
    with pytest.raises(GasbenchError, match="planner_options = \\[1\\] is not allowed; expected a JSON object"):
        Plan.from_dict(data)


def test_plan_json_writes_the_options_in_one_key_order_whatever_order_they_came_in(random8):
    """The same options make the same plan.json: its ``planner_options`` (nested mappings
    too) were in the order given, with exact's time limit from ``time_limit`` last."""
    texts = set()
    for opts in ({"stop_spacing_m": 2.0, "lane_spacing_m": 3.0}, {"lane_spacing_m": 3.0, "stop_spacing_m": 2.0}):
        res = plan_scenario(random8.scenario, planner="lawnmower", problem=random8, cover_options=opts)
        texts.add(json.dumps(res.plan.to_dict()["planner_options"]))
    assert texts == {'{"lane_spacing_m": 3.0, "stop_spacing_m": 2.0}'}
    nested = dataclasses.replace(res.plan, planner_options={"z": {"b": 1, "a": [{"d": 0, "c": 1}]}, "m": 1})
    assert json.dumps(nested.to_dict()["planner_options"]) == '{"m": 1, "z": {"a": [{"c": 1, "d": 0}], "b": 1}}'


def test_run_json_records_the_planner_options(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "random-8", "--set", "sensing.radius_m=4", "--trials", "1", "--planner", "random",
                 "--planner-option", "seed=4", "--out", str(out)]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["planner"] == "random" and run["planner_options"] == {"seed": 4}
    assert Plan.load(out / "plan.json").planner_options == {"seed": 4}


# -- the command line's parsing ------------------------------------------------------------

def test_option_values_are_yaml_and_each_option_is_given_once():
    got = parse_planner_options(["weights={travel: 1, gain: 0}", "seed=3", "tau=0.5"],
                                ["next-best-smell", "random", "conv-spp"])
    assert got == {"next-best-smell": {"weights": {"travel": 1, "gain": 0}}, "random": {"seed": 3},
                   "conv-spp": {"tau": 0.5}}
    with pytest.raises(GasbenchError, match="option 'seed' of planner 'random' is given twice"):
        parse_planner_options(["seed=1", "random.seed=2"], ["random"])
    with pytest.raises(GasbenchError, match=r"expected KEY=VALUE or PLANNER\.KEY=VALUE"):
        parse_planner_options(["max_iterations"], ["conv-spp"])
    with pytest.raises(GasbenchError, match=r"--planner-option weights: value .* is not valid YAML"):
        parse_planner_options(["weights={travel: 1"], ["next-best-smell"])


def test_compare_options_go_to_the_planners_that_take_them_or_the_one_named():
    planners = ["conv-spp", "exact", "random"]
    assert parse_planner_options(["seed=3"], planners) == {"random": {"seed": 3}}
    assert parse_planner_options(["exact.time_limit=5", "mip_gap=0.1"], planners) == {
        "exact": {"time_limit": 5, "mip_gap": 0.1}}
    with pytest.raises(GasbenchError, match=r"no planner here takes option 'sed' \(did you mean 'seed'\?\); their "
                                            r"options: conv-spp: max_iterations, .*; exact: time_limit, .*; random: "
                                            r"seed$"):
        parse_planner_options(["sed=3"], planners)
    with pytest.raises(GasbenchError, match="planner 'greedy' is not planned here; the planners: conv-spp, exact"):
        parse_planner_options(["greedy.seed=3"], planners)
    with pytest.raises(GasbenchError, match="planner 'conv-spp': unknown option 'seed'"):
        parse_planner_options(["conv-spp.seed=3"], planners)


def test_compare_checks_every_planners_options_before_planning(monkeypatch, capsys, tmp_path):
    from gasbench.compare import compare

    monkeypatch.setattr(pipeline, "load_problem", lambda *a, **k: pytest.fail("built the problem"))
    with pytest.raises(GasbenchError, match="planner_options: 'greedy' is not compared"):
        compare(load_scenario("random-8"), ["conv-spp", "random"], planner_options={"greedy": {}})
    with pytest.raises(GasbenchError, match="random: seed must be a whole number >= 0"):
        compare(load_scenario("random-8"), ["conv-spp", "random"], planner_options={"random": {"seed": -2}})
    assert main(["compare", "random-8", "--planners", "conv-spp,random", "--planner-option", "seed=-2",
                 "--out", str(tmp_path / "c")]) == 2
    assert "random: seed must be a whole number >= 0" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()  # refused before the run folder was made


# -- sweeps ----------------------------------------------------------------------------------

def _spec(**kw):
    data = {"name": "t", "kind": "plan", "scenarios": ["random-8"], "planners": ["conv-spp", "greedy"]}
    return spec_from_dict({**data, **kw})


def test_sweep_tasks_carry_the_options_and_their_ids_change_with_them():
    plain = {t.planner: t for t in expand(_spec())}
    capped = {t.planner: t for t in expand(_spec(planner_options={"conv-spp": {"max_iterations": 1}}))}
    other = {t.planner: t for t in expand(_spec(planner_options={"conv-spp": {"max_iterations": 2}}))}
    assert capped["conv-spp"].planner_options == {"max_iterations": 1} and plain["conv-spp"].planner_options == {}
    assert len({plain["conv-spp"].id, capped["conv-spp"].id, other["conv-spp"].id}) == 3
    assert capped["greedy"].id == plain["greedy"].id  # a planner without options keeps its tasks
    # a task without options hashes as before options existed: resumed ledgers keep their rows
    t = plain["conv-spp"]
    blob = json.dumps({"schema": TASK_SCHEMA, "kind": t.kind, "scenario": _identity(t.scenario_dict, t.kind),
                       "params": t.params, "planner": t.planner, "tour": t.tour, "time_limit_s": t.time_limit_s,
                       "seed": t.seed, "trials": t.trials}, sort_keys=True, separators=(",", ":"))
    assert t.id == hashlib.sha256(blob.encode()).hexdigest()[:16]


def test_a_task_id_hashes_the_options_as_json_values():
    """An option given as a numpy number (a spec built in Python) is the same task as the
    plain number, and a value that is not JSON is refused, not hashed by its repr."""
    import datetime

    from gasbench.sweep import task_id

    t = expand(_spec(planner_options={"conv-spp": {"max_iterations": 3}}))[0]
    args = (t.kind, t.scenario_dict, t.params, t.planner, t.tour, t.time_limit_s, t.seed, t.trials)
    assert task_id(*args, {"max_iterations": np.int64(3)}) == task_id(*args, {"max_iterations": 3})
    with pytest.raises(GasbenchError, match=r"planner_options.when = datetime.date\(2020, 1, 1\) is not allowed"):
        task_id(*args, {"when": datetime.date(2020, 1, 1)})


def test_a_number_yaml_reads_as_text_gets_the_hint_on_the_command_line():
    with pytest.raises(GasbenchError, match=r"tau='1e-3'.*\(YAML reads 1e-3 as text; write it with a dot"):
        parse_planner_options(["tau=1e-3"], ["conv-spp"])
    assert parse_planner_options(["tau=1.0e-3"], ["conv-spp"]) == {"conv-spp": {"tau": 0.001}}
    # the hint goes with the option YAML read as text, not on another option's error
    with pytest.raises(GasbenchError, match=r"tau='1e-3'.*\(YAML reads 1e-3 as text"):
        parse_planner_options(["patience=-1", "tau=1e-3"], ["conv-spp"])
    with pytest.raises(GasbenchError) as refused:
        parse_planner_options(["patience=-1", "tau=0.5"], ["conv-spp"])
    assert "patience=-1" in str(refused.value) and "YAML reads" not in str(refused.value)


def test_sweep_workers_plan_with_the_tasks_options(monkeypatch):
    seen = []
    real = pipeline.plan_scenario

    def spy(*args, **kwargs):
        res = real(*args, **kwargs)
        seen.append(len(res.cover.trace))
        return res

    monkeypatch.setattr(pipeline, "plan_scenario", spy)
    (task,) = expand(spec_from_dict({"name": "t", "kind": "plan", "scenarios": ["random-8"],
                                     "planners": ["conv-spp"], "planner_options": {"conv-spp": {"max_iterations": 1}}}))
    row = run_task(task)
    assert row["status"] == "ok", row["error"]
    assert seen == [1]  # one LP: the cap reached conv-SPP in the worker


def test_sweep_spec_options_are_checked_at_load_naming_the_file_and_key(tmp_path):
    f = tmp_path / "s.yaml"
    base = "name: s\nkind: plan\nscenarios: [random-8]\nplanners: [conv-spp, greedy]\n"
    cases = {
        "planner_options: {conv-spp: {max_iteration: 1}}": "planner_options.conv-spp: planner 'conv-spp': unknown "
                                                          "option 'max_iteration' (did you mean 'max_iterations'?)",
        "planner_options: {conv-spp: {patience: 0}}": "planner_options.conv-spp: conv-spp option patience=0",
        "planner_options: {exakt: {mip_gap: 0.1}}": "planner_options: 'exakt' is not a planner of this sweep; its "
                                                    "planners: conv-spp, greedy",
        "planner_options: {conv-spp: 3}": "planner_options must map planner names to their options",
    }
    for text, says in cases.items():
        f.write_text(base + text + "\n")
        with pytest.raises(GasbenchError) as info:
            load_spec(f)
        assert str(info.value).startswith(f"{f}: ") and says in str(info.value), str(info.value)
    # a grid block's own planner may have options too, and the spec round-trips (resume)
    f.write_text(base + "grid: [{planners: [random]}]\nplanner_options: {random: {seed: 7}}\n")
    spec = load_spec(f)
    assert spec.planner_options == {"random": {"seed": 7}}
    assert spec_from_dict(spec.to_dict()).planner_options == spec.planner_options
    assert "planner_options" not in _spec().to_dict()  # specs without options read as before


def test_sweep_options_are_json_values_numpy_ones_as_plain_numbers(tmp_path):
    """Options of a spec made in Python may be numpy values: the same task as the plain
    value (a repr-hashed np.int64 was another id), and the spec stores as JSON (it was a
    TypeError); a YAML date, which JSON cannot hold, is refused naming the option."""
    plain = _spec(planners=["random", "exact"], planner_options={"random": {"seed": 3}, "exact": {"mip_gap": 0.5}})
    typed = _spec(planners=["random", "exact"],
                  planner_options={"random": {"seed": np.int64(3)}, "exact": {"mip_gap": np.float32(0.5)}})
    assert sorted(t.id for t in expand(typed)) == sorted(t.id for t in expand(plain))
    assert json.dumps(typed.to_dict()["planner_options"]) == '{"random": {"seed": 3}, "exact": {"mip_gap": 0.5}}'
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nkind: plan\nscenarios: [random-8]\nplanners: [conv-spp]\n"
                 "planner_options: {conv-spp: {backend: 2020-01-01}}\n")
    with pytest.raises(GasbenchError) as info:
        load_spec(f)
    assert str(info.value).startswith(f"{f}: planner_options.conv-spp: backend = datetime.date(2020, 1, 1) is not "
                                      "allowed; expected a number, string, list, mapping or null"), str(info.value)


def test_the_sweep_report_names_the_planner_options_of_its_tasks(tmp_path):
    """``gasbench report``: the summary's rows are per planner, so the text says which
    options they ran with (it said nothing), and a rerun with other options says why
    the earlier rows are left out."""
    import concurrent.futures as cf

    from gasbench.report import write_report
    from gasbench.sweep import run_sweep

    def sweep(seed):
        spec = _spec(planners=["random"], planner_options={"random": {"seed": seed}})
        with cf.ThreadPoolExecutor(1) as ex:
            run_sweep(expand(spec), tmp_path, ex, meta={"spec": {"spec": spec.to_dict(), "path": ""}})

    sweep(4)
    assert "planner options: random seed=4" in write_report(tmp_path, figures=False).text.splitlines()
    sweep(5)
    text = write_report(tmp_path, figures=False).text
    assert "planner options: random seed=5" in text.splitlines()
    assert "left out: 1 recorded task(s) of earlier specs of this sweep (another grid, time limit, tour, trial " \
           "count or planner options)" in text
    plain = tmp_path / "plain"
    with cf.ThreadPoolExecutor(1) as ex:
        run_sweep(expand(_spec(planners=["greedy"])), plain, ex, meta={"spec": {"spec": _spec().to_dict()}})
    assert "planner options" not in write_report(plain, figures=False).text


# -- planner options as grid axes (a parameter study in one sweep) ---------------------------

PATIENCE = "planner_options.conv-spp.patience"


def _study(values, **kw):
    return _spec(grid={"map.random.n": [6, 8], PATIENCE: values}, **kw)


def test_an_option_axis_multiplies_only_its_planners_tasks():
    tasks = expand(_study([3, 5, 10], planner_options={"conv-spp": {"max_iterations": 20}}))
    conv = [t for t in tasks if t.planner == "conv-spp"]
    greedy = [t for t in tasks if t.planner == "greedy"]
    assert len(conv) == 2 * 3 and len(greedy) == 2  # greedy runs once per map, not once per patience
    assert [t.planner_options for t in conv[:3]] == [{"max_iterations": 20, "patience": p} for p in (3, 5, 10)]
    assert [t.params[PATIENCE] for t in conv[:3]] == [3, 5, 10]
    assert all(PATIENCE not in t.params and t.planner_options == {} for t in greedy)
    # the tasks of a planner the axis does not touch keep the ids they had without it
    plain = expand(_spec(grid={"map.random.n": [6, 8]}))
    assert [t.id for t in greedy] == [t.id for t in plain if t.planner == "greedy"]
    assert len({t.id for t in tasks}) == len(tasks) == 8


def test_an_option_axis_is_checked_at_load_naming_the_file_and_the_key(tmp_path):
    f = tmp_path / "s.yaml"
    base = "name: s\nkind: plan\nscenarios: [random-8]\nplanners: [conv-spp, greedy]\n"
    cases = {
        f"grid: {{{PATIENCE}: [3, 0]}}": f"grid: '{PATIENCE}' = 0: conv-spp option patience=0; allowed",
        "grid: {planner_options.conv-spp.patiense: [3]}": "grid: 'planner_options.conv-spp.patiense' = 3: planner "
                                                         "'conv-spp': unknown option 'patiense' (did you mean",
        "grid: [{planner_options.greedy.seed: [1]}]": "grid[0]: 'planner_options.greedy.seed' = 1: planner 'greedy': "
                                                      "unknown option 'seed'",
        "grid: [{planner_options.exact.mip_gap: [0.1]}]": "grid[0]: 'planner_options.exact.mip_gap': 'exact' is not "
                                                          "a planner of this grid block; its planners: conv-spp",
        "grid: [{planners: [greedy], planner_options.conv-spp.tau: [0.1]}]": "grid[0]: 'planner_options.conv-spp.tau'"
                                                                            ": 'conv-spp' is not a planner of this",
        "grid: {planner_options.conv-spp: [3]}": "grid: grid key 'planner_options.conv-spp': a planner option axis "
                                                 "is planner_options.PLANNER.KEY",
        "grid: {planner_options.conv-spp.tau: [1e-3]}": "conv-spp option tau='1e-3'; allowed: a number in (0, 1) "
                                                        "(YAML reads 1e-3 as text; write it with a dot",
        f"grid: {{{PATIENCE}: [3]}}\nplanner_options: {{conv-spp: {{patience: 5}}}}":
            f"grid: '{PATIENCE}' is swept here and fixed in planner_options.conv-spp (patience=5); keep one of them",
    }
    for text, says in cases.items():
        f.write_text(base + text + "\n")
        with pytest.raises(GasbenchError) as info:
            load_spec(f)
        assert str(info.value).startswith(f"{f}: ") and says in str(info.value), str(info.value)
    # values are checked with the planner's fixed options, and a spec round-trips (resume)
    f.write_text(base + f"grid: {{{PATIENCE}: [3, 5]}}\nplanner_options: {{conv-spp: {{max_iterations: 2}}}}\n")
    spec = load_spec(f)
    assert sorted(t.id for t in expand(spec_from_dict(spec.to_dict()))) == sorted(t.id for t in expand(spec))


def test_two_option_axes_of_one_planner_make_their_product_and_may_hold_inf(tmp_path):
    """Options are not scenario values: ``.inf`` (no ILP time limit) is a value to sweep."""
    spec = _spec(grid={"planner_options.conv-spp.ilp_time_limit": [10, math.inf], PATIENCE: [3, 5]})
    conv = [t.planner_options for t in expand(spec) if t.planner == "conv-spp"]
    assert conv == [{"ilp_time_limit": t, "patience": p} for t in (10, math.inf) for p in (3, 5)]
    summary = _run(spec, tmp_path)
    assert (summary.done, summary.ok) == (5, 5)
    from gasbench.report import UNSET, write_report

    values = write_report(tmp_path, figures=False).summary["planner_options.conv-spp.ilp_time_limit"].tolist()
    assert values.count(UNSET) == 1  # greedy
    assert sorted(v for v in values if v != UNSET) == [10, 10, math.inf, math.inf]


def test_grid_on_the_command_line_sweeps_an_option_in_place_of_the_fixed_value(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nkind: plan\nscenarios: [random-8]\nplanners: [conv-spp, greedy]\n"
                 "planner_options: {conv-spp: {patience: 5, max_iterations: 20}}\n")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), "--dry-run", "--grid", f"{PATIENCE}=3,10"]) == 0
    out = capsys.readouterr().out
    assert "3 plan task(s)" in out and f'"{PATIENCE}": 3}}' in out and f'"{PATIENCE}": 10}}' in out


def _run(spec, folder):
    import concurrent.futures as cf

    from gasbench.sweep import run_sweep

    with cf.ThreadPoolExecutor(1) as ex:
        return run_sweep(expand(spec), folder, ex, meta={"spec": {"spec": spec.to_dict(), "path": ""}})


def test_the_report_has_a_row_per_option_value_and_the_other_planners_once(tmp_path):
    from gasbench.report import UNSET, _share_other_planners, write_report

    spec = _spec(grid={PATIENCE: [3, 5]}, planners=["conv-spp", "greedy", "random"])
    _run(spec, tmp_path)
    rep = write_report(tmp_path, figures=False)
    rows = rep.summary[["planner", PATIENCE, "tasks"]].values.tolist()
    assert rows == [["conv-spp", 3, 1], ["conv-spp", 5, 1], ["greedy", UNSET, 1], ["random", UNSET, 1]]
    assert f"planner options: swept: {PATIENCE}" in rep.text.splitlines()
    assert rep.results.loc[rep.results["planner"] == "greedy", PATIENCE].isna().all()  # empty in results.csv
    # Fig. 7 panels by the option: the other planners are drawn beside conv-SPP in each
    panels = _share_other_planners(rep.results, [PATIENCE])
    assert sorted(panels.groupby(PATIENCE)["planner"].apply(sorted).tolist()) == \
        [["conv-spp", "greedy", "random"]] * 2
    # results.csv keeps the whole numbers whole where the other planners leave them empty
    import pandas as pd

    csv = pd.read_csv(tmp_path / "results.csv", dtype=str, keep_default_na=False)
    assert sorted(csv[PATIENCE].tolist()) == ["", "", "3", "5"]


def test_a_resumed_sweep_with_one_more_option_value_runs_only_the_new_tasks(tmp_path):
    first = _run(_study([3, 5]), tmp_path)
    assert (first.done, first.ok) == (6, 6)
    again = _run(_study([3, 5, 10]), tmp_path)
    assert (again.done, again.skipped) == (2, 6)  # patience 10 on both maps; greedy's tasks are the same
