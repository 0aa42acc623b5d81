"""A TDLAS remote methane sensor such as the LaserMethane mini (Tokyo Gas Engineering /
Anritsu, sold in Europe by Pergam).

A tunable-diode-laser absorption spectrometer sends a 1.65 µm beam to a surface and
measures the methane absorption of the light scattered back; it reports the column
density along the path to the surface in ppm·m.  A reading is modelled as::

    reading = integral + background + noise,   noise ~ N(0, noise_std^2),   clipped at 0

* ``integral`` [ppm·m]: the plume's excess concentration integrated along the beam
  (:meth:`gasbench.gas.PlumeField.beam_integral`).
* ``background`` [ppm·m]: ambient methane (≈1.9 ppm, i.e. ≈2–60 ppm·m over 1–30 m)
  plus the instrument's offset.  Arain et al. (ICRA 2015) report a background of about
  100 ppm·m, which is the default; it is taken as independent of the beam length.
* ``noise`` [ppm·m]: the reading-to-reading scatter.  The LaserMethane mini displays
  1 ppm·m steps over 1–50,000 ppm·m and is specified to ±10 %, so its resolution
  (1 ppm·m) bounds the noise from below; speckle, target reflectivity and residual
  etalon fringes add scatter of a few to some tens of ppm·m on clean-air targets.
  :class:`TDLAS` defaults to 10 ppm·m and the scenarios to 20 ppm·m
  (``sensor.noise_std_ppm_m``), modest values in that range: assumptions, not
  datasheet figures.  It is small against the 1000 ppm·m detection threshold, so
  detections are decided by the plume, not the noise; raise it for a pessimistic
  study.

A beam is a *positive* detection when its reading exceeds ``threshold_ppm_m``
(1000 ppm·m in the paper), strictly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gasbench.errors import GasbenchError

__all__ = ["TDLAS"]


@dataclasses.dataclass(frozen=True)
class TDLAS:
    """Reading model of a TDLAS methane sensor (see the module docstring).

    Attributes:
        background_ppm_m: background added to every reading [ppm·m], >= 0.
        noise_std_ppm_m: standard deviation of the Gaussian reading noise [ppm·m], >= 0.
        threshold_ppm_m: a reading above this is a detection [ppm·m], > 0.
        max_range_m: longest usable beam [m], > 0 (the LaserMethane mini works to
            about 30 m on ordinary surfaces); a scenario's sensing radius may not
            exceed it.
    """

    background_ppm_m: float = 100.0
    noise_std_ppm_m: float = 10.0
    threshold_ppm_m: float = 1000.0
    max_range_m: float = 30.0

    def __post_init__(self) -> None:
        rules = {
            "background_ppm_m": (lambda v: v >= 0, ">= 0 ppm·m"),
            "noise_std_ppm_m": (lambda v: v >= 0, ">= 0 ppm·m"),
            "threshold_ppm_m": (lambda v: v > 0, "> 0 ppm·m"),
            "max_range_m": (lambda v: v > 0, "> 0 m"),
        }
        for name, (ok, allowed) in rules.items():
            raw = getattr(self, name)
            try:
                value = float(raw)
            except (TypeError, ValueError):
                raise GasbenchError(f"TDLAS {name} must be a number {allowed}, got {raw!r}") from None
            if not (math.isfinite(value) and ok(value)):
                raise GasbenchError(f"TDLAS {name} must be finite and {allowed}, got {raw!r}")
            object.__setattr__(self, name, value)
        if self.threshold_ppm_m <= self.background_ppm_m:
            raise GasbenchError(f"TDLAS threshold_ppm_m must be above background_ppm_m = {self.background_ppm_m} "
                                f"ppm·m (else every beam reads positive), got {self.threshold_ppm_m}")

    def read(self, integrals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Simulated readings [ppm·m] for beams with plume ``integrals`` [ppm·m].

        ``reading = integral + background + N(0, noise_std^2)``, drawn independently per
        beam from ``rng`` and clipped at 0 (the instrument reports no negative column).
        Any array shape is accepted; the result has the same shape.
        """
        if not isinstance(rng, np.random.Generator):
            raise GasbenchError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        x = np.asarray(integrals, dtype=float)
        if not np.all(np.isfinite(x)):
            raise GasbenchError("beam integrals must be finite [ppm·m], got a NaN or infinite value")
        if np.any(x < 0):
            raise GasbenchError(f"beam integrals must be >= 0 ppm·m, got {x.min()}")
        noise = rng.normal(0.0, self.noise_std_ppm_m, size=x.shape)  # drawn even if std = 0
        return np.maximum(x + self.background_ppm_m + noise, 0.0)

    def positive(self, readings: np.ndarray) -> np.ndarray:
        """Bool array: ``readings`` [ppm·m] strictly above ``threshold_ppm_m``."""
        return np.asarray(readings, dtype=float) > self.threshold_ppm_m
