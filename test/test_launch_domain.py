"""thor-launch's choice of ROS domain (thor_msgs_py.domain), without DDS: lock files and
RTPS ports read from /proc/net/udp-like tables."""
from __future__ import annotations

import pytest

from thor_msgs_py.domain import DomainBusy, claim_domain, discovery_port, participants_on, try_lock

HEADER = "  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode\n"


def _table(tmp_path, ports):
    """A /proc/net/udp with one socket per port (inodes 1000 + i)."""
    lines = [f"  {i}: 0100007F:{port:04X} 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 "
             f"{1000 + i} 2 0000000000000000 0" for i, port in enumerate(ports)]
    path = tmp_path / "udp"
    path.write_text(HEADER + "\n".join(lines) + "\n")
    return (str(path),)


def test_rtps_ports_follow_the_spec_mapping():
    assert discovery_port(0, 0) == 7410 and discovery_port(121, 0) == 37660 and discovery_port(121, 3) == 37666


def test_a_participant_is_both_of_its_ports_bound(tmp_path):
    d = 42
    both = [discovery_port(d, 0), discovery_port(d, 0) + 1, discovery_port(d, 5), discovery_port(d, 5) + 1]
    found = participants_on(d, _table(tmp_path, both + [discovery_port(d, 2)]), proc=str(tmp_path))
    assert [p.participant_id for p in found] == [0, 5]  # participant 2 has one port only: an unrelated socket
    assert participants_on(d + 1, _table(tmp_path, both), proc=str(tmp_path)) == []


def test_the_launcher_takes_its_domain_when_free_and_moves_off_a_busy_one(tmp_path):
    lock_dir = tmp_path / "locks"
    lock_dir.mkdir()
    nobody = _table(tmp_path, [])
    first = claim_domain(None, 121, lock_dir=lock_dir, tables=nobody, candidates=(215, 216))
    assert first.domain_id == 121 and first.note == "domain 121"
    second = claim_domain(None, 121, lock_dir=lock_dir, tables=nobody, candidates=(215, 216))
    assert second.domain_id == 215 and "ROS domain 121 is in use by thor-launch (PID" in second.note
    with pytest.raises(DomainBusy, match="--domain-id 121: ROS domain 121 is in use on this machine by thor-launch"):
        claim_domain(121, 121, lock_dir=lock_dir, tables=nobody)
    allowed = claim_domain(121, 121, allow_busy=True, lock_dir=lock_dir, tables=nobody)
    assert allowed.domain_id == 121 and allowed.lock is None and "--allow-busy-domain" in allowed.note
    first.release()
    again = claim_domain(121, 121, lock_dir=lock_dir, tables=nobody)  # released: free again
    assert again.domain_id == 121
    for c in (second, again):
        c.release()


def test_participants_of_other_processes_make_a_domain_busy(tmp_path):
    lock_dir = tmp_path / "locks"
    lock_dir.mkdir()
    on_7 = _table(tmp_path, [discovery_port(7, 0), discovery_port(7, 0) + 1])
    with pytest.raises(DomainBusy, match="ROS domain 7 is in use on this machine by 1 DDS participant"):
        claim_domain(7, 0, lock_dir=lock_dir, tables=on_7)
    moved = claim_domain(None, 7, lock_dir=lock_dir, tables=on_7, candidates=(7, 215))
    assert moved.domain_id == 215 and "1 DDS participant" in moved.note
    moved.release()
    held = try_lock(215, lock_dir)
    with pytest.raises(DomainBusy, match="no free ROS domain"):
        claim_domain(None, 7, lock_dir=lock_dir, tables=on_7, candidates=(215,))
    held.close()
