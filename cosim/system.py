"""Set-up of a run: the scenario's FMUs loaded, checked against their model descriptions and
instantiated (the first of libcosim's two phases; the second, execution, is ``cosim.loop``).

Every mismatch between the scenario and the FMUs is a :class:`~cosim.scenario.ScenarioError`
naming the key, before any FMU is instantiated.
"""

from __future__ import annotations

from pathlib import Path

from .fmu import FMUError, FMUFile, FMULoadError, Slave
from .paths import default_fmu_dir, ensure_built
from .scenario import Scenario, ScenarioError

BUNDLED_FMUS = ("EMCController", "PIController", "DCMotor", "DiffDriveRobot")


class System:
    """The scenario's FMUs loaded, checked against their model descriptions, instantiated."""

    def __init__(self, scenario: Scenario, fmu_dir: Path | None = None, *, fmu_loader=None,
                 build: bool = True):
        """``fmu_loader(path) -> FMUFile`` supplies (cached) FMU files that this system then
        neither extracts nor deletes (sweeps load each FMU once per worker process);
        ``build = False`` never (re)builds the bundled FMUs."""
        self.scenario = scenario
        self.fmu_dir = Path(fmu_dir) if fmu_dir else default_fmu_dir(scenario.fmu_kind)
        self.fmu_loader = fmu_loader
        self.build = build
        self.rebuilt: list[str] = []
        self.files: dict[str, FMUFile] = {}
        self.slaves: dict[str, Slave] = {}
        try:
            self._load()
            self._check()
        except BaseException:
            self.close()
            raise

    def _fmu_path(self, spec) -> Path:
        if spec.fmu in BUNDLED_FMUS:
            return self.fmu_dir / f"{spec.fmu}.fmu"
        return Path(spec.fmu)

    def _load(self) -> None:
        bundled = sorted({i.fmu for i in self.scenario.instances if i.fmu in BUNDLED_FMUS})
        if bundled and self.build:
            self.rebuilt = ensure_built(self.fmu_dir, bundled, kind=self.scenario.fmu_kind)
        self.file_of: dict[str, FMUFile] = {}
        for spec in self.scenario.instances:
            path = self._fmu_path(spec)
            key = str(path.resolve())
            if key not in self.files:
                try:
                    self.files[key] = (self.fmu_loader or FMUFile)(path)
                except FMULoadError as exc:
                    raise ScenarioError(self.scenario.file, f"instances.{spec.name}.fmu", str(exc)) from None
            self.file_of[spec.name] = self.files[key]

    def variable(self, ref: str):
        inst, name = ref.split(".", 1)
        return self.file_of[inst].variables.get(name)

    def _check(self) -> None:
        sc = self.scenario
        err = lambda key, msg: ScenarioError(sc.file, key, msg)  # noqa: E731
        for spec in sc.instances:
            f = self.file_of[spec.name]
            for p, value in spec.parameters.items():
                v = f.variables.get(p)
                key = f"instances.{spec.name}.parameters.{p}"
                if v is None:
                    raise err(key, f"{f.path.name} has no variable {p!r}")
                if v.causality != "parameter":
                    raise err(key, f"{p!r} is an {v.causality}, not a parameter")
                if v.type == "Boolean" and not isinstance(value, bool):
                    raise err(key, f"{p!r} is Boolean: expected true or false, got {value!r}")
                if v.type == "Integer" and (isinstance(value, bool) or not isinstance(value, int)):
                    raise err(key, f"{p!r} is Integer: expected an integer, got {value!r}")
                if v.type == "Real" and isinstance(value, bool):
                    raise err(key, f"{p!r} is Real: expected a number, got {value!r}")
            if spec.substep_flag:
                v = f.variables.get(spec.substep_flag)
                if v is None or v.causality != "input" or v.type != "Boolean":
                    raise err(f"instances.{spec.name}.substep_flag",
                              f"{spec.substep_flag!r}: expected a Boolean input of {f.path.name}")
        for k, c in enumerate(sc.connections):
            src, dst = self.variable(c.src), self.variable(c.dst)
            key = f"connections[{k}]"
            if src is None:
                raise err(key + ".from", f"{c.src}: no such variable in {self._file_name(c.src)}")
            if dst is None:
                raise err(key + ".to", f"{c.dst}: no such variable in {self._file_name(c.dst)}")
            if src.causality != "output":
                raise err(key + ".from", f"{c.src} is an {src.causality}, expected an output")
            if dst.causality != "input":
                raise err(key + ".to", f"{c.dst} is an {dst.causality}, expected an input")
            if src.type != dst.type:
                raise err(key, f"type mismatch: {c.src} is {src.type}, {c.dst} is {dst.type}")
            if c.valid:
                v = self.variable(c.valid)
                if v is None or v.causality != "input" or v.type != "Boolean":
                    raise err(key + ".valid", f"{c.valid}: expected a Boolean input")
            if c.link == "actuator" and c.src.split(".")[0] == c.dst.split(".")[0]:
                raise err(key, "an actuator link must join two instances")
        for k, s in enumerate(sc.signals):
            for target in s.targets:
                v = self.variable(target)
                if v is None or v.causality != "input" or v.type != "Real":
                    raise err(f"signals[{k}].to", f"{target}: expected a Real input")
        refs = [("output.record", r) for r in sc.record] + [("output.xy", r) for r in sc.plots["xy"]]
        m = sc.metrics
        refs += [("metrics.tracking", r) for pair in m.tracking for r in pair]
        refs += [("metrics.model_error", r) for r in m.model_error]
        refs += [("metrics.command", r) for r in m.command]
        for key, r in refs:
            if self.variable(r) is None:
                raise err(key, f"{r}: no such variable in {self._file_name(r)}")

    def _file_name(self, ref: str) -> str:
        return self.file_of[ref.split(".", 1)[0]].path.name

    def instantiate(self, start_time: float) -> None:
        for spec in self.scenario.instances:
            slave = Slave(self.file_of[spec.name], spec.name)
            self.slaves[spec.name] = slave
            slave.setup(start_time)
            slave.enter_initialization()
            if spec.parameters:
                slave.set(dict(spec.parameters))
            slave.exit_initialization()

    def close(self) -> None:
        for slave in self.slaves.values():
            try:
                slave.free()
            except FMUError:
                pass
        self.slaves.clear()
        if self.fmu_loader is None:
            for f in self.files.values():
                f.close()
        self.files.clear()
