"""A first-order plant FMU for fault-injection tests: from ``fail_at`` (s) on, doStep fails
the way ``mode`` says: 1 = fmi2Discard with an error log line, 2 = a Python exception
(pythonfmu: fmi2Fatal), 3 = NaN output, 4 = a slow step (``delay`` seconds of sleep),
5 = as 1, and before that an info (fmi2OK, category logAll) and a warning message every step,
6 = as 2 with printf directives in the exception text. With the environment variable
FAULTY_INIT_ERROR set, __init__ logs an error-level message."""

import math
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class FaultyPlant(Fmi2Slave):
    author = "EMC co-simulation tests"
    description = "first-order plant that fails on purpose"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.V = 0.0
        self.omega_meas = 0.0
        self.fail_at = 1e9
        self.mode = 1
        self.delay = 0.0
        self.register_variable(Real("V", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("omega_meas", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Real("delay", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        if os.environ.get("FAULTY_INIT_ERROR"):
            self.log(f"injected init error: {os.environ['FAULTY_INIT_ERROR']}", Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if self.mode == 5:
            self.log(f"info: step at t = {current_time}")
            self.log(f"warning: step at t = {current_time}", Fmi2Status.warning)
        if current_time + step_size > self.fail_at:
            if self.mode in (1, 5):
                self.log(f"injected failure at t = {current_time}", Fmi2Status.error)
                return False
            if self.mode == 2:
                raise RuntimeError(f"injected exception at t = {current_time}")
            if self.mode == 6:
                raise RuntimeError(f"injected exception 100% %s%s%n%d at t = {current_time}")
            if self.mode == 3:
                self.omega_meas = math.nan
                return True
            if self.mode == 4:
                time.sleep(self.delay)
        a = math.exp(-step_size / 0.036)
        self.omega_meas = a * self.omega_meas + (1 - a) * self.V / 1.4067
        return True
