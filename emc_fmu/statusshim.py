"""The status shim: a small C library put in front of pythonfmu's linux64 binary (build time only).

pythonfmu 0.7.0 lets Python return fmi2OK or fmi2Discard, nothing else, and turns an exception
into fmi2Fatal after which its binary can crash the host. ``shim/fmi2_status_shim.c`` exports
the FMI 2.0 co-simulation functions and forwards them to pythonfmu's binary, renamed
``<modelIdentifier>_pythonfmu.so`` next to it. It

* returns fmi2Error for a call during which the FMU logged an error-level message (how the EMC
  FMUs refuse a bad call: the message names the values);
* checks value references (known, right type) and array pointers before any Python runs;
* seals an instance after fmi2Fatal: later calls return fmi2Fatal without reaching pythonfmu;
* forwards error messages to the host even with logging off (pythonfmu drops them then).

:func:`add_status_shim` works on any pythonfmu FMU (the tests put it in front of a deliberately
faulty one); the value-reference table comes from the FMU's modelDescription.xml.
"""

from __future__ import annotations

import platform
import shlex
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .native.toolchain import host_compiler

SHIM_DIR = Path(__file__).resolve().parent / "shim"
SHIM_SOURCE = SHIM_DIR / "fmi2_status_shim.c"
SHIM_PLATFORM = "linux64"
MAX_VALUE_REFERENCE = 1_000_000
_LETTER = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B", "String": "S"}


class BuildError(RuntimeError):
    """The FMUs could not be built."""


def rewrite_zip(path: Path, edit, extra: tuple[tuple[str, bytes], ...] = ()) -> None:
    """Rewrite the zip ``path``: each entry becomes the ``(ZipInfo, bytes)`` pairs that
    ``edit(info, data)`` returns, then the ``extra`` ``(name, bytes)`` entries are added. The
    file is replaced only once the new one is complete."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with zipfile.ZipFile(path) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                for info, data in edit(item, zin.read(item.filename)):
                    zout.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED)
            for name, data in extra:
                zout.writestr(name, data, compress_type=zipfile.ZIP_DEFLATED)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(path)


def find_compiler() -> list[str] | None:
    """The C compiler command: ``$CC`` (may carry flags), else ``cc`` or ``gcc`` on the PATH."""
    return host_compiler()


def shim_unavailable() -> str | None:
    """Why the status shim cannot be built on this machine (None if it can)."""
    if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
        return (f"the status shim is built for {SHIM_PLATFORM} on a linux x86_64 machine; this is"
                f" {sys.platform} {platform.machine()}")
    if find_compiler() is None:
        return "no C compiler found (install gcc, or set CC)"
    return None


def inner_library(model_identifier: str) -> str:
    """File name of pythonfmu's own binary, next to the shim in binaries/linux64."""
    return f"{model_identifier}_pythonfmu.so"


def variable_types(model_description: bytes) -> tuple[str, str]:
    """(model identifier, one letter per value reference 0, 1, ...: R I B S, '-' for none)."""
    root = ET.fromstring(model_description)
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise BuildError("modelDescription.xml has no CoSimulation modelIdentifier")
    types: dict[int, str] = {}
    for sv in root.iterfind("ModelVariables/ScalarVariable"):
        name, vr = sv.get("name"), int(sv.get("valueReference", "-1"))
        letter = next((_LETTER[c.tag] for c in sv if c.tag in _LETTER), None)
        if letter is None or not 0 <= vr < MAX_VALUE_REFERENCE:
            raise BuildError(f"variable {name!r}: valueReference = {vr}, type"
                             f" {[c.tag for c in sv]}: expected 0 <= vr < {MAX_VALUE_REFERENCE}"
                             f" and one of {sorted(_LETTER)}")
        if types.setdefault(vr, letter) != letter:
            raise BuildError(f"value reference {vr} is used by variables of two types; the shim"
                             " needs one type per value reference")
    table = "".join(types.get(i, "-") for i in range(max(types, default=-1) + 1))
    return cs.get("modelIdentifier"), table


def model_guid(model_description: bytes) -> str:
    """The guid of a modelDescription.xml (the shim's fmi2Instantiate checks it)."""
    guid = ET.fromstring(model_description).get("guid")
    if not guid:
        raise BuildError("modelDescription.xml has no guid")
    return guid


def compile_shim(model_identifier: str, types: str, guid: str, dest: Path) -> Path:
    """Compile the shim for ``model_identifier`` with ``guid``, whose value references 0, 1, ...
    have the types ``types`` (see :func:`variable_types`), into the shared library ``dest``."""
    if (not model_identifier.isidentifier() or any(ch not in "RIBS-" for ch in types)
            or not guid or any(not (ch.isalnum() or ch in "{}-") for ch in guid)):
        raise BuildError(f"compile_shim: model_identifier = {model_identifier!r}, types ="
                         f" {types[:40]!r}, guid = {guid!r}: expected a C identifier, letters of"
                         " 'RIBS-' and a guid of letters, digits, '-', '{' and '}'")
    cc = find_compiler()
    if cc is None:
        raise BuildError("no C compiler found for the status shim (install gcc, or set CC)")
    cmd = cc + ["-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
                "-fvisibility=hidden", f"-I{SHIM_DIR / 'include'}",
                f'-DEMC_INNER_LIBRARY="{inner_library(model_identifier)}"',
                f'-DEMC_VARIABLE_TYPES="{types}"', f'-DEMC_MODEL_NAME="{model_identifier}"',
                f'-DEMC_GUID="{guid}"',
                "-pthread", "-o", str(dest), str(SHIM_SOURCE), "-ldl"]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise BuildError(f"cannot run the C compiler {cc[0]!r}: {exc}") from None
    if run.returncode != 0:
        raise BuildError(f"compiling the status shim failed ({shlex.join(cmd)}):\n"
                         f"{(run.stderr or run.stdout).strip()}")
    return dest


def add_status_shim(fmu: str | Path) -> Path:
    """Put the status shim in front of the linux64 binary of the pythonfmu FMU ``fmu`` (in
    place: the file is replaced only once the new one is complete); return its path."""
    fmu = Path(fmu)
    try:
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            xml = z.read("modelDescription.xml")
            ident, types = variable_types(xml)
            guid = model_guid(xml)
    except (OSError, KeyError, zipfile.BadZipFile) as exc:
        raise BuildError(f"{fmu}: not a readable FMU ({exc})") from None
    binary = f"binaries/{SHIM_PLATFORM}/{ident}.so"
    moved = f"binaries/{SHIM_PLATFORM}/{inner_library(ident)}"
    if moved in names:
        raise BuildError(f"{fmu}: already has the status shim ({moved} exists)")
    if binary not in names:
        raise BuildError(f"{fmu}: has no {binary} to put the status shim in front of")
    with tempfile.TemporaryDirectory(prefix="emc_fmu_shim_") as tmp:
        shim = compile_shim(ident, types, guid, Path(tmp) / f"{ident}.so").read_bytes()

    def edit(item, data):
        if item.filename != binary:
            return [(item, data)]
        renamed = zipfile.ZipInfo(moved, item.date_time)
        renamed.external_attr = item.external_attr
        return [(renamed, data), (item, shim)]

    rewrite_zip(fmu, edit)
    return fmu
