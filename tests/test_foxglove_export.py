"""``swarmpath export-foxglove``: a copy with Foxglove's own schemas, one scene update per 0.1 s."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from mcap.reader import make_reader

from shared.mcap_reader import read_records
from tests.conftest import SCENARIOS, run_cli


def test_export_writes_foxglove_scene_and_poses(tmp_path: Path) -> None:
    src, dst = tmp_path / "flight.mcap", tmp_path / "foxglove.mcap"
    assert run_cli("experiment", str(SCENARIOS / "gate_and_obstacles.yaml"), "--record", str(src)).returncode == 0
    result = run_cli("export-foxglove", str(src), str(dst))
    assert result.returncode == 0, result.stderr
    with open(dst, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert summary.schemas[channels["/scene"].schema_id].name == "foxglove.SceneUpdate"
        assert summary.schemas[channels["/drone/cf1/pose"].schema_id].name == "foxglove.PoseInFrame"
        assert all(c.message_encoding == "protobuf" for c in channels.values())
        counts = Counter(summary.channels[k].topic for k in summary.statistics.channel_message_counts
                         for _ in range(summary.statistics.channel_message_counts[k]))
    source = Counter(r.topic for r in read_records(src))
    assert counts["/drone/cf2/pose"] == source["swarm/drone/cf2/pose"]
    duration = (max(r.log_time_ns for r in read_records(src)) - min(r.log_time_ns for r in read_records(src))) / 1e9
    assert abs(counts["/scene"] - duration * 10) <= 2
    bad = run_cli("export-foxglove", str(src), str(src))
    assert bad.returncode == 2 and "must differ" in bad.stderr
