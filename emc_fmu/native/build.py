"""``emc-fmu build --kind native``: the four FMUs in C, with no Python on the host.

Each FMU holds

* ``binaries/linux64/<Name>.so``, compiled here with the host's C compiler (``$CC``, else
  ``cc``), and, when Zig's C compiler is available (``pip install ziglang``, the ``cross``
  extra), ``binaries/win64/<Name>.dll`` and ``binaries/darwin64/<Name>.dylib``;
* ``sources/``: every C file it is built from, listed in ``<SourceFiles>``, so that any importer
  can compile it for its own platform (a source FMU as well as a binary one);
* ``modelDescription.xml`` with the interface of the pythonfmu kind (the same table,
  ``emc_fmu/fmi/interface.py``), its own guid and ``generationTool`` naming the kind;
* ``resources/emc_fmu_build.json``, the build record (kind, sources hash, platforms).

The value-reference table and start values the C code needs are generated from the interface
table (``codegen.py``); nothing of the interface is copied by hand.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
import uuid
import warnings
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .. import __version__
from ..fmi.interface import DESCRIPTIONS, INTERFACES
from ..modeldescription import complete, skeleton
from . import toolchain
from .codegen import config_header

NATIVE_DIR = Path(__file__).resolve().parent
FMI_HEADERS = NATIVE_DIR.parent / "shim" / "include"
KIND = "native"
BUILD_INFO = "resources/emc_fmu_build.json"
DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 10.0, "stepSize": 0.02}
CROSS_MODES = ("auto", "on", "off")
LAYER = ("fmi2/fmi2_cs.c", "fmi2/fmi2_values.c", "fmi2/fmi2_state.c", "fmi2/fmi2_messages.c")
LAYER_HEADERS = ("fmi2/fmi2_layer.h", "fmi2/model.h", "core/core_problem.h", "core/core_checks.h")
CORES = {
    "EMCController": ("core/emc_core.c",),
    "PIController": ("core/pi_core.c",),
    "DCMotor": ("core/motor_core.c", "core/pyrandom.c"),
    "DiffDriveRobot": ("core/robot_core.c", "core/motor_core.c", "core/pyrandom.c"),
}
WARNINGS = ("-Wall", "-Wextra", "-Wpedantic", "-Werror")
# every function an FMI 2.0 co-simulation binary exports (and nothing else leaves ours)
FMI2_CS_FUNCTIONS = frozenset(f"fmi2{f}" for f in (
    "GetTypesPlatform", "GetVersion", "SetDebugLogging", "Instantiate", "FreeInstance",
    "SetupExperiment", "EnterInitializationMode", "ExitInitializationMode", "Terminate", "Reset",
    "GetReal", "GetInteger", "GetBoolean", "GetString", "SetReal", "SetInteger", "SetBoolean",
    "SetString", "GetFMUstate", "SetFMUstate", "FreeFMUstate", "SerializedFMUstateSize",
    "SerializeFMUstate", "DeSerializeFMUstate", "GetDirectionalDerivative",
    "SetRealInputDerivatives", "GetRealOutputDerivatives", "DoStep", "CancelStep", "GetStatus",
    "GetRealStatus", "GetIntegerStatus", "GetBooleanStatus", "GetStringStatus"))


class NativeBuildError(RuntimeError):
    """The native FMUs could not be built."""


class NativeBuildWarning(UserWarning):
    """The native FMUs were built, but for fewer platforms than asked for by default."""


def c_sources(name: str) -> list[str]:
    """The C files of the FMU ``name``, as paths relative to ``emc_fmu/native/``."""
    return [*LAYER, f"models/{name}.c", *CORES[name]]


def c_headers(name: str) -> list[str]:
    """The headers of the FMU ``name`` (the FMI 2.0 headers aside), relative to ``native/``."""
    return [*LAYER_HEADERS, *(c[:-2] + ".h" for c in CORES[name])]


def _inputs() -> list[Path]:
    files = {NATIVE_DIR / f for n in INTERFACES for f in c_sources(n) + c_headers(n)}
    files |= set(FMI_HEADERS.glob("*.h"))
    files |= {NATIVE_DIR / "build.py", NATIVE_DIR / "codegen.py", NATIVE_DIR / "toolchain.py",
              NATIVE_DIR.parent / "fmi" / "interface.py", NATIVE_DIR.parent / "modeldescription.py",
              NATIVE_DIR.parent / "constants.py"}
    return sorted(files)


def source_hash() -> str:
    """Hash of everything a native FMU is built from (C sources, headers, generators)."""
    from ..build import files_hash

    return files_hash(f"emc_fmu {__version__} native", _inputs())


def model_guid(name: str, digest: str) -> str:
    """The guid of a native FMU: the same sources give the same guid."""
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"emc-fmu/{KIND}/{name}/{digest}")) + "}"


def stage_sources(name: str, guid: str, digest: str, dest: Path) -> list[str]:
    """Write the sources/ folder of ``name`` into ``dest`` (flat); return the C files to
    compile, as names in it."""
    dest.mkdir(parents=True, exist_ok=True)
    for rel in (*c_sources(name), *c_headers(name)):
        shutil.copy2(NATIVE_DIR / rel, dest / Path(rel).name)
    for header in FMI_HEADERS.glob("*.h"):
        shutil.copy2(header, dest / header.name)
    (dest / "model_config.h").write_text(config_header(name, INTERFACES[name], guid, digest))
    return [Path(rel).name for rel in c_sources(name)]


def model_description(name: str, guid: str, sources: list[str]) -> bytes:
    header = {
        "description": DESCRIPTIONS[name], "author": "EMC co-simulation developers",
        "version": __version__, "license": "MIT", "copyright": "EMC co-simulation developers",
        "generationTool": f"emc-fmu {__version__} (native C)",
    }
    xml = skeleton(name, INTERFACES[name], guid=guid, source_files=sources)
    return complete(xml, INTERFACES[name], header=header, default_experiment=DEFAULT_EXPERIMENT)


def _platforms(cross: str) -> list[str]:
    if cross not in CROSS_MODES:
        raise NativeBuildError(f"cross = {cross!r}: expected one of {CROSS_MODES}")
    wanted = list(toolchain.PLATFORMS)
    available = [p for p in wanted if toolchain.unavailable(p) is None]
    if "linux64" not in available:
        raise NativeBuildError(f"cannot build linux64: {toolchain.unavailable('linux64')}")
    if cross == "off":
        return ["linux64"]
    missing = [p for p in wanted if p not in available]
    if missing:
        why = "; ".join(f"{p}: {toolchain.unavailable(p)}" for p in missing)
        if cross == "on":
            raise NativeBuildError(f"cannot cross-compile: {why}")
        warnings.warn(f"native FMUs built without {', '.join(missing)} binaries ({why}); install"
                      " the 'cross' extra (pip install ziglang) to build them", NativeBuildWarning,
                      stacklevel=3)
    return available


def _build_one(name: str, digest: str, platforms: list[str], stage: Path) -> Path:
    guid = model_guid(name, digest)
    src = stage / name / "sources"
    files = stage_sources(name, guid, digest, src)
    binaries = {}
    for platform in platforms:
        out = stage / name / "binaries" / platform / f"{name}{toolchain.PLATFORMS[platform].extension}"
        out.parent.mkdir(parents=True, exist_ok=True)
        toolchain.compile_shared(platform, [src / f for f in files], out, include_dirs=[src],
                                 extra_flags=WARNINGS)
        binaries[platform] = out
    info = {"name": name, "kind": KIND, "source_hash": digest, "emc_fmu_version": __version__,
            "platforms": platforms, "built": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    fmu = stage / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description(name, guid, files))
        for platform, path in binaries.items():
            z.write(path, f"binaries/{platform}/{path.name}")
        for path in sorted(src.iterdir()):
            z.write(path, f"sources/{path.name}")
        z.writestr(BUILD_INFO, json.dumps(info, indent=1))
    return fmu


def build_native(out_dir: str | Path, names: tuple[str, ...], *, cross: str = "auto") -> list[Path]:
    """Build the native FMUs ``names`` into ``out_dir``; return their paths. Existing FMUs are
    replaced only once every requested FMU has been built. ``cross``: ``auto`` adds the win64
    and darwin64 binaries when Zig is available (else warns), ``on`` requires them, ``off``
    builds linux64 only."""
    unknown = [n for n in names if n not in INTERFACES]
    if unknown:
        raise NativeBuildError(f"unknown FMU {unknown[0]!r}: expected one of {tuple(INTERFACES)}")
    platforms = _platforms(cross)
    digest = source_hash()
    out_dir = Path(out_dir).resolve()
    with tempfile.TemporaryDirectory(prefix="emc_fmu_native_") as tmp:
        stage = Path(tmp)
        try:
            with ThreadPoolExecutor(max_workers=len(names)) as pool:
                built = list(pool.map(lambda n: _build_one(n, digest, platforms, stage), names))
        except toolchain.ToolchainError as exc:
            raise NativeBuildError(str(exc)) from None
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = []
        for name, fmu in zip(names, built):
            dest = out_dir / f"{name}.fmu"
            shutil.move(str(fmu), dest)
            paths.append(dest)
    return paths
