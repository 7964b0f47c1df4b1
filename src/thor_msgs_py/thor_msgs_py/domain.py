"""Which ROS domain a flight uses: one no other process on this machine is on.

Two flights on one ROS domain see each other's topics (a recorder takes both, a simulator
counts the other flight's recorder as its own, commands cross). ``thor-launch`` therefore
claims a domain before it starts any node (:func:`claim_domain`):

* a lock file per domain (``<tmp>/thor-ros-domain-<id>.lock``, ``flock``): held by the
  launcher for the flight, released by the kernel when it ends (SIGKILL too). Two
  launchers started at once, whose nodes are not up yet, never pick the same domain;
* the DDS participants already on the domain on this machine, found by their RTPS ports
  (:func:`participants_on`): a participant of domain ``d`` and participant id ``p`` binds
  the UDP ports ``7410 + 250 d + 2 p`` (discovery) and ``7411 + 250 d + 2 p`` (user data),
  the RTPS port mapping (spec 9.6.1.1) Fast DDS and the other DDS implementations follow.
  Discovery is localhost-only (``thor_msgs_py.env``), so this machine's participants are all
  a flight can meet. A socket closes when its process dies, so a SIGKILLed process whose
  endpoints other participants still remember holds no port.

Nothing here imports rclpy.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

#: RTPS port mapping (DDSI-RTPS 2.x, 9.6.1.1): PB + DG * domain + d1 + PG * participant.
PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN, DISCOVERY_OFFSET = 7400, 250, 2, 10
#: Participant ids per domain and host (the unicast ports of a domain span 250).
MAX_PARTICIPANTS = 120
#: Domains tried, in order, when the launcher picks one: the asked-for one first, then
#: 215-232 and 1-101 (the ids whose ports are outside Linux's ephemeral range 32768-60999).
FALLBACK_DOMAINS: tuple[int, ...] = tuple(range(215, 233)) + tuple(range(1, 102))


class DomainBusy(RuntimeError):
    """The domain asked for is in use; the message says by whom."""


@dataclass(frozen=True)
class Participant:
    """A DDS participant found on a domain: its discovery port and, where readable, its process."""

    participant_id: int
    port: int
    pid: int | None
    command: str


def discovery_port(domain_id: int, participant_id: int) -> int:
    """The metatraffic (discovery) unicast port of a participant."""
    return PORT_BASE + DOMAIN_GAIN * domain_id + DISCOVERY_OFFSET + PARTICIPANT_GAIN * participant_id


def _bound_udp_ports(tables: Sequence[str]) -> dict[int, set[str]]:
    """Local UDP port -> socket inodes, from ``/proc/net/udp``-like tables."""
    ports: dict[int, set[str]] = {}
    for table in tables:
        try:
            with open(table, encoding="ascii") as f:
                lines = f.read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) < 10:
                continue
            try:
                port = int(fields[1].rsplit(":", 1)[1], 16)
            except (IndexError, ValueError):
                continue
            ports.setdefault(port, set()).add(fields[9])
    return ports


def _socket_owners(inodes: set[str], proc: str = "/proc") -> dict[str, int]:
    """Socket inode -> PID, for the processes whose fds this process may read."""
    owners: dict[str, int] = {}
    if not inodes:
        return owners
    try:
        pids = [d for d in os.listdir(proc) if d.isdigit()]
    except OSError:
        return owners
    for pid in pids:
        fd_dir = f"{proc}/{pid}/fd"
        try:
            fds = os.listdir(fd_dir)
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f"{fd_dir}/{fd}")
            except OSError:
                continue
            if target.startswith("socket:[") and target[8:-1] in inodes:
                owners[target[8:-1]] = int(pid)
    return owners


def _command(pid: int, proc: str = "/proc") -> str:
    try:
        with open(f"{proc}/{pid}/cmdline", "rb") as f:
            words = " ".join(a.decode("utf-8", "replace") for a in f.read().split(b"\0") if a).split()
    except OSError:
        return ""
    text = " ".join(words)
    return text if len(text) <= 80 else text[:77] + "..."


def participants_on(domain_id: int, tables: Sequence[str] = ("/proc/net/udp", "/proc/net/udp6"),
                    proc: str = "/proc") -> list[Participant]:
    """The DDS participants of ``domain_id`` on this machine (see the module docstring).

    A participant counts when both its ports (discovery and user data) are bound, by the same
    process where the owners can be read: a single port of the pair is far more likely an
    unrelated socket that the kernel gave an ephemeral port (domains 102-214 have their ports
    in Linux's ephemeral range).
    """
    bound = _bound_udp_ports(tables)
    pairs: list[tuple[int, int, set[str], set[str]]] = []
    for p in range(MAX_PARTICIPANTS):
        disc = discovery_port(domain_id, p)
        if disc in bound and disc + 1 in bound:
            pairs.append((p, disc, bound[disc], bound[disc + 1]))
    owners = _socket_owners({i for _p, _d, a, b in pairs for i in a | b}, proc)
    found = []
    for p, disc, a, b in pairs:
        pids_a = {owners[i] for i in a if i in owners}
        pids_b = {owners[i] for i in b if i in owners}
        if pids_a and pids_b and not pids_a & pids_b:
            continue  # two unrelated processes' sockets
        pid = min(pids_a & pids_b) if pids_a & pids_b else None
        found.append(Participant(p, disc, pid, _command(pid, proc) if pid is not None else ""))
    return found


def lock_path(domain_id: int, lock_dir: str | os.PathLike[str] | None = None) -> Path:
    """The lock file of ``domain_id``."""
    return Path(tempfile.gettempdir() if lock_dir is None else lock_dir) / f"thor-ros-domain-{domain_id}.lock"


def try_lock(domain_id: int, lock_dir: str | os.PathLike[str] | None = None) -> IO[str] | None:
    """The domain's lock file, locked by this process (keep it open for the flight), or None
    if another process holds it."""
    path = lock_path(domain_id, lock_dir)
    f = open(path, "a+", encoding="utf-8")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    return f


def _holder(domain_id: int, lock_dir: str | os.PathLike[str] | None) -> str:
    try:
        text = lock_path(domain_id, lock_dir).read_text(encoding="utf-8").strip()
    except OSError:
        return "another thor-launch"
    return f"thor-launch (PID {text})" if text.isdigit() else "another thor-launch"


def describe(domain_id: int, participants: Iterable[Participant]) -> str:
    """Who is on the domain, in a few words."""
    ps = list(participants)
    who = ", ".join(f"PID {p.pid}: {p.command}" if p.pid is not None else f"port {p.port}" for p in ps[:3])
    more = f" and {len(ps) - 3} more" if len(ps) > 3 else ""
    return f"{len(ps)} DDS participant{'s' if len(ps) != 1 else ''} ({who}{more})"


@dataclass
class DomainClaim:
    """The domain a flight uses and this launcher's lock on it (None: flown without one,
    ``--allow-busy-domain``). :meth:`release` at the end of the flight."""

    domain_id: int
    lock: IO[str] | None
    note: str

    def release(self) -> None:
        if self.lock is not None:
            self.lock.close()
            self.lock = None


def claim_domain(requested: int | None, base: int, allow_busy: bool = False,
                 lock_dir: str | os.PathLike[str] | None = None,
                 candidates: Sequence[int] = FALLBACK_DOMAINS,
                 tables: Sequence[str] = ("/proc/net/udp", "/proc/net/udp6")) -> DomainClaim:
    """Claim a ROS domain for a flight.

    Parameters
    ----------
    requested : int or None
        ``--domain-id``: that domain or none (refused if busy, unless ``allow_busy``).
        None: ``base`` if free, else the first free one of ``candidates``.
    base : int
        The domain of the environment (``ROS_DOMAIN_ID``, 0 if unset).

    Raises
    ------
    DomainBusy
        The requested domain is in use (and not ``allow_busy``), or no candidate is free.
    """
    if requested is not None:
        lock = try_lock(requested, lock_dir)
        others = participants_on(requested, tables)
        if lock is not None and not others:
            return DomainClaim(requested, lock, f"domain {requested} (--domain-id)")
        busy = (_holder(requested, lock_dir) + " holds it") if lock is None else describe(requested, others)
        if not allow_busy:
            if lock is not None:
                lock.close()
            raise DomainBusy(f"--domain-id {requested}: ROS domain {requested} is in use on this machine by {busy}; "
                             "leave --domain-id out to fly on a free one, or add --allow-busy-domain")
        return DomainClaim(requested, lock, f"domain {requested} (--domain-id), in use by {busy}: "
                                            "--allow-busy-domain")
    seen: list[str] = []
    base_busy = ""
    for d in (base, *[c for c in candidates if c != base]):
        lock = try_lock(d, lock_dir)
        if lock is None:
            why = _holder(d, lock_dir)
        else:
            others = participants_on(d, tables)
            if not others:
                note = f"domain {d}" if d == base else f"domain {d} (ROS domain {base} is in use by {base_busy})"
                return DomainClaim(d, lock, note)
            lock.close()
            why = describe(d, others)
        base_busy = base_busy or why
        seen.append(f"{d}: {why}")
    raise DomainBusy(f"no free ROS domain on this machine ({'; '.join(seen[:3])}; ...)")
