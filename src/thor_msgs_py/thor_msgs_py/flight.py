"""The flight id: a token the launcher gives every node of one flight (no ROS import).

A node takes commands, ticks and setpoints of its own flight only: the id rides in standard
fields, ``header.frame_id`` of the ``/thor/actuators`` and ``/thor/sequencer/setpoint``
JointStates, and as :func:`flight_key` in a sixth element of the tick
(:mod:`thor_msgs_py.convert`). '' means none: a node without one takes any.
"""
from __future__ import annotations

import hashlib
import re
import secrets
from typing import Final

#: What a flight id may be: what :func:`new_flight_id` makes, or a user's own.
FLIGHT_ID_RE: Final = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def new_flight_id() -> str:
    """A fresh flight id: 12 random hex digits, one per launch."""
    return secrets.token_hex(6)


def check_flight_id(flight_id: str) -> str:
    """``flight_id`` if it is '' (no flight id) or matches :data:`FLIGHT_ID_RE`.

    Raises
    ------
    ValueError
        Naming the value and the rule.
    """
    if flight_id and not FLIGHT_ID_RE.fullmatch(flight_id):
        raise ValueError(f"flight id {flight_id!r}: 1-64 of A-Z a-z 0-9 _ . - (or '' for none)")
    return flight_id


def flight_key(flight_id: str) -> int:
    """The flight id as the int64 a tick carries: 0 for '', else 56 bits of its BLAKE2b hash."""
    if not flight_id:
        return 0
    return int.from_bytes(hashlib.blake2b(flight_id.encode("utf-8"), digest_size=7).digest(), "little") or 1
