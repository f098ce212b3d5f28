"""Time you can trust: which stamps a receiver acts on, and how far one control step may reach.

A message's ``stamp_ns`` is the sender's clock. A receiver compares it with its own clock and refuses:

* a stamp more than ``max_future_s`` ahead (a forged stamp, or a sender whose clock runs ahead),
* a stamp older than ``max_age_s`` (stale: delayed in a queue, replayed, or from a clock behind),
* on an ordered stream, a stamp that does not advance past the last one accepted.

Because a stamp from the future is refused, the last accepted stamp is never more than ``max_future_s``
ahead of the receiver's clock, so a forged tick can stall later genuine ticks for at most that long; and
a control step takes ``dt = min(stamp - last, max_step_s)``, so no stamp can lift a step cap. Pure: the
receiver's clock is passed in.

Hosts' clocks differ. :class:`SenderClocks` measures, per key (each key has one sender), how far the
sender's clock is from the receiver's: the smallest delay ``now - stamp`` seen over the last
``SKEW_WINDOW_S``, which is the clock offset plus the fastest transit. Rules then judge ``stamp + skew``: a
sender half a second behind is not stale, one ahead is not refused, while a message delayed in a queue
(or sent by a process that was stopped) still is, since its delay exceeds the best one of its key. Only
delays within ``MAX_SKEW_S`` are measured: a sender further off is judged on its raw stamps (refused) and
reported. Ordering and control steps use the raw stamps, so a step never depends on the estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.units import NS_PER_S

MAX_FUTURE_S = 0.5
"""A stamp this far [s] ahead of the receiver's clock is refused (also bounds tolerated clock offset)."""
MAX_AGE_S = 0.5
"""A stamp this far [s] behind the receiver's clock is stale."""
MAX_STEP_S = 0.1
"""The longest step [s] a control loop takes from two stamps, whatever the gap between them."""
COMMAND_MAX_AGE_S = 2.0
"""A mission command older than this [s] is not acted on (a stuck queue, a replayed takeoff)."""


MAX_SKEW_S = 1.0
"""The largest sender clock offset [s] the rules correct for."""
SKEW_WINDOW_S = 10.0
SKEW_BUCKET_S = 1.0
MAX_SKEW_KEYS = 10_000
"""Keys whose skew is tracked at most (a flood of forged keys cannot grow the table past this)."""


class SenderClocks:
    """Per key: the smallest delay [ns] seen in each ``SKEW_BUCKET_S`` of the last ``SKEW_WINDOW_S``."""

    def __init__(self, max_skew_s: float = MAX_SKEW_S, window_s: float = SKEW_WINDOW_S,
                 bucket_s: float = SKEW_BUCKET_S, max_keys: int = MAX_SKEW_KEYS) -> None:
        self.max_skew_ns = int(max_skew_s * NS_PER_S)
        self.buckets = max(1, round(window_s / bucket_s))
        self.bucket_ns = int(bucket_s * NS_PER_S)
        self.max_keys = max_keys
        self._seen: dict[str, list[tuple[int, int]]] = {}  # key -> [(bucket index, smallest delay [ns])]
        self.beyond: dict[str, float] = {}
        """Keys whose last delay was beyond ``MAX_SKEW_S``: that delay [s] (a sender to fix, or a stale burst)."""

    def skew_ns(self, key: str, stamp_ns: int, now_ns: int) -> int:
        """Note a message on ``key`` stamped ``stamp_ns`` [ns, sender's clock] arriving at ``now_ns`` [ns, ours];
        the skew [ns] to add to its stamp to put it on our clock (0 while nothing is known)."""
        delay = now_ns - stamp_ns
        bucket = now_ns // self.bucket_ns
        seen = self._seen.get(key)
        if abs(delay) <= self.max_skew_ns:
            self.beyond.pop(key, None)
            if seen is None and len(self._seen) < self.max_keys:
                seen = self._seen[key] = []
            if seen is not None:
                if seen and seen[-1][0] == bucket:
                    seen[-1] = (bucket, min(seen[-1][1], delay))
                else:
                    seen.append((bucket, delay))
        elif len(self.beyond) < self.max_keys or key in self.beyond:
            self.beyond[key] = delay / NS_PER_S
        if not seen:
            return 0
        while seen and seen[0][0] <= bucket - self.buckets:
            seen.pop(0)
        return min(d for _, d in seen) if seen else 0

    def offsets_s(self) -> dict[str, float]:
        """Each key's current skew [s] (positive: the sender's clock is behind ours, or its transit slow).
        Safe to call from another thread than the one measuring (a status query)."""
        offsets = {}
        for key, seen in list(self._seen.items()):
            smallest = min((d for _, d in list(seen)), default=None)
            if smallest is not None:
                offsets[key] = smallest / NS_PER_S
        return offsets


@dataclass(frozen=True)
class FreshnessRule:
    """How far from the receiver's clock a stamp may be [s]."""

    max_age_s: float = MAX_AGE_S
    max_future_s: float = MAX_FUTURE_S

    def problem(self, stamp_ns: int, now_ns: int) -> str | None:
        """Why a message stamped ``stamp_ns`` must not be acted on at ``now_ns``, or None if it may."""
        ahead_s = (stamp_ns - now_ns) / NS_PER_S
        if ahead_s > self.max_future_s:
            return f"stamp {ahead_s:.3g} s ahead of this clock (limit {self.max_future_s:g} s)"
        if -ahead_s > self.max_age_s:
            return f"stamp {-ahead_s:.3g} s old (limit {self.max_age_s:g} s)"
        return None


class OrderedStream:
    """An ordered stream of stamped ticks (the leader's): fresh, strictly increasing, bounded steps."""

    def __init__(self, rule: FreshnessRule | None = None, max_step_s: float = MAX_STEP_S) -> None:
        self.rule = rule or FreshnessRule()
        self.max_step_s = max_step_s
        self.last_ns: int | None = None

    def accept(self, stamp_ns: int, now_ns: int, skew_ns: int = 0) -> tuple[float | None, str | None]:
        """``(dt [s], None)`` for an accepted tick (dt None for the first), or ``(None, reason)`` to drop it;
        freshness is judged on ``stamp_ns + skew_ns`` (see :class:`SenderClocks`), order and dt on raw stamps."""
        problem = self.rule.problem(stamp_ns + skew_ns, now_ns)
        if problem is not None:
            return None, problem
        if self.last_ns is None:
            self.last_ns = stamp_ns
            return None, None
        if stamp_ns <= self.last_ns:
            return None, f"stamp {(self.last_ns - stamp_ns) / NS_PER_S:.3g} s behind the last tick accepted"
        dt = min((stamp_ns - self.last_ns) / NS_PER_S, self.max_step_s)
        self.last_ns = stamp_ns
        return dt, None


def bounded_step_s(previous_ns: int, now_ns: int, max_step_s: float = MAX_STEP_S) -> float:
    """A loop's step [s] between two readings of its own clock: 0 if the clock went back, at most
    ``max_step_s`` if it jumped ahead (or the process was stopped)."""
    return min(max(now_ns - previous_ns, 0) / NS_PER_S, max_step_s)


MAX_POLE_SPEED_MPS = 0.5
"""The fastest a pole may move [m/s, world]; a reported pose implying more is refused."""
POLE_JITTER_M = 0.02
"""Measurement noise a pole's reported position may show on top of its motion [m]."""


class PoleReports:
    """Which reported pole poses to believe: fresh, newer than the last, and no faster than
    ``MAX_POLE_SPEED_MPS`` from where the pole was last believed to be (the scenario's place at first)."""

    def __init__(self, poles: dict[str, tuple[float, float]], start_ns: int, rule: FreshnessRule | None = None,
                 max_speed_mps: float = MAX_POLE_SPEED_MPS) -> None:
        self.rule = rule or FreshnessRule()
        self.max_speed_mps = max_speed_mps
        self._last = {name: (center, start_ns) for name, center in poles.items()}

    def accept(self, name: str, center: tuple[float, float], stamp_ns: int, now_ns: int,
               skew_ns: int = 0) -> str | None:
        """None if pole ``name`` may be moved to ``center`` [m, world], else why not (freshness judged on
        ``stamp_ns + skew_ns``)."""
        known = self._last.get(name)
        if known is None:
            return f"no pole {name[:64]!r} in the scenario"
        problem = self.rule.problem(stamp_ns + skew_ns, now_ns)
        if problem is not None:
            return problem
        (x, y), last_ns = known
        if stamp_ns <= last_ns:
            return "stamp not after the pole's last pose"
        moved = ((center[0] - x) ** 2 + (center[1] - y) ** 2) ** 0.5
        allowed = self.max_speed_mps * (stamp_ns - last_ns) / NS_PER_S + POLE_JITTER_M
        if moved > allowed:
            return f"pole would move {moved:.2f} m, more than {allowed:.2f} m at {self.max_speed_mps:g} m/s"
        self._last[name] = ((float(center[0]), float(center[1])), stamp_ns)
        return None
