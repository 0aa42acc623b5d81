"""Tests of the Gaussian plume model, its beam integrals and wall occlusion."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gasbench.errors import GasbenchError
from gasbench.gas import (
    PPM_PER_G_M3,
    STABILITY_CLASSES,
    PlumeField,
    Source,
    WallFace,
    Wind,
    sigma_y_z,
)
from gasbench.grid import OccupancyGrid, from_ascii


def plume_frame_points(src: Source, wind: Wind, x, y, z) -> np.ndarray:
    """World points (n, 3) at plume-frame (downwind x, crosswind y, height z) [m]."""
    ux, uy = wind.unit
    x, y, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(z, float))
    return np.stack([src.x + x * ux - y * uy, src.y + x * uy + y * ux, z], axis=-1).reshape(-1, 3)


def no_reflection(q: float, u: float, sy, sz, y, z, h: float) -> np.ndarray:
    """Textbook plume without the image source [ppm]."""
    return (
        q / (2 * np.pi * u * sy * sz) * np.exp(-(y**2) / (2 * sy**2)) * np.exp(-((z - h) ** 2) / (2 * sz**2))
    ) * PPM_PER_G_M3


def fine_reference(field: PlumeField, o: np.ndarray, e: np.ndarray, panels: int = 600) -> np.ndarray:
    """Beam integrals [ppm·m] by composite 8-node Gauss–Legendre on fixed panels.

    Each beam is split where it crosses a source's crosswind plane (x = 0, where the
    plume starts with a jump) and the ground, so every panel sees a smooth integrand;
    600 panels on <= 30 m are <= 5 cm, i.e. 8 nodes per 5 cm against spreads >= 5 cm,
    which resolves the Gaussians to round-off.
    """
    gx, gw = np.polynomial.legendre.leggauss(8)
    length = np.linalg.norm(e - o, axis=1)
    d = (e - o) / np.where(length > 0, length, 1.0)[:, None]
    ux, uy = field.wind.unit
    out = np.zeros(len(o))
    for s in field.sources:
        single = PlumeField([s], field.wind, field.stability, field.min_wind_speed, field.sigma0)
        x0 = (o[:, 0] - s.x) * ux + (o[:, 1] - s.y) * uy
        dx = d[:, 0] * ux + d[:, 1] * uy
        with np.errstate(divide="ignore", invalid="ignore"):
            cut_x, cut_z = -x0 / dx, -o[:, 2] / d[:, 2]
        cuts = np.stack([np.zeros_like(length), length, cut_x, cut_z], axis=1)
        cuts = np.where(np.isfinite(cuts), np.clip(cuts, 0.0, length[:, None]), 0.0)
        cuts.sort(axis=1)  # (n, 4): three pieces per beam, some empty
        a, b = cuts[:, :-1], cuts[:, 1:]
        f = (np.arange(panels)[:, None] + 0.5 * (gx + 1.0)).ravel() / panels  # (panels * 8,)
        w = np.tile(0.5 * gw, panels) / panels
        t = a[..., None] + (b - a)[..., None] * f  # (n, 3, nodes)
        pts = o[:, None, None, :] + t[..., None] * d[:, None, None, :]
        c = single.concentration(pts.reshape(-1, 3)).reshape(t.shape)
        out += ((c * w).sum(axis=2) * (b - a)).sum(axis=1)
    return out


# -- constants and sigma table ---------------------------------------------------------


def test_ppm_conversion_constant() -> None:
    # 1 g/m³ of methane at 25 °C, 1 atm is 1/16.04 mol in 1 m³ of air (40.87 mol).
    assert PPM_PER_G_M3 == pytest.approx(1e6 / 16.04 / (1.0 / 0.024465), rel=1e-12)
    assert PPM_PER_G_M3 == pytest.approx(1525.25, abs=0.01)


def test_briggs_values_without_initial_spread() -> None:
    sy, sz = sigma_y_z(np.array([100.0, 1000.0]), "D", sigma0=0.0)
    np.testing.assert_allclose(sy, [8.0 / math.sqrt(1.01), 80.0 / math.sqrt(1.1)], rtol=1e-12)
    np.testing.assert_allclose(sz, [6.0 / math.sqrt(1.15), 60.0 / math.sqrt(2.5)], rtol=1e-12)
    sy, sz = sigma_y_z(500.0, "F", sigma0=0.0)
    assert float(sy) == pytest.approx(20.0 / math.sqrt(1.05))
    assert float(sz) == pytest.approx(8.0 / 1.15)
    sy, sz = sigma_y_z(10.0, "A", sigma0=0.0)
    assert float(sz) == pytest.approx(2.0)


def test_initial_spread_adds_in_quadrature() -> None:
    sy0, sz0 = sigma_y_z(0.0, "C", sigma0=0.3)
    assert float(sy0) == pytest.approx(0.3) and float(sz0) == pytest.approx(0.3)
    sy, sz = sigma_y_z(7.0, "C", sigma0=0.3)
    by, bz = sigma_y_z(7.0, "C", sigma0=0.0)
    assert float(sy) == pytest.approx(math.hypot(0.3, float(by)))
    assert float(sz) == pytest.approx(math.hypot(0.3, float(bz)))
    # upwind counts as the source itself
    assert float(sigma_y_z(-5.0, "C", sigma0=0.3)[0]) == pytest.approx(0.3)


@pytest.mark.parametrize("stability", STABILITY_CLASSES)
def test_sigma_monotone_in_x(stability: str) -> None:
    x = np.geomspace(0.01, 1e4, 400)
    sy, sz = sigma_y_z(x, stability)
    assert np.all(np.diff(sy) > 0) and np.all(np.diff(sz) > 0)


@pytest.mark.parametrize("x", [0.5, 5.0, 20.0, 100.0, 1000.0])
def test_sigma_ordered_unstable_to_stable(x: float) -> None:
    sy, sz = zip(*(sigma_y_z(x, c) for c in STABILITY_CLASSES), strict=True)
    assert all(a > b for a, b in itertools.pairwise(sy)), sy
    assert all(a > b for a, b in itertools.pairwise(sz)), sz


def test_bad_stability_class_names_allowed() -> None:
    with pytest.raises(GasbenchError, match=r"'G'.*A, B, C, D, E, F"):
        sigma_y_z(1.0, "G")
    assert sigma_y_z(1.0, "d")[0] == sigma_y_z(1.0, "D")[0]


# -- point concentrations ---------------------------------------------------------------


@pytest.mark.parametrize("stability", ["A", "D", "F"])
@pytest.mark.parametrize("height", [0.0, 1.0])
@pytest.mark.parametrize("x", [1.0, 5.0, 20.0])
def test_crosswind_integral_is_q_over_u(stability: str, height: float, x: float) -> None:
    src, wind = Source(3.0, -2.0, height, 0.7), Wind(1.3, 0.7)
    field = PlumeField([src], wind, stability)
    sy, sz = sigma_y_z(x, stability)
    y = np.linspace(-10 * sy, 10 * sy, 801)
    z = np.linspace(0.0, height + 10 * sz, 1201)
    yy, zz = np.meshgrid(y, z, indexing="ij")
    c = field.concentration(plume_frame_points(src, wind, x, yy, zz)).reshape(yy.shape)
    # Simpson in both directions; the Gaussians are resolved with >= 40 points per sigma.
    from scipy.integrate import simpson

    total = simpson(simpson(c, x=z, axis=1), x=y)
    assert total == pytest.approx(src.rate / wind.speed * PPM_PER_G_M3, rel=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(0.05, 50.0),
    y=st.floats(0.0, 5.0),
    z=st.floats(0.0, 3.0),
    direction=st.floats(-math.pi, math.pi),
    stability=st.sampled_from(STABILITY_CLASSES),
)
def test_crosswind_symmetry(x: float, y: float, z: float, direction: float, stability: str) -> None:
    src, wind = Source(1.0, 2.0, 0.5, 0.2), Wind(0.8, direction)
    field = PlumeField([src], wind, stability)
    c = field.concentration(plume_frame_points(src, wind, [x, x], [y, -y], [z, z]))
    assert c[0] == pytest.approx(c[1], rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("stability", ["B", "D", "E"])
def test_ground_reflection_doubles_ground_level_concentration(stability: str) -> None:
    src, wind = Source(0.0, 0.0, 0.0, 0.3), Wind(2.0, 1.0)
    field = PlumeField([src], wind, stability)
    x = np.array([0.5, 2.0, 8.0, 15.0])
    y = np.array([0.0, 0.1, -0.4, 1.0])
    sy, sz = sigma_y_z(x, stability)
    c = field.concentration(plume_frame_points(src, wind, x, y, 0.0))
    np.testing.assert_allclose(c, 2 * no_reflection(0.3, 2.0, sy, sz, y, 0.0, 0.0), rtol=1e-12)
    # for a ground source the image coincides with the source at every height
    c_up = field.concentration(plume_frame_points(src, wind, x, y, 0.3))
    np.testing.assert_allclose(c_up, 2 * no_reflection(0.3, 2.0, sy, sz, y, 0.3, 0.0), rtol=1e-12)


def test_elevated_source_matches_formula() -> None:
    src, wind = Source(0.0, 0.0, 1.5, 0.05), Wind(0.5, -2.0)
    field = PlumeField([src], wind, "C", sigma0=0.2)
    x, y, z = np.array([0.3, 3.0, 10.0]), np.array([0.0, 0.2, -1.0]), np.array([1.5, 0.0, 2.5])
    sy, sz = sigma_y_z(x, "C", sigma0=0.2)
    expected = no_reflection(0.05, 0.5, sy, sz, y, z, 1.5) + no_reflection(0.05, 0.5, sy, sz, y, -z, 1.5)
    np.testing.assert_allclose(field.concentration(plume_frame_points(src, wind, x, y, z)), expected, rtol=1e-12)


def test_zero_upwind_and_below_ground() -> None:
    src, wind = Source(5.0, 5.0, 0.2, 1.0), Wind(1.0, 2.5)
    field = PlumeField([src], wind, "F")
    upwind = plume_frame_points(src, wind, [-0.01, -1.0, -20.0, 0.0], [0.0, 0.0, 0.5, 0.0], 0.2)
    assert np.all(field.concentration(upwind) == 0.0)
    below = plume_frame_points(src, wind, [1.0, 5.0], [0.0, 0.0], -0.01)
    assert np.all(field.concentration(below) == 0.0)
    assert np.all(field.concentration(plume_frame_points(src, wind, [1.0, 5.0], 0.0, 0.0)) > 0)


def test_superposition() -> None:
    rng = np.random.default_rng(1)
    wind = Wind(0.6, 0.3)
    a, b = Source(0.0, 0.0, 0.0, 0.1), Source(2.0, -1.0, 0.8, 0.4)
    both, fa, fb = (PlumeField(s, wind, "D") for s in ([a, b], [a], [b]))
    pts = np.c_[rng.uniform(-2, 15, (500, 2)), rng.uniform(0, 2, 500)]
    np.testing.assert_allclose(both.concentration(pts), fa.concentration(pts) + fb.concentration(pts), rtol=1e-13)
    o = np.c_[rng.uniform(-2, 15, (300, 2)), rng.uniform(0, 2, 300)]
    e = o + rng.normal(0, 6, (300, 3)) * [1, 1, 0.05]
    np.testing.assert_allclose(
        both.beam_integral(o, e, atol=1e-9), fa.beam_integral(o, e, atol=1e-9) + fb.beam_integral(o, e, atol=1e-9),
        rtol=1e-12, atol=1e-8,
    )


def test_calm_uses_min_wind_speed_and_c_scales_as_one_over_u() -> None:
    src = Source(0.0, 0.0, 0.0, 0.1)
    pts = np.array([[2.0, 0.1, 0.2], [5.0, -0.3, 0.0]])
    calm = PlumeField([src], Wind(0.0), min_wind_speed=0.1)
    assert calm.u == 0.1
    slow = PlumeField([src], Wind(0.1)).concentration(pts)
    np.testing.assert_allclose(calm.concentration(pts), slow, rtol=0)
    np.testing.assert_allclose(PlumeField([src], Wind(0.4)).concentration(pts), slow / 4, rtol=1e-13)


def test_meteorological_wind_direction() -> None:
    assert Wind.from_meteorological(2.0, 0.0).direction == pytest.approx(-math.pi / 2)  # northerly blows south
    assert Wind.from_meteorological(2.0, 270.0).direction == pytest.approx(0.0, abs=1e-12)  # westerly blows east
    assert Wind.from_meteorological(2.0, 180.0).direction == pytest.approx(math.pi / 2)
    assert Wind.from_meteorological(2.0, 90.0).direction == pytest.approx(math.pi)
    field = PlumeField([Source(0.0, 0.0, 0.0, 1.0)], Wind.from_meteorological(1.0, 0.0))
    c = field.concentration(np.array([[0.0, -5.0, 0.0], [0.0, 5.0, 0.0], [5.0, 0.0, 0.0]]))
    assert c[0] > 0 and c[1] == 0 and c[2] < 1e-6 * c[0]


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Source(0, 0, -1.0, 1.0), "height"),
        (lambda: Source(0, 0, 0, -0.1), "rate"),
        (lambda: Source(0, float("nan"), 0, 1.0), "finite"),
        (lambda: Wind(-1.0), "speed"),
        (lambda: Wind(1.0, float("inf")), "direction"),
        (lambda: Source(10**400, 0, 0, 1), "source x must be finite"),  # an int too large for a float
        (lambda: PlumeField([Source(0, 0, 0, 1)], Wind(1), stability="Z"), "stability"),
        (lambda: PlumeField([Source(0, 0, 0, 1)], Wind(1), sigma0=0.0), "sigma0"),
        (lambda: PlumeField([Source(0, 0, 0, 1)], Wind(1), min_wind_speed=0.0), "min_wind_speed"),
        (lambda: PlumeField([(0, 0, 0, 1)], Wind(1)), "Source"),
        (lambda: PlumeField([Source(0, 0, 0, 1)], Wind(1)).concentration(np.zeros((4, 2))), "shape"),
        (lambda: PlumeField([Source(0, 0, 0, 1)], Wind(1)).beam_integral(np.zeros((2, 3)), np.zeros((3, 3))), "shape"),
        (lambda: PlumeField([Source(0, 0, 0, 1)], Wind(1)).beam_integral(np.zeros((1, 3)), np.ones((1, 3)), 0), "atol"),
    ],
)
def test_bad_input_raises(make, match: str) -> None:
    with pytest.raises(GasbenchError, match=match):
        make()


def test_dataclasses_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        Source(0, 0, 0, 1).rate = 2.0  # type: ignore[misc]


# -- beam integrals ---------------------------------------------------------------------


@pytest.mark.parametrize("stability", STABILITY_CLASSES)
@pytest.mark.parametrize(
    ("x", "height", "sigma0"), [(0.3, 0.0, 0.1), (2.0, 0.5, 0.1), (12.0, 1.0, 0.05), (25.0, 0.2, 0.3)]
)
def test_beam_across_centreline_matches_closed_form(stability: str, x: float, height: float, sigma0: float) -> None:
    src, wind = Source(-3.0, 4.0, height, 0.25), Wind(0.7, 2.2)
    field = PlumeField([src], wind, stability, sigma0=sigma0)
    sy, sz = (float(v) for v in sigma_y_z(x, stability, sigma0))
    half = 12 * sy
    o = plume_frame_points(src, wind, x, -half, height)
    e = plume_frame_points(src, wind, x, half, height)
    # ∫ C dy at z = H: Q / (sqrt(2 pi) u sz) * (1 + exp(-2 H^2 / sz^2)); the tails beyond
    # 12 sy are below 1e-30 relative.
    expected = (
        src.rate / (math.sqrt(2 * math.pi) * wind.speed * sz) * (1 + math.exp(-2 * height**2 / sz**2)) * PPM_PER_G_M3
    )
    got = field.beam_integral(np.vstack([o, e]), np.vstack([e, o]), atol=1e-9)
    np.testing.assert_allclose(got, expected, rtol=1e-8)


@pytest.mark.parametrize("stability", STABILITY_CLASSES)
def test_beam_integral_error_bound_on_random_beams(stability: str) -> None:
    rng = np.random.default_rng(STABILITY_CLASSES.index(stability))
    srcs = [Source(*rng.uniform(-4, 4, 2), rng.uniform(0, 1.5), rng.uniform(0.01, 1.0)) for _ in range(2)]
    field = PlumeField(srcs, Wind(rng.uniform(0.05, 3.0), rng.uniform(-3, 3)), stability, sigma0=0.05)
    n = 40
    o = np.c_[rng.uniform(-12, 12, (n, 2)), rng.uniform(0, 2, n)]
    near = np.array([[s.x, s.y, s.z] for s in srcs])[rng.integers(0, 2, n)] + rng.normal(0, 0.3, (n, 3))
    dirn = np.where(rng.random(n)[:, None] < 0.6, near - o, rng.normal(size=(n, 3)) * [1, 1, 0.1])
    dirn /= np.linalg.norm(dirn, axis=1)[:, None]
    e = o + dirn * rng.uniform(0, 30, n)[:, None]
    ref = fine_reference(field, o, e)
    assert (ref > 100).sum() >= 5  # the beams do meet the plumes
    tight = field.beam_integral(o, e, atol=1e-9)
    np.testing.assert_allclose(tight, ref, rtol=1e-7, atol=1e-6)
    # default atol: error <= atol per source plus the relative quadrature error
    loose = field.beam_integral(o, e)
    assert np.all(np.abs(loose - ref) <= 2 * 1e-3 + 1e-8 * ref)


def test_beam_integral_is_additive_and_direction_free() -> None:
    rng = np.random.default_rng(7)
    field = PlumeField([Source(0, 0, 0.3, 0.2), Source(3, 1, 0.0, 0.05)], Wind(0.4, 0.2), "E")
    o = np.c_[rng.uniform(-1, 10, (100, 2)), rng.uniform(0, 1, 100)]
    e = o + rng.normal(0, 5, (100, 3)) * [1, 1, 0.05]
    m = o + rng.uniform(0, 1, (100, 1)) * (e - o)
    whole = field.beam_integral(o, e, atol=1e-9)
    np.testing.assert_allclose(field.beam_integral(e, o, atol=1e-9), whole, rtol=1e-9, atol=1e-7)
    parts = field.beam_integral(o, m, atol=1e-9) + field.beam_integral(m, e, atol=1e-9)
    np.testing.assert_allclose(parts, whole, rtol=1e-9, atol=1e-7)
    assert np.all(field.beam_integral(o, o) == 0.0)
    assert field.beam_integral(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)


def test_beam_entirely_upwind_is_zero() -> None:
    field = PlumeField([Source(0, 0, 0, 1.0)], Wind(1.0, 0.0))
    o = np.array([[-0.01, -20.0, 0.0], [-5.0, 0.0, 0.0]])
    e = np.array([[-0.01, 20.0, 0.0], [-30.0, 0.0, 1.0]])
    assert np.all(field.beam_integral(o, e) == 0.0)


def test_beam_through_the_source_along_the_wind_is_finite_and_accurate() -> None:
    src, wind = Source(0, 0, 0.0, 0.1), Wind(0.2, 0.0)
    field = PlumeField([src], wind, "F", sigma0=0.05)
    o, e = np.array([[-5.0, 0.0, 0.0]]), np.array([[25.0, 0.0, 0.0]])
    got = field.beam_integral(o, e, atol=1e-9)
    ref = fine_reference(field, o, e, panels=20000)
    assert np.isfinite(got[0]) and got[0] > 1e4
    np.testing.assert_allclose(got, ref, rtol=1e-8)


# -- occlusion --------------------------------------------------------------------------

WALL_MAP = """
....................
....................
....................
........#...........
........#...........
........#...........
........#...........
........#...........
....................
....................
....................
"""


def wall_field() -> tuple[PlumeField, PlumeField, OccupancyGrid]:
    """A wide plume (class A) blowing at 0.5 rad into a wall; part of it passes the end.

    The wall is column 8 (x = 4.0–4.5 m), rows 3–7 (y = 1.5–4.0 m); the source is at
    the centre of row 5, column 4.  Behind the wall (x > 4.5 m) only the cells above
    the line from the source over the wall's top end are seen.
    """
    grid = from_ascii(WALL_MAP, cell_size=0.5)
    src = Source(2.25, 2.75, 0.3, 0.1)
    wind = Wind(0.5, 0.5)
    return PlumeField([src], wind, "A", occlusion=grid), PlumeField([src], wind, "A"), grid


def brute_force_lit(grid: OccupancyGrid, sx: float, sy: float, samples: int = 4000) -> np.ndarray:
    rows, cols = grid.shape
    rs, cs = grid.world_to_cell(sx, sy)
    lit = np.zeros(grid.shape, dtype=bool)
    t = np.linspace(0.0, 1.0, samples)
    for r in range(rows):
        for c in range(cols):
            tx, ty = grid.cell_to_world(r, c)
            rr, cc = grid.world_to_cell(sx + t * (tx - sx), sy + t * (ty - sy))
            hit = grid.occupied[rr, cc] & ~((rr == rs) & (cc == cs))
            lit[r, c] = not hit.any() and not grid.occupied[r, c]
    return lit


def test_wall_shadows_far_side() -> None:
    occluded, free, _ = wall_field()
    z = 0.3
    near = np.array([[3.25, 3.25, z], [3.75, 3.75, z], [3.6, 2.8, z]])  # between source and wall
    behind = np.array([[4.75, 4.25, z], [6.0, 4.0, z], [7.5, 3.25, z], [4.6, 3.4, z]])  # in its shadow
    past_end = np.array([[4.75, 5.25, z], [4.75, 4.75, z], [5.2, 5.4, z]])  # seen over the wall's end
    for pts in (near, behind, past_end):
        assert np.all(free.concentration(pts) > 1.0)
    assert np.all(occluded.concentration(behind) == 0.0)
    np.testing.assert_array_equal(occluded.concentration(near), free.concentration(near))
    np.testing.assert_array_equal(occluded.concentration(past_end), free.concentration(past_end))
    # inside the wall and off the grid: nothing
    assert occluded.concentration(np.array([[4.25, 3.9, z], [10.5, 4.0, z], [5.0, 5.6, z]])).max() == 0.0


def test_lit_grid_matches_brute_force_visibility() -> None:
    rng = np.random.default_rng(3)
    occ = rng.random((12, 14)) < 0.15
    grid = OccupancyGrid(occ, np.zeros_like(occ), 0.5, origin=(-1.0, 2.0))
    for _ in range(3):
        r, c = np.argwhere(~occ)[rng.integers((~occ).sum())]
        x, y = grid.cell_to_world(r, c)
        sx, sy = float(x) + rng.uniform(-0.2, 0.2), float(y) + rng.uniform(-0.2, 0.2)
        field = PlumeField([Source(sx, sy, 0.0, 1.0)], Wind(1.0), occlusion=grid)
        np.testing.assert_array_equal(field.lit_grids[0], brute_force_lit(grid, sx, sy))


def test_a_leak_inside_a_wall_cell_sees_out_of_it_and_its_cell_stays_empty() -> None:
    # the source's own cell never blocks, and an occupied cell holds no gas, the leak's own included
    grid = from_ascii("...#...\n...#...\n...#...", cell_size=1.0)
    field = PlumeField([Source(3.5, 1.5, 0.0, 1.0)], Wind(1.0), "D", sigma0=0.3, occlusion=grid)
    lit = field.lit_grids[0]
    assert lit[:, :3].any() and lit[:, 4:].any() and not lit[grid.occupied].any()
    inside, east = field.concentration(np.array([[3.5, 1.5, 0.0], [4.5, 1.5, 0.0]]))
    assert inside == 0.0 and east > 0.0


def test_diagonal_wall_touching_at_corners_blocks() -> None:
    grid = from_ascii(
        """
        .....
        #....
        .#...
        ..#..
        ...#.
        """
    )
    field = PlumeField([Source(0.5, 0.5, 0.0, 1.0)], Wind(1.0, math.pi / 4), occlusion=grid)
    lit = field.lit_grids[0]
    assert lit[1, 1] and lit[0, 2] and lit[2, 0] and lit[0, 0]  # source side
    assert not lit[2, 2] and not lit[4, 4]  # through the corner where (1, 2) and (2, 1) touch
    assert not lit[3, 3] and not lit[2, 3] and not lit[0, 4]
    assert not lit[1, 2]  # occupied cells are dark


def test_occluded_beam_integral_counts_only_lit_cells() -> None:
    occluded, free, grid = wall_field()
    lit = occluded.lit_grids[0]
    z = 0.3
    for x in (4.6, 4.9, 5.1):  # beams along y behind the wall, through lit and dark cells
        o, e = np.array([[x, 0.1, z]]), np.array([[x, 5.4, z]])
        col = int((x - grid.origin[0]) // grid.cell_size)
        expected = 0.0
        for row in range(grid.shape[0]):
            if lit[row, col]:
                y0, y1 = max(0.1, row * 0.5), min(5.4, (row + 1) * 0.5)
                expected += free.beam_integral(np.array([[x, y0, z]]), np.array([[x, y1, z]]), atol=1e-9)[0]
        got = occluded.beam_integral(o, e, atol=1e-9)[0]
        assert 0 < got < free.beam_integral(o, e)[0]
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-6)


def beams_across_the_wall(field: PlumeField, seed: int, n: int = 30, m: int = 100_000):
    """Random near-level beams over the wall map: (origins, ends, beam integrals, and the
    integrals by a midpoint rule of ``m`` samples of the concentration) [m, ppm·m]."""
    rng = np.random.default_rng(seed)
    o = np.c_[rng.uniform(-0.5, 10.5, (n, 2)), rng.uniform(0, 1, n)]
    d = rng.normal(size=(n, 3)) * [1, 1, 0.05]
    e = o + d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(1, 10, (n, 1))
    t = (np.arange(m) + 0.5) / m
    ref = np.array([field.concentration(o[i] + t[:, None] * (e[i] - o[i])).sum() for i in range(n)])
    return o, e, field.beam_integral(o, e, atol=1e-9), ref * np.linalg.norm(e - o, axis=1) / m


def test_occluded_beams_match_sampled_concentration() -> None:
    occluded, free, _ = wall_field()
    o, e, got, ref = beams_across_the_wall(occluded, seed=11)
    # the midpoint rule errs by up to (step/2) * jump at each shadow edge
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=0.05)
    assert (free.beam_integral(o, e) - got > 10).sum() >= 3  # some beams are shadowed


def test_occlusion_needs_sources_on_the_grid() -> None:
    grid = from_ascii("...\n...")
    with pytest.raises(GasbenchError, match="outside the occlusion grid"):
        PlumeField([Source(5.0, 0.5, 0.0, 1.0)], Wind(1.0), occlusion=grid)


# -- virtual source ---------------------------------------------------------------------

def test_virtual_source_is_sigma0_wide_and_deep_at_the_leak_and_conserves_mass():
    # Turner's virtual point source: the spreads are the Briggs spreads x_v further
    # downwind, with s_Briggs(x_v) = sigma0 for y and z separately; no gas upwind.
    from gasbench.gas import PPM_PER_G_M3, PlumeField, Source, Wind

    q, u, h, s0 = 0.2, 0.5, 0.5, 0.3
    field = PlumeField([Source(0.0, 0.0, h, q)], Wind(u, 0.0), "B", sigma0=s0, virtual_source=True)
    xy, xz = field.virtual_offsets
    assert 0.16 * xy / math.sqrt(1 + 1e-4 * xy) == pytest.approx(s0) and xz == pytest.approx(s0 / 0.12)
    upwind = np.array([[-0.2, 0.0, h], [-xy, 0.0, h], [-1e-6, 0.0, h]])
    np.testing.assert_array_equal(field.concentration(upwind), 0.0)
    # just downwind of the leak the plume is sigma0 wide and sigma0 deep
    x = 1e-9
    at = field.concentration(np.array([[x, 0.0, h], [x, s0, h], [x, 0.0, h + s0]]))
    assert at[1] / at[0] == pytest.approx(np.exp(-0.5), rel=1e-6)
    reflected = (np.exp(-0.5) + np.exp(-0.5 * ((2 * h + s0) / s0) ** 2)) / (1 + np.exp(-0.5 * (2 * h / s0) ** 2))
    assert at[2] / at[0] == pytest.approx(reflected, rel=1e-6)
    # 3 m downwind: the Briggs spreads at 3 m + x_v, on the axis
    sy, sz = 0.16 * (3 + xy) / math.sqrt(1 + 1e-4 * (3 + xy)), 0.12 * (3 + xz)
    axis = q / (2 * math.pi * u * sy * sz) * (1 + math.exp(-2 * h**2 / sz**2)) * PPM_PER_G_M3
    assert field.concentration(np.array([[3.0, 0.0, h]]))[0] == pytest.approx(axis, rel=1e-12)
    # mass flux through a crosswind plane 3 m downwind is Q/u
    y = np.linspace(-6, 6, 601)
    z = np.linspace(0, 6, 301)
    Y, Z = np.meshgrid(y, z)
    pts = np.stack([np.full(Y.size, 3.0), Y.ravel(), Z.ravel()], axis=1)
    c = field.concentration(pts).reshape(Z.shape) / PPM_PER_G_M3
    flux = np.trapezoid(np.trapezoid(c, y, axis=1), z)
    assert flux == pytest.approx(q / u, rel=5e-3)


@pytest.mark.parametrize("stability", ["A", "C", "D", "E", "F"])
def test_virtual_source_distances_invert_every_briggs_curve(stability: str):
    from gasbench.gas import PlumeField, Source, Wind, sigma_y_z

    field = PlumeField([Source(0.0, 0.0, 0.5, 0.2)], Wind(1.0, 0.0), stability, sigma0=0.25, virtual_source=True)
    assert min(field.virtual_offsets) > 0
    sy, _ = sigma_y_z(field.virtual_offsets[0], stability, 0.0)
    _, sz = sigma_y_z(field.virtual_offsets[1], stability, 0.0)
    assert sy == pytest.approx(0.25, rel=1e-12) and sz == pytest.approx(0.25, rel=1e-12)


def test_virtual_source_larger_than_a_stable_plume_ever_gets_is_an_error():
    # class F's sigma_z = 0.016 x / (1 + 0.0003 x) levels off at 53 m
    with pytest.raises(GasbenchError, match=r"sigma0 = 60\.0 m is beyond"):
        PlumeField([Source(0.0, 0.0, 0.5, 0.2)], Wind(1.0, 0.0), "F", sigma0=60.0, virtual_source=True)


def test_virtual_source_beam_integrals_match_fine_quadrature():
    from gasbench.gas import PlumeField, Source, Wind

    field = PlumeField([Source(1.0, 2.0, 0.5, 0.3)], Wind(0.3, 0.7), "A", sigma0=0.3, virtual_source=True)
    rng = np.random.default_rng(5)
    o = np.column_stack([rng.uniform(-4, 6, 40), rng.uniform(-3, 7, 40), np.full(40, 1.0)])
    e = np.column_stack([rng.uniform(-4, 6, 40), rng.uniform(-3, 7, 40), rng.uniform(0, 1.0, 40)])
    got = field.beam_integral(o, e, atol=1e-9)
    t = np.linspace(0, 1, 40001)
    ref = np.array([
        np.trapezoid(field.concentration(a + t[:, None] * (b - a)), t) * np.linalg.norm(b - a)
        for a, b in zip(o, e, strict=True)
    ])
    assert np.allclose(got, ref, rtol=2e-4, atol=1e-3)


# -- plume meander (AERMOD random plume) ------------------------------------------------

def test_meander_off_is_the_coherent_plume_exactly():
    src, wind = Source(1.0, 2.0, 0.5, 0.3), Wind(0.4, 0.7)
    plain = PlumeField([src], wind, "A", sigma0=0.3, virtual_source=True)
    off = PlumeField([src], wind, "A", sigma0=0.3, virtual_source=True, sigma_v=0.0)
    rng = np.random.default_rng(3)
    o = np.column_stack([rng.uniform(-4, 6, 50), rng.uniform(-3, 7, 50), np.full(50, 1.0)])
    e = np.column_stack([rng.uniform(-4, 6, 50), rng.uniform(-3, 7, 50), np.zeros(50)])
    assert off.random_fraction == 0.0 and off.u_eff == plain.u
    np.testing.assert_array_equal(off.beam_integral(o, e), plain.beam_integral(o, e))
    np.testing.assert_array_equal(off.concentration(o), plain.concentration(o))


def test_meander_mixes_the_aermod_random_plume_and_conserves_mass():
    q, u, h, sv, s0 = 0.2, 0.4, 0.5, 0.2, 0.3
    field = PlumeField([Source(0.0, 0.0, h, q)], Wind(u, 0.0), "B", sigma0=s0, sigma_v=sv)
    u_eff = math.sqrt(u**2 + 2 * sv**2)
    fr = 2 * sv**2 / u_eff**2
    assert field.u_eff == pytest.approx(u_eff) and field.random_fraction == pytest.approx(fr)
    # 2 m upwind only the random plume is left: Q f_r / (2 pi rho u_eff) F_z
    rho = 2.0
    sz = math.hypot(s0, 0.12 * rho)
    fz = (1.0 + math.exp(-((2 * h) ** 2) / (2 * sz**2))) / (math.sqrt(2 * math.pi) * sz)
    expect = q * fr / (2 * math.pi * math.hypot(rho, s0) * u_eff) * fz * PPM_PER_G_M3
    assert field.concentration(np.array([[-rho, 0.0, h]]))[0] == pytest.approx(expect, rel=1e-12)
    # the random plume is radially even: same value at every bearing
    ang = np.linspace(0, 2 * math.pi, 7)[:-1]
    ring = np.column_stack([rho * np.cos(ang), rho * np.sin(ang), np.full(6, h)])
    random_only = field.concentration(ring) - (1 - fr) * u / u_eff * PlumeField(
        [Source(0.0, 0.0, h, q)], Wind(u, 0.0), "B", sigma0=s0).concentration(ring)
    np.testing.assert_allclose(random_only, expect, rtol=1e-9)
    # mass: the flux of the random share through a cylinder of radius R is Q f_r R / sqrt(R^2 + s0^2)
    R = 4.0
    z = np.linspace(0, 12, 2401)
    theta = np.linspace(-math.pi, math.pi, 721)
    T, Z = np.meshgrid(theta, z)
    pts = np.stack([R * np.cos(T.ravel()), R * np.sin(T.ravel()), Z.ravel()], axis=1)
    upwind_half = np.abs(T.ravel()) > math.pi / 2 + 0.4  # beyond the coherent plume's reach
    c = np.where(upwind_half, field.concentration(pts), np.nan).reshape(Z.shape) / PPM_PER_G_M3
    flux_per_rad = np.nanmean(np.trapezoid(np.nan_to_num(c, nan=0.0), z, axis=0)[np.abs(theta) > math.pi / 2 + 0.4])
    flux = 2 * math.pi * R * u_eff * flux_per_rad
    assert flux == pytest.approx(q * fr * R / math.hypot(R, s0), rel=2e-3)


@pytest.mark.parametrize("stability", ["A", "D", "F"])
@pytest.mark.parametrize("virtual", [False, True])
def test_meander_beam_integrals_match_fine_quadrature(stability: str, virtual: bool):
    # sigma_v = 3 m/s in a 0.3 m/s wind puts 99.5 % of the gas in the random plume
    field = PlumeField([Source(1.0, 2.0, 0.5, 0.3), Source(-2.0, 4.0, 0.0, 0.1)], Wind(0.3, 0.7), stability,
                       sigma0=0.3, virtual_source=virtual, sigma_v=3.0)
    rng = np.random.default_rng(11)
    m = 60
    o = np.column_stack([rng.uniform(-4, 6, m), rng.uniform(-3, 7, m), rng.uniform(0, 2, m)])
    e = np.column_stack([rng.uniform(-4, 6, m), rng.uniform(-3, 7, m), rng.uniform(0, 1, m)])
    # through a leak horizontally, vertically down onto it, steeply past it, and along the ground
    o = np.vstack([o, [[-3, 2, 0.5], [1, 2, 2.0], [1, -5, 1.0], [-6, 4, 0.0]]])
    e = np.vstack([e, [[6, 2, 0.5], [1, 2, 0.0], [1.02, 9, 0.0], [3, 4, 0.0]]])
    got = field.beam_integral(o, e, atol=1e-9)
    t = np.linspace(0, 1, 100001)
    ref = np.array([np.trapezoid(field.concentration(a + t[:, None] * (b - a)), t) * np.linalg.norm(b - a)
                    for a, b in zip(o, e, strict=True)])
    assert (ref > 1).all()
    np.testing.assert_allclose(got, ref, rtol=2e-5)


def test_meander_respects_walls():
    grid = from_ascii("\n".join(["......", "......", "..#...", "..#...", "..#...", "......"]), cell_size=1.0)
    src = Source(0.5, 2.5, 0.3, 0.2)
    field = PlumeField([src], Wind(0.2, 0.0), "B", sigma0=0.2, occlusion=grid, sigma_v=0.5)
    behind = np.array([[3.5, 2.5, 0.3], [3.5, 3.5, 0.3]])
    upwind_open = np.array([[0.5, 5.5, 0.3]])  # north of the leak, off the wind axis: random plume only
    assert (field.concentration(behind) == 0).all()
    assert field.concentration(upwind_open)[0] > 0


def test_meander_rejects_negative_sigma_v():
    with pytest.raises(GasbenchError, match="sigma_v"):
        PlumeField([Source(0, 0, 0, 1)], Wind(1), sigma_v=-0.1)


@pytest.mark.parametrize("sigma_v", [0.0, 0.3])
def test_source_integrals_are_each_leak_alone(sigma_v: float):
    grid = from_ascii("\n".join(["........", "...#....", "...#....", "........"]), cell_size=1.0)
    leaks = [Source(0.5, 1.5, 0.5, 0.3), Source(6.5, 2.5, 0.2, 0.1), Source(2.5, 0.5, 0.0, 0.0)]
    wind = Wind(0.4, 0.3)
    field = PlumeField(leaks, wind, "B", sigma0=0.3, occlusion=grid, virtual_source=True, sigma_v=sigma_v)
    rng = np.random.default_rng(2)
    o = np.column_stack([rng.uniform(0, 8, 30), rng.uniform(0, 4, 30), np.full(30, 1.0)])
    e = np.column_stack([rng.uniform(0, 8, 30), rng.uniform(0, 4, 30), np.zeros(30)])
    per = field.source_integrals(o, e)
    assert per.shape == (30, 3) and (per[:, 2] == 0).all()
    for k, leak in enumerate(leaks):
        alone = PlumeField([leak], wind, "B", sigma0=0.3, occlusion=grid, virtual_source=True, sigma_v=sigma_v)
        np.testing.assert_array_equal(per[:, k], alone.beam_integral(o, e))
    np.testing.assert_allclose(field.beam_integral(o, e), per.sum(axis=1), rtol=1e-13)


def test_occluded_meander_beams_match_sampled_concentration() -> None:
    _, _, grid = wall_field()
    src, wind = Source(2.25, 2.75, 0.3, 0.1), Wind(0.3, 0.5)
    occluded = PlumeField([src], wind, "A", occlusion=grid, sigma_v=0.4)
    open_air = PlumeField([src], wind, "A", sigma_v=0.4)
    o, e, got, ref = beams_across_the_wall(occluded, seed=12)
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=0.05)
    # the random plume reaches beams upwind of the leak, except those behind the wall
    assert (open_air.beam_integral(o, e) - got > 10).sum() >= 3


# -- reflecting walls ---------------------------------------------------------------------

def corridor_grid() -> OccupancyGrid:
    """40 x 60 cells of 0.5 m with a wall along the bottom row (its face at y = 0.5 m)."""
    occ = np.zeros((40, 60), dtype=bool)
    occ[0, :] = True
    return OccupancyGrid(occ, np.zeros_like(occ), 0.5)


def free_side_flux(field: PlumeField, x: float, y_wall: float, z_top: float = 12.0, n_z: int = 200) -> float:
    """``∫∫ C dy dz`` [ppm·m²] over the crosswind plane at ``x`` [m] (wind along +x), on
    the free side ``y > y_wall``: beams along y at Gauss–Legendre heights."""
    gz, gw = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(0.0, z_top, n_z + 1)
    z = (edges[:-1, None] + (gz + 1) / 2 * np.diff(edges)[:, None]).ravel()
    w = (gw / 2 * np.diff(edges)[:, None]).ravel()
    o = np.c_[np.full_like(z, x), np.full_like(z, y_wall), z]
    e = np.c_[np.full_like(z, x), np.full_like(z, 19.9), z]
    return float(field.beam_integral(o, e, atol=1e-9) @ w)


@pytest.mark.parametrize("virtual", [False, True])
def test_reflecting_wall_keeps_every_gram_in_a_wind_along_it(virtual: bool) -> None:
    # A leak 0.25 m from a long wall, wind along the wall: the image plume is the exact
    # zero-flux solution, so the flux through any crosswind plane is Q / u; the absorbing
    # wall loses the part of the plume beyond the face (a fifth at the leak, more later).
    grid, src, wind = corridor_grid(), Source(2.0, 0.75, 0.5, 0.2), Wind(0.4, 0.0)
    kw = dict(stability="A", sigma0=0.3, occlusion=grid, virtual_source=virtual)
    reflect = PlumeField([src], wind, reflect_walls=True, **kw)
    absorb = PlumeField([src], wind, **kw)
    assert reflect.wall_faces == ((WallFace(axis=1, at=0.5, side=1),),)
    q_over_u = src.rate / wind.speed * PPM_PER_G_M3
    for x in (2.3, 4.0, 10.0):
        assert free_side_flux(reflect, x, 0.5) == pytest.approx(q_over_u, rel=2e-4)
        assert free_side_flux(absorb, x, 0.5) < 0.8 * q_over_u


def test_reflected_gas_is_the_plume_plus_its_mirror_image() -> None:
    # Wind away from the wall at 45°: on the free side, C = C_plume(p) + C_plume(mirror(p)).
    grid, src, wind = corridor_grid(), Source(10.0, 0.75, 0.5, 0.2), Wind(0.3, math.pi / 4)
    reflect = PlumeField([src], wind, "B", sigma0=0.3, occlusion=grid, reflect_walls=True)
    open_air = PlumeField([src], wind, "B", sigma0=0.3)
    assert reflect.plumes == (((*wind.unit, 1.0),),)  # blowing away from the wall: unchanged
    rng = np.random.default_rng(5)
    p = np.c_[rng.uniform(0.0, 30.0, 500), rng.uniform(0.5, 20.0, 500), rng.uniform(0.0, 2.0, 500)]
    mirrored = p * [1, -1, 1] + [0, 1.0, 0]
    np.testing.assert_allclose(reflect.concentration(p), open_air.concentration(p) + open_air.concentration(mirrored),
                               rtol=1e-12)
    assert reflect.concentration(np.array([[10.0, 0.25, 0.5], [10.0, -3.0, 0.5]])).max() == 0.0  # wall, off grid


@pytest.mark.parametrize("angle_deg", [90.0, 60.0, 20.0])
def test_wind_into_the_wall_turns_along_it_and_splits_like_a_jet_on_a_plate(angle_deg: float) -> None:
    # A wind at theta to the wall leaves along it with shares (1 ± cos theta) / 2 at the
    # same speed: the flux through crosswind planes 3 m along the wall either way.
    grid, src = corridor_grid(), Source(15.0, 0.75, 0.5, 0.2)
    theta = math.radians(angle_deg)
    wind = Wind(0.3, -theta)  # towards +x and into the wall at y = 0.5
    field = PlumeField([src], wind, "A", sigma0=0.3, occlusion=grid, virtual_source=True, reflect_walls=True)
    plus, minus = (1 + math.cos(theta)) / 2, (1 - math.cos(theta)) / 2
    np.testing.assert_allclose(field.plumes[0], [(1.0, 0.0, plus), (-1.0, 0.0, minus)], rtol=1e-12, atol=1e-15)
    q_over_u = src.rate / wind.speed * PPM_PER_G_M3
    assert free_side_flux(field, 18.0, 0.5) == pytest.approx(plus * q_over_u, rel=2e-4)
    assert free_side_flux(field, 12.0, 0.5) == pytest.approx(minus * q_over_u, rel=2e-4, abs=1e-9 * q_over_u)
    # nothing bounces back against the wind: 3 m out from the leak the air is clean
    # (the specular image alone put a plume there reading ~1000 ppm·m on such a beam)
    o, e = np.array([[14.0, 3.75, 0.5]]), np.array([[16.0, 3.75, 0.5]])
    assert field.beam_integral(o, e)[0] < 1e-6 * q_over_u


def test_wall_flow_is_continuous_in_the_wind_direction() -> None:
    grid, src = corridor_grid(), Source(15.0, 0.75, 0.5, 0.2)
    o = np.array([[16.0, 0.6, 0.5], [20.0, 0.6, 0.3], [13.0, 1.5, 0.5], [17.0, 0.6, 1.0]])
    e = np.array([[16.0, 9.0, 0.5], [20.0, 9.0, 0.8], [22.0, 1.5, 0.5], [25.0, 6.0, 0.0]])

    def read(direction: float) -> np.ndarray:
        return PlumeField([src], Wind(0.3, direction), "B", sigma0=0.3, occlusion=grid,
                          reflect_walls=True).beam_integral(o, e)

    np.testing.assert_allclose(read(-1e-7), read(1e-7), rtol=1e-5)  # into the wall / away from it
    assert read(0.0).min() > 10.0


CORNER_MAP = """
#...................
#...................
#...................
#...................
#...................
#....#..............
#....#..............
#...................
#...................
####################
"""


@pytest.mark.parametrize("sigma_v", [0.0, 0.3])
@pytest.mark.parametrize("direction", [-2.5, 0.3, 2.0])
def test_corner_leak_beams_match_sampled_concentration(sigma_v: float, direction: float) -> None:
    grid = from_ascii(CORNER_MAP, cell_size=0.5)  # row 0 of the text is the top (largest y)
    src = Source(0.75, 0.75, 0.3, 0.1)  # the inner corner: walls west (x = 0.5) and south (y = 0.5)
    field = PlumeField([src], Wind(0.3, direction), "A", sigma0=0.3, occlusion=grid, virtual_source=True,
                       reflect_walls=True, sigma_v=sigma_v)
    assert set(field.wall_faces[0]) == {WallFace(0, 0.5, 1), WallFace(1, 0.5, 1)}
    _, _, got, ref = beams_across_the_wall(field, seed=13)
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=0.05)


@pytest.mark.parametrize("sigma_v", [0.0, 0.3])
@pytest.mark.parametrize("thin", [False, True])
def test_corner_leak_keeps_its_gas_in_the_corner(sigma_v: float, thin: bool) -> None:
    # Walls west and south of a 10 m x 10 m room, wind into the corner: the gas leaves
    # along both walls, half each, and the room holds (at any height) what those two
    # plumes (and the meander's random plume) spread over the 20 m x 20 m square of its
    # mirror copies, whether the walls are one cell thick with open ground behind or
    # solid to the map's edge; the absorbing corner keeps a sliver (and, with meander, the
    # random plume's quarter).
    occ = np.zeros((31, 31), dtype=bool)
    if thin:
        occ[5, 5:] = occ[5:, 5] = True
    else:
        occ[:6, :] = occ[:, :6] = True
    grid = OccupancyGrid(occ, np.zeros_like(occ), 0.5)
    src, wind = Source(3.25, 3.25, 0.3, 0.1), Wind(0.3, -2.5)
    kw = dict(stability="A", sigma0=0.3, virtual_source=True, sigma_v=sigma_v)
    reflect = PlumeField([src], wind, occlusion=grid, reflect_walls=True, **kw)
    assert len(reflect.wall_faces[0]) == 2
    assert sorted(reflect.plumes[0]) == [(0.0, 1.0, 0.5), (1.0, 0.0, 0.5)]
    c = (np.arange(200) + 0.5) * 0.05
    xx, yy = np.meshgrid(3.0 + c, 3.0 + c)
    room = np.c_[xx.ravel(), yy.ravel(), np.full(xx.size, 0.3)]
    xx, yy = np.meshgrid(np.r_[3.0 - c[::-1], 3.0 + c], np.r_[3.0 - c[::-1], 3.0 + c])
    square = np.c_[xx.ravel(), yy.ravel(), np.full(xx.size, 0.3)]
    half = Source(src.x, src.y, src.z, src.rate / 2)  # each exit, with half the random plume
    exits = sum(PlumeField([half], Wind(0.3, a), **kw).concentration(square).sum() for a in (0.0, math.pi / 2))
    in_room = reflect.concentration(room).sum()
    assert in_room == pytest.approx(exits, rel=1e-9)
    absorbed = PlumeField([src], wind, occlusion=grid, **kw).concentration(room).sum()
    assert absorbed < (0.2 if sigma_v == 0 else 0.3) * in_room  # the random plume keeps its quarter


SHORT_WALL_MAP = """
..........................
..........................
..........................
..........................
.......................###
.......................###
..........................
.......#########..........
..........................
....................#.....
..........................
"""


@pytest.mark.parametrize("direction", [0.0, 0.4, -0.6, 2.8, 1.5708])
def test_a_short_wall_reflects_only_where_it_is(direction: float) -> None:
    # A leak below a wall 4.5 m long, 0.75 m from its east end; a post stands further
    # east, a machine past the wall's end beyond its line.  An image adds gas at a point
    # only if the reflection path (the line from the leak to the mirror point) meets the
    # wall: past the wall's end it is the plume alone, so nothing is counted twice and
    # the machine reflects nothing.  A wind into the wall turns along it only westwards,
    # where it runs on for more than a metre; the share that keeps the wind eastwards is
    # not reflected (it passes the wall's end instead of bouncing back upwind).
    grid = from_ascii(SHORT_WALL_MAP, cell_size=0.5)  # wall: y = 1.5-2.0 m, x = 3.5-8.0 m
    src = Source(7.25, 1.25, 0.5, 0.1)
    kw = dict(stability="A", sigma0=0.3, virtual_source=True)
    field = PlumeField([src], Wind(0.4, direction), occlusion=grid, reflect_walls=True, **kw)
    assert field.wall_faces == ((WallFace(1, 1.5, -1),),)
    unit = Wind(0.4, direction).unit
    turned = [pl for pl in field.plumes[0] if (pl.ux, pl.uy) != unit]
    if unit[1] > 0:  # into the wall: a share turns west, none east
        assert [(pl.ux, pl.uy) for pl in turned] == [(-1.0, 0.0)]
    plumes = [(Source(src.x, src.y, src.z, src.rate * sh), Wind(0.4, math.atan2(uy, ux)))
              for ux, uy, sh in field.plumes[0]]
    reflected = [(q, w) for q, w in plumes if w.unit[1] <= 1e-12]  # those not blowing into the face
    rng = np.random.default_rng(21)
    p = np.c_[rng.uniform(0.0, 13.0, 4000), rng.uniform(0.0, 5.5, 4000), rng.uniform(0.0, 1.5, 4000)]
    r, c = grid.world_to_cell(p[:, 0], p[:, 1])
    centre = np.c_[grid.cell_to_world(r, c)]
    m = p * [1, -1, 1] + [0, 3.0, 0]
    real = sum(PlumeField([q], w, occlusion=grid, **kw).concentration(p) for q, w in plumes)
    image = sum((PlumeField([q], w, **kw).concentration(m) for q, w in reflected), np.zeros(len(p)))
    # where the line from the leak to the mirrored cell centre crosses y = 1.5
    mx, my = centre[:, 0], 3.0 - centre[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):  # my = src.y only behind the wall
        x_cross = src.x + (1.5 - src.y) / (my - src.y) * (mx - src.x)
    counts = field.lit_grids[0][r, c] & (p[:, 1] < 1.5) & (x_cross >= 3.5) & (x_cross < 8.0)
    np.testing.assert_allclose(field.concentration(p), real + np.where(counts, image, 0.0), rtol=1e-12, atol=1e-12)
    past_end = field.lit_grids[0][r, c] & (p[:, 1] < 1.5) & (x_cross >= 8.0) & (image > 1.0)
    if direction in (0.0, -0.6):  # a reflected plume passes the wall's end: the plume alone there
        assert past_end.sum() >= 20
    _, _, got, ref = beams_across_the_wall(field, seed=17)
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=0.05)


def test_a_post_does_not_turn_the_wind() -> None:
    # One occupied cell: the air flows round it, so a wind into it keeps its direction.
    grid = from_ascii(
        """
        .........
        ....#....
        .........
        .........
        """,
        cell_size=0.5,
    )
    wind = Wind(0.3, math.pi / 2)
    field = PlumeField([Source(2.25, 0.75, 0.5, 0.1)], wind, "B", occlusion=grid, reflect_walls=True)
    assert field.wall_faces == ((WallFace(1, 1.0, -1),),)
    assert field.plumes == (((*wind.unit, 1.0),),)
    # nor bounce it back: upwind of the leak there is no gas, as in the open air
    o, e = np.array([[1.0, 0.25, 0.5], [1.0, 0.6, 0.5]]), np.array([[3.5, 0.25, 0.5], [3.5, 0.6, 0.5]])
    assert field.beam_integral(o, e).max() == 0.0


def test_wall_faces_pick_the_leaks_own_walls() -> None:
    grid = from_ascii(
        """
        ......
        .#.#..
        ......
        """,
        cell_size=1.0,
    )
    wind = Wind(0.5, 1.0)
    slot = PlumeField([Source(2.3, 1.5, 0.2, 0.1)], wind, occlusion=grid, reflect_walls=True)
    assert slot.wall_faces == ((WallFace(0, 2.0, 1),),)  # walls both sides: the nearer face
    upper = PlumeField([Source(2.8, 1.5, 0.2, 0.1)], wind, occlusion=grid, reflect_walls=True)
    assert upper.wall_faces == ((WallFace(0, 3.0, -1),),)
    for direction, face in ((0.2, WallFace(0, 3.0, -1)), (math.pi - 0.2, WallFace(0, 2.0, 1))):
        middle = PlumeField([Source(2.5, 1.5, 0.2, 0.1)], Wind(0.5, direction), occlusion=grid, reflect_walls=True)
        assert middle.wall_faces == ((face,),)  # equal distance: the face the wind blows towards
    alone = Source(5.5, 0.5, 0.2, 0.1)  # no occupied 4-neighbour: no image, the same field
    reflect = PlumeField([alone], wind, occlusion=grid, reflect_walls=True)
    absorb = PlumeField([alone], wind, occlusion=grid)
    assert reflect.wall_faces == ((),)
    o = np.array([[0.1, 0.1, 0.2], [5.9, 0.2, 0.3]])
    e = np.array([[5.9, 2.9, 0.2], [0.2, 2.8, 0.1]])
    np.testing.assert_array_equal(reflect.beam_integral(o, e), absorb.beam_integral(o, e))
    with pytest.raises(GasbenchError, match="reflect_walls needs an occlusion grid"):
        PlumeField([alone], wind, reflect_walls=True)
    with pytest.raises(GasbenchError, match=r"sources\[0\] at \(1.5, 1.5\) m lies in an occupied cell"):
        PlumeField([Source(1.5, 1.5, 0.2, 0.1)], wind, occlusion=grid, reflect_walls=True)
