"""A thin layer over fmpy's FMU2Slave: load and extract an FMU safely, instantiate it with its
log captured, and check every FMI status in one place.

Every failing call raises :class:`FMUError` naming the instance, the FMI call, the simulation
time and the status, with the FMU's own error messages. fmpy raises for any status worse than
fmi2Warning; warnings are kept in the log.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from collections import deque
from ctypes import byref, c_double, c_int, c_uint
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from fmpy import calloc, free, platform, read_model_description, sharedLibraryExtension
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


def status_name(status: int) -> str:
    return f"fmi2{STATUS[status].capitalize()}" if 0 <= status < len(STATUS) else f"status {status}"


class FMUError(RuntimeError):
    """An FMI call failed: ``instance``, ``call``, ``time`` (s), ``status``, ``messages``."""

    def __init__(self, instance: str, call: str, time: float | None, status: int | None,
                 messages: list[str] | None = None, detail: str = ""):
        self.instance, self.call, self.time, self.status = instance, call, time, status
        self.messages = list(messages or [])
        when = "" if time is None else f" at t = {time:.9g} s"
        what = status_name(status) if status is not None else detail
        text = f"FMU '{instance}': {call}{when} returned {what}"
        if self.messages:
            text += "\n  " + "\n  ".join(m.strip() for m in self.messages[-5:])
        super().__init__(text)


class FMULoadError(ValueError):
    """An FMU file cannot be used: missing, not a zip, no co-simulation, no binary..."""


@dataclass(frozen=True)
class Variable:
    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    unit: str | None
    start: object


def _typed_start(v):
    """fmpy gives start values as the XML's strings: convert them to the variable's type."""
    if v.start is None:
        return None
    try:
        if v.type == "Real":
            return float(v.start)
        if v.type in ("Integer", "Enumeration"):
            return int(v.start)
        if v.type == "Boolean":
            return str(v.start).strip().lower() in ("true", "1")
    except ValueError:
        raise FMULoadError(f"variable {v.name}: start value {v.start!r} is not a {v.type}") from None
    return v.start


def _safe_extract(path: Path, target: Path) -> None:
    """Extract the zip ``path`` into ``target``, refusing entries that would land outside it."""
    root = target.resolve()
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            name = info.filename
            pure = PurePosixPath(name)
            if "\\" in name or pure.is_absolute() or ":" in name or ".." in pure.parts:
                raise FMULoadError(f"{path}: entry {name!r} would be extracted outside its folder")
            dest = (root / name).resolve()
            if root not in dest.parents and dest != root:
                raise FMULoadError(f"{path}: entry {name!r} would be extracted outside its folder")
        zf.extractall(root)


class FMUFile:
    """One .fmu: its model description, extracted once to a private temporary folder.

    Use as a context manager, or call :meth:`close` to delete the folder.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise FMULoadError(f"{self.path}: no such FMU file")
        if not zipfile.is_zipfile(self.path):
            raise FMULoadError(f"{self.path}: not an FMU (not a zip archive)")
        try:
            self.description = read_model_description(str(self.path), validate=False)
        except Exception as exc:  # fmpy raises bare Exception subclasses of many kinds
            raise FMULoadError(f"{self.path}: unreadable modelDescription.xml: {exc}") from None
        if self.description.fmiVersion != "2.0":
            raise FMULoadError(f"{self.path}: FMI version {self.description.fmiVersion!r}:"
                               " expected 2.0")
        cs = self.description.coSimulation
        if cs is None:
            raise FMULoadError(f"{self.path}: no CoSimulation interface (Model Exchange only?)")
        self.model_identifier = cs.modelIdentifier
        self.guid = self.description.guid
        self.variables = {v.name: Variable(v.name, v.valueReference, v.type, v.causality,
                                           v.variability, v.unit, _typed_start(v))
                          for v in self.description.modelVariables}
        binary = f"binaries/{platform}/{self.model_identifier}{sharedLibraryExtension}"
        with zipfile.ZipFile(self.path) as zf:
            if binary not in zf.namelist():
                raise FMULoadError(f"{self.path}: no binary for this platform ({binary})")
        self.unzip_dir = Path(tempfile.mkdtemp(prefix=f"fmu_{self.model_identifier}_"))
        try:
            _safe_extract(self.path, self.unzip_dir)
        except BaseException:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
            raise

    @property
    def name(self) -> str:
        return self.description.modelName

    def variable(self, name: str) -> Variable:
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.path.name}: no variable {name!r}") from None

    def close(self) -> None:
        shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass(frozen=True)
class LogRecord:
    instance: str
    status: int
    category: str
    message: str


class FMU2SlaveCached(FMU2Slave):
    """fmpy's FMU2Slave, its FMI function prototypes worked out once per process.

    fmpy derives the ctypes argument and result types of every FMI function from its own
    method annotations with ``inspect.signature`` each time a slave is made: ~3.5 ms per
    instance, half the fixed cost of a short run in a sweep. The types depend on nothing but
    fmpy, so they are derived once and then only attached to each new library's functions.
    """

    _prototypes: dict | None = None   # (fmpy picks the FMI version from the class name: FMU2...)

    def _loadFunctions(self) -> None:
        protos = FMU2SlaveCached._prototypes
        if protos is None:
            super()._loadFunctions()
            FMU2SlaveCached._prototypes = {n: (f.argnames, f.argtypes, f.restype)
                                      for n, f in self._functions.items()}
            return
        for name, (argnames, argtypes, restype) in protos.items():
            f = getattr(self.dll, name)
            f.argnames, f.argtypes, f.restype = argnames, argtypes, restype
            self._functions[name] = f


class Slave:
    """One instance of a co-simulation FMU. Every call is checked; failures raise FMUError."""

    MAX_LOG = 1000

    def __init__(self, fmu: FMUFile, instance_name: str, *, logging_on: bool = True):
        self.fmu = fmu
        self.name = instance_name
        self.log: deque[LogRecord] = deque(maxlen=self.MAX_LOG)
        self.n_logged = 0
        self.time: float | None = None
        self._callbacks = self._make_callbacks()
        self._slave = FMU2SlaveCached(guid=fmu.guid, unzipDirectory=str(fmu.unzip_dir),
                                modelIdentifier=fmu.model_identifier, instanceName=instance_name)
        self._instantiated = False
        self.fatal = False      # after fmi2Fatal the instance must not be called again
        self._check("fmi2Instantiate", lambda: self._slave.instantiate(
            callbacks=self._callbacks, loggingOn=logging_on))
        self._instantiated = True

    def _make_callbacks(self):
        from fmpy.logging import addLoggerProxy

        def logger(env, instance, status, category, message):
            self.n_logged += 1
            self.log.append(LogRecord((instance or b"").decode(errors="replace"), status,
                                      (category or b"").decode(errors="replace"),
                                      (message or b"").decode(errors="replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._logger_ref = logger  # the ctypes callback must outlive the instance
        return cb

    def since(self, mark: int) -> list[LogRecord]:
        """Records logged after ``n_logged`` was ``mark`` (as far as the log still holds)."""
        new = self.n_logged - mark
        return list(self.log)[-new:] if new > 0 else []

    def errors_since(self, mark: int) -> list[str]:
        return [r.message for r in self.since(mark) if r.status >= 3]

    def failure(self, exc: FMICallException, time: float | None, mark: int | None = None) -> FMUError:
        """The typed error for a failed raw fmpy call (the master's fast path calls fmpy
        directly and converts here, in one place), with the messages logged since ``mark``."""
        if exc.status >= 4:
            self.fatal = True
        records = self.since(mark) if mark is not None else list(self.log)[-5:]
        return FMUError(self.name, exc.function, time, exc.status, [r.message for r in records])

    def _check(self, call: str, fn, *, time: float | None = None):
        n_before = len(self.log)
        try:
            return fn()
        except FMICallException as exc:
            new = list(self.log)[n_before:] if len(self.log) >= n_before else list(self.log)
            if exc.status >= 4:
                self.fatal = True
            raise FMUError(self.name, call, time, exc.status, [r.message for r in new]) from None
        except Exception as exc:  # fmpy raises plain Exception for some failures
            text = str(exc)
            text = text if len(text) <= 300 else text[:300] + "..."
            raise FMUError(self.name, call, time, None, [r.message for r in self.log][-3:],
                           detail=f"an exception: {type(exc).__name__}: {text}") from None

    # -------------------------------------------------------------- life cycle
    def setup(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        self._check("fmi2SetupExperiment",
                    lambda: self._slave.setupExperiment(startTime=start_time, stopTime=stop_time),
                    time=start_time)
        self.time = start_time

    def enter_initialization(self) -> None:
        self._check("fmi2EnterInitializationMode", self._slave.enterInitializationMode, time=self.time)

    def exit_initialization(self) -> None:
        n = len(self.log)
        self._check("fmi2ExitInitializationMode", self._slave.exitInitializationMode, time=self.time)
        errors = [r.message for r in list(self.log)[n:] if r.status >= 3]
        if errors:  # a pythonfmu FMU without the status shim returns OK; its log says it
            raise FMUError(self.name, "fmi2ExitInitializationMode", self.time, 3, errors)

    def do_step(self, t: float, h: float) -> None:
        self._check("fmi2DoStep", lambda: self._slave.doStep(t, h), time=t)
        self.time = t + h

    def reset(self) -> None:
        self._check("fmi2Reset", self._slave.reset, time=self.time)
        self.time = None

    def terminate(self) -> None:
        self._check("fmi2Terminate", self._slave.terminate, time=self.time)

    def free(self) -> None:
        """Free the instance. After fmi2Fatal it is abandoned instead: the standard forbids any
        further call, and pythonfmu's wrapper can crash the host on one."""
        if self._instantiated:
            self._instantiated = False
            if not self.fatal:
                self._check("fmi2FreeInstance", self._slave.freeInstance)

    # -------------------------------------------------------------- values
    def get_real(self, vrs: list[int]) -> list[float]:
        return self._check("fmi2GetReal", lambda: self._slave.getReal(vrs), time=self.time)

    def get_integer(self, vrs: list[int]) -> list[int]:
        return self._check("fmi2GetInteger", lambda: self._slave.getInteger(vrs), time=self.time)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return self._check("fmi2GetBoolean", lambda: self._slave.getBoolean(vrs), time=self.time)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._check("fmi2SetReal", lambda: self._slave.setReal(vrs, values), time=self.time)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._check("fmi2SetInteger", lambda: self._slave.setInteger(vrs, values), time=self.time)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._check("fmi2SetBoolean", lambda: self._slave.setBoolean(vrs, values), time=self.time)

    def get(self, names: list[str]) -> dict[str, object]:
        """Values by variable name (any type)."""
        out = {}
        by_type: dict[str, list[Variable]] = {}
        for n in names:
            v = self.fmu.variable(n)
            by_type.setdefault(v.type, []).append(v)
        for typ, vs in by_type.items():
            getter = {"Real": self.get_real, "Integer": self.get_integer,
                      "Boolean": self.get_boolean}.get(typ)
            if getter is None:
                raise TypeError(f"{self.name}: cannot get {typ} variables ({vs[0].name})")
            for v, value in zip(vs, getter([v.value_reference for v in vs])):
                out[v.name] = value
        return out

    def set(self, values: dict[str, object]) -> None:
        """Set values by variable name; each converted to the variable's type."""
        by_type: dict[str, tuple[list[int], list]] = {}
        for n, value in values.items():
            v = self.fmu.variable(n)
            vrs, vals = by_type.setdefault(v.type, ([], []))
            vrs.append(v.value_reference)
            vals.append(value)
        for typ, (vrs, vals) in by_type.items():
            setter = {"Real": self.set_real, "Integer": self.set_integer,
                      "Boolean": self.set_boolean}.get(typ)
            if setter is None:
                raise TypeError(f"{self.name}: cannot set {typ} variables")
            setter(vrs, vals)

    # -------------------------------------------------------------- fast path
    # The master's loop calls the FMI functions through ctypes directly, with argument arrays
    # allocated once: fmpy's getReal/setReal build new ctypes arrays and lists at every call.
    # Statuses are checked exactly as fmpy does (worse than fmi2Warning raises
    # FMICallException); Slave.failure turns that into an FMUError.

    _CTYPES = {"Real": c_double, "Integer": c_int, "Boolean": c_int}

    def _raw(self, name: str, typ: str, vrs: list[int]):
        """The ctypes function, component, value-reference and value arrays of a raw call."""
        n = len(vrs)
        return (self._slave._functions[name], self._slave.component, (c_uint * n)(*vrs), n,
                (self._CTYPES[typ] * n)())

    def raw_getter(self, typ: str, vrs: list[int]):
        """A function returning a ctypes array with the current values of ``vrs``."""
        name = f"fmi2Get{typ}"
        f, comp, vr_arr, n, buf = self._raw(name, typ, vrs)

        def get():
            status = f(comp, vr_arr, n, buf)
            if status > 1:
                raise FMICallException(name, status)
            return buf
        return get

    def raw_setter(self, typ: str, vrs: list[int]):
        """A function setting ``vrs`` to a sequence of values."""
        name = f"fmi2Set{typ}"
        f, comp, vr_arr, n, buf = self._raw(name, typ, vrs)

        def set_(values):
            buf[:] = values
            status = f(comp, vr_arr, n, buf)
            if status > 1:
                raise FMICallException(name, status)
        return set_

    def raw_do_step(self):
        """fmi2DoStep(t, h) with noSetFMUStatePriorToCurrentPoint = true."""
        f = self._slave._functions["fmi2DoStep"]
        comp = self._slave.component

        def do_step(t, h):
            status = f(comp, t, h, 1)
            if status > 1:
                raise FMICallException("fmi2DoStep", status)
        return do_step

    # -------------------------------------------------------------- state
    def get_state(self):
        return self._check("fmi2GetFMUstate", self._slave.getFMUstate, time=self.time)

    def set_state(self, state, time: float | None = None) -> None:
        self._check("fmi2SetFMUstate", lambda: self._slave.setFMUstate(state), time=time)
        self.time = time

    def free_state(self, state) -> None:
        self._check("fmi2FreeFMUstate", lambda: self._slave.freeFMUstate(state), time=self.time)

    def serialize_state(self, state) -> bytes:
        return bytes(self._check("fmi2SerializeFMUstate",
                                 lambda: self._slave.serializeFMUstate(state), time=self.time))

    def deserialize_state(self, data: bytes):
        return self._check("fmi2DeSerializeFMUstate",
                           lambda: self._slave.deSerializeFMUstate(bytes(data)), time=self.time)
