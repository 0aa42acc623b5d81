"""Methane plumes from point leaks: Gaussian plume model and TDLAS beam integrals.

Model
-----
Each leak is a continuous point source of strength ``Q`` [g/s] at height ``H`` [m] in
a uniform wind of speed ``u`` [m/s].  In the plume frame of a source (``x`` downwind,
``y`` crosswind to the left, ``z`` height above ground) the steady Gaussian plume with
total ground reflection is::

    C(x, y, z) = Q / (2 pi u sy sz) * exp(-y^2 / (2 sy^2))
                 * [exp(-(z - H)^2 / (2 sz^2)) + exp(-(z + H)^2 / (2 sz^2))]

for ``x > 0`` and ``z >= 0``; ``C = 0`` upwind (``x <= 0``) and below ground
(``z < 0``).  Several sources superpose linearly.  Concentrations are returned as ppm
by volume via :data:`PPM_PER_G_M3`, and beam integrals as ppm·m.

Dispersion coefficients
-----------------------
``sy(x)``, ``sz(x)`` [m] follow the Pasquill–Gifford stability classes with Briggs'
(1973) open-country formulas, as tabulated in D. B. Turner, *Workbook of Atmospheric
Dispersion Estimates*, 2nd ed. (1994) and A. de Visscher, *Air Dispersion Modeling*
(2014), ``x`` [m] downwind::

    class  sigma_y                      sigma_z
    A      0.22 x (1 + 0.0001 x)^-1/2   0.20 x
    B      0.16 x (1 + 0.0001 x)^-1/2   0.12 x
    C      0.11 x (1 + 0.0001 x)^-1/2   0.08 x (1 + 0.0002 x)^-1/2
    D      0.08 x (1 + 0.0001 x)^-1/2   0.06 x (1 + 0.0015 x)^-1/2
    E      0.06 x (1 + 0.0001 x)^-1/2   0.03 x (1 + 0.0003 x)^-1
    F      0.04 x (1 + 0.0001 x)^-1/2   0.016 x (1 + 0.0003 x)^-1

Briggs fitted them for 100 m < x < 10 km.  Near a small leak (x = 0.5–20 m, indoors)
they go to zero with ``x`` although a real leak has a finite size and jet-mixing zone,
so the plume starts with a spread ``sigma0`` [m] at the leak, in one of two ways:

* added in quadrature, ``s^2 = sigma0^2 + s_Briggs(x)^2`` (the default of
  :class:`PlumeField`);
* Turner's virtual point source (Workbook, §3): ``s(x) = s_Briggs(x + x_v)`` with the
  distance ``x_v`` for which ``s_Briggs(x_v) = sigma0``, one ``x_v`` for ``sy`` and one
  for ``sz``.  Only the spreads move upwind, not the plume: ``C = 0`` upwind of the
  leak either way.

Limits of the model
-------------------
* Obstacles do not deflect or channel the gas, except the wall a leak sits on (below).
  With ``occlusion=`` a grid, the concentration from a source is zero in cells the
  source cannot see (see :class:`PlumeField`); gas that reaches any other wall is lost.
* The wind is uniform; only at the leak's own wall does the plume turn (below).
* The plume is steady and time-averaged; there is no puff intermittency.  Meander is
  modelled only in the time-averaged sense of AERMOD (below).
* At calm the model breaks down (``C ~ 1/u``); ``min_wind_speed`` bounds ``u`` below.

The leak's own wall (``reflect_walls=True``, with ``occlusion``)
----------------------------------------------------------------
A leak on a pipe along a wall is a fraction of a metre from the wall face, and in half
of all wind directions its plume blows into that face at once.  Zeroing the gas behind
the face, as occlusion alone does, deletes it: a leak 0.25 m from a wall with
``sigma0`` = 0.3 m loses a fifth of its gas at the leak and, for classes A–C, a third
to two fifths 3 m downwind even in a wind along the wall, and in a wind into the wall
at more than ~20° most of it within a metre.  A wall neither absorbs methane nor lets
air through, so the faces the leak's cell shares with occupied cells (at most one per
axis) shape its plume in two ways.

*Wall flow.*  Air cannot blow through the face, so a wind into it turns along it.  The
plume then follows the wall, split by analogy with a free jet striking an inclined
plate (momentum along the plate conserved, speed unchanged): for a wind at angle
``theta`` to the wall, shares ``(1 + cos theta) / 2`` in the direction of the wind's
along-wall component and ``(1 - cos theta) / 2`` against it, each a plume at speed ``u``
along the wall.  That is a heuristic, not a solution for a wind on a wall (a
stagnation flow, in which the gas follows the streamline through the leak and the
share sent against the along-wall wind would not travel far), chosen because it keeps
every gram and is continuous in the wind direction.  A share that runs into the other
wall of an inner corner turns out along that wall; a wind into both walls of a corner
leaves along each with half the gas.  A share turns only if its wall runs on at least
:data:`MIN_TURNING_WALL_M` beyond the leak; the air flows round a shorter wall (a
post, a door jamb), and that share keeps the wind: it is not reflected by the face it
blows into (it would bounce back upwind), and the short wall absorbs what reaches it,
as any other obstacle does.  A wind along the wall or away from it is unchanged.  The
wind elsewhere stays uniform, so a turned plume goes on straight after its wall ends
instead of turning back downwind.

*Reflection.*  Each face is a reflecting plane, by the method of images that already
gives the ground reflection in ``z``::

    C(p) = C_plume(p) + sum over images  C_plume(M(p))     for p on the free side

``M`` mirrors a point across the face (an inner corner has three images).
``C_plume(M(p))`` is the plume's gas beyond the face folded back onto the free side:
for a plume along the wall that is the exact zero-flux wall, for a wall that outlasts
the plume; for a plume blowing away from the wall it returns exactly the gas beyond the
face.  An image term counts only in cells the leak sees, on the free side of all its
faces, and where the reflection path meets the wall: the line from the leak to the
mirror of the cell's centre crosses each mirrored face on one of that wall's cells
(for a corner's double image, the second crossing mirrored back across the first
face).  Past the end of a wall or across a doorway nothing reflects, and no gas is
counted twice.  Only plumes that do not blow into a face are reflected by it.

Where a leak's cell has walls on both sides along one axis (a one-cell slot), only the
nearer face acts, and at equal distance the one the wind blows towards (the lower one
in a wind along the slot); the other wall absorbs what reaches it, and in a one-cell
dead end a corner wind's share runs into it.

Plume meander at low wind (optional, ``sigma_v > 0``)
-----------------------------------------------------
In light winds the plume's direction wanders by more than its own width, and a steady
Gaussian plume, which puts no gas upwind of the leak, misplaces much of it.  AERMOD
(Cimorelli et al., *J. Appl. Meteor.* 44, 2005; EPA-454/R-03-004, §5.4) treats this with
two limiting states of the plume: the *coherent* plume above, and a *random* plume that
spreads the same mass evenly over all directions around the leak::

    C = (1 - f_r) C_coherent + f_r C_random

    C_random(rho, z) = Q / (2 pi rho u_eff) * F_z(z; sz(rho)),
    F_z = [exp(-(z - H)^2 / (2 sz^2)) + exp(-(z + H)^2 / (2 sz^2))] / (sqrt(2 pi) sz)

with ``rho`` the horizontal distance from the leak, and, with ``sigma_v`` [m/s] the
lateral turbulence velocity and ``u`` the mean wind::

    u_eff^2 = u^2 + 2 sigma_v^2            (dilution wind, both states)
    f_r     = 2 sigma_v^2 / u_eff^2        (random share of the horizontal wind energy)

AERMOD's random energy also gains ``u^2 (1 - exp(-rho / (u_eff T_r)))`` with
``T_r = 24 h``; within 1 km that adds under 0.1 % and is left out.  AERMOD's floor on
``sigma_v`` is 0.2 m/s.  At 0.4 m/s indoors that gives ``f_r ≈ 0.33``; at 2 m/s
outdoors ``f_r ≈ 0.02``.  Near the leak the random plume is regularised by the leak's
initial spread ``sigma0`` (``rho^2 -> rho^2 + sigma0^2``, ``sz^2 = sigma0^2 +
sz_Briggs(rho)^2``), as the coherent one is in quadrature; it is centred on the leak and
occluded like the coherent plume.

Beam integrals
--------------
:meth:`PlumeField.beam_integral` integrates ``C`` along straight beams with a
quadrature adapted to the plume; see its docstring for the rule and its error bound.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from gasbench.errors import GasbenchError, require_finite
from gasbench.grid import OccupancyGrid

__all__ = [
    "METHANE_MOLAR_MASS",
    "MOLAR_VOLUME",
    "PPM_PER_G_M3",
    "STABILITY_CLASSES",
    "Plume",
    "PlumeField",
    "Source",
    "WallFace",
    "Wind",
    "sigma_y_z",
    "sum_over_sources",
    "virtual_source_distances",
]

#: Molar mass of methane [g/mol].
METHANE_MOLAR_MASS = 16.04
#: Molar volume of an ideal gas at 25 °C and 1 atm [m³/mol].
MOLAR_VOLUME = 0.024465
#: Volume mixing ratio [ppm] of methane per mass concentration [g/m³]: ppm = C * this.
PPM_PER_G_M3 = MOLAR_VOLUME / METHANE_MOLAR_MASS * 1e6

#: Pasquill–Gifford stability classes, very unstable (A) to moderately stable (F).
STABILITY_CLASSES = ("A", "B", "C", "D", "E", "F")

# Briggs (1973) open country: sigma = a * x * (1 + b * x) ** -p, for (y, z).
_BRIGGS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "A": ((0.22, 1e-4, 0.5), (0.20, 0.0, 0.0)),
    "B": ((0.16, 1e-4, 0.5), (0.12, 0.0, 0.0)),
    "C": ((0.11, 1e-4, 0.5), (0.08, 2e-4, 0.5)),
    "D": ((0.08, 1e-4, 0.5), (0.06, 1.5e-3, 0.5)),
    "E": ((0.06, 1e-4, 0.5), (0.03, 3e-4, 1.0)),
    "F": ((0.04, 1e-4, 0.5), (0.016, 3e-4, 1.0)),
}

# -- beam quadrature constants (see PlumeField.beam_integral) ------------------------
#: Gauss–Legendre nodes per panel.
_GL_ORDER = 10
#: Panel width in units of the local length scale of the integrand.
_PANEL_SCALE = 5.0
#: Panel width [in ln(x + x_c)] that resolves the along-wind 1/(sy sz) decay.
_PANEL_LOG = 1.0
#: Safety cap on panels per beam piece (real beams need fewer than 100).
_MAX_PANELS = 4096
#: Quadrature nodes evaluated at once (bounds memory to ~ 20 arrays of this size).
_NODES_PER_CHUNK = 1 << 18
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_ORDER)




@dataclasses.dataclass(frozen=True)
class Source:
    """A continuous point leak.

    Attributes:
        x: release position east [m], world frame.
        y: release position north [m], world frame.
        z: release height above ground [m], >= 0.
        rate: methane emission rate [g/s], >= 0 (1 g/s ≈ 92 L/min = 5.5 m³/h of pure methane at 25 °C).
    """

    x: float
    y: float
    z: float
    rate: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "z", "rate"):
            object.__setattr__(self, name, require_finite(f"source {name}", getattr(self, name)))
        if self.z < 0:
            raise GasbenchError(f"source height z must be >= 0 m (above ground), got {self.z}")
        if self.rate < 0:
            raise GasbenchError(f"source rate must be >= 0 g/s, got {self.rate}")


@dataclasses.dataclass(frozen=True)
class Wind:
    """Uniform horizontal wind.

    Convention: ``direction`` [rad] is the direction the wind blows **towards**,
    counter-clockwise from +x (east), the mathematical convention of the map frame:
    ``direction = 0`` carries gas east, ``pi/2`` north.  Meteorologists report the
    direction the wind comes **from**, in degrees clockwise from north; convert with
    :meth:`from_meteorological`.

    Attributes:
        speed: wind speed [m/s], >= 0.
        direction: direction the air moves towards [rad], CCW from +x.
    """

    speed: float
    direction: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed", require_finite("wind speed", self.speed))
        object.__setattr__(self, "direction", require_finite("wind direction", self.direction))
        if self.speed < 0:
            raise GasbenchError(f"wind speed must be >= 0 m/s, got {self.speed}")

    @classmethod
    def from_meteorological(cls, speed: float, deg_from: float) -> Wind:
        """Wind of ``speed`` [m/s] coming **from** compass bearing ``deg_from`` [deg].

        ``deg_from`` is clockwise from north (0 = northerly wind, blowing south;
        270 = westerly, blowing east).  The result's ``direction`` is in (-pi, pi].
        """
        deg_from = require_finite("wind bearing", deg_from)
        towards = math.remainder(math.radians(-90.0 - deg_from), 2.0 * math.pi)
        return cls(speed, math.pi if towards <= -math.pi else towards)

    @property
    def unit(self) -> tuple[float, float]:
        """Unit vector (east, north) [-] the wind blows towards."""
        return math.cos(self.direction), math.sin(self.direction)


def _check_stability(stability: str) -> str:
    s = str(stability).strip().upper()
    if s not in _BRIGGS:
        raise GasbenchError(
            f"stability class {stability!r} is not one of {', '.join(STABILITY_CLASSES)}"
        )
    return s


def _briggs(x: np.ndarray, coeff: tuple[float, float, float]) -> np.ndarray:
    """Briggs ``a x (1 + b x)^-p`` [m] for ``x >= 0`` [m]."""
    a, b, p = coeff
    if p == 0.0:
        return a * x
    if p == 0.5:
        return a * x / np.sqrt(1.0 + b * x)
    return a * x / (1.0 + b * x) ** p


def _briggs_slope(x: np.ndarray, coeff: tuple[float, float, float]) -> np.ndarray:
    """``sigma_Briggs(x) / x = a (1 + b x)^-p`` [-], decreasing in ``x >= 0`` [m]."""
    a, b, p = coeff
    if p == 0.0:
        return np.full_like(x, a)
    return a * (1.0 + b * x) ** -p


def _briggs_inverse(sigma: float, coeff: tuple[float, float, float]) -> float:
    """The distance ``x`` [m] at which the Briggs spread ``a x (1 + b x)^-p`` is ``sigma``
    [m]; a GasbenchError if the curve never reaches it (it levels off at ``a / b`` for
    ``p = 1``)."""
    a, b, p = coeff
    if p == 0.0:
        return sigma / a
    if p == 0.5:  # a^2 x^2 = sigma^2 (1 + b x)
        return (b * sigma**2 + math.sqrt((b * sigma**2) ** 2 + 4.0 * a**2 * sigma**2)) / (2.0 * a**2)
    if p == 1.0:
        if sigma * b >= a:
            raise GasbenchError(f"sigma0 = {sigma} m is beyond this class's largest spread {a / b:g} m")
        return sigma / (a - sigma * b)
    raise AssertionError(f"no inverse for the Briggs exponent {p}")


def virtual_source_distances(sigma0: float, stability: str) -> tuple[float, float]:
    """Turner's virtual-source distances ``(x_vy, x_vz)`` [m]: where the Briggs spreads of
    ``stability`` reach ``sigma0`` [m]; a GasbenchError naming the class if one never does."""
    cls = _check_stability(stability)
    cy, cz = _BRIGGS[cls]
    try:
        return _briggs_inverse(sigma0, cy), _briggs_inverse(sigma0, cz)
    except GasbenchError as exc:
        raise GasbenchError(f"stability class {cls}: {exc}") from None


def sigma_y_z(
    x: np.ndarray | float, stability: str = "D", sigma0: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Plume spreads ``(sigma_y, sigma_z)`` [m] at downwind distance ``x`` [m].

    ``sigma^2 = sigma0^2 + sigma_Briggs(x)^2`` with the Briggs open-country formulas of
    the module docstring; ``x < 0`` counts as 0 (the spread at the source is
    ``sigma0`` [m]).  Vectorised over ``x``.
    """
    cls = _check_stability(stability)
    sigma0 = require_finite("sigma0", sigma0)
    if sigma0 < 0:
        raise GasbenchError(f"sigma0 must be >= 0 m, got {sigma0}")
    xx = np.maximum(np.asarray(x, dtype=float), 0.0)
    cy, cz = _BRIGGS[cls]
    sy = np.sqrt(sigma0**2 + _briggs(xx, cy) ** 2)
    sz = np.sqrt(sigma0**2 + _briggs(xx, cz) ** 2)
    return sy, sz


def _interval_where(
    lo: np.ndarray, hi: np.ndarray, a: np.ndarray, b: np.ndarray, vmin: np.ndarray | float,
    vmax: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """Intersect ``[lo, hi]`` with ``{t : vmin <= a + b t <= vmax}`` (elementwise).

    ``lo``, ``hi`` must be finite; an empty result is returned as ``[0, 0]``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (vmin - a) / b
        t2 = (vmax - a) / b
    still = b == 0
    inside = (a >= vmin) & (a <= vmax)
    t_lo = np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_hi = np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    new_lo, new_hi = np.maximum(lo, t_lo), np.minimum(hi, t_hi)
    empty = ~(new_hi > new_lo)
    # Empty intervals become [0, 0], which stays empty and keeps later arithmetic finite.
    return np.where(empty, 0.0, new_lo), np.where(empty, 0.0, new_hi)


def _as_points(name: str, arr: np.ndarray) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise GasbenchError(f"{name} must be an (n, 3) array of x, y, z [m], got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GasbenchError(f"{name} must be finite, got a NaN or infinite coordinate")
    return a


class PlumeField:
    """Superposed Gaussian plumes of several leaks in one wind (see module docstring).

    Args:
        sources: the leaks.
        wind: the wind; its speed is raised to ``min_wind_speed``.
        stability: Pasquill–Gifford class "A".."F".  "D" (neutral) is the usual default
            for overcast or windy conditions and a reasonable one indoors.
        min_wind_speed: lower bound on the advection speed ``u`` [m/s], > 0.  The plume
            model has ``C ~ 1/u`` and assumes advection dominates along-wind diffusion,
            so it breaks down at calm.  The default 0.1 m/s is the typical residual air
            movement in ventilated rooms (comfort standards keep indoor drafts at
            0.1–0.2 m/s; natural convection near warm surfaces gives ~0.05–0.2 m/s).
            Outdoors, regulatory models use 0.5–1 m/s; raise it there.
        sigma0: initial spread [m] of the leak, > 0: added in quadrature to the Briggs
            spreads (they vanish at the source), or with ``virtual_source`` the spread
            at which the Briggs spreads start.  It also keeps beam
            integrals through the source finite.  0.1 m suits a small leak (a fitting
            or valve) after its initial jet mixing.
        occlusion: optional grid.  When given, the concentration due to a source is
            zero at points whose grid cell the source cannot see: the straight 2-D
            segment from the source position to the cell's centre touches an occupied
            cell (corner contact counts, so diagonal walls are tight; the source's own
            cell never blocks; unknown cells are transparent).  Occupied cells and
            points off the grid get zero.  Sources must lie on the grid.  The test is an
            exact grid traversal.  Use it for indoor maps; outdoors leave it ``None``.
        virtual_source: model the leak's initial cloud by Turner's virtual point
            source instead of a spread added in quadrature: downwind of the leak the
            spreads are the Briggs spreads ``x_vy`` (``x_vz``) further downwind, the
            distances at which they reach ``sigma0`` (:attr:`virtual_offsets`).  The
            plume is ``sigma0`` wide and deep at the leak, as in quadrature, but its
            spreads then grow at the full Briggs rate.  Upwind of the leak there is no
            gas either way.
        sigma_v: lateral turbulence velocity [m/s], >= 0, for plume meander (module
            docstring): with ``sigma_v > 0`` a share ``f_r = 2 sigma_v^2 / u_eff^2`` of
            each leak's mass goes into AERMOD's random (radially even) plume, and both
            states dilute with ``u_eff = sqrt(u^2 + 2 sigma_v^2)``.  0 (the default)
            keeps the coherent Gaussian plume alone; AERMOD's floor is 0.2 m/s.
        reflect_walls: each leak's own wall (the faces between its cell and occupied
            4-neighbours) turns a wind into it along the wall and reflects the gas
            (module docstring) instead of absorbing it; needs ``occlusion`` and every
            leak in a free cell.  :attr:`wall_faces` and :attr:`plumes` list the result.
    """

    def __init__(
        self,
        sources: Sequence[Source],
        wind: Wind,
        stability: str = "D",
        min_wind_speed: float = 0.1,
        sigma0: float = 0.1,
        occlusion: OccupancyGrid | None = None,
        virtual_source: bool = False,
        sigma_v: float = 0.0,
        reflect_walls: bool = False,
    ) -> None:
        self.sources: tuple[Source, ...] = tuple(sources)
        for i, s in enumerate(self.sources):
            if not isinstance(s, Source):
                raise GasbenchError(f"sources[{i}] must be a gasbench.gas.Source, got {type(s).__name__}")
        if not isinstance(wind, Wind):
            raise GasbenchError(f"wind must be a gasbench.gas.Wind, got {type(wind).__name__}")
        self.wind = wind
        self.stability = _check_stability(stability)
        self.min_wind_speed = require_finite("min_wind_speed", min_wind_speed)
        if self.min_wind_speed <= 0:
            raise GasbenchError(f"min_wind_speed must be > 0 m/s, got {min_wind_speed}")
        self.sigma0 = require_finite("sigma0", sigma0)
        if self.sigma0 <= 0:
            raise GasbenchError(f"sigma0 must be > 0 m (a point source has infinite beam integrals), got {sigma0}")
        if occlusion is not None and not isinstance(occlusion, OccupancyGrid):
            raise GasbenchError(f"occlusion must be an OccupancyGrid or None, got {type(occlusion).__name__}")
        self.occlusion = occlusion
        #: advection speed used in the plume formula [m/s]
        self.u = max(wind.speed, self.min_wind_speed)
        self.sigma_v = require_finite("sigma_v", sigma_v)
        if self.sigma_v < 0:
            raise GasbenchError(f"sigma_v must be >= 0 m/s (0 = no meander), got {sigma_v}")
        #: dilution wind speed [m/s]: ``sqrt(u^2 + 2 sigma_v^2)`` (``u`` without meander)
        self.u_eff = math.sqrt(self.u**2 + 2.0 * self.sigma_v**2)
        #: share of each leak's mass in the random (meandering) plume [-]
        self.random_fraction = 2.0 * self.sigma_v**2 / self.u_eff**2
        #: initial spread [m] of the random plume (in quadrature, with or without a virtual source)
        self.random_sigma0 = self.sigma0
        self._cy, self._cz = _BRIGGS[self.stability]
        self.virtual_source = bool(virtual_source)
        #: Turner's virtual-source distances ``(x_vy, x_vz)`` [m]: the Briggs spreads
        #: reach ``sigma0`` there (``(0, 0)`` without ``virtual_source``)
        self.virtual_offsets = (0.0, 0.0)
        if self.virtual_source:
            self.virtual_offsets = virtual_source_distances(self.sigma0, self.stability)
        self._lit: tuple[np.ndarray, ...] | None = None
        if occlusion is not None:
            self._lit = tuple(_lit_cells(occlusion, s.x, s.y) for s in self.sources)
        self.reflect_walls = bool(reflect_walls)
        if self.reflect_walls and occlusion is None:
            raise GasbenchError("reflect_walls needs an occlusion grid (the walls to reflect from)")
        terms = [self._source_terms(i, s) for i, s in enumerate(self.sources)]
        #: per source, the wall faces that shape its plume (empty without ``reflect_walls``)
        self.wall_faces: tuple[tuple[WallFace, ...], ...] = tuple(faces for faces, _, _ in terms)
        #: per source, its coherent plumes: the wind and all the gas, or, in a wind into the
        #: leak's wall, the wall-parallel plumes it splits into
        self.plumes: tuple[tuple[Plume, ...], ...] = tuple(plumes for _, plumes, _ in terms)
        # Per source, its terms (image, cells, plumes): see _source_terms.
        self._terms: tuple[tuple[_Term, ...], ...] = tuple(own_and_images for _, _, own_and_images in terms)

    def _source_terms(
        self, i: int, s: Source
    ) -> tuple[tuple[WallFace, ...], tuple[Plume, ...], tuple[_Term, ...]]:
        """Source ``i``'s wall faces, coherent plumes and terms ``(image, cells, plumes)``:
        first the leak itself (image ``()``, cells None), then, with ``reflect_walls``, each
        image (every non-empty subset of its faces, mirrored across each) with the cells
        where it counts and the plumes it reflects, those that do not blow into its faces
        (a plume into a short wall passes it by, it does not bounce back upwind)."""
        unit = self.wind.unit
        plumes = (Plume(*unit, 1.0),)
        grid = self.occlusion
        if not (self.reflect_walls and grid is not None and self._lit is not None):
            return (), plumes, (((), None, plumes),)
        r, c = grid.world_to_cell(s.x, s.y)
        if grid.occupied[r, c]:
            raise GasbenchError(
                f"sources[{i}] at ({s.x}, {s.y}) m lies in an occupied cell; reflecting walls "
                "(gas.reflect_walls) need each leak in a free cell: move it into the free cell "
                "beside the wall"
            )
        faces = _wall_faces(grid, s.x, s.y, unit)
        plumes = _wall_plumes(faces, unit, _wall_runs(grid, faces, s.x, s.y))
        images = tuple(
            (sub, _image_cells(grid, self._lit[i], faces, sub, s.x, s.y),
             tuple(pl for pl in plumes if all(_into(f, (pl.ux, pl.uy)) <= 1e-12 for f in sub)))
            for k in range(1, len(faces) + 1) for sub in itertools.combinations(faces, k)
        )
        return faces, plumes, (((), None, plumes), *images)

    # -- plume kernel -----------------------------------------------------------------
    def _sigmas(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(sy, sz)`` [m] at ``x >= 0`` [m] downwind of the leak, increasing in ``x``."""
        if self.virtual_source:
            xy, xz = self.virtual_offsets
            return _briggs(x + xy, self._cy), _briggs(x + xz, self._cz)
        s02 = self.sigma0**2
        sy = np.sqrt(s02 + _briggs(x, self._cy) ** 2)
        sz = np.sqrt(s02 + _briggs(x, self._cz) ** 2)
        return sy, sz

    def _unit_plume(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, h: float) -> np.ndarray:
        """``C u / Q`` [1/m²] in a source's plume frame; 0 upwind and below ground."""
        xp = np.maximum(x, 0.0)
        sy, sz = self._sigmas(xp)
        ey = -0.5 * (y / sy) ** 2
        if h == 0.0:  # ground source: the image coincides with it
            val = np.exp(ey - 0.5 * (z / sz) ** 2) / (np.pi * sy * sz)
        else:
            val = (np.exp(ey - 0.5 * ((z - h) / sz) ** 2) + np.exp(ey - 0.5 * ((z + h) / sz) ** 2)) / (
                2.0 * np.pi * sy * sz
            )
        return np.where((x > 0) & (z >= 0), val, 0.0)

    def _unit_random(self, rho_h: np.ndarray, z: np.ndarray, h: float) -> np.ndarray:
        """``C_random u_eff / Q`` [1/m²] at horizontal distance ``rho_h`` [m] from a leak
        at height ``h`` [m]; 0 below ground."""
        s02 = self.random_sigma0**2
        sz = np.sqrt(s02 + _briggs(rho_h, self._cz) ** 2)
        if h == 0.0:
            fz = np.exp(-0.5 * (z / sz) ** 2) * (2.0 / (math.sqrt(2.0 * np.pi) * sz))
        else:
            fz = (np.exp(-0.5 * ((z - h) / sz) ** 2) + np.exp(-0.5 * ((z + h) / sz) ** 2)) / (
                math.sqrt(2.0 * np.pi) * sz
            )
        return np.where(z >= 0, fz / (2.0 * np.pi * np.sqrt(rho_h**2 + s02)), 0.0)

    @property
    def lit_grids(self) -> tuple[np.ndarray, ...] | None:
        """Per source, the ``(rows, cols)`` bool cells it can see, or None without occlusion."""
        return self._lit

    # -- point concentrations -----------------------------------------------------------
    def concentration(self, points: np.ndarray) -> np.ndarray:
        """Methane concentration [ppm] above ambient at ``points`` ((n, 3) [m], world frame).

        Sum over sources of the reflected Gaussian plume (and, with meander, of the
        random plume); vectorised over points, one pass per source, in chunks to bound
        memory.
        """
        pts = _as_points("points", points)
        out = np.zeros(len(pts))
        grid, lit = self.occlusion, self._lit
        chunk = 1 << 16
        for i0 in range(0, len(pts), chunk):
            p = pts[i0 : i0 + chunk]
            if grid is not None:
                row, col = grid.world_to_cell(p[:, 0], p[:, 1])
                on = grid.contains(row, col)
                row, col = np.where(on, row, 0), np.where(on, col, 0)
            for k, s in enumerate(self.sources):
                if s.rate == 0:
                    continue
                terms = self._terms[k]
                c = self._unit_concentration(k, p, terms[0][2])
                if grid is not None and lit is not None:
                    c = np.where(on & lit[k][row, col], c, 0.0)
                for image, cells, plumes in terms[1:]:
                    c = c + np.where(on & cells[row, col], self._unit_concentration(k, _mirror(p, image), plumes), 0.0)
                out[i0 : i0 + chunk] += (s.rate / self.u_eff * PPM_PER_G_M3) * c
        return out

    def _unit_concentration(self, k: int, p: np.ndarray, plumes: tuple[Plume, ...]) -> np.ndarray:
        """``C u_eff / Q`` [1/m²] of source ``k``'s ``plumes`` (and random plume) at points
        ``p`` ((n, 3) [m]), unoccluded."""
        s, fr = self.sources[k], self.random_fraction
        dxs, dys = p[:, 0] - s.x, p[:, 1] - s.y
        c = np.zeros(len(p))
        if fr < 1.0:
            for ux, uy, share in plumes:
                c += ((1.0 - fr) * share) * self._unit_plume(dxs * ux + dys * uy, -dxs * uy + dys * ux, p[:, 2], s.z)
        if fr > 0:
            c = c + fr * self._unit_random(np.hypot(dxs, dys), p[:, 2], s.z)
        return c

    # -- beam integrals -----------------------------------------------------------------
    def beam_integral(self, origins: np.ndarray, ends: np.ndarray, atol: float = 1e-3) -> np.ndarray:
        """Path-integrated concentration [ppm·m] along beams: :meth:`source_integrals`
        summed over the sources, ``(n,)``."""
        return sum_over_sources(self.source_integrals(origins, ends, atol))

    def source_integrals(self, origins: np.ndarray, ends: np.ndarray, atol: float = 1e-3) -> np.ndarray:
        """Path-integrated concentration [ppm·m] along straight beams ``origins -> ends``,
        one column per source: ``(n, sources)``.

        Args:
            origins: ``(n, 3)`` beam start points [m], world frame.
            ends: ``(n, 3)`` beam end points [m] (where the beam hits a surface).
            atol: absolute error allowed per beam, source and term [ppm·m] for cutting
                off the plume's tails (the quadrature error itself is relative, see
                below).  A leak's terms are its plumes (two if its wall splits the wind)
                times the plume and its wall images (up to three in a corner).

        Returns:
            ``(n, sources)`` integrals [ppm·m] of each source's concentration above
            ambient (the gas is linear in the sources, so the columns add up).

        Rule, per beam and source, ``t`` [m] the distance along the beam and ``(x, y, z)``
        the plume frame (``x`` downwind, ``H`` the release height):

        1. *Support.*  The beam is clipped to ``x > 0`` and ``z >= 0`` (and, with
           occlusion, cut exactly at grid lines into runs of cells the source sees).  On
           each piece the integrand is below ``g_max = Q / (pi u sy sz)`` taken at the
           piece's smallest ``x``; the piece is dropped if ``span * g_max <= atol``, else
           cut to ``|y| <= k sy(x_max)``, ``|z - H| <= k sz(x_max)`` with
           ``k = sqrt(2 ln(span * g_max / atol))`` (typically 5–7) and ``x_max`` the
           largest ``x`` on the piece (three passes; spreads grow with ``x``, so the cut
           is conservative).  Outside, the integrand is below ``g_max e^{-k²/2}``, so
           the cut loses at most ``atol`` per piece.
        2. *Stretched panels.*  The piece is mapped to ``s = ln(x + x_c)`` with
           ``x_c = sigma0 / alpha`` (``alpha`` the smaller Briggs slope on the piece;
           with a virtual source ``x_c`` is the smaller virtual-source distance) and
           split into ``N`` equal panels in ``s``: near the source, where the plume is
           narrow, panels are short, and they grow geometrically downwind; for a
           crosswind beam they are uniform.  ``N`` makes every panel at most 5 local
           length scales ``sigma_low(x) / (|d_perp| + U a_max |d_x|)`` long
           (``sigma_low = alpha (x + x_c) / sqrt(2)`` is below both spreads, ``d`` the
           beam direction in the plume frame, ``U <= k`` the largest offset in spreads
           on the piece, ``a_max`` the larger Briggs slope) and at most 1 in ``s``, to
           follow the along-wind decay of ``1 / (sy sz)``.
        3. *Gauss–Legendre*, 10 nodes per panel.  For a Gaussian, 10-node panels of
           5 standard deviations integrate with a relative error of 1.5e-8.

        Error bound: ``|error| <= atol * pieces + 1e-8 * integral``, ``pieces`` being the
        number of sources times their terms (times the lit runs per beam under
        occlusion).  Measured against fine composite quadrature on ~13,000 random beams
        of 0–30 m, many aimed at the sources, for every stability class, ``sigma0``
        0.02–0.5 m and winds 0–3 m/s: relative error <= 7e-10 with a negligible
        ``atol``, and <= 4e-4 ppm·m absolute with the default ``atol = 1e-3`` ppm·m
        (``tests/test_gas.py`` checks 1e-7 and the bound).  Wall images are the same
        rule along the mirrored beam; with walls, the tests check beams against sampled
        concentration instead (corner, short wall, meander).  Cost: 10–100 plume
        evaluations per beam and source that meet a plume; beams that miss a plume's
        support cost only the clipping (100,000 beams of 10 m with 4 sources: ~0.35–0.75
        s of CPU on one core).
        """
        o = _as_points("origins", origins)
        e = _as_points("ends", ends)
        if o.shape != e.shape:
            raise GasbenchError(f"origins {o.shape} and ends {e.shape} must have the same shape")
        atol = require_finite("atol", atol)
        if atol <= 0:
            raise GasbenchError(f"atol must be > 0 ppm·m, got {atol}")
        n = len(o)
        out = np.zeros((n, len(self.sources)))
        if n == 0 or not self.sources:
            return out
        vec = e - o
        length = np.linalg.norm(vec, axis=1)
        d = vec / np.where(length > 0, length, 1.0)[:, None]
        pieces = None if self.occlusion is None else _grid_pieces(self.occlusion, o, d, length)
        fr = self.random_fraction
        for k, s in enumerate(self.sources):
            if s.rate == 0:
                continue
            scale = s.rate * PPM_PER_G_M3 / self.u_eff  # [ppm·m] per unit of the integral [1/m]
            if pieces is None or self._lit is None:
                beam, t0, t1 = np.arange(n), np.zeros(n), length
            else:
                beam, t0, t1 = _lit_runs(pieces, self._lit[k])
            # The leak's own term along the beam, then each image's: the plume along the
            # mirrored beam, over the beam's runs of cells where that image counts (the
            # faces lie on grid lines, so a cell of the beam is wholly on one side).
            for image, cells, plumes in self._terms[k]:
                o_, d_, beam_, t0_, t1_ = o, d, beam, t0, t1
                if cells is not None and pieces is not None:
                    o_, d_ = _mirror(o, image), _mirror(d, image, direction=True)
                    beam_, t0_, t1_ = _lit_runs(pieces, cells)
                if fr < 1.0:
                    for ux, uy, share in plumes:
                        c = (1.0 - fr) * share * scale
                        out[:, k] += c * self._integrate(s, (ux, uy), o_, d_, beam_, t0_, t1_, n, atol / c)
                if fr > 0.0:
                    c = fr * scale
                    out[:, k] += c * self._integrate_random(s, o_, d_, beam_, t0_, t1_, n, atol / c)
        return out

    def _integrate_random(
        self, s: Source, o: np.ndarray, d: np.ndarray, beam: np.ndarray, t0: np.ndarray,
        t1: np.ndarray, n: int, tol: float,
    ) -> np.ndarray:
        """Per beam, sum over pieces of ``∫ C_random u_eff / Q dt`` [1/m]; ``tol`` [1/m] per piece.

        Rule: pieces are clipped to ``z >= 0`` and dropped when their length times the
        integrand's bound at the smallest horizontal distance is below ``tol``.  The rest
        are mapped to ``t = t* + L sinh(w)`` about the closest horizontal approach ``t*``
        (``L = sqrt(p^2 + sigma0^2) / |d_h|``), under which ``1 / rho`` is flat in ``w``, and
        integrated by 10-node Gauss–Legendre on panels at most ``_PANEL_LOG`` wide in ``w``
        and at most ``_PANEL_SCALE`` vertical spreads of height change.  Checked against
        fine quadrature in ``tests/test_gas.py`` (relative error <= 2e-5).
        """
        ob, db = o[beam], d[beam]
        rx, ry, z0 = ob[:, 0] - s.x, ob[:, 1] - s.y, ob[:, 2]
        hx, hy, dz = db[:, 0], db[:, 1], db[:, 2]
        dh = np.maximum(np.hypot(hx, hy), 1e-9)
        h, s0 = s.z, self.random_sigma0
        # Above ground only.
        lo, hi = _interval_where(t0, t1, z0, dz, 0.0, np.inf)
        # Closest horizontal approach t* and the map t = t* + L sinh(w), L = b / |d_h|,
        # under which rho = b cosh(w) and the 1/rho factor becomes flat in w.
        tstar = -(rx * hx + ry * hy) / dh**2
        p2 = np.maximum((rx + hx * tstar) ** 2 + (ry + hy * tstar) ** 2, 0.0)
        b = np.sqrt(p2 + s0**2)
        length_scale = b / dh
        # Drop pieces whose whole integral is below tol: the integrand is at most
        # 2 / (sqrt(2 pi) sz) / (2 pi rho) at the piece's smallest rho.
        tc = np.clip(tstar, lo, hi)
        rho_min = np.sqrt(np.maximum((rx + hx * tc) ** 2 + (ry + hy * tc) ** 2, 0.0))
        sz_min = np.sqrt(s0**2 + _briggs(rho_min, self._cz) ** 2)
        bound = (hi - lo) * 2.0 / (math.sqrt(2.0 * np.pi) * sz_min) / (2.0 * np.pi * np.sqrt(rho_min**2 + s0**2))
        live = np.flatnonzero((hi > lo) & (bound > tol))
        if live.size == 0:
            return np.zeros(n)
        beam, lo, hi = beam[live], lo[live], hi[live]
        rx, ry, z0, hx, hy, dz, dh, tstar, length_scale = (
            a[live] for a in (rx, ry, z0, hx, hy, dz, dh, tstar, length_scale)
        )
        w_lo = np.arcsinh((lo - tstar) / length_scale)
        w_hi = np.arcsinh((hi - tstar) / length_scale)
        span_w = w_hi - w_lo
        # Panels: at most _PANEL_LOG wide in w, and at most _PANEL_SCALE vertical spreads
        # of the beam's height change (dz dt/dw / sz <= sqrt(2) |dz| / (|d_h| a_z)).
        a_z = float(self._cz[0])
        w_rate = math.sqrt(2.0) * np.abs(dz) / (dh * min(a_z, 1.0))
        density = span_w / _PANEL_LOG + span_w * w_rate / _PANEL_SCALE
        panels = np.clip(np.ceil(density), 1, _MAX_PANELS).astype(np.int64)
        acc = np.zeros(len(live))
        for p0, p1, pid, f, inv_n in _panel_chunks(panels):
            w = w_lo[pid][:, None] + f * span_w[pid][:, None]
            ls = length_scale[pid][:, None]
            t = tstar[pid][:, None] + ls * np.sinh(w)
            rho_h = np.hypot(rx[pid][:, None] + hx[pid][:, None] * t, ry[pid][:, None] + hy[pid][:, None] * t)
            g = self._unit_random(rho_h, z0[pid][:, None] + dz[pid][:, None] * t, h)
            panel_sum = (g * (ls * np.cosh(w))) @ (0.5 * _GL_W) * (inv_n * span_w[pid])
            acc[p0:p1] += np.bincount(pid - p0, weights=panel_sum, minlength=p1 - p0)
        return np.bincount(beam, weights=acc, minlength=n)

    def _integrate(
        self, s: Source, unit: tuple[float, float], o: np.ndarray, d: np.ndarray, beam: np.ndarray,
        t0: np.ndarray, t1: np.ndarray, n: int, tol: float,
    ) -> np.ndarray:
        """Per beam, sum over pieces ``i`` (on beam ``beam[i]``, ``t`` in ``[t0[i], t1[i]]``
        [m]) of ``∫ C u / Q dt`` [1/m] for the plume blowing along ``unit``; each piece's
        tails cut with error <= ``tol`` [1/m].  The three steps of
        :meth:`source_integrals`' rule: :meth:`_plume_support`, :meth:`_stretched_panels`,
        then Gauss–Legendre on every panel."""
        pieces = self._plume_support(s, unit, o, d, beam, t0, t1, tol)
        if pieces is None:
            return np.zeros(n)
        panels, a_pair, jac_pair, start, step = self._stretched_panels(pieces, s.z)

        # 3. Gauss–Legendre on every panel, in chunks of about _NODES_PER_CHUNK nodes.
        acc = np.zeros(len(pieces.beam))
        for p0, p1, pid, f, inv_n in _panel_chunks(panels):
            efa = np.expm1(f * a_pair[pid][:, None])
            x, y, z = (p_[pid][:, None] + q_[pid][:, None] * efa for p_, q_ in zip(start, step, strict=True))
            g = self._unit_plume(x, y, z, s.z)
            panel_sum = (g * (1.0 + efa)) @ (0.5 * _GL_W) * (inv_n * jac_pair[pid])
            acc[p0:p1] += np.bincount(pid - p0, weights=panel_sum, minlength=p1 - p0)
        return np.bincount(pieces.beam, weights=acc, minlength=n)

    def _plume_support(
        self, s: Source, unit: tuple[float, float], o: np.ndarray, d: np.ndarray, beam: np.ndarray,
        t0: np.ndarray, t1: np.ndarray, tol: float,
    ) -> _PlumePieces | None:
        """Step 1 of the rule: the beam pieces (arguments as in :meth:`_integrate`) in the
        plume frame, clipped to downwind and above ground, those whose integral may exceed
        ``tol`` [1/m] cut to within ``k`` spreads of the plume axis; None if none is left."""
        # Beam pieces in the plume frame: x = x0 + dx t, etc.
        ux, uy = unit
        ob, db = o[beam], d[beam]
        rx, ry = ob[:, 0] - s.x, ob[:, 1] - s.y
        x0, y0, z0 = rx * ux + ry * uy, -rx * uy + ry * ux, ob[:, 2] - s.z
        dx, dy, dz = db[:, 0] * ux + db[:, 1] * uy, -db[:, 0] * uy + db[:, 1] * ux, db[:, 2]
        h = s.z

        # 1. Support: downwind, above ground, then within k spreads of the plume axis.
        lo, hi = _interval_where(t0, t1, x0, dx, 0.0, np.inf)
        lo, hi = _interval_where(lo, hi, z0, dz, -h, np.inf)
        ok = hi > lo
        x_lo = np.where(ok, np.maximum(np.minimum(x0 + dx * lo, x0 + dx * hi), 0.0), 0.0)
        sy, sz = self._sigmas(x_lo)
        bound = np.where(ok, (hi - lo) / (np.pi * sy * sz), 0.0)  # >= ∫ over the piece
        live = np.flatnonzero(bound > tol)
        if live.size == 0:
            return None
        beam, lo, hi, bound = beam[live], lo[live], hi[live], bound[live]
        x0, y0, z0, dx, dy, dz = (a[live] for a in (x0, y0, z0, dx, dy, dz))
        k = np.sqrt(2.0 * np.log(bound / tol))
        for _ in range(3):
            xmax = np.maximum(np.maximum(x0 + dx * lo, x0 + dx * hi), 0.0)
            sy, sz = self._sigmas(np.where(hi > lo, xmax, 0.0))
            lo, hi = _interval_where(lo, hi, y0, dy, -k * sy, k * sy)
            lo, hi = _interval_where(lo, hi, z0, dz, -k * sz, k * sz)
        keep = np.flatnonzero(hi > lo)
        if keep.size == 0:
            return None
        return _PlumePieces(*(a[keep] for a in (beam, lo, hi, x0, y0, z0, dx, dy, dz, k)))

    def _stretched_panels(
        self, pieces: _PlumePieces, h: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """Step 2 of the rule: per piece, its number of panels, equal in ``s = ln(x + xc)``,
        and the map from ``f`` in [0, 1] to the node: ``a_pair`` [-] and ``jac_pair`` [m]
        (``dt/df = jac_pair (1 + expm1(f a_pair))``), and ``start``, ``step`` [m] (the
        node's ``(x, y, z)`` is ``start + step expm1(f a_pair)``, ``z`` above the ground;
        ``h`` [m] is the release height)."""
        _, lo, hi, x0, y0, z0, dx, dy, dz, k = pieces
        span = hi - lo

        # 2. Panels, equal in s = ln(x + xc).
        xa = np.maximum(x0 + dx * lo, 0.0)
        xb = np.maximum(x0 + dx * hi, 0.0)
        x_far, x_near = np.maximum(xa, xb), np.minimum(xa, xb)
        xy, xz = self.virtual_offsets
        alpha = np.minimum(_briggs_slope(x_far + xy, self._cy), _briggs_slope(x_far + xz, self._cz))
        if self.virtual_source:
            # s_i(x) = (x + x_vi) slope_i(x + x_vi) >= alpha (x + xc) on the piece, as
            # slope_i decreases: sigma_low is below both spreads.
            xc = np.full_like(alpha, min(xy, xz))
        else:
            xc = self.sigma0 / alpha
        a_max = max(self._cy[0], self._cz[0])
        sy_n, sz_n = self._sigmas(x_near)
        u_y = np.maximum(np.abs(y0 + dy * lo), np.abs(y0 + dy * hi)) / sy_n
        u_z = np.maximum(np.abs(z0 + dz * lo), np.abs(z0 + dz * hi)) / sz_n
        u_max = np.minimum(np.maximum(u_y, u_z), k)
        v = dx * span / (xa + xc)  # > -1
        lnr = np.log1p(v)  # ln((xb + xc) / (xa + xc))
        q = np.where(np.abs(v) > 1e-8, lnr / np.where(v == 0, 1.0, v), 1.0 - 0.5 * v)
        lnr_per_dx = span / (xa + xc) * q  # |lnr| / |dx|, finite as dx -> 0
        d_perp = np.hypot(dy, dz)
        density = (math.sqrt(2.0) / (_PANEL_SCALE * alpha)) * (
            d_perp * lnr_per_dx + u_max * a_max * np.abs(lnr)
        ) + np.abs(lnr) / _PANEL_LOG
        panels = np.clip(np.ceil(density), 1, _MAX_PANELS).astype(np.int64)
        # t(f) = lo + span expm1(f a) / expm1(a), f in [0, 1], a = lnr: x + xc grows
        # geometrically with f; as a -> 0 this tends to t linear in f.
        a_pair = np.where(lnr == 0.0, 1e-200, lnr)
        scale_pair = span / np.expm1(a_pair)  # [m]
        jac_pair = scale_pair * a_pair  # dt/df = jac_pair (1 + expm1(f a)) [m]
        # node position = start of the piece + (direction * scale_pair) * expm1(f a)
        start = (x0 + dx * lo, y0 + dy * lo, z0 + dz * lo + h)
        step = (dx * scale_pair, dy * scale_pair, dz * scale_pair)
        return panels, a_pair, jac_pair, start, step


def sum_over_sources(per_source: np.ndarray) -> np.ndarray:
    """``(n, sources)`` beam integrals [ppm·m] summed over the sources, in source order
    (the order every caller uses, so totals agree bit for bit)."""
    out = np.zeros(per_source.shape[0])
    for k in range(per_source.shape[1]):
        out += per_source[:, k]
    return out


def _panel_chunks(panels: np.ndarray):
    """Gauss–Legendre nodes of equal panels, in chunks of about :data:`_NODES_PER_CHUNK`.

    ``panels[i]`` panels split piece *i*'s parameter range [0, 1].  Yields
    ``(p0, p1, pid, f, inv_n)`` for the pieces ``p0 .. p1-1``: the piece of every panel
    ``pid``, the nodes ``f`` ``(panels, order)`` in [0, 1], and ``inv_n = 1 / panels`` of
    the panel's piece (the panel width in the parameter).
    """
    cum = np.cumsum(panels)
    per_chunk = max(1, _NODES_PER_CHUNK // _GL_ORDER)
    p0 = 0
    while p0 < len(panels):
        base = int(cum[p0 - 1]) if p0 > 0 else 0
        p1 = max(int(np.searchsorted(cum, base + per_chunk, side="right")), p0 + 1)
        npan = panels[p0:p1]
        pid = np.repeat(np.arange(p0, p1), npan)  # piece of every panel
        j = np.arange(len(pid)) - np.repeat(cum[p0:p1] - npan - base, npan)  # its index in the piece
        inv_n = 1.0 / npan.repeat(npan)
        yield p0, p1, pid, (j[:, None] + 0.5 * (_GL_X + 1.0)) * inv_n[:, None], inv_n
        p0 = p1


# -- occlusion ---------------------------------------------------------------------------

_EPS_CELL = 1e-9  # [cells] tolerance that makes corner contacts count on both sides


def _crossing_marks(
    a0: np.ndarray, b0: np.ndarray, a1: np.ndarray, b1: np.ndarray, blocked: np.ndarray,
    n_a: int, n_b: int, transpose: bool,
) -> np.ndarray:
    """For segments (a0, b0) -> (a1, b1) in cell units, whether a crossing of a line
    ``a = k`` touches a blocked cell; ``blocked`` is indexed [b, a] (or [a, b] if
    ``transpose``).  Returns a bool per segment."""
    m = len(a0)
    k_lo = np.floor(np.minimum(a0, a1)).astype(np.int64) + 1
    k_hi = np.ceil(np.maximum(a0, a1)).astype(np.int64) - 1
    cnt = np.maximum(k_hi - k_lo + 1, 0)
    hit = np.zeros(m, dtype=bool)
    total = int(cnt.sum())
    if total == 0:
        return hit
    seg = np.repeat(np.arange(m), cnt)
    off = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    kk = k_lo[seg] + off
    da = a1[seg] - a0[seg]
    b = b0[seg] + (kk - a0[seg]) * (b1[seg] - b0[seg]) / da
    left = np.clip(kk - 1, 0, n_a - 1)
    right = np.clip(kk, 0, n_a - 1)
    r1 = np.clip(np.floor(b - _EPS_CELL).astype(np.int64), 0, n_b - 1)
    r2 = np.clip(np.floor(b + _EPS_CELL).astype(np.int64), 0, n_b - 1)
    if transpose:
        any_b = blocked[left, r1] | blocked[right, r1] | blocked[left, r2] | blocked[right, r2]
    else:
        any_b = blocked[r1, left] | blocked[r1, right] | blocked[r2, left] | blocked[r2, right]
    hit |= np.bincount(seg, weights=any_b, minlength=m) > 0
    return hit


class _PlumePieces(NamedTuple):
    """Beam pieces in a plume's frame (:meth:`PlumeField._plume_support`): piece ``i``
    lies on beam ``beam[i]`` for ``t`` in ``[lo[i], hi[i]]`` [m], at
    ``(x0 + dx t, y0 + dy t, z0 + dz t)`` [m] (``x`` downwind, ``z`` relative to the
    release height); ``k`` [-] is its cut-off in spreads."""

    beam: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    z0: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    k: np.ndarray


class Plume(NamedTuple):
    """One coherent plume of a leak: it blows along the unit vector ``(ux, uy)`` [-] and
    carries ``share`` [-] of the leak's coherent gas."""

    ux: float
    uy: float
    share: float


@dataclasses.dataclass(frozen=True)
class WallFace:
    """An axis-aligned wall face that reflects a leak's gas.

    Attributes:
        axis: 0 for a face in the plane ``x = at``, 1 for ``y = at``.
        at: the plane's coordinate [m], world frame.
        side: +1 if the free side is at larger ``x`` (``y``), -1 if at smaller.
    """

    axis: int
    at: float
    side: int


#: One term of a leak's gas: the faces it is mirrored across (none for the leak itself),
#: the cells where it counts (None: wherever the leak sees), and the plumes it carries.
_Term = tuple[tuple[WallFace, ...], np.ndarray | None, tuple[Plume, ...]]


def _wall_faces(grid: OccupancyGrid, sx: float, sy: float, unit: tuple[float, float]) -> tuple[WallFace, ...]:
    """The faces between the cell of the point (sx, sy) [m] and its occupied 4-neighbours,
    at most one per axis: with walls on both sides along an axis (a one-cell slot), the
    nearer face, and at equal distance the one the wind (unit vector ``unit``) blows
    towards (the lower one in a wind along the slot)."""
    r, c = (int(v) for v in grid.world_to_cell(sx, sy))
    rows, cols = grid.shape
    s = grid.cell_size
    faces = []
    for axis, pos, idx, size, origin in ((0, sx, c, cols, grid.origin[0]), (1, sy, r, rows, grid.origin[1])):
        found = []
        for step, side in ((-1, 1), (1, -1)):
            j = idx + step
            if 0 <= j < size and (grid.occupied[r, j] if axis == 0 else grid.occupied[j, c]):
                at = origin + (idx + (step > 0)) * s  # the shared edge of the two cells
                found.append(WallFace(axis, float(at), side))
        if len(found) == 2:
            gap = abs(pos - found[0].at) - abs(pos - found[1].at)
            if abs(gap) > 1e-9 * s:
                found = [found[0] if gap < 0 else found[1]]
            else:  # the face the wind blows into has its wall on side -side
                found = [found[1] if unit[axis] > 1e-12 else found[0]]
        faces.extend(found)
    return tuple(faces)


def _into(face: WallFace, unit: tuple[float, float]) -> float:
    """The component [-] of the unit vector ``unit`` that points into ``face``'s wall."""
    return -face.side * unit[face.axis]


def _face_lines(grid: OccupancyGrid, face: WallFace) -> tuple[int, int]:
    """``(line, layer)``: the index of the grid line ``face`` lies on, and of the row or
    column of wall cells just behind it."""
    line = round((face.at - grid.origin[face.axis]) / grid.cell_size)
    return line, (line - 1 if face.side > 0 else line)


#: A wall turns the wind along it only where it runs on at least this far [m] beyond the
#: leak; the air flows round a shorter one (a post, a pipe stand, a door jamb).
MIN_TURNING_WALL_M = 1.0

#: How far [m] each face's wall runs on beyond a leak, for each way along it (+1, -1).
WallRuns = dict[tuple[WallFace, int], float]


def _wall_runs(grid: OccupancyGrid, faces: tuple[WallFace, ...], sx: float, sy: float) -> WallRuns:
    """For each face and each way along it: how far [m] its wall runs on beyond the point
    (sx, sy) [m], over consecutive occupied cells of the wall's layer."""
    r, c = (int(v) for v in grid.world_to_cell(sx, sy))
    rows, cols = grid.shape
    s = grid.cell_size
    runs: WallRuns = {}
    for f in faces:
        _, layer = _face_lines(grid, f)
        along, pos, size, origin = (r, sy, rows, grid.origin[1]) if f.axis == 0 else (c, sx, cols, grid.origin[0])
        for way in (1, -1):
            j = along
            while 0 <= j + way < size and (grid.occupied[j + way, layer] if f.axis == 0
                                           else grid.occupied[layer, j + way]):
                j += way
            end = origin + (j + (way > 0)) * s  # the wall's far edge that way
            runs[f, way] = abs(end - pos)
    return runs


def _wall_plumes(faces: tuple[WallFace, ...], unit: tuple[float, float], runs: WallRuns) -> tuple[Plume, ...]:
    """A leak's coherent plumes in a wind along ``unit`` by the wall-flow rule (module
    docstring); ``runs`` from :func:`_wall_runs`."""
    into = [f for f in faces if _into(f, unit) > 0.0]
    if not into:
        return (Plume(*unit, 1.0),)

    def away(f: WallFace) -> tuple[float, float]:  # along the other wall, away from f
        return (float(f.side), 0.0) if f.axis == 0 else (0.0, float(f.side))

    def runs_on(d: tuple[float, float]) -> bool:  # the wall along d continues far enough
        wall = next(g for g in faces if g.axis == (0 if d[0] == 0.0 else 1))
        return runs[wall, 1 if d[0] + d[1] > 0 else -1] >= MIN_TURNING_WALL_M

    if len(into) == 2:  # into an inner corner: out along both walls
        split = [(away(into[1]), 0.5), (away(into[0]), 0.5)]
    else:
        f = into[0]
        along = unit[1 - f.axis]  # the wind's component along the wall
        t = (0.0, 1.0) if f.axis == 0 else (1.0, 0.0)
        sign = 1.0 if along >= 0 else -1.0
        split = []
        for way, share in ((sign, (1.0 + abs(along)) / 2.0), (-sign, (1.0 - abs(along)) / 2.0)):
            d = (way * t[0], way * t[1])
            if any(g is not f and _into(g, d) > 0.0 for g in faces):
                d = away(f)  # runs into the corner's other wall: out along it, away from f
            split.append((d, share))
    merged: dict[tuple[float, float], float] = {}
    for d, share in split:
        d = d if runs_on(d) else unit  # past a short wall the share keeps the wind
        if share > 0.0:
            merged[d] = merged.get(d, 0.0) + share
    return tuple(Plume(dx, dy, share) for (dx, dy), share in merged.items())


def _image_cells(grid: OccupancyGrid, lit: np.ndarray, faces: tuple[WallFace, ...],
                 image: tuple[WallFace, ...], sx: float, sy: float) -> np.ndarray:
    """``(rows, cols)`` bool: where the image across ``image`` counts for the leak at
    (sx, sy) [m]: cells the leak sees, on the free side of all its ``faces``, whose
    reflection path hits the walls.  The straight line from the leak to the mirror of
    the cell's centre is the unfolded path; where it crosses a face's plane (a crossing
    after the first is mirrored back across the face crossed before it) must be one of
    that wall's cells.  Past the end of a wall, or across a doorway, nothing reflects."""
    rows, cols = grid.shape
    s = grid.cell_size
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    ok = lit.copy()
    for f in faces:
        line, _ = _face_lines(grid, f)
        idx = cc if f.axis == 0 else rr
        ok &= (idx >= line) if f.side > 0 else (idx < line)
    px, py = grid.cell_to_world(rr, cc)
    m = [px, py]
    for f in image:
        m[f.axis] = 2.0 * f.at - m[f.axis]
    leak = (sx, sy)
    ts, crossings = [], []
    for f in image:
        a, b = f.axis, 1 - f.axis
        with np.errstate(divide="ignore", invalid="ignore"):  # m[a] = leak[a] only behind the wall
            t = (f.at - leak[a]) / (m[a] - leak[a])
            crossings.append(leak[b] + t * (m[b] - leak[b]))  # along the face's plane [m]
        ts.append(t)
    if len(image) == 2:  # perpendicular faces: each crossing's coordinate is the other's axis
        first = ts[0] <= ts[1]
        crossings[1] = np.where(first, 2.0 * image[0].at - crossings[1], crossings[1])
        crossings[0] = np.where(first, crossings[0], 2.0 * image[1].at - crossings[0])
    for f, cross in zip(image, crossings, strict=True):
        a, b = f.axis, 1 - f.axis
        _, layer = _face_lines(grid, f)
        kf = np.floor((cross - grid.origin[b]) / s)
        size = rows if b == 1 else cols
        on = np.isfinite(kf) & (kf >= 0) & (kf < size)
        kk = np.where(on, kf, 0).astype(np.int64)
        wall = grid.occupied[kk, layer] if a == 0 else grid.occupied[layer, kk]
        ok &= on & wall
    return ok


def _mirror(a: np.ndarray, faces: tuple[WallFace, ...], direction: bool = False) -> np.ndarray:
    """Points (or, with ``direction``, direction vectors) ``(n, 3)`` mirrored across ``faces``."""
    m = a.copy()
    for f in faces:
        m[:, f.axis] = -m[:, f.axis] if direction else 2.0 * f.at - m[:, f.axis]
    return m


def _lit_cells(grid: OccupancyGrid, sx: float, sy: float) -> np.ndarray:
    """``(rows, cols)`` bool: cells whose centre the point (sx, sy) [m] sees.

    Exact traversal: every crossing of the segment with a grid line marks the cells on
    both sides (both rows/cols within 1e-9 cells of a corner), so a segment is blocked
    iff it touches an occupied cell other than the source's own.  Cost grows as
    ``rows * cols * (rows + cols)``: ~0.06 s for 100 x 100 cells, ~0.4 s for 200 x 200.
    """
    rs, cs = grid.world_to_cell(sx, sy)
    rs, cs = int(rs), int(cs)
    if not bool(grid.contains(rs, cs)):
        raise GasbenchError(
            f"source at ({sx}, {sy}) m lies outside the occlusion grid (extent {grid.extent}); "
            "occlusion needs sources on the grid"
        )
    rows, cols = grid.shape
    occ = grid.occupied.copy()
    occ[rs, cs] = False
    ox, oy = grid.origin
    s = grid.cell_size
    px, py = (sx - ox) / s, (sy - oy) / s
    rr, cc = np.divmod(np.arange(rows * cols), cols)
    tx, ty = cc + 0.5, rr + 0.5
    blocked = np.zeros(rows * cols, dtype=bool)
    # Chunk targets so that the flat crossing lists stay small.
    per = max(1, (1 << 21) // (rows + cols + 2))
    for i0 in range(0, rows * cols, per):
        sl = slice(i0, i0 + per)
        ax, ay = np.full(len(tx[sl]), px), np.full(len(tx[sl]), py)
        hit = _crossing_marks(ax, ay, tx[sl], ty[sl], occ, cols, rows, transpose=False)
        hit |= _crossing_marks(ay, ax, ty[sl], tx[sl], occ, rows, cols, transpose=True)
        blocked[sl] = hit
    return (~blocked).reshape(rows, cols) & ~grid.occupied


@dataclasses.dataclass
class _Pieces:
    """Beam pieces inside single grid cells, sorted by beam and then along it."""

    beam: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    row: np.ndarray
    col: np.ndarray
    on: np.ndarray  # piece lies on the grid


def _grid_pieces(grid: OccupancyGrid, o: np.ndarray, d: np.ndarray, length: np.ndarray) -> _Pieces:
    """Cut each beam's 2-D projection at every grid line it crosses (exact)."""
    n = len(o)
    s = grid.cell_size
    ox, oy = grid.origin
    # Key = beam * W + t with W a power of two > max length: sorting by key orders
    # pieces by beam, then along the beam.  All lists below are already sorted, so the
    # stable sort (timsort) only merges runs.
    w = 2.0 ** math.ceil(math.log2(float(length.max()) + 2.0))
    keys = [np.arange(n) * w, np.arange(n) * w + length]
    for axis, org in ((0, ox), (1, oy)):
        a0 = (o[:, axis] - org) / s
        da = d[:, axis] / s  # cells per metre
        a1 = a0 + da * length
        k_lo = np.floor(np.minimum(a0, a1)).astype(np.int64) + 1
        k_hi = np.ceil(np.maximum(a0, a1)).astype(np.int64) - 1
        cnt = np.maximum(k_hi - k_lo + 1, 0)
        total = int(cnt.sum())
        if total == 0:
            continue
        b = np.repeat(np.arange(n), cnt)
        off = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        # Walk lines in the direction of travel so t increases within a beam.
        fwd = da[b] > 0
        kk = np.where(fwd, k_lo[b] + off, k_hi[b] - off)
        t = np.clip((kk - a0[b]) / da[b], 0.0, length[b])
        keys.append(b * w + t)
    key = np.sort(np.concatenate(keys), kind="stable")
    beam = np.floor(key / w).astype(np.int64)
    t = key - beam * w
    same = beam[1:] == beam[:-1]
    ta, tb, pb = t[:-1][same], t[1:][same], beam[:-1][same]
    pos = tb > ta
    ta, tb, pb = ta[pos], tb[pos], pb[pos]
    tm = 0.5 * (ta + tb)
    row, col = grid.world_to_cell(o[pb, 0] + d[pb, 0] * tm, o[pb, 1] + d[pb, 1] * tm)
    on = grid.contains(row, col)
    return _Pieces(pb, ta, tb, np.where(on, row, 0), np.where(on, col, 0), on)


def _lit_runs(p: _Pieces, lit: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge consecutive lit pieces of each beam into runs (beam, t0, t1)."""
    ok = p.on & lit[p.row, p.col]
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        empty = np.zeros(0)
        return np.zeros(0, dtype=np.int64), empty, empty
    b = p.beam[idx]
    # A new run starts unless the previous lit piece is the previous piece of this beam.
    new = np.ones(idx.size, dtype=bool)
    new[1:] = (idx[1:] != idx[:-1] + 1) | (b[1:] != b[:-1])
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], idx.size) - 1
    return b[starts], p.t0[idx[starts]], p.t1[idx[ends]]
