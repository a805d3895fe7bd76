"""A pythonfmu slave driven by an interface table: the FMI boilerplate of every FMU, once.

What it does for each FMU:

* registers the table's variables in order (value reference = position), values kept in one
  dictionary; outputs are published from the plain model after every step;
* builds the plain model from the parameters at exit of initialization mode;
* checks every call of the master: currentCommunicationPoint must be the end of the previous
  step, the step size finite and > 0, inputs and parameters valid (the plain models name the
  bad value); fixed parameters and outputs cannot be set;
* saves and restores the whole state (values, model including its random generator, the
  expected next communication point) for fmi2GetFMUstate / fmi2SetFMUstate, serialisable;
* never lets a Python exception reach pythonfmu's C wrapper.

Why the last point. pythonfmu 0.7.0 turns any exception raised in a callback into fmi2Fatal,
after which its wrapper keeps using Python objects it has released: later calls on that instance
can crash the host. So a refused call is reported as an error-level log message naming the
values, and doStep returns fmi2Discard (the only non-OK status pythonfmu lets Python return).
The status shim in front of pythonfmu's binary (``emc_fmu/shim/fmi2_status_shim.c``) turns any
call during which such a message was logged into fmi2Error; without it (``--shim off``, win64)
the host sees fmi2Discard plus the message. A refused call changes nothing, so the master may
correct it and go on; an unexpected failure (a bug) or an illegal parameter leaves the instance
refusing every step until fmi2Reset.
"""

from __future__ import annotations

import copy
import math
import pickle
import traceback

from pythonfmu import Boolean, Fmi2Slave, Integer, Real
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability

from .. import __version__
from ..errors import ModelError
from .interface import BOOLEAN, INPUT, INTEGER, OUTPUT, PARAMETER, REAL, Var

_TYPES = {REAL: Real, INTEGER: Integer, BOOLEAN: Boolean}
_CONVERT = {REAL: float, INTEGER: int, BOOLEAN: bool}
_CAUSALITY = {PARAMETER: Fmi2Causality.parameter, INPUT: Fmi2Causality.input,
              OUTPUT: Fmi2Causality.output}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete}


class MasterCallError(Exception):
    """A call of the master that the FMU refuses (the state is left unchanged)."""


class _InvalidState:
    """What fmi2DeSerializeFMUstate makes of bytes that are no state of this FMU: pythonfmu
    calls the static deserializer without the instance, and an exception there would be
    fmi2Fatal. fmi2SetFMUstate refuses it, naming why."""

    def __init__(self, reason: str):
        self.reason = reason


class ModelSlave(Fmi2Slave):
    """Base of the four FMUs. A subclass sets ``INTERFACE`` (a table of
    :class:`~.interface.Var`), ``OUTPUTS`` (FMI output name -> model attribute) and implements
    :meth:`build_model` and :meth:`advance`."""

    INTERFACE: tuple[Var, ...] = ()
    OUTPUTS: dict[str, str] = {}
    author = "EMC co-simulation developers"
    license = "MIT"
    version = __version__
    copyright = "EMC co-simulation developers"

    TIME_REL_TOL = 1e-9
    TIME_ABS_TOL = 1e-12

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._spec = {v.name: v for v in self.INTERFACE}
        self._inputs = tuple(v.name for v in self.INTERFACE if v.causality == INPUT)
        self._values = {v.name: (v.start if v.start is not None else _CONVERT[v.type](0))
                        for v in self.INTERFACE}
        self.model = None
        self._start_time = 0.0
        self._t_next = None
        self._failure = None
        self._initialized = False
        for v in self.INTERFACE:
            self.register_variable(_TYPES[v.type](
                v.name, start=v.start, causality=_CAUSALITY[v.causality],
                variability=_VARIABILITY[v.variability], description=v.description,
                getter=lambda n=v.name: self._values[n],
                setter=lambda value, n=v.name: self._set(n, value)), nested=False)

    # ------------------------------------------------------------- to implement
    def build_model(self, p: dict):
        """The plain model for the parameter values ``p`` (raise ModelError if invalid)."""
        raise NotImplementedError

    def advance(self, t: float, h: float, inputs: dict) -> None:
        """Advance the model over [t, t + h] with ``inputs`` (raise ModelError if invalid,
        before changing anything)."""
        raise NotImplementedError

    # ------------------------------------------------------------- helpers
    def _error(self, message: str) -> None:
        # pythonfmu hands the text to the FMI logger as a printf format: escape '%'
        self.log(f"{self.instance_name}: {message}".replace("%", "%%"), Fmi2Status.error)

    def _fail(self, message: str) -> None:
        """Refuse every further step until fmi2Reset."""
        self._failure = message
        self._error(message)

    def _publish(self) -> None:
        m, values = self.model, self._values
        for name, attr in self.OUTPUTS.items():
            values[name] = getattr(m, attr)

    def _set(self, name: str, value) -> None:
        try:
            v = self._spec[name]
            if v.causality == OUTPUT:
                self._fail(f"set {name} = {value!r}: {name} is an output and cannot be set")
            elif v.causality == PARAMETER and self._initialized:
                self._fail(f"set {name} = {value!r}: the parameter is fixed and was set after"
                           f" initialization (it keeps {self._values[name]!r})")
            else:
                self._values[name] = _CONVERT[v.type](value)
        except Exception:   # never let an exception reach the C wrapper
            self._fail(f"set {name} = {value!r}: {traceback.format_exc()}")

    # ------------------------------------------------------------- FMI callbacks
    def setup_experiment(self, start_time=0.0, stop_time=None, tolerance=None):
        try:
            t = float(start_time)
            if not math.isfinite(t):
                self._fail(f"setupExperiment: startTime = {start_time!r}: expected a finite time")
            else:
                self._start_time = t
        except Exception:
            self._fail(f"setupExperiment: {traceback.format_exc()}")

    def enter_initialization_mode(self):
        pass

    def exit_initialization_mode(self):
        try:
            params = {v.name: self._values[v.name] for v in self.INTERFACE
                      if v.causality == PARAMETER}
            self.model = self.build_model(params)
            self._publish()
            self._initialized = True
        except ModelError as exc:
            self._fail(f"exitInitializationMode: parameter out of range: {exc}")
        except Exception:
            self._fail(f"exitInitializationMode: {traceback.format_exc()}")

    def do_step(self, current_time, step_size):
        call = f"doStep(currentCommunicationPoint={current_time!r}, communicationStepSize={step_size!r})"
        if self._failure is not None:
            self._error(f"{call} refused: the instance failed earlier ({self._failure});"
                        " fmi2Reset and initialize it again")
            return False
        try:
            self._check_call(current_time, step_size)
            self.advance(current_time, step_size, {n: self._values[n] for n in self._inputs})
            self._publish()
            self._t_next = current_time + step_size
            return True
        except (MasterCallError, ModelError) as exc:
            self._error(f"{call} refused: {exc}")
            return False
        except Exception:
            self._fail(f"{call} failed: {traceback.format_exc()}")
            return False

    def _check_call(self, t: float, h: float) -> None:
        if not self._initialized:
            raise MasterCallError("the FMU is not initialized (call fmi2ExitInitializationMode first)")
        if not (math.isfinite(h) and h > 0.0):
            raise MasterCallError(f"communicationStepSize = {h!r}: expected a finite step > 0 s")
        expected = self._start_time if self._t_next is None else self._t_next
        if not math.isclose(t, expected, rel_tol=self.TIME_REL_TOL, abs_tol=self.TIME_ABS_TOL):
            where = "the start time" if self._t_next is None else "the end of the previous step"
            raise MasterCallError(f"expected currentCommunicationPoint = {expected:.16g} ({where})"
                                  f" but was {t:.16g}")

    def terminate(self):
        pass

    # ------------------------------------------------------------- FMU state
    _STATE = ("_values", "model", "_start_time", "_t_next", "_failure", "_initialized")

    def _get_fmu_state(self):
        return copy.deepcopy({k: getattr(self, k) for k in self._STATE})

    def _set_fmu_state(self, state):
        if isinstance(state, _InvalidState):
            self._error(f"setFMUstate refused: {state.reason}")
            return
        try:
            for k, v in copy.deepcopy(state).items():
                setattr(self, k, v)
        except Exception:
            self._fail(f"setFMUstate: {traceback.format_exc()}")

    # called by the C wrapper on the class: static
    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        # Only bytes this FMU serialised are states: unpickling runs code named in the data, so
        # never deserialise state bytes from a source you would not run code from.
        try:
            state = pickle.loads(data)
        except Exception as exc:
            return _InvalidState(f"the {len(data)} bytes are not a serialised state of this FMU"
                                 f" ({type(exc).__name__}: {exc})")
        if not (isinstance(state, dict) and set(state) == set(ModelSlave._STATE)):
            return _InvalidState(f"the {len(data)} bytes hold a {type(state).__name__}, not a"
                                 " serialised state of this FMU")
        return state
