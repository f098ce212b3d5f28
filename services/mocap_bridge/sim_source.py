"""``--source sim``: the simulator's ground truth through :class:`SimMocap`'s real-system effects."""

from __future__ import annotations

import numpy as np

from services.mocap_bridge.sim_mocap import SimMocap
from services.mocap_bridge.source import Frame, SourceOptions
from shared.scenario import MocapParams, Scenario
from shared.units import NS_PER_S

IDLE_WAIT_S = 0.05


class SimSource:
    """Frames from truth samples, released after the simulated latency, stamped with their capture time."""

    needs_truth = True
    name = "sim"

    def __init__(self, drone_ids: list[str], effects: MocapParams) -> None:
        self.core = SimMocap(drone_ids, effects)

    def capture(self, stamp_ns: int, ids: tuple[str, ...], positions: np.ndarray) -> None:
        self.core.capture(stamp_ns, ids, positions)

    def frames(self, now_ns: int) -> list[Frame]:
        return self.core.due(now_ns)

    def wait_s(self, now_ns: int) -> float:
        release = self.core.next_release_ns()
        return IDLE_WAIT_S if release is None else min(IDLE_WAIT_S, max(0.0, (release - now_ns) / NS_PER_S))

    def close(self) -> None:
        pass


def make_sim_source(scenario: Scenario, drone_ids: list[str], effects: MocapParams,
                    options: SourceOptions) -> SimSource:
    return SimSource(drone_ids, effects)
