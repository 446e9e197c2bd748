"""The testbed's contract: the names, axes, units and formats that other tools rely on.

A rig's data-acquisition node replaces the simulated beam on these topics, so every name here
is defined once and imported wherever it is used. Every signal is a
``geometry_msgs/msg/Vector3Stamped`` in SI units (REP 103) whose ``header.stamp`` is the
sample instant; the voltage's stamp is the stamp of the measurement it answers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final


@dataclass(frozen=True)
class SignalSpec:
    """One signal of the loop as it travels on a topic.

    Attributes
    ----------
    name : str
        Signal name used in plant models and aligned signals (``tip_displacement``, ...).
    topic : str
        ROS topic carrying it.
    axis : str
        Field of ``Vector3Stamped.vector`` holding the value (``x``, ``y`` or ``z``).
    unit : str
        SI unit of the value.
    """

    name: str
    topic: str
    axis: str
    unit: str

    @property
    def axis_index(self) -> int:
        """Index of :attr:`axis` in (x, y, z)."""
        return AXES.index(self.axis)


AXES: Final = ("x", "y", "z")

TIP_TOPIC: Final = "/acld/tip_displacement"
VOLTAGE_TOPIC: Final = "/acld/control_voltage"
SPEAKER_TOPIC: Final = "/acld/speaker"
#: The beam's own record of the voltage it applied (an extension of the first contract).
APPLIED_VOLTAGE_TOPIC: Final = "/acld/applied_voltage"
CLOCK_TOPIC: Final = "/clock"
#: Lockstep: the beam's word that it took its last step (``rosgraph_msgs/Clock``, the sim time
#: of that step), latched (transient local, depth 1) so that a supervisor that matched late
#: still reads it. An extension of the contract.
LOCKSTEP_DONE_TOPIC: Final = "/acld/lockstep_done"
DIAGNOSTICS_TOPIC: Final = "/diagnostics"
#: Where every ROS node announces its parameter changes (rclpy's, recorded with each session).
PARAMETER_EVENTS_TOPIC: Final = "/parameter_events"

#: Node names of the testbed's graph: the sections of a session's parameter file, the targets
#: of live parameter changes, the ``custom_data`` keys of a bag (``acld_beam.<parameter>``).
BEAM_NODE: Final = "acld_beam"
SPEAKER_NODE: Final = "acld_speaker"
CONTROLLER_NODE: Final = "acld_controller"
RECORDER_NODE: Final = "acld_recorder"
IDENTIFIER_NODE: Final = "acld_identification"
#: The white voltage source of the identification sessions (``graph excite``).
EXCITATION_NODE: Final = "acld_excitation"
#: The Foxglove live view.
FOXGLOVE_NODE: Final = "acld_foxglove"
#: The bag player (``ros2 bag play``).
PLAYER_NODE: Final = "acld_player"
#: The live view's WebSocket server: the only address it binds to (whoever connects can change
#: the controller, so a remote viewer comes through an SSH tunnel) and its default port.
FOXGLOVE_HOST: Final = "127.0.0.1"
FOXGLOVE_PORT: Final = 8765

#: The message type of every signal topic.
SIGNAL_TYPE: Final = "geometry_msgs/msg/Vector3Stamped"

TIP_DISPLACEMENT: Final = SignalSpec("tip_displacement", TIP_TOPIC, "z", "m")
CONTROL_VOLTAGE: Final = SignalSpec("control_voltage", VOLTAGE_TOPIC, "x", "V")
SPEAKER_FORCE: Final = SignalSpec("speaker_force", SPEAKER_TOPIC, "z", "N")
#: Every signal by name.
SIGNALS: Final = {spec.name: spec for spec in (TIP_DISPLACEMENT, CONTROL_VOLTAGE, SPEAKER_FORCE)}

#: Input and output names of the beam's plant model, in this order.
PLANT_INPUTS: Final = (SPEAKER_FORCE.name, CONTROL_VOLTAGE.name)
PLANT_OUTPUTS: Final = (TIP_DISPLACEMENT.name,)

#: Beam treatments: active constrained layer damping, active control with passive constrained
#: layer damping, passive constrained layer damping only, the bare beam.
TREATMENTS: Final = ("acld", "acpcld", "pcld", "bare")
#: The two treatments with an actuator, compared by the paper and the experiment.
ACTIVE_TREATMENTS: Final = ("acld", "acpcld")
#: Built-in layer stacks (a stack file is accepted wherever a stack is).
STACKS: Final = ("paper", "stiff")
#: Control laws a controller file or a design holds.
LAWS: Final = ("hinf", "pd")
#: The controller node's ``controller`` parameter: a law, or no control.
CONTROLLER_OFF: Final = "off"
CONTROLLERS: Final = (*LAWS, CONTROLLER_OFF)
#: What may name a law (a user's from a controller file or a plug-in, besides LAWS): a
#: letter, then letters, digits, ``_``, ``-`` or ``.``, at most 64 characters.
LAW_NAME_PATTERN: Final = r"[A-Za-z][A-Za-z0-9_.-]{0,63}"
#: The beam's clock modes.
CLOCK_MODES: Final = ("realtime", "lockstep")
#: The speaker's disturbance signals.
SPEAKER_SIGNALS: Final = ("off", "sine", "white", "chirp", "impulse")

#: The paper's two test temperatures, C: every law is designed at the first (its design plant),
#: and the second is where the paper finds the PD worse than open loop.
DESIGN_TEMPERATURE_C: Final = 20.0
HOT_TEMPERATURE_C: Final = 50.0
#: Core temperatures the beam accepts (its ``temperature_c``), C, inclusive: the range of the
#: data the viscoelastic core's material model is fitted to (10 to 60 C, also the paper's span).
BEAM_TEMPERATURE_RANGE_C: Final = (10.0, 60.0)

#: The controller's sample period (s): the paper's 200 Hz loop.
SAMPLE_PERIOD_S: Final = 0.005
SAMPLE_RATE_HZ: Final = 1.0 / SAMPLE_PERIOD_S
#: The beam's internal integration step (s): its ZOH runs at 1 kHz between samples.
INTERNAL_STEP_S: Final = 0.001
INTERNAL_RATE_HZ: Final = 1.0 / INTERNAL_STEP_S
#: Default limit of the control voltage (V): the beam clamps what it applies to +-this, and the
#: controller saturates what it commands at the same value (anti-windup).
VOLTAGE_LIMIT_V: Final = 200.0
#: Highest voltage limit either node accepts (V).
VOLTAGE_LIMIT_MAX_V: Final = 2000.0
#: Default actuation delay (s): the time from a sample's instant to the moment the voltage that
#: answers it acts on the beam. The realtime graph's median sample-to-voltage latency
#: (``bench/bench_latency.py``, about 2 ms) rounded to the internal step. Both the beam and the
#: controller designs use it, so the design plant is the plant the controller meets.
ACTUATION_DELAY_S: Final = 0.002

#: Confidence level of every interval the project prints or writes (modes' ``*_ci`` keys,
#: metrics, verdicts): 95 %.
INTERVAL_LEVEL: Final = 0.95

#: File formats (the ``format`` key of each YAML document).
PLANT_FORMAT: Final = "acld-statespace/1"
CONTROLLER_FORMAT: Final = "acld-controller/1"
MANIFEST_FORMAT: Final = "acld-experiment/1"
#: The experiment's manifest file name inside a results directory.
MANIFEST: Final = "manifest.yaml"
