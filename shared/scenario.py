"""Scenario files: the arena, the obstacles, the swarm and the parameters of one mission.

``load_scenario(path)`` reads and validates a YAML file and raises :class:`ScenarioError`
with one line naming the file and the field for anything wrong. The format is documented in
README.md; tests and outside checks write their own files in it, so keys keep their meaning.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from shared.files import read_limited
from shared.keys import check_name

DRONE_RADIUS_M = 0.06
"""A Crazyflie with propellers, treated as a disc of this radius [m]."""


COORDINATE_LIMIT_M = 1000.0
"""No position in a scenario is further than this from the origin on any axis [m]."""
MAX_OBSTACLES = 1000
MAX_DRONES = 500
"""Most drones a scenario, and so every service, the dashboard and every tool, takes."""
MAX_FILE_BYTES = 1024 * 1024
"""A scenario file (or one stored in a recording) longer than this is refused unread."""


class ScenarioError(ValueError):
    """A scenario file that cannot be flown; the message names the file and the field."""


@dataclass(frozen=True)
class Obstacle:
    """A vertical pole: centre (x, y) [m, world], physical radius, APF and impedance radii [m]."""

    name: str
    center: tuple[float, float]
    radius: float
    r_apf: float
    r_imp: float


REPULSION_LAWS = ("paper", "goal_scaled")


@dataclass(frozen=True)
class PlannerParams:
    """APF gains (dimensionless), leader speed [m/s], goal threshold [m], publish rate [Hz] and the
    repulsion law: ``paper`` (the paper's eq. 3-4) or ``goal_scaled`` (Ge and Cui's law, which the
    authors' code uses; see services/planner/core.py)."""

    k_att: float = 1.0
    k_rep: float = 0.8
    speed: float = 0.4
    goal_threshold: float = 0.2
    rate_hz: float = 100.0
    repulsion: str = "paper"

    choices = {"repulsion": REPULSION_LAWS}
    bounds = {"k_att": (1e-3, 1e3), "k_rep": (1e-3, 1e3), "speed": (0.01, 3.0), "goal_threshold": (0.01, 10.0),
              "rate_hz": (10.0, 500.0)}

    def __post_init__(self) -> None:
        if self.repulsion not in REPULSION_LAWS:
            raise ValueError(f"repulsion must be one of {', '.join(REPULSION_LAWS)}, got {self.repulsion!r}")


@dataclass(frozen=True)
class ImpedanceParams:
    """Virtual link: mass [kg], damping [N s/m], stiffness [N/m] (the paper's values)."""

    mass: float = 1.9
    damping: float = 12.6
    stiffness: float = 20.88

    bounds = {"mass": (1e-3, 1e3), "damping": (1e-3, 1e4), "stiffness": (1e-3, 1e4)}


@dataclass(frozen=True)
class FollowerParams:
    """Leader-link force gain [N s/m] (force = -gain * leader velocity), setpoint speed cap [m/s],
    least and greatest drone-drone distance [m], how far the obstacle deflection grows with speed [s],
    setpoint acceleration cap [m/s^2] and the deceleration braking plans with before poles and drones
    [m/s^2] (services/follower/flyable.py: setpoints a quadrotor can fly).

    ``max_spread`` bounds the *setpoints*; the drones' tracking lag adds a few centimetres to it while a
    deflected drone moves fast (up to 0.1 m before setpoints were made flyable), so 1.35 m keeps the
    measured pairs within 1.5 m (docs/results.md)."""

    trail_gain: float = 4.0
    max_speed: float = 1.0
    min_separation: float = 0.25
    max_spread: float = 1.35
    deflection_lead_s: float = 0.25
    max_accel: float = 3.5
    brake_accel: float = 1.0

    bounds = {"trail_gain": (1e-3, 1e3), "max_speed": (0.01, 3.0), "min_separation": (1e-3, 5.0),
              "max_spread": (0.1, 100.0), "deflection_lead_s": (1e-3, 10.0), "max_accel": (0.1, 20.0),
              "brake_accel": (0.05, 20.0)}


@dataclass(frozen=True)
class MocapParams:
    """Simulated motion capture: frame rate [Hz], noise [m, 1 sigma per axis], latency [s], dropout
    probability per drone and frame, dropout length [frames], random seed."""

    rate_hz: float = 100.0
    noise_m: float = 0.0005
    latency_s: float = 0.005
    dropout_prob: float = 0.0
    dropout_burst: int = 1
    seed: int = 0

    bounds = {"rate_hz": (1.0, 1000.0), "noise_m": (0.0, 1.0), "latency_s": (0.0, 1.0), "dropout_prob": (0.0, 1.0),
              "dropout_burst": (1, 10_000), "seed": (0, 2**32 - 1)}

    def __post_init__(self) -> None:
        """The scenario's bounds hold however the parameters were made (a file, a flag, ``replace``)."""
        for name, (lo, hi) in self.bounds.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise ValueError(f"mocap {name} must be in [{_number(lo)}, {_number(hi)}], got {_number(value)}")
        if self.dropout_burst != int(self.dropout_burst) or self.seed != int(self.seed):
            raise ValueError("mocap dropout_burst and seed must be whole numbers")


@dataclass(frozen=True)
class Arena:
    """Geofence box: min and max corners (x, y, z) [m, world]."""

    min: tuple[float, float, float]
    max: tuple[float, float, float]


@dataclass(frozen=True)
class Formation:
    """Ring formation: radius [m] and rotation [deg]."""

    radius: float = 0.6
    rotation_deg: float = 0.0

    bounds = {"radius": (-50.0, 50.0), "rotation_deg": (-360.0, 360.0)}


@dataclass(frozen=True)
class Scenario:
    """One mission, validated."""

    name: str
    drone_ids: tuple[str, ...]
    altitude: float
    start: tuple[float, float]
    goal: tuple[float, float]
    formation: Formation
    obstacles: tuple[Obstacle, ...]
    arena: Arena
    planner: PlannerParams = field(default_factory=PlannerParams)
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)
    follower: FollowerParams = field(default_factory=FollowerParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    source: str = ""

    def with_repulsion(self, law: str) -> Scenario:
        """This scenario with the planner's repulsion law replaced (one of ``REPULSION_LAWS``)."""
        return dataclasses.replace(self, planner=dataclasses.replace(self.planner, repulsion=law))

    def slot_offsets(self) -> np.ndarray:
        """Formation offsets from the leader, shape (N, 3) [m, world]: slot i at angle
        a = 2*pi*i/N + rotation, offset (-R cos a, R sin a, 0)."""
        n = len(self.drone_ids)
        angles = 2 * np.pi * np.arange(n) / n + math.radians(self.formation.rotation_deg)
        r = self.formation.radius
        return np.stack([-r * np.cos(angles), r * np.sin(angles), np.zeros(n)], axis=1)

    def start_slots(self) -> np.ndarray:
        """Each drone's formation slot at the start, on the ground, shape (N, 3) [m, world]."""
        return self.slot_offsets() + np.array([*self.start, 0.0])

    def goal_slots(self) -> np.ndarray:
        """Each drone's formation slot at the goal, at flight altitude, shape (N, 3) [m, world]."""
        return self.slot_offsets() + np.array([*self.goal, self.altitude])

    def obstacle_array(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Obstacle centres (M, 2) [m], radii, r_apf and r_imp (M,) [m]."""
        if not self.obstacles:
            empty = np.zeros(0)
            return np.zeros((0, 2)), empty, empty, empty
        return (
            np.array([o.center for o in self.obstacles], dtype=float),
            np.array([o.radius for o in self.obstacles]),
            np.array([o.r_apf for o in self.obstacles]),
            np.array([o.r_imp for o in self.obstacles]),
        )


_TOP_KEYS = {"name", "drones", "altitude", "start", "goal", "formation", "obstacles", "arena",
             "planner", "impedance", "follower", "mocap", "description"}
_REQUIRED = ("name", "drones", "altitude", "start", "goal")


class _Reader:
    """Field-by-field checks that raise with the file name and the field path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {path}: {problem}")

    def number(self, path: str, value: Any, positive: bool = False, minimum: float | None = None,
               maximum: float = COORDINATE_LIMIT_M) -> float:
        """A finite number, positive if asked, within ``[minimum, maximum]`` (default ``±COORDINATE_LIMIT_M``)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"expected a finite number, got {_short(value)}")
        if isinstance(value, int) and abs(value) > 10**15:
            raise self.fail(path, f"number out of range, got {_short(value)}")
        if not math.isfinite(value):
            raise self.fail(path, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(path, f"must be positive, got {value!r}")
        lowest = -COORDINATE_LIMIT_M if minimum is None else minimum
        if value < lowest:
            raise self.fail(path, f"must be at least {lowest:g}, got {value!r}")
        if value > maximum:
            raise self.fail(path, f"must be at most {maximum:g}, got {value!r}")
        return float(value)

    def vector(self, path: str, value: Any, size: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(path, f"expected a list of {size} numbers, got {value!r}")
        return tuple(self.number(f"{path}[{i}]", x) for i, x in enumerate(value))

    def mapping(self, path: str, value: Any) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f"expected a mapping, got {type(value).__name__}")
        return value

    def choice(self, path: str, value: Any, allowed: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in allowed:
            raise self.fail(path, f"expected one of {', '.join(allowed)}, got {_short(value)}")
        return value

    def params(self, path: str, value: Any, cls: type, positive: bool = True) -> Any:
        """A mapping of parameters into dataclass ``cls``: numbers, or a name from ``cls.choices`` for
        the fields listed there; unknown keys are errors."""
        raw = self.mapping(path, value)
        known = {f for f in cls.__dataclass_fields__}
        choices: dict[str, tuple[str, ...]] = getattr(cls, "choices", {})
        bounds: dict[str, tuple[float, float]] = getattr(cls, "bounds", {})
        for key in raw:
            if key not in known:
                raise self.fail(f"{path}.{_key(key)}", f"unknown key (known: {', '.join(sorted(known))})")

        def read(k: str, v: Any) -> Any:
            if k in choices:
                return self.choice(f"{path}.{k}", v, choices[k])
            lo, hi = bounds.get(k, (None, COORDINATE_LIMIT_M))
            return self.number(f"{path}.{k}", v, positive=positive, minimum=lo, maximum=hi)

        return cls(**{k: read(k, v) for k, v in raw.items()})


def _number(value: float) -> str:
    """A bound or a value as a person writes it: ``1000``, ``0.5``, ``4294967295``."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a 400-digit number or a huge list stays one line)."""
    try:
        text = repr(value) if not isinstance(value, int) or abs(value) < 10**40 else "a number of more than 40 digits"
    except (ValueError, RecursionError):  # int too large for repr, or a self-referencing structure
        text = f"a {type(value).__name__}"
    return text if len(text) <= limit else text[:limit] + "..."


def _key(key: Any) -> str:
    """A mapping key as it appears in a field path, cut to 60 characters."""
    return key[:60] if isinstance(key, str) else _short(key)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate the scenario file at ``path``."""
    return scenario_from_text(read_limited(path, MAX_FILE_BYTES, ScenarioError, "a scenario"), str(path))


def scenario_from_text(data: bytes | str, source: str) -> Scenario:
    """Parse and validate scenario YAML from ``source`` (a file, or a recording's metadata): every problem,
    whatever it is, is a one-line :class:`ScenarioError`."""
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(f"{source}: longer than {MAX_FILE_BYTES} bytes, not a scenario")
    try:
        text = data.decode() if isinstance(data, bytes) else data
        raw = yaml.safe_load(text)
    except UnicodeDecodeError:
        raise ScenarioError(f"{source}: not UTF-8 text") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ScenarioError(f"{source}: not valid YAML{where}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: nested too deeply") from None
    try:
        return parse_scenario(raw, source)
    except ScenarioError:
        raise
    except RecursionError:
        raise ScenarioError(f"{source}: nested too deeply") from None
    except (ValueError, TypeError, OverflowError, MemoryError) as exc:  # anything a check above missed
        raise ScenarioError(f"{source}: {type(exc).__name__}: {_short(str(exc), 120)}") from None


def load_scenario_or_report(path: str | Path, prog: str) -> Scenario | None:
    """:func:`load_scenario`, or print the one-line problem as ``prog: ...`` and return None."""
    try:
        return load_scenario(path)
    except ScenarioError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return None


def parse_scenario(raw: Any, source: str = "<scenario>") -> Scenario:
    """Validate an already-parsed scenario mapping."""
    r = _Reader(source)
    raw = r.mapping("(top level)", raw)
    for key in raw:
        if key not in _TOP_KEYS:
            raise r.fail(_key(key), f"unknown top-level key (known: {', '.join(sorted(_TOP_KEYS))})")
    for key in _REQUIRED:
        if key not in raw:
            raise r.fail(key, "missing")

    name = raw["name"]
    if not isinstance(name, str) or not name or len(name) > 200:
        raise r.fail("name", f"expected a non-empty string of at most 200 characters, got {_short(name)}")
    drone_ids = _drone_ids(r, raw["drones"])
    altitude = r.number("altitude", raw["altitude"], positive=True, maximum=10.0)
    start = r.vector("start", raw["start"], 2)
    goal = r.vector("goal", raw["goal"], 2)

    formation = r.params("formation", raw.get("formation", {}), Formation, positive=False)
    if formation.radius <= 0:
        raise r.fail("formation.radius", f"must be positive, got {formation.radius}")

    obstacles = _obstacles(r, raw.get("obstacles", []) or [])
    planner = r.params("planner", raw.get("planner", {}), PlannerParams)
    impedance = r.params("impedance", raw.get("impedance", {}), ImpedanceParams)
    follower = r.params("follower", raw.get("follower", {}), FollowerParams)
    mocap = _mocap(r, raw.get("mocap", {}))

    for label, point in (("start", start), ("goal", goal)):
        for o in obstacles:
            if math.dist(point, o.center) <= o.radius + DRONE_RADIUS_M:
                raise r.fail(label, f"{list(point)} is inside obstacle {o.name!r}")
    arena = _arena(r, raw.get("arena"), start, goal, obstacles, formation.radius, altitude)
    return Scenario(name=name, drone_ids=drone_ids, altitude=altitude, start=start, goal=goal,
                    formation=formation, obstacles=obstacles, arena=arena, planner=planner,
                    impedance=impedance, follower=follower, mocap=mocap, source=source)


def _mocap(r: _Reader, value: Any) -> MocapParams:
    raw = r.mapping("mocap", value)
    known = {f for f in MocapParams.__dataclass_fields__}
    values: dict[str, Any] = {}
    for key, v in raw.items():
        if key not in known:
            raise r.fail(f"mocap.{_key(key)}", f"unknown key (known: {', '.join(sorted(known))})")
        lo, hi = MocapParams.bounds[key]
        number = r.number(f"mocap.{key}", v, minimum=lo, maximum=hi)
        if key in ("dropout_burst", "seed"):
            if number != int(number):
                raise r.fail(f"mocap.{key}", f"expected a whole number, got {v!r}")
            number = int(number)
        values[key] = number
    try:
        return MocapParams(**values)
    except ValueError as exc:
        raise r.fail("mocap", str(exc)) from None


def _drone_ids(r: _Reader, value: Any) -> tuple[str, ...]:
    if isinstance(value, bool):
        raise r.fail("drones", f"expected a count or a list of ids, got {value!r}")
    if isinstance(value, int):
        if not 1 <= value <= MAX_DRONES:
            raise r.fail("drones", f"count must be 1..{MAX_DRONES}, got {value}")
        return tuple(f"cf{i + 1}" for i in range(value))
    if isinstance(value, list) and 0 < len(value) <= MAX_DRONES:
        ids = []
        for i, item in enumerate(value):
            if not isinstance(item, str):
                raise r.fail(f"drones[{i}]", f"expected an id string, got {item!r}")
            try:
                ids.append(check_name("drone id", item))
            except ValueError as exc:
                raise r.fail(f"drones[{i}]", str(exc)) from None
        if len(set(ids)) != len(ids):
            raise r.fail("drones", "ids are not unique")
        return tuple(ids)
    raise r.fail("drones", f"expected a count or a non-empty list of ids, got {value!r}")


def _obstacles(r: _Reader, value: Any) -> tuple[Obstacle, ...]:
    if not isinstance(value, list):
        raise r.fail("obstacles", f"expected a list, got {type(value).__name__}")
    if len(value) > MAX_OBSTACLES:
        raise r.fail("obstacles", f"more than {MAX_OBSTACLES} obstacles")
    result: list[Obstacle] = []
    names: set[str] = set()
    for i, item in enumerate(value):
        path = f"obstacles[{i}]"
        item = r.mapping(path, item)
        for key in ("name", "center", "radius", "r_apf", "r_imp"):
            if key not in item:
                raise r.fail(f"{path}.{key}", "missing")
        extra = [k for k in item if k not in ("name", "center", "radius", "r_apf", "r_imp")]
        if extra:
            raise r.fail(f"{path}.{_key(extra[0])}", "unknown key")
        name = item["name"]
        try:
            check_name("obstacle name", name if isinstance(name, str) else "")
        except ValueError:
            raise r.fail(f"{path}.name", f"expected a name of letters, digits, '_' or '-', got {name!r}") from None
        if name in names:
            raise r.fail(f"{path}.name", f"duplicate obstacle name {name!r}")
        names.add(name)
        radius = r.number(f"{path}.radius", item["radius"], positive=True, maximum=100.0)
        r_apf = r.number(f"{path}.r_apf", item["r_apf"], positive=True, maximum=100.0)
        r_imp = r.number(f"{path}.r_imp", item["r_imp"], positive=True, maximum=100.0)
        if r_apf <= radius:
            raise r.fail(f"{path}.r_apf", f"must exceed the radius {radius}")
        if r_imp <= radius:
            raise r.fail(f"{path}.r_imp", f"must exceed the radius {radius}")
        result.append(Obstacle(name, r.vector(f"{path}.center", item["center"], 2), radius, r_apf, r_imp))
    return tuple(result)


def _arena(r: _Reader, value: Any, start: tuple[float, ...], goal: tuple[float, ...],
           obstacles: tuple[Obstacle, ...], formation_radius: float, altitude: float) -> Arena:
    if value is None:
        xy = np.array([start, goal, *[o.center for o in obstacles]])
        margin = formation_radius + 1.0
        lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
        return Arena((float(lo[0]), float(lo[1]), 0.0), (float(hi[0]), float(hi[1]), max(2.0, altitude + 1.0)))
    raw = r.mapping("arena", value)
    for key in raw:
        if key not in ("min", "max"):
            raise r.fail(f"arena.{_key(key)}", "unknown key (known: max, min)")
    for key in ("min", "max"):
        if key not in raw:
            raise r.fail(f"arena.{key}", "missing")
    lo, hi = r.vector("arena.min", raw["min"], 3), r.vector("arena.max", raw["max"], 3)
    if any(a >= b for a, b in zip(lo, hi, strict=True)):
        raise r.fail("arena", "min must be below max on every axis")
    if not lo[2] <= altitude <= hi[2]:
        raise r.fail("altitude", f"{altitude} m is outside the arena's z range")
    for label, point in (("start", start), ("goal", goal)):
        if not (lo[0] <= point[0] <= hi[0] and lo[1] <= point[1] <= hi[1]):
            raise r.fail(label, f"{list(point)} is outside the arena")
    return Arena(lo, hi)  # type: ignore[arg-type]
