"""Tests of the TDLAS reading model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gasbench.errors import GasbenchError
from gasbench.sensor import TDLAS


def test_defaults_follow_the_paper() -> None:
    s = TDLAS()
    assert s.background_ppm_m == 100.0
    assert s.threshold_ppm_m == 1000.0
    assert s.max_range_m == 30.0
    assert 0 < s.noise_std_ppm_m < 0.1 * s.threshold_ppm_m


def test_background_is_added() -> None:
    s = TDLAS(background_ppm_m=80.0, noise_std_ppm_m=0.0)
    integrals = np.array([0.0, 5.0, 1234.5, 40000.0])
    np.testing.assert_array_equal(s.read(integrals, np.random.default_rng(0)), integrals + 80.0)


def test_noise_statistics() -> None:
    s = TDLAS(background_ppm_m=100.0, noise_std_ppm_m=25.0)
    n = 200_000
    r = s.read(np.full(n, 500.0), np.random.default_rng(42))
    # sample std of n normals has relative standard error 1/sqrt(2n) = 0.16 %
    assert r.std() == pytest.approx(25.0, rel=0.01)
    assert r.mean() == pytest.approx(600.0, abs=4 * 25.0 / np.sqrt(n))
    # independent between beams
    assert abs(np.corrcoef(r[:-1], r[1:])[0, 1]) < 0.01


def test_same_seed_same_readings_and_shape_kept() -> None:
    s = TDLAS()
    x = np.linspace(0, 3000, 60).reshape(3, 20)
    a = s.read(x, np.random.default_rng(7))
    b = s.read(x, np.random.default_rng(7))
    c = s.read(x, np.random.default_rng(8))
    assert a.shape == x.shape
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_readings_clipped_at_zero() -> None:
    s = TDLAS(background_ppm_m=0.0, noise_std_ppm_m=50.0)
    r = s.read(np.zeros(10_000), np.random.default_rng(3))
    assert r.min() == 0.0
    assert 0.45 < np.mean(r == 0.0) < 0.55


def test_threshold_is_strict() -> None:
    s = TDLAS(threshold_ppm_m=1000.0)
    readings = np.array([0.0, 999.999, 1000.0, 1000.001, 5e4])
    np.testing.assert_array_equal(s.positive(readings), [False, False, False, True, True])


def test_detection_of_a_plume_beam() -> None:
    s = TDLAS()
    rng = np.random.default_rng(0)
    r = s.read(np.array([0.0, 2000.0]), rng)
    np.testing.assert_array_equal(s.positive(r), [False, True])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"noise_std_ppm_m": -1.0}, "noise_std_ppm_m.*>= 0"),
        ({"background_ppm_m": -5.0}, "background_ppm_m"),
        ({"threshold_ppm_m": 0.0}, "threshold_ppm_m.*> 0"),
        ({"threshold_ppm_m": -10.0}, "threshold_ppm_m"),
        ({"max_range_m": 0.0}, "max_range_m"),
        ({"background_ppm_m": float("nan")}, "background_ppm_m"),
        ({"noise_std_ppm_m": float("inf")}, "noise_std_ppm_m"),
        ({"threshold_ppm_m": "high"}, "threshold_ppm_m.*'high'"),
        ({"threshold_ppm_m": 80.0, "background_ppm_m": 100.0}, "threshold_ppm_m must be above background_ppm_m"),
        ({"threshold_ppm_m": 100.0, "background_ppm_m": 100.0}, "threshold_ppm_m must be above background_ppm_m"),
    ],
)
def test_bad_parameters_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(GasbenchError, match=match):
        TDLAS(**kwargs)


def test_bad_read_input_raises() -> None:
    s = TDLAS()
    with pytest.raises(GasbenchError, match="Generator"):
        s.read(np.zeros(3), np.random.RandomState(0))  # type: ignore[arg-type]
    with pytest.raises(GasbenchError, match="Generator"):
        s.read(np.zeros(3), 0)  # type: ignore[arg-type]
    with pytest.raises(GasbenchError, match=">= 0"):
        s.read(np.array([1.0, -2.0]), np.random.default_rng(0))
    with pytest.raises(GasbenchError, match=">= 0"):  # however small: no plume has a negative column
        s.read(np.array([1.0, -1e-9]), np.random.default_rng(0))
    with pytest.raises(GasbenchError, match="finite"):
        s.read(np.array([np.nan]), np.random.default_rng(0))


def test_frozen_and_numbers_normalised() -> None:
    s = TDLAS(background_ppm_m=50)
    assert isinstance(s.background_ppm_m, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.threshold_ppm_m = 5.0  # type: ignore[misc]
