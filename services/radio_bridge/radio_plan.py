"""What each Crazyradio carries, and at what rates its drones fly: the radio budget, from what cflib sends.

Per dongle, every second: each link's packets (cflib's link thread sends one packet per turn, a setpoint or a
poll, and the ack brings the downlink: log blocks, parameter replies, pings), limited to ``link_hz`` by cflib's
``rate_limit``; the broadcasts of packed poses (``ceil(N / 4)`` a frame for positions, ``ceil(N / 2)`` for poses with
their orientation, for the drones whose mocap gives it);
and before nearly every packet a vendor request, since the next packet goes to another address (cflib
switches the dongle's address per packet, Crazyradio PA firmware has no per-packet address); and two more a
frame, which turn the dongle's retries off for the broadcasts and back on (services/radio_bridge/cflib_radio.py).
The dongle's time: ``TRANSFER_S`` a packet and ``ADDRESS_SWITCH_S`` a vendor request (docs/speed.md, "The radio
budget", has what was measured). Setpoints go at 50 Hz; each dongle's poses at the mocap rate if that keeps it under
``BUSY_LIMIT``, else at 50 Hz; a dongle whose drones do not fit at 50 Hz is refused. Pure: no cflib.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

from services.radio_bridge.fleet_schema import RADIO_URI
from services.radio_bridge.packing import POSES_PER_PACKET, POSITIONS_PER_PACKET

TRANSFER_S = 0.001
"""One packet and its ack on a Crazyradio PA [s] (about 1000 a second)."""
ADDRESS_SWITCH_S = 0.0005
"""A vendor request: the one that sets the dongle's address for the next packet, or its retries [s]."""
ARC_REQUESTS_PER_FRAME = 2
"""Retries off before a frame's broadcasts, back on after."""
BUSY_LIMIT = 0.90
"""The fraction of a dongle's time a plan may fill: links queue for it, and a full dongle slows every one. Eight
drones at 50 Hz plan 89.6% (87% measured) and got 97-100% of their setpoints; nine would need 106%."""
LINK_HEADROOM_HZ = 8.0
"""A link's packets a second beyond its setpoints, at least: the polls that bring its downlink (a 10 Hz log
block rides on every ack, setpoints' included), and turns to spare for a setpoint that just missed one (eight
drones' links at 55 packets/s got 94% of their 50 Hz setpoints, at 58 97-100%)."""
FILL_TO = 0.75
"""Spare time on the dongle goes to its links up to this fraction of its time: a fuller dongle queues every
link and the broadcasts behind the others."""
LINK_AT_MOST = 1.6
"""A link's packets a second at most, over its setpoint rate: a link's thread sends on its turn, so a setpoint
that just missed one waits for the next; beyond this the turns are polls that bring nothing (the gate's links
at 80 packets/s: every drone 100% of its 50 Hz setpoints)."""
SETPOINT_HZ = 50.0
"""Setpoints to a drone on a Crazyradio. Full-state setpoints carry velocity, and 50 Hz flies well; 100 Hz to
the gate's four drones arrived at 97.6 Hz but filled 95% of the dongle, with no room for a fifth drone
(docs/speed.md, "The radio budget")."""
POSE_RATES_HZ = (100.0, 50.0)


@dataclass(frozen=True)
class DonglePlan:
    """One Crazyradio's drones and the rates they get [Hz], what it then carries [packets/s] and how busy
    that keeps it [fraction of its time]."""

    dongle: str
    channel: int
    datarate: str
    drones: tuple[str, ...]
    setpoint_hz: float
    pose_hz: float
    posed: tuple[str, ...]
    """The drones whose mocap gives their orientation: broadcast as poses, the others as positions."""
    link_hz: float
    """Each link's packets a second (what cflib's ``rate_limit`` is set for)."""
    broadcasts_per_s: float
    packets_per_s: float
    switches_per_s: float
    """Address switches a second (the retries' requests are in ``requests_per_s``)."""
    requests_per_s: float
    """Vendor requests a second: address switches and the broadcasts' retries off and on."""
    busy: float

    @property
    def fits(self) -> bool:
        return self.busy <= BUSY_LIMIT

    @property
    def rate_limit_hz(self) -> float:
        """What to ask of cflib's ``rate_limit`` for ``link_hz``: cflib sleeps ``1 / rate_limit`` after each
        packet's ack, and each packet first waits its turn at the dongle (queued behind the other links and
        the broadcasts: a queue of fixed service time, its mean wait ``busy / (2 (1 - busy))`` service
        times) and then takes a transfer and a switch."""
        service = TRANSFER_S + (ADDRESS_SWITCH_S if self.switches_per_s else 0.0)
        busy = min(self.busy, BUSY_LIMIT)
        turn = service * (1.0 + busy / (2.0 * (1.0 - busy)))
        return 1.0 / max(1.0 / self.link_hz - turn, 1e-3)


def broadcasts_per_frame(drones: int, posed: int) -> int:
    """Packets a frame for ``drones``, ``posed`` of them with their orientation."""
    return math.ceil(posed / POSES_PER_PACKET) + math.ceil((drones - posed) / POSITIONS_PER_PACKET)


def _plan(dongle: str, channel: int, datarate: str, drones: tuple[str, ...], setpoint_hz: float, pose_hz: float,
          posed: tuple[str, ...]) -> DonglePlan:
    broadcasts = broadcasts_per_frame(len(drones), len(posed)) * pose_hz
    switching = len(drones) + (broadcasts > 0) > 1  # one address only: never switched
    service = TRANSFER_S + (ADDRESS_SWITCH_S if switching else 0.0)
    arc_requests = ARC_REQUESTS_PER_FRAME * pose_hz if broadcasts else 0.0
    spare = ((FILL_TO - arc_requests * ADDRESS_SWITCH_S) / service - broadcasts) / max(len(drones), 1)
    link_hz = max(setpoint_hz + LINK_HEADROOM_HZ, min(LINK_AT_MOST * setpoint_hz, spare))
    packets = len(drones) * link_hz + broadcasts
    switches = packets if switching else 0.0
    requests = switches + arc_requests
    return DonglePlan(dongle, channel, datarate, drones, setpoint_hz, pose_hz, posed, link_hz,
                      broadcasts, packets, switches, requests, packets * TRANSFER_S + requests * ADDRESS_SWITCH_S)


def plan_dongle(dongle: str, channel: int, datarate: str, drones: tuple[str, ...], mocap_hz: float = 100.0,
                posed: frozenset[str] = frozenset()) -> DonglePlan:
    """Setpoints at ``SETPOINT_HZ``; poses at the first of 100 and 50 Hz that fits, else at 50 Hz (which does
    not fit: its ``fits`` is False). Poses never faster than mocap sends them; ``posed``: the drones whose
    mocap gives their orientation."""
    choices = [(SETPOINT_HZ, min(p, mocap_hz)) for p in POSE_RATES_HZ]
    with_q = tuple(d for d in drones if d in posed)
    plans = [_plan(dongle, channel, datarate, drones, s, p, with_q) for s, p in choices]
    return next((p for p in plans if p.fits), plans[-1])


def plan_radios(uris: dict[str, str], mocap_hz: float = 100.0, posed: frozenset[str] = frozenset()
                ) -> list[DonglePlan]:
    """Each Crazyradio's plan for drones ``uris`` (drone id -> URI; links that are not ``radio://`` have no
    dongle to share and are left out), ``posed`` those whose mocap gives their orientation."""
    groups: dict[tuple[str, int, str], list[str]] = defaultdict(list)
    for drone, uri in uris.items():
        match = RADIO_URI.fullmatch(uri)
        if match:
            groups[(f"radio://{match.group(1)}", int(match.group(2)), match.group(3) or "2M")].append(drone)
    return [plan_dongle(dongle, channel, rate, tuple(ids), mocap_hz, posed)
            for (dongle, channel, rate), ids in sorted(groups.items())]


def whole_dongles(plans: list[DonglePlan], drones: set[str], shared_channels: frozenset[int]) -> list[DonglePlan]:
    """The dongles a broadcast for ``drones`` may go out on: all of whose drones are among them, on a channel
    no other dongle of the fleet uses (its drones would hear it too)."""
    return [p for p in plans if set(p.drones) <= drones and p.channel not in shared_channels]


def format_plans(plans: list[DonglePlan]) -> str:
    """One line per dongle, as the bridge prints it at start and ``swarmpath check`` shows it."""
    lines = []
    for p in plans:
        kind = ("positions" if not p.posed else "poses" if len(p.posed) == len(p.drones)
                else f"poses ({', '.join(p.posed)}) and positions")
        lines.append(f"{p.dongle} (channel {p.channel}, {p.datarate}): {len(p.drones)} drone(s) "
                     f"({', '.join(p.drones)}): setpoints {p.setpoint_hz:.0f} Hz, {kind} {p.pose_hz:.0f} Hz "
                     f"broadcast ({p.broadcasts_per_s:.0f} packets/s); {p.packets_per_s:.0f} packets/s and "
                     f"{p.requests_per_s:.0f} vendor requests/s: {100 * p.busy:.0f}% of the dongle"
                     + ("" if p.fits else f" OVER BUDGET (at most {100 * BUSY_LIMIT:.0f}%)"))
    return "\n".join(lines)
