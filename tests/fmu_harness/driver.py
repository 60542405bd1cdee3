"""A thin driver over fmpy's FMU2Slave / FMU2Model for the FMU tests (inputs and outputs by name).

It records every log message the FMU sends (status, category, text), so tests can assert warnings
and errors. Each Slave is one FMU instance; several may share a process.
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "fmus" / "build"
IEHA_FMU = BUILD / "IEHA.fmu"
ELECTRIC_FMU = BUILD / "ElectricDrive.fmu"
STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]


@functools.cache
def unpacked(fmu: Path) -> tuple[str, object]:
    """Extract an FMU once per test session; returns (directory, model description)."""
    directory = tempfile.mkdtemp(prefix=f"hydroid_{fmu.stem}_")
    atexit.register(shutil.rmtree, directory, ignore_errors=True)
    extract(str(fmu), directory)
    return directory, read_model_description(str(fmu))


class Slave:
    """One Co-Simulation instance, initialised with the given parameters."""

    def __init__(
        self,
        fmu: Path,
        name: str = "instance",
        params: Mapping[str, float] | None = None,
        start_time: float = 0.0,
        init: bool = True,
    ) -> None:
        directory, md = unpacked(fmu)
        self.md = md
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
        self.fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=directory, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name
        )
        self.fmu.instantiate(callbacks=self.callbacks)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.time = start_time
        if params:
            self.set(**params)
        if init:
            self.fmu.exitInitializationMode()

    def _log(self, env, instance, status, category, message) -> None:
        self.messages.append((STATUS[status], category.decode(), message.decode()))

    def vr(self, name: str) -> int:
        return self.variables[name].valueReference

    def set(self, **values: float) -> None:
        for name, value in values.items():
            v = self.variables[name]
            if v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            else:
                self.fmu.setReal([v.valueReference], [float(value)])

    def get(self, *names: str) -> list[float]:
        out = []
        for name in names:
            v = self.variables[name]
            if v.type == "Integer":
                out.append(self.fmu.getInteger([v.valueReference])[0])
            else:
                out.append(self.fmu.getReal([v.valueReference])[0])
        return out

    def step(self, h: float) -> None:
        self.fmu.doStep(self.time, h)
        self.time += h

    def warnings(self) -> list[str]:
        return [m for s, _, m in self.messages if s == "Warning"]

    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s == "Error"]

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def run(
    slave: Slave, h: float, n: int, inputs: Callable[[int, float], Mapping[str, float]], outputs: list[str]
) -> dict[str, np.ndarray]:
    """Step n times; inputs(k, t) gives the inputs held over step k (starting at t). Outputs are sampled
    after each step and at t0; 'time' is included."""
    rec = {name: np.empty(n + 1) for name in ["time", *outputs]}
    rec["time"][0] = slave.time
    for name, value in zip(outputs, slave.get(*outputs), strict=True):
        rec[name][0] = value
    for k in range(n):
        slave.set(**inputs(k, slave.time))
        slave.step(h)
        rec["time"][k + 1] = slave.time
        for name, value in zip(outputs, slave.get(*outputs), strict=True):
            rec[name][k + 1] = value
    return rec


def balance(rec: Mapping[str, np.ndarray]) -> np.ndarray:
    """E_el − E_mech − (E_stored − E_stored(0)) − E_loss along a record."""
    return rec["E_el"] - rec["E_mech"] - (rec["E_stored"] - rec["E_stored"][0]) - rec["E_loss"]


def cpu_count() -> int:
    return os.cpu_count() or 1
