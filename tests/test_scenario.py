"""Scenario files: loading, base chains, validation messages, the shipped scenarios."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from gasbench.errors import GasbenchError
from gasbench.scenario import apply_overrides, list_scenarios, load_scenario


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_indoor_matches_the_paper():
    s = load_scenario("indoor")
    grid = s.load_grid()
    assert grid.shape == (40, 123) and grid.cell_size == 0.5
    assert grid.n_free == 1126 and grid.free_components()[1] == 1
    assert (s.sensing.headings, s.sensing.radius_m, s.sensing.fov_deg) == (4, 10.0, 90.0)
    assert len(s.load_pipes()) >= 4
    assert s.sensor.threshold_ppm_m == 1000 and s.sensor.background_ppm_m == 100
    assert s.start_cell(grid) is not None


def test_outdoor_matches_the_paper():
    s = load_scenario("outdoor")
    grid = s.load_grid()
    assert grid.n_free == 3494 and grid.free_components()[1] == 1
    area = grid.shape[0] * grid.shape[1] * grid.cell_size**2
    assert area == pytest.approx(900, rel=0.05)
    assert (s.sensing.headings, s.sensing.radius_m, s.sensing.fov_deg) == (4, 10.0, 90.0)


def test_random_names():
    s = load_scenario("random-12-s3")
    g = s.load_grid()
    assert g.shape == (12, 12) and s.map.random.seed == 3 and g.n_occupied == round(0.1 * 144)
    assert load_scenario("random-12").map.random.seed == 0


def test_leaks_default_to_a_small_pipe_leak():
    """0.1-0.5 g/s (a ~1 mm hole in a 1-3 bar(g) line, README) wherever a scenario sets no
    rate, so random-N leaks are detectable at the paper's 1000 ppm·m threshold."""
    for name in ("default", "random-8"):
        assert load_scenario(name).gas.sources.rate_g_s == (0.1, 0.5)


def test_list_has_descriptions():
    items = list_scenarios()
    assert {"indoor", "outdoor", "random"} <= set(items)
    assert all(items[k] for k in ("indoor", "outdoor"))


def test_base_chain_and_relative_paths(tmp_path):
    write(tmp_path, "map:\n  ascii: |\n    ..#\n    ...\n  cell_size_m: 1.0\nsensing: {radius_m: 3}\n", "base.yaml")
    sub = tmp_path / "sub"
    sub.mkdir()
    p = write(sub, "base: ../base.yaml\nsensing: {fov_deg: 180}\n")
    s = load_scenario(p)
    assert s.sensing.radius_m == 3.0 and s.sensing.fov_deg == 180.0 and s.sensing.headings == 4
    assert s.load_grid().n_occupied == 1
    assert s.geometry().fov == pytest.approx(math.pi)


def test_a_derived_scenario_is_named_by_its_own_file_not_its_base(tmp_path):
    """Trials, result rows and sweep ledgers are labelled by the scenario's name (and the
    trial seeds hash it): a file deriving from indoor is not indoor."""
    s = load_scenario(write(tmp_path, "base: indoor\nsensing: {radius_m: 8}\n", "indoor-r8.yaml"))
    assert s.name == "indoor-r8" and s.sensing.radius_m == 8.0
    named = load_scenario(write(tmp_path, "base: indoor\nname: short-beam\nsensing: {radius_m: 8}\n", "x.yaml"))
    assert named.name == "short-beam"


def test_overrides_are_validated():
    s = load_scenario("indoor")
    t = apply_overrides(s, {"sensing.radius_m": 5})
    assert t.sensing.radius_m == 5.0 and s.sensing.radius_m == 10.0
    with pytest.raises(GasbenchError, match="radius_m"):
        apply_overrides(s, {"sensing.radius_m": 0})


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("map: {ascii: '..'}\nsensing: {raduis_m: 3}\n",
         r"unknown key 'sensing.raduis_m' \(did you mean 'radius_m'\?\)"),
        ("map: {ascii: '..'}\nsensign: {}\n", r"did you mean 'sensing'"),
        ("map: {ascii: '..'}\nsensing: {radius_m: -1}\n", r"sensing.radius_m = -1.0 is not allowed"),
        ("map: {ascii: '..'}\nsensing: {fov_deg: 0}\n", r"fov_deg = 0.0 .*\(0, 360\]"),
        ("map: {ascii: '..'}\nsensing: {fov_deg: 400}\n", r"fov_deg = 400.0"),
        ("map: {ascii: '..'}\nsensing: {headings: 0}\n", r"sensing.headings = 0"),
        ("map: {ascii: '..'}\nsensing: {headings: 6}\n", r"sensing.headings = 6 .*a multiple of 4"),
        ("map: {ascii: '..'}\nsensing: {headings: 2.5}\n", r"headings = 2.5 .*whole number"),
        ("map: {ascii: '..'}\nsensing: {radius_m: ten}\n", r"radius_m = 'ten' .*a number"),
        ("map: {}\n", r"exactly one of ros, ascii, random"),
        ("map: {ascii: '..', random: {n: 3}}\n", r"exactly one of"),
        ("map: {ascii: '..'}\ngas: {sources: {placement: near_wall}}\n", r"did you mean 'near_walls'"),
        ("map: {ascii: '..'}\ngas: {wind: {stability: [G]}}\n", r"stability = 'G'"),
        ("map: {ascii: '..'}\ngas: {sigma_v_m_s: -0.2}\n", r"gas.sigma_v_m_s = -0.2 .*>= 0"),
        ("map: {ascii: '..'}\nsensing: {aim_height_m: -0.5}\n", r"sensing.aim_height_m = -0.5 .*>= 0"),
        ("map: {ascii: '..'}\nsensing: {min_range_m: 12}\n", r"sensing.min_range_m = 12.0 .*below radius_m"),
        ("map: {ascii: '..', obstacle_height_m: 2.5}\nsensing: {aim_height_m: 3.0}\n",
         r"sensing.aim_height_m = 3.0 .*below map.obstacle_height_m = 2.5"),
        ("map: {ascii: '..'}\nsensing: {ground_ranges_m: [0.5, 3]}\n",
         r"sensing.ground_ranges_m = 0.5 .*>= 0.577 m: from sensing.sensor_height_m = 1.0 m .*tilt limit of 60 deg"),
        ("map: {ascii: '..'}\nsensing: {radius_m: 0.3}\n", r"sensing.radius_m = 0.3 .*a range >= 0.577 m"),
        ("map: {ascii: '..'}\ngas: {sigma0_m: 60.0, wind: {stability: [D, F]}}\n",
         r"gas.sigma0_m = 60.0 .*stability class F: sigma0 = 60.0 m is beyond this class's largest spread 53.3"),
        ("map: {ascii: '..'}\nsensing: {radius_m: 40}\n",
         r"sensing.radius_m = 40.0 .*at most sensor.max_range_m = 30.0"),
        ("map: {random: {n: 5, seed: -2}}\n", r"map.random.seed = -2 .*>= 0"),
        ("map: {ascii: '..'}\nsensing: {sensor_height_m: 0.3}\n",
         r"sensing.sensor_height_m = 0.3 .*at least 0.557 m, the beam origin with the pan-tilt unit directly"),
        ("map: {ascii: '..', obstacle_height_m: 0.8}\n",
         r"sensing.sensor_height_m = 1.0 .*below map.obstacle_height_m = 0.8 m .*see over them"),
        ("map: {ascii: '..'}\nsensor: {threshold_ppm_m: 100}\n",
         r"sensor.threshold_ppm_m = 100.0 .*above sensor.background_ppm_m = 100.0"),
        ("map: {ascii: '..'}\nmotion: {start: [0.5, 0.5, 45]}\n",
         r"motion.start = \[0.5, 0.5, 45.0\] .*yaw one of the 4 headings \(a multiple of 90 deg\)"),
        ("map: {ascii: '..'}\ntrials: {seed: -3}\n", r"trials.seed = -3 .*>= 0"),
        ("map: {ascii: '..'}\nsensing: {fov_deg: 10, sweep_step_deg: 15}\n",
         r"sensing.sweep_step_deg = 15.0 .*at most sensing.fov_deg = 10.0 deg"),
        ("map: {ascii: '..', obstacle_height_m: 2.5}\ngas: {sources: {height_m: 3}}\n",
         r"gas.sources.height_m = 3.0 .*below map.obstacle_height_m = 2.5 m"),
        ("map: {ascii: '..'}\ngas: {sources: {pipes_only: true}}\n",
         r"gas.sources.pipes_only = True .*false, unless map.pipes names the pipe runs yaml"),
        # the gas and sensor ranges a trial draws from, and the boundaries of the height rules
        ("map: {ascii: '..'}\ngas: {sources: {count: 0}}\n", r"gas.sources.count = 0 .*a whole number >= 1"),
        ("map: {ascii: '..'}\ngas: {sources: {min_spacing_m: -1}}\n", r"gas.sources.min_spacing_m = -1.0 .*>= 0"),
        ("map: {ascii: '..'}\ngas: {sources: {rate_g_s: [0, 0.2]}}\n",
         r"gas.sources.rate_g_s = \[0.0, 0.2\] .*0 < low <= high"),
        ("map: {ascii: '..'}\ngas: {sources: {rate_g_s: [0.3, 0.2]}}\n",
         r"gas.sources.rate_g_s = \[0.3, 0.2\] .*0 < low <= high"),
        ("map: {ascii: '..'}\ngas: {wind: {speed_m_s: [1.0, 0.5]}}\n",
         r"gas.wind.speed_m_s = \[1.0, 0.5\] .*0 <= low <= high"),
        ("map: {ascii: '..'}\ngas: {wind: {speed_m_s: [-0.5, 0.5]}}\n",
         r"gas.wind.speed_m_s = \[-0.5, 0.5\] .*0 <= low <= high"),
        ("map: {ascii: '..'}\ngas: {wind: {direction_deg: [90, 0]}}\n",
         r"gas.wind.direction_deg = \[90.0, 0.0\] .*low <= high"),
        ("map: {ascii: '..'}\nsensor: {noise_std_ppm_m: -1}\n", r"sensor.noise_std_ppm_m = -1.0 .*>= 0"),
        ("map: {ascii: '..'}\nsensor: {background_ppm_m: -1}\n", r"sensor.background_ppm_m = -1.0 .*>= 0"),
        ("map: {ascii: '..'}\nsensing: {min_range_m: 10}\n", r"sensing.min_range_m = 10.0 .*below radius_m"),
        ("map: {random: {n: 5, obstacle_fraction: 1.0}}\n", r"map.random.obstacle_fraction = 1.0 .*\[0, 1\)"),
        ("map: {ascii: '..', obstacle_height_m: 1.0}\n",
         r"sensing.sensor_height_m = 1.0 .*below map.obstacle_height_m = 1.0 m"),
        ("map: {ascii: '..', obstacle_height_m: 2.0}\ngas: {sources: {height_m: 2.0}}\n",
         r"gas.sources.height_m = 2.0 .*below map.obstacle_height_m = 2.0 m"),
        ("map: {ascii: '..'}\nname: ''\n", r"name = '' is not allowed; expected a non-empty name"),
        ("map: {ascii: '..'}\nname: runs/x\n", r"name = 'runs/x' is not allowed"),
        ("map: {ascii: '..'}\nname: ' x'\n", r"name = ' x' is not allowed"),
        ("map: {ascii: '..'}\npath: elsewhere.yaml\n", r"unknown key 'path'"),
        ("map: {ascii: '..'}\nsensing:\n  radius_m: 3\n  radius_m: 5\n",
         r"malformed YAML \(duplicate key 'radius_m' \(line 4\)\)"),
        ("[1, 2]\n", r"must be a mapping"),
        ("map: {ascii: '..'\n", r"malformed YAML"),
        ("map: {ros: nothere.yaml}\n", None),
    ],
)
def test_bad_scenarios(tmp_path, text, match):
    p = write(tmp_path, text)
    if match is None:  # the error comes when the map is read
        with pytest.raises(GasbenchError, match=r"map\.ros: file not found: .*nothere\.yaml"):
            load_scenario(p).load_grid()
        return
    with pytest.raises(GasbenchError, match=match) as info:
        load_scenario(p)
    assert str(p) in str(info.value) or "malformed" in str(info.value) or "mapping" in str(info.value)


def test_unknown_scenario_name_suggests():
    with pytest.raises(GasbenchError, match=r"did you mean 'indoor'"):
        load_scenario("indor")
    with pytest.raises(GasbenchError, match="scenario file: file not found"):
        load_scenario("missing.yaml")


def test_a_missing_map_names_the_scenario_and_its_key(tmp_path):
    p = write(tmp_path, "map: {ros: maps/site.yaml}\n")
    with pytest.raises(GasbenchError, match=r"s\.yaml: map\.ros: file not found: .*maps/site\.yaml"):
        load_scenario(p).load_grid()
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "site.yaml").write_text("image: site.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(GasbenchError, match=r"site\.yaml: image = 'site\.pgm': file not found: .*site\.pgm"):
        load_scenario(p).load_grid()


def test_cell_size_below_resolution(tmp_path, shared_maps):
    p = write(tmp_path, f"map: {{ros: {shared_maps / 'depot.yaml'}, cell_size_m: 0.01}}\n")
    with pytest.raises(GasbenchError, match=r"depot\.yaml: cell size 0\.01 m is below the map resolution"):
        load_scenario(p).load_grid()


def test_no_free_cells_and_unreachable_regions(tmp_path):
    p = write(tmp_path, "map: {ascii: '##', cell_size_m: 1.0}\n")
    with pytest.raises(GasbenchError, match="no free cell"):
        load_scenario(p).load_grid()
    two = "map:\n  cell_size_m: 1.0\n  ascii: |\n    ..#..\n    ..#..\n"
    p = write(tmp_path, two)
    with pytest.raises(GasbenchError, match=r"4 free cell\(s\) in 1 region\(s\) cannot be reached"):
        load_scenario(p).load_grid()
    p = write(tmp_path, two.replace("map:\n", "map:\n  unreachable: exclude\n"))
    with pytest.warns(UserWarning, match="excluding 4 unreachable"):
        g = load_scenario(p).load_grid()
    assert g.n_free == 4
    p = write(tmp_path, two + "motion: {start: [3.5, 0.5, 0]}\n")
    with pytest.raises(GasbenchError, match=r"cannot be reached from the start.*\(or pass --exclude-unreachable\)"):
        load_scenario(p).load_grid()
    p = write(tmp_path, two + "motion: {start: [2.5, 0.5, 0]}\n")
    with pytest.raises(GasbenchError, match=r"motion.start = \(2.5, 0.5\) is in cell \(row 0, col 2\), which is "
                       r"occupied; the nearest free cell centre is \(1.5, 0.5\)"):
        load_scenario(p).load_grid()
    p = write(tmp_path, two + "motion: {start: [50, -1, 0]}\n")
    with pytest.raises(GasbenchError, match=r"motion.start = \(50.0, -1.0\) is off the map, which spans x 0..5 m "
                       r"and y 0..2 m"):
        load_scenario(p).load_grid()


def test_every_scenario_map_and_urdf_ships_in_the_wheel():
    # pyproject maps scenarios/ and urdf/ into the package; a new file or folder there must
    # be listed too, or a wheel install cannot load it (a source checkout would not notice)
    import fnmatch

    tomllib = pytest.importorskip("tomllib")
    root = Path(__file__).resolve().parents[1]
    conf = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {"gasbench._scenarios": "scenarios", "gasbench._scenarios.maps": "scenarios/maps",
               "gasbench._urdf": "urdf"}
    for package, folder in folders.items():
        assert conf["package-dir"][package] == folder and package in conf["packages"]
    # every file of the two trees lies in a listed folder and matches its globs, except
    # the map generator (a module, shipped as code) and the URDF's notes
    not_data = {"scenarios/make_maps.py", "urdf/README.md"}
    for tree in ("scenarios", "urdf"):
        for f in (root / tree).rglob("*"):
            if not f.is_file() or "__pycache__" in f.parts or f.relative_to(root).as_posix() in not_data:
                continue
            folder = f.parent.relative_to(root).as_posix()
            package = next((k for k, v in folders.items() if v == folder), None)
            assert package is not None, f"{folder} is not shipped"
            assert any(fnmatch.fnmatch(f.name, g) for g in conf["package-data"][package]), f


def test_scenario_files_that_are_folders_or_not_text_are_named(tmp_path):
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(GasbenchError, match=r"dir\.yaml: the scenario file is a folder, not a file"):
        load_scenario(tmp_path / "dir.yaml")
    (tmp_path / "latin1.yaml").write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(GasbenchError, match=r"latin1\.yaml: the scenario file is not UTF-8 text"):
        load_scenario(tmp_path / "latin1.yaml")
    with pytest.raises(GasbenchError, match=r"dir\.yaml: the scenario file is a folder"):
        load_scenario(write(tmp_path, "base: dir.yaml\n", "child.yaml"))
    # one broken file does not break the listing of the others
    write(tmp_path, "map: {ascii: '..'}\ndescription: fine\n", "good.yaml")
    listing = list_scenarios(tmp_path)
    assert listing["good"] == "fine" and "latin1" not in listing


def test_a_missing_pipes_file_or_base_names_the_scenario_and_its_key(tmp_path):
    sc = load_scenario(write(tmp_path, "map: {ascii: '...', pipes: nopipes.yaml}\n"))
    with pytest.raises(GasbenchError, match=r"s\.yaml: map\.pipes: file not found: .*nopipes\.yaml"):
        sc.load_pipes()
    p = write(tmp_path, "base: nobase.yaml\n", "derived.yaml")
    with pytest.raises(GasbenchError, match=r"derived\.yaml: base = 'nobase\.yaml': file not found: .*nobase\.yaml$"):
        load_scenario(p)


def test_pipe_points_must_be_finite(tmp_path):
    (tmp_path / "pipes.yaml").write_text("pipes:\n  - [[.nan, 1.0], [2.0, 1.0]]\n")
    sc = load_scenario(write(tmp_path, "map: {ascii: '...', pipes: pipes.yaml}\n"))
    with pytest.raises(GasbenchError, match=r"pipes\.yaml: pipes\[0\] has the point \[nan, 1\.0\]; points must"):
        sc.load_pipes()


@pytest.mark.parametrize("run, n", [("[]", 0), ("[[1.0, 1.0]]", 1)])
def test_a_pipe_run_needs_two_points(tmp_path, run, n):
    (tmp_path / "pipes.yaml").write_text(f"pipes:\n  - {run}\n  - [[1.0, 1.0], [3.0, 1.0]]\n")
    sc = load_scenario(write(tmp_path, "map: {ascii: '...', pipes: pipes.yaml}\n"))
    with pytest.raises(GasbenchError, match=rf"pipes\.yaml: pipes\[0\] has {n} point\(s\); a pipe run is a polyline"):
        sc.load_pipes()


def test_errors_in_a_base_file_name_that_file(tmp_path):
    write(tmp_path, "map: {ascii: '..'}\ngas: {sources: {foo: 1}}\n", "parent.yaml")
    with pytest.raises(GasbenchError, match=r"parent\.yaml: unknown key 'gas\.sources\.foo'"):
        load_scenario(write(tmp_path, "base: parent.yaml\nname: child\n", "child.yaml"))
    write(tmp_path, "map: {ascii: '..'}\nsensing: {radius_m: -2}\n", "neg.yaml")
    with pytest.raises(GasbenchError, match=r"kid\.yaml \(with base .*neg\.yaml.*\): sensing\.radius_m = -2\.0"):
        load_scenario(write(tmp_path, "base: neg.yaml\n", "kid.yaml"))


def test_base_cannot_be_overridden_and_1e6_gets_a_hint():
    sc = load_scenario("default")
    with pytest.raises(GasbenchError, match=r"'base' cannot be overridden"):
        apply_overrides(sc, {"base": "indoor"})
    with pytest.raises(GasbenchError, match=r"radius_m = '1e6' is not allowed; expected a number \(write 1\.0e\+06"):
        apply_overrides(sc, {"sensing.radius_m": "1e6"})
    # an int too large for a float (a YAML literal of 400 digits) is refused, not an OverflowError
    with pytest.raises(GasbenchError, match=r"radius_m = 1000+ is not allowed; expected a number$"):
        apply_overrides(sc, {"sensing.radius_m": 10**400})


def test_a_section_given_as_a_mapping_merges_into_the_scenario():
    s = apply_overrides(load_scenario("indoor"), {"sensing": {"radius_m": 5.0}, "gas.sources": {"count": 2}})
    assert s.sensing.radius_m == 5.0 and s.sensing.aim_height_m == 0.5 and s.sensing.pan_rate_deg_s == 3.0
    assert s.gas.sources.count == 2 and s.gas.sources.pipes_only and s.gas.sources.min_spacing_m == 4.0


def test_a_map_source_named_by_a_derived_file_or_override_replaces_the_inherited_one(tmp_path):
    write(tmp_path, "map: {ascii: '...', cell_size_m: 1.0}\n", "parent.yaml")
    child = load_scenario(write(tmp_path, "base: parent.yaml\nmap: {random: {n: 4, seed: 2}}\n", "child.yaml"))
    assert child.map.ascii is None and child.map.random.n == 4 and child.map.cell_size_m == 1.0
    indoor = load_scenario("indoor")
    assert indoor.map.ros is not None
    swapped = apply_overrides(indoor, {"map.ascii": "...", "gas.sources.pipes_only": False})
    assert swapped.map.ros is None and swapped.load_grid().n_free == 3
    assert apply_overrides(indoor, {"map": {"ascii": "..", "cell_size_m": 1.0},
                                    "gas.sources.pipes_only": False}).map.ros is None
    # a key inside the source keeps the rest of it
    grown = apply_overrides(load_scenario("random"), {"map.random.n": 12})
    assert grown.map.random.n == 12 and grown.map.random == dataclasses.replace(
        load_scenario("random").map.random, n=12)
    # the pipes are drawn on the map: another map leaves them behind, unless it names its own
    assert indoor.map.pipes is not None
    other = apply_overrides(indoor, {"map.ros": str(tmp_path / "site.yaml"), "gas.sources.pipes_only": False})
    assert other.map.pipes is None
    assert apply_overrides(indoor, {"map.ros": indoor.map.ros}).map.pipes == indoor.map.pipes
    with pytest.raises(GasbenchError, match=r"pipes_only = True .*leaves the base's pipes behind"):
        apply_overrides(indoor, {"map.ros": str(tmp_path / "site.yaml")})
    piped = apply_overrides(indoor, {"map": {"ros": str(tmp_path / "site.yaml"), "pipes": "mine.yaml"}})
    assert piped.map.pipes == "mine.yaml"
    # in any order: the overrides are one change
    for pair in ({"map.pipes": "mine.yaml", "map.ros": str(tmp_path / "site.yaml")},
                 {"map.ros": str(tmp_path / "site.yaml"), "map.pipes": "mine.yaml"}):
        assert apply_overrides(indoor, pair).map.pipes == "mine.yaml"
    # one file naming two sources is still an error
    with pytest.raises(GasbenchError, match=r"exactly one of ros, ascii, random \(got \['ascii', 'random'\]\)"):
        load_scenario(write(tmp_path, "base: parent.yaml\nmap: {ascii: '..', random: {n: 3}}\n", "two.yaml"))


def test_map_errors_name_the_file_and_the_key(tmp_path):
    bad = write(tmp_path, "map: {ascii: \"...\\n..\"}\n", "ragged.yaml")
    with pytest.raises(GasbenchError, match=r"ragged\.yaml: map\.ascii: ASCII map line 2"):
        load_scenario(bad).load_grid()
    full = apply_overrides(load_scenario("random"), {"map.random.n": 12, "map.random.obstacle_fraction": 0.6})
    with pytest.raises(GasbenchError, match=r"random\.yaml: map\.random: no connected random 12x12 map"):
        full.load_grid()


def test_every_yaml_file_a_user_writes_words_a_malformed_one_alike(tmp_path):
    """Scenario, pipe runs, ROS map yaml and sweep spec are read by errors.read_yaml: one
    message naming the file and the parser's first line (a duplicate key included)."""
    from gasbench.grid import load_ros_map
    from gasbench.sweep import load_spec

    bad = tmp_path / "bad.yaml"
    bad.write_text("a: 1\na: 2\n")
    sc = load_scenario(write(tmp_path, "map: {ascii: '...', pipes: bad.yaml}\n"))
    for read in (lambda: load_scenario(bad), sc.load_pipes, lambda: load_ros_map(bad), lambda: load_spec(bad)):
        with pytest.raises(GasbenchError, match=rf"^{bad}: malformed YAML \(duplicate key 'a' \(line 2\)\)$"):
            read()


def test_to_dict_keeps_map_files_as_the_scenario_holds_them(tmp_path):
    """A loaded scenario's map files are absolute (the loader resolves them); one built
    from a dict keeps a relative path as given, and resolve() takes it from its folder."""
    from gasbench.scenario import scenario_from_dict

    assert Path(load_scenario("indoor").to_dict()["map"]["ros"]).is_absolute()
    sc = scenario_from_dict({"map": {"ros": "maps/x.yaml"}}, path=str(tmp_path / "s.yaml"))
    assert sc.to_dict()["map"]["ros"] == "maps/x.yaml"
    assert sc.resolve(sc.map.ros) == tmp_path / "maps" / "x.yaml"
