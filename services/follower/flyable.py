"""Setpoints a drone can fly: bounded acceleration, and braking in time before poles and other drones.

A follower's desired point can turn or stop within a tick (a deflection switching poles, the spacing rule,
the last filter's wait). A point-mass follows that; a real quadrotor cannot: its tilt limit bounds its
acceleration (about ``g * tan(20 deg) = 3.6 m/s^2`` for a Crazyflie), and its position loop lags a
reference that accelerates (about ``a / omega^2``: 0.2 m at 1 m/s turning sharply, measured on the
``quadrotor`` model in dense forests). This shapes the setpoint's velocity, per drone, vectorised over
runs:

* **reach the desired point without overshoot**: the velocity is the desired point's own velocity plus a
  correction toward it no faster than what ``max_accel`` can stop in the remaining distance;
* **bounded acceleration**: the velocity changes by at most ``max_accel * dt`` per tick;
* **brake in time**: the speed toward any pole's keep-out (radius + drone radius + ``BRAKE_MARGIN_M``)
  and the closing speed toward any other drone (down to ``min_separation``) stay within
  ``sqrt(2 * brake_accel * gap)``, so the setpoint can always stop before it, at less than ``max_accel``.

Braking wins over the acceleration bound: a drone that must stop, stops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.numeric import cap_norm, pair_distances, row_norm
from shared.scenario import DRONE_RADIUS_M

BRAKE_MARGIN_M = 0.10
"""Braking aims this far outside the contact distance [m]: room for the drone's tracking error."""


def _stopping_speed(gap: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Greatest speed [m/s] from which ``accel`` [m/s^2] stops within ``gap`` [m] (0 at or below 0)."""
    return np.sqrt(2.0 * accel * np.maximum(gap, 0.0))


def toward(velocity: np.ndarray, position: np.ndarray, target: np.ndarray, target_velocity: np.ndarray,
           max_speed: np.ndarray, max_accel: np.ndarray, dt: float) -> np.ndarray:
    """Velocity (R, N, 3) [m/s] that takes ``position``, now moving at ``velocity``, to ``target`` (where the
    target is after this tick of ``dt`` [s], moving at ``target_velocity``): speed at most ``max_speed``
    (R, 1) [m/s], change at most ``max_accel`` (R, 1) [m/s^2] times ``dt``. A setpoint already on its target
    keeps the target's velocity."""
    residual = target - target_velocity * dt - position
    distance = row_norm(residual)
    # the greatest speed from which steps shrinking by max_accel * dt each tick stop within the distance
    per_tick = max_accel * dt
    ticks = 0.5 * (np.sqrt(1.0 + 8.0 * distance / (per_tick * dt)) - 1.0)
    correction = np.minimum(distance / dt, ticks * per_tick)
    wanted = target_velocity + residual / np.maximum(distance, 1e-12)[..., None] * correction[..., None]
    wanted = cap_norm(wanted, max_speed[..., None])
    return velocity + cap_norm(wanted - velocity, max_accel[..., None] * dt)


@dataclass(frozen=True)
class Poles:
    """Where the poles are from each setpoint, for :func:`brake_for_poles`: computed once a tick, used by every
    braking pass (setpoints do not move between passes, only velocities)."""

    outward: np.ndarray                # unit vector from each pole's axis to each setpoint (R, N, M, 2)
    stopping_speed: np.ndarray         # speed toward each pole that stops before its keep-out (R, N, M) [m/s]


def poles_around(position: np.ndarray, centers: np.ndarray, radius: np.ndarray,
                 brake_accel: np.ndarray) -> Poles | None:
    """Setpoints (R, N, 3) [m], pole centres (R, M, 2) and radii (R, M) [m], ``brake_accel`` (R, 1) [m/s^2];
    None without poles."""
    if centers.shape[1] == 0:
        return None
    outward = position[:, :, None, :2] - centers[:, None]                                 # (R, N, M, 2)
    dist = row_norm(outward)
    outward = outward / np.maximum(dist, 1e-12)[..., None]
    gap = dist - (radius[:, None] + DRONE_RADIUS_M + BRAKE_MARGIN_M)
    return Poles(outward, _stopping_speed(gap, brake_accel[..., None]))


def brake_for_poles(velocity: np.ndarray, poles: Poles | None) -> np.ndarray:
    """``velocity`` (R, N, 3) with its speed toward each pole cut to what stops before the pole's keep-out."""
    if poles is None:
        return velocity
    approach = -np.einsum("rnmk,rnk->rnm", poles.outward, velocity[..., :2])
    excess = np.maximum(approach - poles.stopping_speed, 0.0)
    if not excess.any():
        return velocity
    velocity = velocity.copy()
    velocity[..., :2] += (excess[..., None] * poles.outward).sum(axis=2)
    return velocity


@dataclass(frozen=True)
class Neighbours:
    """Where the other drones are, for :func:`brake_for_drones` and the pair rules: computed once a tick, used
    by every braking pass (positions do not change between passes, only velocities)."""

    position: np.ndarray               # the group's setpoints (R, N, 3) [m]
    partners: list[np.ndarray]         # per partner set: their positions (R, K, 3) [m]
    dist: list[np.ndarray]             # distance from each drone to each partner (R, N, K) [m]
    closing_room: list[np.ndarray]     # squared closing speed limit, 2 a max(dist - min_separation, 0) [m^2/s^2]
    opening_room: list[np.ndarray | None]  # squared opening speed limit (group only), 2 a max(max_spread - dist, 0)
    in_group: list[bool]               # partners of the group (they move too, and share the cut) or others
    min_separation: np.ndarray         # (R, 1) [m]
    max_spread: np.ndarray             # (R, 1) [m]
    brake_accel: np.ndarray            # (R, 1) [m/s^2]


def neighbours(position: np.ndarray, min_separation: np.ndarray, max_spread: np.ndarray, brake_accel: np.ndarray,
               others: np.ndarray | None) -> Neighbours:
    """Setpoints (R, N, 3) [m] of the group, ``others`` (R, K, 3) [m] served elsewhere (or None);
    ``min_separation``, ``max_spread`` [m] and ``brake_accel`` [m/s^2], each (R, 1)."""
    out = Neighbours(position, [], [], [], [], [], min_separation, max_spread, brake_accel)
    n = position.shape[1]
    twice_accel = 2.0 * brake_accel[..., None]
    for partner, in_group in ((position, True), (others, False)):
        if partner is None or partner.shape[1] == 0 or (in_group and n < 2):
            continue
        dist = pair_distances(position, partner)                                          # (R, N, K)
        closing = twice_accel * np.maximum(dist - min_separation[..., None], 0.0)
        opening = twice_accel * np.maximum(max_spread[..., None] - dist, 0.0) if in_group else None
        if in_group:  # a drone is not its own neighbour
            closing[:, np.arange(n), np.arange(n)] = np.inf
            opening[:, np.arange(n), np.arange(n)] = np.inf
        out.partners.append(partner)
        out.dist.append(dist)
        out.closing_room.append(closing)
        out.opening_room.append(opening)
        out.in_group.append(in_group)
    return out


ROOM_TOLERANCE = 1e-9
"""A pair counts as reachable a hair before its bound reaches its limit: rounding never skips a cut."""


def brake_for_drones(velocity: np.ndarray, around: Neighbours) -> np.ndarray:
    """``velocity`` (R, N, 3) with closing speeds toward the group's other drones (each pair shares the cut)
    and toward drones served elsewhere (taken as still: ours takes all of it) cut to what stops at
    ``min_separation``, and opening speeds within the group to what stops at ``max_spread``.

    Only the drones a cut may reach are computed: a pair's relative speed is at most the sum of the two
    drones' speeds relative to the group's mean velocity (ours alone against a still drone), so a drone
    whose every pair has a limit above that bound is left as it is, exactly as the full computation would.
    In formation flight that is most drones: the pairs cost a comparison each, not a vector computation."""
    for k, (partner, in_group) in enumerate(zip(around.partners, around.in_group, strict=True)):
        if in_group:
            mean = np.add.reduce(velocity, axis=1, keepdims=True) / velocity.shape[1]        # as np.mean, cheaper
            deviation = row_norm(velocity - mean)                                            # (R, N)
            bound = deviation[:, :, None] + deviation[:, None, :]                            # (R, N, N)
        else:
            bound = row_norm(velocity)[:, :, None]                                           # (R, N, 1)
        bound_squared = bound * bound * (1.0 + ROOM_TOLERANCE)
        reachable = bound_squared >= around.closing_room[k]
        if in_group:
            reachable |= bound_squared >= around.opening_room[k]
        runs, drones = np.nonzero(np.logical_or.reduce(reachable, axis=2) & (np.maximum.reduce(bound, axis=2) > 0.0))
        if len(runs) == 0:
            continue
        apart = around.position[runs, drones][:, None] - partner[runs]                      # (A, K, 3)
        dist = around.dist[k][runs, drones]
        apart /= np.maximum(dist, 1e-12)[..., None]
        accel = around.brake_accel[runs]                                                     # (A, 1)
        closing_limit = _stopping_speed(dist - around.min_separation[runs], accel)
        relative = velocity[runs, drones][:, None] - (velocity[runs] if in_group else 0.0)
        opening = np.einsum("akc,akc->ak", apart, relative)
        if in_group:  # a drone is not its own neighbour
            closing_limit[np.arange(len(runs)), drones] = np.inf
        push = np.maximum(-opening - closing_limit, 0.0)
        if in_group:
            opening_limit = _stopping_speed(around.max_spread[runs] - dist, accel)
            opening_limit[np.arange(len(runs)), drones] = np.inf
            push = push - np.maximum(opening - opening_limit, 0.0)
        if push.any():
            velocity = velocity.copy()
            velocity[runs, drones] += (0.5 if in_group else 1.0) * (push[..., None] * apart).sum(axis=1)
    return velocity


def within_reach(around: Neighbours, in_group: bool, slack: np.ndarray, near: np.ndarray,
                 far: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int | None]:
    """The drones (run and drone indices, each (A,)) with a partner of the set (``in_group``, else the drones
    served elsewhere) that may come nearer than ``near`` or farther than ``far`` (R, 1) [m] once each drone
    has moved up to ``slack`` (R, N) [m] from its setpoint (the partners of the group too; the others stay);
    and which of ``around``'s sets that is (None: no such partners). The pair rules need look at no other
    drone: for every other pair, nothing can change."""
    if in_group not in around.in_group:
        return np.zeros(0, int), np.zeros(0, int), None
    k = around.in_group.index(in_group)
    dist = around.dist[k]
    margin = slack[:, :, None] + slack[:, None, :] if in_group else slack[:, :, None]
    reach = dist - margin < near[..., None]
    if far is not None:
        reach |= dist + margin > far[..., None]
    if in_group:
        n = dist.shape[1]
        reach[:, np.arange(n), np.arange(n)] = False
    runs, drones = np.nonzero(np.logical_or.reduce(reach, axis=2))
    return runs, drones, k
