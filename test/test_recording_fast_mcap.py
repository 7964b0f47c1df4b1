"""``recording.add_message`` (the recorder's per-message MCAP path) writes the bytes of the
mcap library's ``Writer.add_message``."""
from __future__ import annotations

from pathlib import Path

import pytest

from thor_msgs_py import recording
from thor_msgs_py.recording import RecordingWriter, read_recording

from test_recording import _flight


def _write_raw(path: Path, fast: bool, monkeypatch: pytest.MonkeyPatch, **kwargs: object) -> bytes:
    """The flight of test_recording written raw (encoded first), as the recorder writes, with the
    fast path on or off; the MCAP file's bytes."""
    from thor_msgs_py import cdr

    monkeypatch.setattr(recording, "_FAST_MCAP", fast)
    samples = _flight(1500)
    with RecordingWriter(path, **kwargs) as writer:  # type: ignore[arg-type]
        for k, (topic, sample) in enumerate(samples):
            type_name = cdr.SAMPLE_TYPE_NAMES[type(sample)]
            # log times out of order now and then (min / max of the statistics and the chunks)
            log_ns = sample.stamp_ns - (7_000_000 if k % 97 == 5 else 0)  # type: ignore[attr-defined]
            writer.write_raw(topic, type_name, max(log_ns, 0), cdr.encode(sample))  # type: ignore[arg-type]
    mcap = path if path.suffix == ".mcap" else next(path.glob("*.mcap"))
    return mcap.read_bytes()


def test_fast_path_is_on_for_this_mcap():
    assert recording._FAST_MCAP, "the pinned mcap (requirements.lock) is the one add_message mirrors"


@pytest.mark.parametrize("chunk_size", [4096, 256 * 1024])
def test_fast_add_message_writes_the_bytes_of_mcaps_add_message(tmp_path, monkeypatch, chunk_size):
    slow = _write_raw(tmp_path / "slow.mcap", False, monkeypatch, bare=True, chunk_size=chunk_size)
    fast = _write_raw(tmp_path / "fast.mcap", True, monkeypatch, bare=True, chunk_size=chunk_size)
    assert len(fast) > 10_000 and fast == slow
    r = read_recording(tmp_path / "fast.mcap")
    assert not r.truncated and len(r.imu.t) == 1500


def test_fast_add_message_in_a_rosbag2_folder(tmp_path, monkeypatch):
    slow = _write_raw(tmp_path / "slow", False, monkeypatch, chunk_size=8192)
    fast = _write_raw(tmp_path / "fast", True, monkeypatch, chunk_size=8192)
    assert fast == slow
