"""Positive position feedback (PPF) on the beam's first mode: an example plug-in law.

PPF feeds the tip displacement y (m) through a second-order low-pass filter tuned on the mode
and back as the voltage (V)::

    v = g w^2 / (s^2 + 2 zeta w s + w^2) y

(Goh and Caughey, 1985). At the mode the filter lags y by 90 degrees, so the voltage acts like
viscous damping on that mode; above it the filter rolls off, which keeps the higher modes
alone. The filter is realized at the sample period by Tustin's map prewarped at the mode (exact
there) as a biquad in transposed direct form II.

The defaults are tuned on the built-in beam (acld, paper stack, 20 C): the first mode at
6.62 Hz, filter damping 0.5, and ``g = 0.3 / G2(0)`` with ``G2(0) = -5.29e-7 m/V`` the static
gain from the voltage to the tip (``ros2 run acld_plant model --out plant.yaml`` writes the
model it comes from); stability of PPF needs ``g G2(0) < 1``.

This module is the template of a plug-in law: a class with ``dt``, ``reset()``,
``step(y) -> v`` and, optionally, ``state()``, named in the entry-point group
``acld_controller.laws`` of its package's ``setup.py``.
"""

from __future__ import annotations

import math

#: The built-in beam's first mode, Hz (acld, paper stack, 20 C).
MODE_1_HZ = 6.62
#: Static gain from the voltage to the tip of that beam, m/V.
STATIC_GAIN_M_PER_V = -5.29e-7
#: PPF gain: 30 % of the stability limit 1 / G2(0), V/m.
DEFAULT_GAIN_V_PER_M = 0.3 / STATIC_GAIN_M_PER_V


class PositivePositionFeedback:
    """PPF of one mode, one sample at a time.

    Parameters
    ----------
    dt : float
        Sample period, s (the controller node passes its own).
    frequency_hz : float
        Filter frequency, Hz: the mode to damp, below the Nyquist frequency 1 / (2 dt).
    damping : float
        Filter damping ratio (> 0).
    gain_v_per_m : float
        Static gain g of the law, V/m.
    """

    def __init__(
        self,
        dt: float = 0.005,
        frequency_hz: float = MODE_1_HZ,
        damping: float = 0.5,
        gain_v_per_m: float = DEFAULT_GAIN_V_PER_M,
    ):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive sample period in s, got {dt!r}")
        if not (0 < frequency_hz < 0.5 / dt):
            raise ValueError(f"frequency_hz must lie in (0, {0.5 / dt:g}) Hz, got {frequency_hz!r}")
        if not (math.isfinite(damping) and damping > 0):
            raise ValueError(f"damping must be positive, got {damping!r}")
        self.dt = float(dt)
        w = 2 * math.pi * frequency_hz
        k = w / math.tan(w * dt / 2)  # Tustin, prewarped: exact at the filter frequency
        a0 = k * k + 2 * damping * w * k + w * w
        scale = gain_v_per_m * w * w / a0
        self.b = (scale, 2 * scale, scale)
        self.a = (2 * (w * w - k * k) / a0, (k * k - 2 * damping * w * k + w * w) / a0)
        self.z = [0.0, 0.0]

    def reset(self) -> None:
        """Back to rest."""
        self.z = [0.0, 0.0]

    def step(self, y: float) -> float:
        """One sample: tip displacement ``y`` (m) in, voltage (V) out."""
        b0, b1, b2 = self.b
        a1, a2 = self.a
        v = b0 * y + self.z[0]
        self.z = [b1 * y - a1 * v + self.z[1], b2 * y - a2 * v]
        return v

    def state(self) -> list[float]:
        """The filter's two states (V)."""
        return list(self.z)
