"""Topics the project defines beyond INTERFACES.md: the lockstep tick, setpoints, diagnostics.

Like :mod:`thor_msgs_py.names`, the one place these strings are typed. All use standard
message types (docs/nodes.md):

=========================  ==================================  ==============================
topic                      type                                content
=========================  ==================================  ==============================
``/thor/sim/tick``         ``std_msgs/msg/Int64MultiArray``    lockstep request, see
                                                               :class:`thor_msgs_py.convert.SimTick`
``/thor/setpoint/body_rate`` ``geometry_msgs/msg/Vector3Stamped`` body-rate setpoint, rad/s,
                                                               frame ``thor/base_link``;
                                                               NaN on an axis not controlled
``/thor/diagnostics``      ``diagnostic_msgs/msg/DiagnosticArray`` 1 Hz health of each node
``/thor/command/transition`` ``std_msgs/msg/Empty``            request the forward transition
                                                               (``controller.request_transition()``,
                                                               or the sequencer node's)
``/thor/command/back_transition`` ``std_msgs/msg/Empty``       request the planned back transition
                                                               cruise -> hover (the sequencer node's)
``/thor/sequencer/setpoint`` ``sensor_msgs/msg/JointState``    the FT sequencer's phase and
                                                               setpoint, one per tick, see
                                                               :class:`thor_msgs_py.convert.PhaseSetpoint`
=========================  ==================================  ==============================

Service ``/thor/sequencer/request_transition`` (``std_srvs/srv/Trigger``): the same request as
``/thor/command/transition``, answered with accepted/refused and the reason.
"""
from __future__ import annotations

from typing import Final

from thor_msgs_py.names import TOPIC_TYPES

TOPIC_SIM_TICK: Final = "/thor/sim/tick"
TOPIC_SETPOINT_BODY_RATE: Final = "/thor/setpoint/body_rate"
TOPIC_DIAGNOSTICS: Final = "/thor/diagnostics"
TOPIC_TRANSITION_REQUEST: Final = "/thor/command/transition"
TOPIC_BACK_TRANSITION_REQUEST: Final = "/thor/command/back_transition"
TOPIC_SEQUENCER_SETPOINT: Final = "/thor/sequencer/setpoint"
SERVICE_REQUEST_TRANSITION: Final = "/thor/sequencer/request_transition"
SERVICE_REQUEST_TRANSITION_TYPE: Final = "std_srvs/srv/Trigger"

EXT_TOPIC_TYPES: Final = {
    TOPIC_SIM_TICK: "std_msgs/msg/Int64MultiArray",
    TOPIC_SETPOINT_BODY_RATE: "geometry_msgs/msg/Vector3Stamped",
    TOPIC_DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    TOPIC_TRANSITION_REQUEST: "std_msgs/msg/Empty",
    TOPIC_BACK_TRANSITION_REQUEST: "std_msgs/msg/Empty",
    TOPIC_SEQUENCER_SETPOINT: "sensor_msgs/msg/JointState",
}

ALL_TOPIC_TYPES: Final = {**TOPIC_TYPES, **EXT_TOPIC_TYPES}
"""Every topic of the THOR graph -> its ROS type (INTERFACES.md + the project's own)."""

# Node names (the launcher and the docs refer to them).
NODE_SIM: Final = "thor_sim"
NODE_CONTROLLER: Final = "thor_controller"
NODE_RECORDER: Final = "thor_recorder"
NODE_PLAYER: Final = "thor_player"
NODE_SEQUENCER: Final = "thor_sequencer"
