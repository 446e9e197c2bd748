"""The speaker node's logic without ROS: its parameter table, its checks and its sample clock.

:class:`SpeakerCore` holds the :class:`~acld_plant.waveforms.SignalGenerator` of the current
settings and answers the two timings of the node (``acld_plant.speaker_node``):

- sim time (``use_sim_time:=true``, the lockstep graph): a ``/clock`` stamp ``t_k`` is answered
  with the force of sample ``k = round(t_k / dt)``, stamped ``t_k``;
- wall time: sample ``k`` is due at ``t0_mono + k dt`` on the steady clock and stamped
  ``t0_wall + k dt``; a tick a whole period or more late skips the samples it missed (counted),
  so the signal keeps to the wall-clock sample grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Final

from acld_core.contract import SPEAKER_SIGNALS
from acld_core.parameters import DOUBLE, INTEGER, STRING, ParameterSpec
from acld_plant.errors import SpeakerSignalError
from acld_plant.waveforms import CHIRP_METHODS, SignalGenerator, SpeakerSignal


def _settable(*args, **kwargs) -> ParameterSpec:
    """A spec settable at run time."""
    return ParameterSpec(*args, runtime=True, **kwargs)


#: The speaker signal's own defaults: the node's parameters start from them.
_DEFAULT: Final = SpeakerSignal()

#: Every parameter of the speaker node; all but ``sample_rate_hz`` settable at run time.
SPEAKER_PARAMETERS: Final = (
    _settable(
        "signal",
        _DEFAULT.kind,
        STRING,
        "speaker signal: off, sine, white, chirp or impulse",
        choices=SPEAKER_SIGNALS,
    ),
    _settable(
        "amplitude_n",
        _DEFAULT.amplitude_n,
        DOUBLE,
        "force amplitude in N: peak for sine, chirp and impulse, standard deviation for white; at most "
        "force_limit_n",
        0.0,
        10.0,
    ),
    _settable(
        "frequency_hz",
        _DEFAULT.frequency_hz,
        DOUBLE,
        "sine frequency in Hz, below the Nyquist frequency",
        0.0,
        5000.0,
    ),
    _settable("seed", _DEFAULT.seed, INTEGER, "seed of the white noise ({range})", 0, 2**31 - 1),
    _settable("chirp_start_hz", _DEFAULT.chirp_start_hz, DOUBLE, "chirp start frequency in Hz", 0.0, 5000.0),
    _settable("chirp_end_hz", _DEFAULT.chirp_end_hz, DOUBLE, "chirp end frequency in Hz", 0.0, 5000.0),
    _settable(
        "chirp_duration_s", _DEFAULT.chirp_duration_s, DOUBLE, "length of one chirp sweep in s", 0.0, 3600.0
    ),
    _settable("chirp_method", _DEFAULT.chirp_method, STRING, "chirp frequency law", choices=CHIRP_METHODS),
    _settable(
        "impulse_period_s", _DEFAULT.impulse_period_s, DOUBLE, "time between impulses in s", 0.0, 3600.0
    ),
    _settable(
        "white_low_hz", _DEFAULT.white_low_hz, DOUBLE, "white noise band, lower -6 dB edge in Hz", 0.0, 5000.0
    ),
    _settable(
        "white_high_hz",
        _DEFAULT.white_high_hz,
        DOUBLE,
        "white noise band, upper -6 dB edge in Hz",
        0.0,
        5000.0,
    ),
    _settable(
        "force_limit_n",
        _DEFAULT.force_limit_n,
        DOUBLE,
        "amplitude limit of the speaker: every value is clipped to it, N",
        0.0,
        10.0,
    ),
    ParameterSpec(
        "sample_rate_hz",
        _DEFAULT.sample_rate_hz,
        DOUBLE,
        "sample rate of the force in Hz ({range})",
        1.0,
        10000.0,
    ),
)

#: Node parameters that map one to one onto SpeakerSignal fields (``signal`` maps onto ``kind``).
SPEC_PARAMETERS: Final = tuple(spec.name for spec in SPEAKER_PARAMETERS if spec.name != "sample_rate_hz")


def spec_from(values: Mapping[str, object]) -> SpeakerSignal:
    """A SpeakerSignal from node parameter values.

    Raises
    ------
    SpeakerSignalError
        When the values are inconsistent (the reason names the parameter).
    """
    fields = {("kind" if name == "signal" else name): values[name] for name in SPEC_PARAMETERS}
    for name, value in fields.items():
        if name not in ("kind", "chirp_method", "seed") and isinstance(value, int):
            fields[name] = float(value)
    return SpeakerSignal(sample_rate_hz=float(values["sample_rate_hz"]), **fields)  # type: ignore[arg-type]


class SpeakerCore:
    """The speaker's settings, signal and sample clock.

    Parameters
    ----------
    values : mapping of str to value
        Every parameter of :data:`SPEAKER_PARAMETERS` by name.

    Raises
    ------
    SpeakerSignalError
        When the values are inconsistent.
    """

    def __init__(self, values: Mapping[str, object]) -> None:
        self._values = {spec.name: values[spec.name] for spec in SPEAKER_PARAMETERS}
        self.generator = SignalGenerator(spec_from(self._values))
        self.rate_hz = float(self._values["sample_rate_hz"])
        #: Samples produced, samples clipped to the force limit, wall samples skipped.
        self.published = 0
        self.clipped = 0
        self.missed = 0
        self._index = 0
        self._t0_wall_ns = 0
        self._t0_mono_ns = 0

    # ------------------------------------------------------------------ settings
    def check_change(self, changes: Mapping[str, object]) -> str | None:
        """Reason to refuse a set of changes as a whole (no side effects), or None."""
        values = dict(self._values)
        for name, value in changes.items():
            if name == "sample_rate_hz":
                return "sample_rate_hz is read-only while the speaker runs"
            if name in values:
                values[name] = value
        try:
            spec_from(values)
        except SpeakerSignalError as err:
            return str(err)
        return None

    def apply(self, changes: Mapping[str, object]) -> bool:
        """Take accepted changes; True when the signal changed (it does from the next sample)."""
        changed = False
        for name, value in changes.items():
            if name in SPEC_PARAMETERS:
                self._values[name] = value
                changed = True
        if changed:
            self.generator = SignalGenerator(spec_from(self._values))
        return changed

    # ------------------------------------------------------------------ samples
    def value(self, index: int) -> float:
        """The force of sample ``index``, N (clipping counted)."""
        value, clipped = self.generator.evaluate(index)
        self.clipped += clipped
        self.published += 1
        return value

    def at_clock(self, stamp_ns: int) -> float:
        """Sim time: the force answering the ``/clock`` stamp ``stamp_ns`` (ns), N."""
        return self.value(round(stamp_ns * 1e-9 * self.rate_hz))

    def start_wall(self, t0_wall_ns: int, t0_mono_ns: int) -> None:
        """Wall time: sample 0 is at ``t0_wall_ns`` (wall clock) = ``t0_mono_ns`` (steady clock)."""
        self._t0_wall_ns = int(t0_wall_ns)
        self._t0_mono_ns = int(t0_mono_ns)
        self._index = 0

    def tick(self, now_mono_ns: int) -> tuple[int, float]:
        """Wall time: the next sample's stamp (ns) and force (N) at the steady-clock ``now_mono_ns``.

        One sample per tick; a lag of a whole period or more skips the samples missed.
        """
        lag = (now_mono_ns - self._t0_mono_ns) * 1e-9 * self.rate_hz - (self._index + 1)
        skipped = max(0, math.floor(lag))
        self.missed += skipped
        self._index += 1 + skipped
        return self._t0_wall_ns + round(self._index * 1e9 / self.rate_hz), self.value(self._index)
