"""Recording an offline run with the same topics and messages as a live run, on the virtual clock."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.radio_bridge.sim_backend import FULL_BATTERY_V
from shared import messages as m
from shared.keys import Keys
from shared.mcap_reader import scenario_metadata
from shared.mcap_writer import McapRecorder
from swarmpath.offline.runner import OfflineBatch, TickFrame

PATH_EVERY_TICKS = 100      # 1 Hz, as the planner node
STATUS_EVERY_TICKS = 100    # 1 Hz and on change, as the radio bridge
LINK_EVERY_TICKS = 100      # 1 Hz and on change, as the follower node
OFFLINE_METADATA = "swarmpath.offline.runner"


class FrameRecorder:
    """Writes run ``run`` of ``batch`` tick by tick (pass ``record`` as the batch's ``on_tick``)."""

    def __init__(self, path: Path, batch: OfflineBatch, run: int = 0, namespace: str = "swarm") -> None:
        self.batch, self.run = batch, run
        self.keys = Keys(namespace)
        self.ids = list(batch.scenarios[run].drone_ids)
        self.obstacle_names = [o.name for o in batch.scenarios[run].obstacles]
        scenario = batch.scenarios[run]
        metadata = scenario_metadata(scenario.source, namespace)
        # what the scenario file does not say: how this run was flown
        metadata[OFFLINE_METADATA] = {"method": batch.method, "model": batch.model,
                                      "repulsion": scenario.planner.repulsion}
        self.recorder = McapRecorder(path, self.keys, flush_period_s=1e9, metadata=metadata, overwrite=True)
        self._seq: dict[str, int] = {}
        self._ticks = 0
        self._links = np.full(len(self.ids), -2)
        self._modes = np.full(len(self.ids), -1)
        self._reasons: list[str] = []

    def _put(self, key: str, cls: type[m.Message], stamp: int, **fields: object) -> None:
        seq = self._seq.get(key, 0)
        self._seq[key] = seq + 1
        self.recorder.write(key, m.encode(cls(stamp_ns=stamp, seq=seq, **fields)), stamp)

    def record(self, frame: TickFrame) -> None:
        r, k, stamp = self.run, self.keys, frame.stamp_ns
        for run, command in frame.commands:
            if run == r:
                self._put(k.cmd, m.Command, stamp, command=command, drones=())
        if self.batch.method == "swarmpath":
            self._put(k.leader_state, m.LeaderState, stamp, position=tuple(frame.leader_position[r].tolist()),
                      velocity=tuple(frame.leader_velocity[r].tolist()), phase=m.LEADER_PHASES[frame.leader_phase[r]],
                      progress=float(frame.leader_progress[r]))
            if self._ticks % PATH_EVERY_TICKS == 0:
                points = tuple(map(tuple, self.batch.planner.preview(r).tolist()))
                self._put(k.leader_path, m.LeaderPath, stamp, points=points)
        links_due = (frame.link[r] != self._links) | (self._ticks % LINK_EVERY_TICKS == 0)
        reasons = frame.reasons[r * len(self.ids):(r + 1) * len(self.ids)]
        status_due = (frame.mode[r] != self._modes) | (self._ticks % STATUS_EVERY_TICKS == 0)
        if self._reasons:
            status_due |= np.array([now != before for now, before in zip(reasons, self._reasons, strict=True)])
        for i, drone in enumerate(self.ids):
            self._put(k.setpoint(drone), m.Setpoint, stamp, position=tuple(frame.setpoint[r, i].tolist()),
                      velocity=tuple(frame.setpoint_velocity[r, i].tolist()), yaw=0.0)
            self._put(k.pose(drone), m.Pose, stamp, position=tuple(frame.position[r, i].tolist()),
                      orientation=m.IDENTITY_QUATERNION)
            if links_due[i]:
                obstacle = int(frame.link[r, i])
                kind = m.LinkKind.OBSTACLE if obstacle >= 0 else m.LinkKind.LEADER
                self._put(k.link(drone), m.Link, stamp, kind=kind,
                          target=self.obstacle_names[obstacle] if obstacle >= 0 else "",
                          offset=tuple(frame.offset[r, i].tolist()))
            if status_due[i]:
                self._put(k.status(drone), m.DroneStatus, stamp, state=m.DRONE_STATES[frame.mode[r, i]],
                          battery_v=FULL_BATTERY_V, link_quality=1.0, link_latency_s=0.0, reason=reasons[i])
        self._put(k.sim_truth, m.SimTruth, stamp, ids=tuple(self.ids),
                  positions=tuple(map(tuple, frame.position[r].tolist())),
                  velocities=tuple(map(tuple, frame.velocity[r].tolist())))
        self._links, self._modes, self._reasons = frame.link[r].copy(), frame.mode[r].copy(), reasons
        self._ticks += 1

    def close(self) -> None:
        self.recorder.close()
