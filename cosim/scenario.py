"""Scenario files (TOML): which FMUs, instances, parameters, connections, reference signals,
timing and network model, duration, seed, metrics and outputs -- validated before anything runs.

Every problem is reported as ``<file>: <key>: <problem>``. Any value can be overridden by its
dotted path (``timing.max=0.15``, ``instances.ctrl.parameters.exact_discretization=true``).
See ``cosim/scenarios/*.toml`` for complete examples and the README for the reference.
"""

from __future__ import annotations

import copy
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

BUNDLED_DIR = Path(__file__).resolve().parent / "scenarios"
ORDERINGS = ("gauss-seidel", "jacobi")
FMU_KINDS = ("python", "native")   # which kind of the bundled FMUs the master loads
RESULT_FORMATS = ("csv", "npy", "csv+npy")
ROLES = ("controller", "plant")
LINKS = ("sensor", "actuator")
_MISSING = object()


class ScenarioError(ValueError):
    """A scenario that cannot be run: names the file, the key and the problem."""

    def __init__(self, file: str | Path, key: str, problem: str):
        self.file, self.key, self.problem = str(file), key, problem
        super().__init__(f"{file}: {key}: {problem}" if key else f"{file}: {problem}")


class Table:
    """A TOML table read with type checks; :meth:`done` rejects keys nobody asked for."""

    def __init__(self, data: Any, path: str, file: str):
        if not isinstance(data, dict):
            raise ScenarioError(file, path, f"expected a table, got {_kind(data)}")
        self.data, self.path, self.file = data, path, file
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, problem: str) -> ScenarioError:
        return ScenarioError(self.file, self.key(name), problem)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self.used.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "missing (required)")
        return default

    def number(self, name: str, default: Any = _MISSING, *, positive: bool = False,
               non_negative: bool = False, negative: bool = False, maximum: float | None = None) -> float:
        value = self.raw(name, default)
        if value is None:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"expected a number, got {_kind(value)} {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(name, f"expected a finite number, got {value!r}")
        if positive and x <= 0:
            raise self.error(name, f"expected a number > 0, got {value!r}")
        if non_negative and x < 0:
            raise self.error(name, f"expected a number >= 0, got {value!r}")
        if negative and x >= 0:
            raise self.error(name, f"expected a number < 0, got {value!r}")
        if maximum is not None and x > maximum:
            raise self.error(name, f"expected a number <= {maximum}, got {value!r}")
        return x

    def probability(self, name: str, default: Any = _MISSING) -> float:
        return self.number(name, default, non_negative=True, maximum=1.0)

    def integer(self, name: str, default: Any = _MISSING) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {_kind(value)} {value!r}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {_kind(value)} {value!r}")
        return value

    def string(self, name: str, default: Any = _MISSING, *, choices: tuple[str, ...] | None = None):
        value = self.raw(name, default)
        if value is None:
            return value
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {_kind(value)} {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"expected one of {', '.join(choices)}; got {value!r}")
        return value

    def array(self, name: str, default: Any = _MISSING) -> list:
        value = self.raw(name, default)
        if not isinstance(value, list):
            raise self.error(name, f"expected an array, got {_kind(value)} {value!r}")
        return value

    def table(self, name: str, default: Any = _MISSING) -> "Table":
        value = self.raw(name, default)
        return Table(value, self.key(name), self.file)

    def done(self) -> None:
        unknown = [k for k in self.data if k not in self.used]
        if unknown:
            known = ", ".join(sorted(self.used)) or "none"
            raise self.error(unknown[0], f"unknown key (known here: {known})")


def _kind(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


# ---------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class InstanceSpec:
    name: str
    fmu: str                 # a bundled FMU name (EMCController, ...) or a path to a .fmu
    role: str                # 'controller' (sample-and-hold) or 'plant'
    parameters: dict
    substep_flag: str | None  # Boolean input set false on sub-steps inserted by actuation delays


@dataclass(frozen=True)
class ConnectionSpec:
    src: str                 # 'instance.variable' (an output)
    dst: str                 # 'instance.variable' (an input)
    link: str | None         # None (ideal), 'sensor' or 'actuator'
    valid: str | None        # Boolean input told whether a sensor packet arrived


@dataclass(frozen=True)
class LossSpec:
    kind: str = "none"       # none | bernoulli | gilbert_elliott
    p: float = 0.0           # bernoulli: loss probability
    p_gb: float = 0.0        # gilbert_elliott: P(good -> bad) per packet
    p_bg: float = 1.0        # P(bad -> good) per packet
    loss_good: float = 0.0   # loss probability in the good state
    loss_bad: float = 1.0    # loss probability in the bad state
    outages: tuple = ()      # (start, end) windows in which every packet is lost, s


@dataclass(frozen=True)
class DelaySpec:
    kind: str = "none"       # none | fixed | uniform
    value: float = 0.0
    min: float = 0.0
    max: float = 0.0


@dataclass(frozen=True)
class LinkSpec:
    loss: LossSpec = field(default_factory=LossSpec)
    delay: DelaySpec = field(default_factory=DelaySpec)


@dataclass(frozen=True)
class TimingSpec:
    kind: str                # fixed | uniform | replay
    step: float | None = None
    min: float | None = None
    max: float | None = None
    file: Path | None = None
    column: int = 0


@dataclass(frozen=True)
class SignalSpec:
    kind: str                # constant | steps | first_order | csv | path
    targets: tuple[str, ...]
    options: dict


@dataclass(frozen=True)
class MetricsSpec:
    tracking: tuple[tuple[str, str], ...] = ()   # (reference, output) pairs
    model_error: tuple[str, ...] = ()
    command: tuple[str, ...] = ()
    start: float = 0.0
    encoder_resolution: float = 0.0


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    file: Path
    duration: float
    seed: int
    ordering: str
    timing: TimingSpec
    instances: tuple[InstanceSpec, ...]
    connections: tuple[ConnectionSpec, ...]
    signals: tuple[SignalSpec, ...]
    network: dict[str, LinkSpec]
    metrics: MetricsSpec
    record: tuple[str, ...]
    plots: dict
    raw: dict                # the validated data, overrides applied
    fmu_kind: str = "python"  # the bundled FMUs: 'python' (pythonfmu) or 'native' (C)
    results: dict = field(default_factory=lambda: {"every": 1, "formats": ("csv",), "variables": None})

    def instance(self, name: str) -> InstanceSpec:
        for inst in self.instances:
            if inst.name == name:
                return inst
        raise KeyError(name)


# ---------------------------------------------------------------------------- loading
def bundled() -> dict[str, Path]:
    """Bundled scenario names -> files."""
    return {p.stem: p for p in sorted(BUNDLED_DIR.glob("*.toml"))}


def resolve(name_or_path: str | Path) -> Path:
    """A bundled scenario name or a path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(path, "", "no such scenario file")
        return path
    found = bundled().get(str(name_or_path))
    if found is None:
        names = ", ".join(bundled()) or "none"
        raise ScenarioError(name_or_path, "", f"no bundled scenario of that name (bundled: {names})")
    return found


def parse_override(text: str) -> tuple[str, Any]:
    """``key.path=value``; the value is read as TOML (``0.15``, ``true``, ``"x"``, ``[1, 2]``),
    or taken as a plain string if it is not valid TOML."""
    if "=" not in text:
        raise ScenarioError("--set", text, "expected key=value")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError("--set", text, "empty key")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key, parsed


def apply_override(data: dict, key: str, value: Any, file: str = "--set") -> None:
    """Set ``value`` at dotted ``key`` in ``data``; a component matching an existing key that
    itself contains dots (``left.tau_m``) is matched whole."""
    parts = key.split(".")
    node: Any = data
    i = 0
    while i < len(parts):
        if isinstance(node, list):
            try:
                index = int(parts[i])
                node[index]
            except (ValueError, IndexError):
                raise ScenarioError(file, key, f"{parts[i]!r} is not an index of an array of"
                                               f" {len(node)}") from None
            if i == len(parts) - 1:
                node[index] = value
                return
            node, i = node[index], i + 1
            continue
        if not isinstance(node, dict):
            raise ScenarioError(file, key, f"{'.'.join(parts[:i])} is not a table")
        match = None
        for j in range(len(parts), i, -1):
            if ".".join(parts[i:j]) in node:
                match = j
                break
        if match is None:
            if i == len(parts) - 1:
                node[parts[i]] = value
                return
            node = node.setdefault(parts[i], {})
            i += 1
            continue
        name = ".".join(parts[i:match])
        if match == len(parts):
            node[name] = value
            return
        node, i = node[name], match


_PARSED: dict[tuple[str, str], dict] = {}      # (path, text) -> parsed TOML


def _parse(path: Path) -> dict:
    """The file's TOML, parsed once per content (a sweep loads its scenario once a point)."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(path, "", f"cannot be read: {exc}") from None
    key = (str(path), text)
    if key not in _PARSED:
        try:
            parsed = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(path, "", f"not valid TOML: {exc}") from None
        if len(_PARSED) > 64:
            _PARSED.clear()
        _PARSED[key] = parsed
    try:                         # scenarios hold plain TOML values: a JSON round trip copies
        return json.loads(json.dumps(_PARSED[key]))       # them several times faster
    except (TypeError, ValueError):                        # (dates, say)
        return copy.deepcopy(_PARSED[key])


def load(name_or_path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read, override and validate a scenario."""
    path = resolve(name_or_path)
    data = _parse(path)
    for text in overrides:
        apply_override(data, *parse_override(text))
    return validate(data, path)


def validate(data: dict, path: Path) -> Scenario:
    file = str(path)
    top = Table(data, "", file)
    name = top.string("name", path.stem)
    description = top.string("description", "")
    duration = top.number("duration", positive=True)
    seed = top.integer("seed")
    if seed < 0:
        raise top.error("seed", f"expected an integer >= 0, got {seed}")
    master = top.table("master", {})
    ordering = master.string("ordering", "gauss-seidel", choices=ORDERINGS)
    fmu_kind = master.string("fmu_kind", "python", choices=FMU_KINDS)
    master.done()
    timing = _timing(top.table("timing"), path)
    instances = _instances(top.table("instances"), path)
    names = {i.name for i in instances}
    connections = tuple(_connection(Table(c, f"connections[{k}]", file), names)
                        for k, c in enumerate(top.array("connections", [])))
    signals = tuple(_signal(Table(s, f"signals[{k}]", file), names, path)
                    for k, s in enumerate(top.array("signals", [])))
    network_table = top.table("network", {})
    network = {link: _link(network_table.table(link, {})) for link in LINKS}
    network_table.done()
    metrics = _metrics(top.table("metrics", {}), names)
    output = top.table("output", {})
    record = tuple(_ref(output, "record", r, names) for r in output.array("record", []))
    plots = {"enabled": output.boolean("plots", True),
             "xy": tuple(_ref(output, "xy", r, names) for r in output.array("xy", []))}
    every = output.integer("every", 1)
    if every < 1:
        raise output.error("every", f"expected an integer >= 1 (record every k-th point), got {every}")
    fmt = output.string("format", "csv", choices=RESULT_FORMATS)
    chosen = [_ref(output, "variables", r, names) for r in output.array("variables", [])]
    results = {"every": every, "formats": tuple(fmt.split("+")), "variables": tuple(chosen) or None}
    output.done()
    top.done()
    driven: dict[str, str] = {}
    for k, c in enumerate(connections):
        for target in (c.dst,) + ((c.valid,) if c.valid else ()):
            if target in driven:
                raise ScenarioError(file, f"connections[{k}]", f"{target} is already driven by {driven[target]}")
            driven[target] = f"connections[{k}]"
    for k, s in enumerate(signals):
        for target in s.targets:
            if target in driven:
                raise ScenarioError(file, f"signals[{k}]", f"{target} is already driven by {driven[target]}")
            driven[target] = f"signals[{k}]"
    return Scenario(name, description, path, duration, seed, ordering, timing, instances,
                    connections, signals, network, metrics, record, plots, copy.deepcopy(data),
                    fmu_kind, results)


def _ref(table: Table, key: str, value: Any, names: set[str]) -> str:
    if not isinstance(value, str) or "." not in value:
        raise table.error(key, f"expected 'instance.variable', got {value!r}")
    inst = value.split(".", 1)[0]
    if inst not in names:
        raise table.error(key, f"{value!r}: no instance {inst!r} (instances: {', '.join(sorted(names))})")
    return value


def _timing(t: Table, path: Path) -> TimingSpec:
    """Keys of every kind are known (so ``--set timing.kind=fixed`` works on a uniform
    scenario); those of the chosen kind are required and checked."""
    kind = t.string("kind", choices=("fixed", "uniform", "replay"))
    known = {"step", "min", "max", "file", "column"}
    if kind == "fixed":
        spec = TimingSpec(kind, step=t.number("step", positive=True))
    elif kind == "uniform":
        lo, hi = t.number("min", positive=True), t.number("max", positive=True)
        if hi < lo:
            raise t.error("max", f"expected >= timing.min = {lo}, got {hi}")
        spec = TimingSpec(kind, min=lo, max=hi)
    else:
        file = Path(t.string("file"))
        file = file if file.is_absolute() else path.parent / file
        column = t.integer("column", 0)
        if column < 0:
            raise t.error("column", f"expected an integer >= 0, got {column}")
        spec = TimingSpec(kind, file=file, column=column)
    t.used |= known & set(t.data)
    t.done()
    return spec


def _instances(t: Table, path: Path) -> tuple[InstanceSpec, ...]:
    if not t.data:
        raise ScenarioError(t.file, "instances", "expected at least one instance")
    out = []
    for name in list(t.data):
        if not name.isidentifier():
            raise t.error(name, "an instance name must be an identifier (letters, digits, _)")
        i = t.table(name)
        fmu = i.string("fmu")
        if fmu.endswith(".fmu") and not Path(fmu).is_absolute():
            fmu = str(path.parent / fmu)
        role = i.string("role", choices=ROLES)
        params = i.table("parameters", {})
        for key, value in params.data.items():
            params.used.add(key)
            if not isinstance(value, (bool, int, float)):
                raise params.error(key, f"expected a number or boolean, got {_kind(value)} {value!r}")
        flag = i.string("substep_flag", None)
        i.done()
        out.append(InstanceSpec(name, fmu, role, dict(params.data), flag))
    return tuple(out)


def _connection(c: Table, names: set[str]) -> ConnectionSpec:
    src = _ref(c, "from", c.raw("from"), names)
    dst = _ref(c, "to", c.raw("to"), names)
    link = c.string("link", None, choices=LINKS)
    valid = c.raw("valid", None)
    if valid is not None:
        valid = _ref(c, "valid", valid, names)
        if link != "sensor":
            raise c.error("valid", "only a sensor link can signal lost packets")
    c.done()
    return ConnectionSpec(src, dst, link, valid)


_SIGNAL_KINDS = ("constant", "steps", "first_order", "csv", "path")


def _steps(t: Table, key: str = "steps") -> tuple[tuple[float, float], ...]:
    rows = t.array(key)
    if not rows:
        raise t.error(key, "expected at least one [time, value] pair")
    out = []
    for k, row in enumerate(rows):
        if (not isinstance(row, list) or len(row) != 2
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in row)
                or not all(math.isfinite(x) for x in row)):
            raise t.error(f"{key}[{k}]", f"expected [time s, value], got {row!r}")
        if out and row[0] <= out[-1][0]:
            raise t.error(f"{key}[{k}]", f"times must increase: {row[0]} after {out[-1][0]}")
        out.append((float(row[0]), float(row[1])))
    return tuple(out)


def _signal(s: Table, names: set[str], path: Path) -> SignalSpec:
    kind = s.string("kind", choices=_SIGNAL_KINDS)
    if kind == "path":
        targets = s.array("to")
        if len(targets) != 2:
            raise s.error("to", f"expected [left target, right target], got {targets!r}")
        targets = tuple(_ref(s, "to", x, names) for x in targets)
    else:
        targets = (_ref(s, "to", s.raw("to"), names),)
    options: dict[str, Any] = {}
    if kind == "constant":
        options["value"] = s.number("value")
    elif kind in ("steps", "first_order"):
        options["steps"] = _steps(s)
        if kind == "first_order":
            options["mu"] = s.number("mu", negative=True)
            options["y0"] = s.number("y0", 0.0)
    elif kind == "csv":
        file = Path(s.string("file"))
        options["file"] = file if file.is_absolute() else path.parent / file
        options["time_column"] = s.integer("time_column", 0)
        options["value_column"] = s.integer("value_column", 1)
        options["interpolation"] = s.string("interpolation", "hold", choices=("hold", "linear"))
    else:  # path
        options["wheel_radius"] = s.number("wheel_radius", positive=True)
        options["track"] = s.number("track", positive=True)
        rows = s.array("segments")
        segs = []
        for k, row in enumerate(rows):
            if (not isinstance(row, list) or len(row) != 3
                    or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in row)):
                raise s.error(f"segments[{k}]", f"expected [start s, v m/s, yaw rate rad/s], got {row!r}")
            if segs and row[0] <= segs[-1][0]:
                raise s.error(f"segments[{k}]", f"start times must increase: {row[0]} after {segs[-1][0]}")
            segs.append(tuple(float(x) for x in row))
        if not segs:
            raise s.error("segments", "expected at least one segment")
        options["segments"] = tuple(segs)
        options["mu"] = s.number("mu", None, negative=True)
    s.done()
    return SignalSpec(kind, targets, options)


def _link(t: Table) -> LinkSpec:
    loss_t = t.table("loss", {})
    kind = loss_t.string("kind", "none", choices=("none", "bernoulli", "gilbert_elliott"))
    if kind == "bernoulli":
        loss = LossSpec(kind, p=loss_t.probability("p"))
    elif kind == "gilbert_elliott":
        loss = LossSpec(kind, p_gb=loss_t.probability("p_gb"), p_bg=loss_t.probability("p_bg"),
                        loss_good=loss_t.probability("loss_good", 0.0),
                        loss_bad=loss_t.probability("loss_bad", 1.0))
        if loss.p_gb + loss.p_bg == 0.0:
            raise loss_t.error("p_bg", "p_gb and p_bg cannot both be 0")
    else:
        loss = LossSpec()
    outages = []
    for k, w in enumerate(loss_t.array("outages", [])):
        if (not isinstance(w, list) or len(w) != 2
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in w) or w[1] <= w[0]):
            raise loss_t.error(f"outages[{k}]", f"expected [start s, end s] with end > start, got {w!r}")
        outages.append((float(w[0]), float(w[1])))
    loss = LossSpec(**{**loss.__dict__, "outages": tuple(outages)})
    loss_t.used |= {"p", "p_gb", "p_bg", "loss_good", "loss_bad"} & set(loss_t.data)
    loss_t.done()
    delay_t = t.table("delay", {})
    dkind = delay_t.string("kind", "none", choices=("none", "fixed", "uniform"))
    if dkind == "fixed":
        delay = DelaySpec(dkind, value=delay_t.number("value", non_negative=True))
    elif dkind == "uniform":
        lo, hi = delay_t.number("min", non_negative=True), delay_t.number("max", non_negative=True)
        if hi < lo:
            raise delay_t.error("max", f"expected >= min = {lo}, got {hi}")
        delay = DelaySpec(dkind, min=lo, max=hi)
    else:
        delay = DelaySpec()
    delay_t.used |= {"value", "min", "max"} & set(delay_t.data)
    delay_t.done()
    t.done()
    return LinkSpec(loss, delay)


def _metrics(t: Table, names: set[str]) -> MetricsSpec:
    pairs = []
    for k, pair in enumerate(t.array("tracking", [])):
        if not isinstance(pair, list) or len(pair) != 2:
            raise t.error(f"tracking[{k}]", f"expected [reference, output], got {pair!r}")
        pairs.append((_ref(t, "tracking", pair[0], names), _ref(t, "tracking", pair[1], names)))
    spec = MetricsSpec(
        tracking=tuple(pairs),
        model_error=tuple(_ref(t, "model_error", x, names) for x in t.array("model_error", [])),
        command=tuple(_ref(t, "command", x, names) for x in t.array("command", [])),
        start=t.number("start", 0.0, non_negative=True),
        encoder_resolution=t.number("encoder_resolution", 0.8726, non_negative=True),
    )
    t.done()
    return spec
