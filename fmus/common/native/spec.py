"""What every native model's builder shares, declared once: a `NativeSpec` names the model's FMU
identity, its C files, its step data file, its prefix, its runtime parameters and its default
experiment; `spec.model(...)` turns the model's own numbers (constants, step data, limits) into a
`codegen.NativeModel`, and `spec.build(...)` writes the FMU (FMI 2.0 `<identifier>.fmu`, FMI 3.0
`<identifier>_fmi3.fmu`, the model's README as its documentation).

A model's build.py keeps only what is its own: how the build's parameters become its Python model
and which numbers of that model the C code reads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..ports import Port
from . import codegen
from .codegen import PLATFORMS


@dataclass(frozen=True)
class NativeSpec:
    """The declaration of one native model (see the module docstring)."""

    identifier: str                # modelIdentifier, binary and FMU name
    folder: Path                   # the model's native/ folder: src/ and README.md
    sources: tuple[str, ...]       # its C files under src/ (.c compiled, .h shipped)
    stepdata_file: str             # resources/<stepdata_file> of a resource build
    prefix: str                    # of every external C name
    runtime: tuple[str, ...]       # the parameters an importer may set; every other one is fixed by the build
    experiment: dict               # startTime, stopTime, stepSize (the pythonfmu FMU's default experiment)

    @property
    def rebuild_hint(self) -> str:
        return f"catenary-hil build --only {self.identifier} --set"

    def split(self, port_list: list[Port], fixed: Callable[[Port], object],
              runtime_start: Callable[[Port], object]) -> tuple[dict, dict]:
        """(constants, starts): every parameter port not in `runtime` is a constant of the build
        (`fixed(port)`, the build's value); a runtime one starts at `runtime_start(port)`; every
        other port at its declared start."""
        constants, starts = {}, {}
        for port in port_list:
            if port.causality == "parameter" and port.name not in self.runtime:
                constants[port.name] = fixed(port)
            elif port.name in self.runtime:
                starts[port.name] = runtime_start(port)
            else:
                starts[port.name] = port.start
        return constants, starts

    def model(self, *, description: str, ports: list[Port], constants: dict, starts: dict, arrays: dict,
              limits: dict, accept: dict | None = None, **extra) -> codegen.NativeModel:
        """The codegen.NativeModel of a build of this model (extra: NativeModel's optional fields)."""
        return codegen.NativeModel(
            identifier=self.identifier, description=description, ports=ports, constants=constants, starts=starts,
            arrays=arrays, sources=tuple(self.folder / "src" / f for f in self.sources), prefix=self.prefix,
            stepdata_file=self.stepdata_file, experiment=self.experiment, rebuild_hint=self.rebuild_hint,
            accept=accept or {}, limits=limits, **extra)

    def build(self, model: codegen.NativeModel, out_dir, *, platforms=tuple(PLATFORMS),
              use_system_compiler: bool = False, fmu_name: str | None = None, embedded: bool = False,
              fmi_version: int = 2) -> Path:
        """Write the FMU of `model` into out_dir; returns its path."""
        if fmu_name is None:
            fmu_name = self.identifier if fmi_version == 2 else f"{self.identifier}_fmi3"
        return codegen.build(model, out_dir, fmu_name=fmu_name, platforms=platforms,
                             use_system_compiler=use_system_compiler, embedded=embedded,
                             readme=self.folder / "README.md", fmi_version=fmi_version)


def port_ranges(port_list: list[Port], skip: tuple[str, ...] = ()) -> dict:
    """{port: (min, max, rule)} of every port with a declared min or max (but `skip`): the ranges
    the layer enforces before a model adds its own."""
    out = {}
    for port in port_list:
        if port.name not in skip and (port.min is not None or port.max is not None):
            lo = -codegen.UNBOUNDED if port.min is None else float(port.min)
            hi = codegen.UNBOUNDED if port.max is None else float(port.max)
            out[port.name] = (lo, hi, port.description)
    return out
