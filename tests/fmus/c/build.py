"""Compile errorplant.c with gcc into an FMI 2.0 Co-Simulation FMU, ErrorPlant.fmu (see README.md)."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import fmpy

SOURCE = Path(__file__).with_name("errorplant.c")
GUID = "{5d1c0e7a-3b9f-4c2e-9a61-e770b1a5c0de}"

_VARIABLES = """\
    <ScalarVariable name="V" valueReference="0" causality="input" variability="continuous"
                    description="armature voltage">
      <Real unit="V" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="omega_meas" valueReference="1" causality="output"
                    variability="continuous" initial="calculated" description="speed">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <ScalarVariable name="fail_at" valueReference="2" causality="parameter" variability="tunable"
                    description="time from which the fault is injected">
      <Real unit="s" start="1e9"/>
    </ScalarVariable>
    <ScalarVariable name="mode" valueReference="3" causality="parameter" variability="tunable"
                    description="0 none, 1 fmi2Error, 2 fmi2Discard at fail_at, 3 fmi2Discard of steps longer than max_step, 4 NaN">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="max_step" valueReference="4" causality="parameter" variability="tunable"
                    description="mode 3: longest step accepted">
      <Real unit="s" start="1e9"/>
    </ScalarVariable>
    <ScalarVariable name="tau" valueReference="5" causality="parameter" variability="fixed"
                    description="time constant">
      <Real unit="s" start="0.036"/>
    </ScalarVariable>
    <ScalarVariable name="k_v" valueReference="6" causality="parameter" variability="fixed"
                    description="speed constant">
      <Real unit="V/(rad/s)" start="1.4067"/>
    </ScalarVariable>"""


def _model_description(guid: str, model_exchange_only: bool) -> str:
    if model_exchange_only:
        interface = '<ModelExchange modelIdentifier="ErrorPlant"/>'
    else:
        interface = ('<CoSimulation modelIdentifier="ErrorPlant" '
                     'canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"/>')
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ErrorPlant" guid="{guid}"
    description="first-order plant that fails on purpose (fault-injection tests)"
    generationTool="tests/fmus/c/build.py" variableNamingConvention="flat"
    numberOfEventIndicators="0">
  {interface}
  <UnitDefinitions>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="V/(rad/s)"><BaseUnit kg="1" m="2" s="-2" A="-1" rad="-1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning"/>
    <Category name="logStatusDiscard"/>
    <Category name="logStatusError"/>
    <Category name="logCalls"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
{_VARIABLES}
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="2" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_error_plant(out_dir: Path, *, guid: str = GUID, md_guid: str | None = None,
                      model_exchange_only: bool = False, drop_binary: bool = False) -> Path:
    """Build ``out_dir/ErrorPlant.fmu``: errorplant.c compiled with GUID ``guid``, and a
    modelDescription.xml with ``md_guid`` (default ``guid``; another value makes the
    wrong-GUID FMU). ``model_exchange_only``: a <ModelExchange> interface instead of
    <CoSimulation>; ``drop_binary``: no binaries/ folder."""
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found on PATH: it is needed to build the ErrorPlant C FMU")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / "ErrorPlant.fmu"
    with tempfile.TemporaryDirectory(prefix="errorplant_") as tmp:
        root = Path(tmp)
        (root / "modelDescription.xml").write_text(
            _model_description(guid if md_guid is None else md_guid, model_exchange_only),
            encoding="utf-8")
        if not drop_binary:
            lib = root / "binaries" / fmpy.platform / f"ErrorPlant{fmpy.sharedLibraryExtension}"
            lib.parent.mkdir(parents=True)
            cmd = [gcc, "-shared", "-fPIC", "-O2", "-Wall",
                   f"-I{Path(fmpy.__file__).parent / 'c-code'}", f'-DGUID="{guid}"',
                   str(SOURCE), "-o", str(lib), "-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise RuntimeError(f"compiling {SOURCE.name} failed (gcc exit {res.returncode}):\n"
                                   f"{' '.join(cmd)}\n{res.stderr}")
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
    return fmu


if __name__ == "__main__":
    import sys

    print(build_error_plant(Path(sys.argv[1] if len(sys.argv) > 1 else ".")))
