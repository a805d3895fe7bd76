"""``emc-fmu build``: write the four FMUs (EMCController, PIController, DCMotor, DiffDriveRobot).

Each FMU carries the code it runs in its resources/: this package, copied under a name unique
to its content (``emc_fmu_<hash>``), and a slave script ``<Name>_<hash>.py``. pythonfmu FMUs run
inside the host's interpreter and share its ``sys.modules``; with build-unique names an FMU can
never pick up the host's ``emc_fmu`` or another build's copy, and FMUs of different builds can
coexist in one process. The model identifier (and binary name) stays ``<Name>``.

pythonfmu's builder runs in a subprocess: it imports the scripts and edits ``sys.path``, and a
process that has loaded an FMU has that FMU's resources first on ``sys.path``.

The linux64 binary is a status shim (``shim/fmi2_status_shim.c``, compiled here with the C
compiler ``$CC`` or ``cc``) in front of pythonfmu's binary, renamed ``<Name>_pythonfmu.so``: it
turns a call the FMU refused into fmi2Error (pythonfmu can only return fmi2Discard), checks value
references before any Python runs, and seals an instance after fmi2Fatal so that pythonfmu cannot
crash the host. Without a compiler (``--shim off``, or ``auto`` on a machine without one) the
FMUs carry pythonfmu's binary alone and refuse calls with fmi2Discard plus an error-level log
message. The win64 binary is always pythonfmu's alone (no cross-compiler is assumed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from . import __version__
from .fmi.interface import INTERFACES
from .modeldescription import complete
from .statusshim import (SHIM_DIR, SHIM_PLATFORM, BuildError, add_status_shim, rewrite_zip,
                         shim_unavailable)

PACKAGE_DIR = Path(__file__).resolve().parent
FMU_NAMES = tuple(INTERFACES)
BUILD_INFO = "resources/emc_fmu_build.json"
# build-time modules, not needed inside an FMU
_NOT_BUNDLED = ("build.py", "__main__.py", "modeldescription.py", "statusshim.py", "docs.py")
_NOT_BUNDLED_DIRS = ("native", "shim")     # the native kind's C and its build; the shim's C
KINDS = ("python", "native")
DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 10.0, "stepSize": 0.02}
SHIM_MODES = ("auto", "on", "off")


class BuildWarning(UserWarning):
    """The FMUs were built, but not as asked for by default (e.g. without the status shim)."""


def _pythonfmu_version() -> str:
    from pythonfmu import __version__ as v
    return v


def _bundled_files() -> list[Path]:
    return sorted(p for p in PACKAGE_DIR.rglob("*.py")
                  if "__pycache__" not in p.parts and p.relative_to(PACKAGE_DIR).parts[0]
                  not in _NOT_BUNDLED_DIRS and p.relative_to(PACKAGE_DIR).as_posix()
                  not in _NOT_BUNDLED)


_HASHES: dict[tuple, str] = {}


def files_hash(prefix: str, files: list[Path]) -> str:
    """sha256 (12 hex digits) of ``prefix`` and each file's path (relative to the package) and
    bytes; remembered while no file changes (size, modification time), so that checking the
    FMUs before every run of a sweep does not read every source again."""
    stats = [(p, p.stat()) for p in files]
    key = (prefix,) + tuple((str(p), st.st_mtime_ns, st.st_size) for p, st in stats)
    if key not in _HASHES:
        h = hashlib.sha256(prefix.encode())
        for path in files:
            h.update(path.relative_to(PACKAGE_DIR).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
        _HASHES[key] = h.hexdigest()[:12]
    return _HASHES[key]


def source_hash() -> str:
    """Hash of everything an FMU is built from: bundled sources, the build code, pythonfmu."""
    shim = sorted(p for p in SHIM_DIR.rglob("*") if p.is_file() and p.suffix in (".c", ".h"))
    return files_hash(f"emc_fmu {__version__} pythonfmu {_pythonfmu_version()}",
                      _bundled_files() + [PACKAGE_DIR / n for n in _NOT_BUNDLED] + shim)


def build_info(fmu: Path) -> dict | None:
    """The build record inside ``fmu`` (None if it has none or is not a readable zip)."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return json.loads(z.read(BUILD_INFO))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def kind_source_hash(kind: str) -> str:
    """The sources hash of the FMUs of ``kind`` ('python' or 'native')."""
    if kind == "python":
        return source_hash()
    if kind == "native":
        from .native.build import source_hash as native_hash
        return native_hash()
    raise BuildError(f"kind = {kind!r}: expected one of {KINDS}")


def is_stale(fmu: Path, kind: str = "python") -> bool:
    """True when ``fmu`` is missing, unreadable, of another kind, or built from other sources
    than these."""
    info = build_info(Path(fmu))
    return (info is None or info.get("kind", "python") != kind
            or info.get("source_hash") != kind_source_hash(kind))


def _slave_script(name: str, package: str, digest: str) -> str:
    slave = f"{name}Slave"
    return f'''"""{name} FMU: generated by emc-fmu build {digest}; do not edit."""

from {package}.fmi.slaves import {slave} as _Slave

# pythonfmu 0.7.0's loader releases one reference to this module's globals at every
# instantiation (a Py_DECREF on the borrowed PyModule_GetDict in its findClass). Unless something
# takes it back, the dict is freed and the next instantiation crashes the host: a class without
# methods here did exactly that. Each instantiation holds one reference (a pointer a time).
_GLOBALS_REFS = []


class {name}(_Slave):
    """{name} (model identifier); the FMI mapping lives in {package}.fmi.slaves."""

    def __init__(self, **kwargs):
        _GLOBALS_REFS.append(globals())
        super().__init__(**kwargs)
'''


def _finish(fmu: Path, name: str, digest: str, shim: bool) -> None:
    """Complete modelDescription.xml and add the build record, writing a new zip."""
    header = {
        "description": _slave_description(name),
        "author": "EMC co-simulation developers",
        "version": __version__,
        "license": "MIT",
        "copyright": "EMC co-simulation developers",
        "generationTool": f"emc-fmu {__version__} (PythonFMU {_pythonfmu_version()})",
    }
    info = {"name": name, "kind": "python", "source_hash": digest, "emc_fmu_version": __version__,
            "pythonfmu_version": _pythonfmu_version(),
            "status_shim": [SHIM_PLATFORM] if shim else [],
            "built": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    def edit(item, data):
        if item.filename == "modelDescription.xml":
            data = complete(data, INTERFACES[name], header=header,
                            default_experiment=DEFAULT_EXPERIMENT)
        return [(item, data)]

    rewrite_zip(fmu, edit, extra=((BUILD_INFO, json.dumps(info, indent=1).encode()),))


def _slave_description(name: str) -> str:
    from .fmi.slaves import SLAVES
    return SLAVES[name].description


def _use_shim(shim: str) -> bool:
    if shim not in SHIM_MODES:
        raise BuildError(f"shim = {shim!r}: expected one of {SHIM_MODES}")
    if shim == "off":
        return False
    why = shim_unavailable()
    if why is None:
        return True
    if shim == "on":
        raise BuildError(f"cannot build the status shim: {why} (or build with --shim off: refused"
                         " calls are then fmi2Discard with an error-level log message)")
    warnings.warn(f"FMUs built without the status shim: {why}. They refuse bad calls with"
                  " fmi2Discard and an error-level log message instead of fmi2Error.",
                  BuildWarning, stacklevel=3)
    return False


def build(out_dir: str | Path = "fmus", names: tuple[str, ...] = FMU_NAMES,
          shim: str = "auto") -> list[Path]:
    """Build the FMUs ``names`` into ``out_dir``; return their paths. Existing FMUs are replaced
    only once every requested FMU has been built. ``shim``: ``auto`` puts the status shim in
    front of the linux64 binary when this machine can compile it (else warns), ``on`` requires
    it, ``off`` leaves pythonfmu's binary alone."""
    unknown = [n for n in names if n not in INTERFACES]
    if unknown:
        raise BuildError(f"unknown FMU {unknown[0]!r}: expected one of {FMU_NAMES}")
    with_shim = _use_shim(shim)
    out_dir = Path(out_dir).resolve()
    digest = source_hash()
    package = f"emc_fmu_{digest}"
    with tempfile.TemporaryDirectory(prefix="emc_fmu_build_") as tmp:
        stage, staged = Path(tmp) / "stage", Path(tmp) / "fmus"
        stage.mkdir()
        staged.mkdir()
        for path in _bundled_files():
            target = stage / package / path.relative_to(PACKAGE_DIR)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
        jobs = []
        for name in names:
            script = stage / f"{name}_{digest}.py"
            script.write_text(_slave_script(name, package, digest))
            jobs.append((str(script), str(staged / f"{name}.fmu")))
        code = ("import sys\nfrom pythonfmu.builder import FmuBuilder\n"
                f"for script, dest in {jobs!r}:\n"
                f"    FmuBuilder.build_FMU(script, dest=dest, project_files=[{str(stage / package)!r}],"
                " canGetAndSetFMUstate=True, canSerializeFMUstate=True)\n")
        run = subprocess.run([sys.executable, "-c", code], cwd=stage, capture_output=True, text=True)
        if run.returncode != 0:
            raise BuildError(f"pythonfmu failed to build the FMUs:\n{run.stderr.strip()}")
        for name in names:
            _finish(staged / f"{name}.fmu", name, digest, with_shim)
        if with_shim:   # one compiler run per FMU, side by side
            with ThreadPoolExecutor(max_workers=len(names)) as pool:
                list(pool.map(add_status_shim, [staged / f"{n}.fmu" for n in names]))
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = []
        for name in names:
            dest = out_dir / f"{name}.fmu"
            shutil.move(str(staged / f"{name}.fmu"), dest)
            paths.append(dest)
    return paths


DEFAULT_OUT = {"python": Path("fmus"), "native": Path("fmus") / "native"}


def build_kind(kind: str, out_dir: str | Path | None = None, names: tuple[str, ...] = FMU_NAMES,
               *, shim: str = "auto", cross: str = "auto") -> list[Path]:
    """Build the FMUs ``names`` of ``kind`` ('python', 'native' or 'all') into ``out_dir``
    (default ``fmus/`` for python, ``fmus/native/`` for native; with 'all' the native ones go
    to ``<out_dir>/native``). ``shim`` applies to the python kind, ``cross`` (win64 and
    darwin64 binaries) to the native kind."""
    if kind not in (*KINDS, "all"):
        raise BuildError(f"kind = {kind!r}: expected one of {KINDS + ('all',)}")
    paths = []
    if kind in ("python", "all"):
        paths += build(out_dir or DEFAULT_OUT["python"], names, shim=shim)
    if kind in ("native", "all"):
        from .native.build import NativeBuildError, build_native
        where = DEFAULT_OUT["native"] if out_dir is None else Path(out_dir)
        try:
            paths += build_native(where / "native" if kind == "all" else where, names, cross=cross)
        except NativeBuildError as exc:
            raise BuildError(str(exc)) from None
    return paths


def _docs(readme: str | None) -> int:
    from . import docs
    if readme is None:
        print(docs.fmu_sections(), end="")
        return 0
    try:
        changed = docs.write(readme)
    except (OSError, ValueError) as exc:
        print(f"emc-fmu: error: {readme}: {exc}", file=sys.stderr)
        return 1
    print(f"{readme}: {'updated' if changed else 'already up to date'}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="emc-fmu", description="Build the EMC co-simulation FMUs.")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="write the FMUs")
    b.add_argument("--kind", choices=(*KINDS, "all"), default="python",
                   help="python (default: pythonfmu, needs Python on the host), native (C, needs"
                        " nothing) or all (native ones in OUT/native)")
    b.add_argument("--out", type=Path,
                   help="output folder (default: fmus/ for python and all, fmus/native/ for native)")
    b.add_argument("--only", nargs="+", choices=FMU_NAMES, help="build only these FMUs")
    b.add_argument("--shim", choices=SHIM_MODES, default="auto",
                   help="python kind: the linux64 status shim that returns fmi2Error for refused"
                        " calls (needs a C compiler): auto (default: if one is found), on, off")
    b.add_argument("--cross", choices=("auto", "on", "off"), default="auto",
                   help="native kind: also the win64 and darwin64 binaries, cross-compiled with Zig"
                        " (pip install ziglang): auto (default: if Zig is found), on, off")
    d = sub.add_parser("docs", help="print the README's section per FMU, from the interface tables")
    d.add_argument("--write", metavar="README", help="replace the generated block in this file")
    return parser


def main(argv: list[str] | None = None) -> int:
    from .native.build import NativeBuildWarning

    args = _parser().parse_args(argv)
    if args.command == "docs":
        return _docs(args.write)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", BuildWarning)
            warnings.simplefilter("always", NativeBuildWarning)
            paths = build_kind(args.kind, args.out, tuple(args.only or FMU_NAMES), shim=args.shim,
                               cross=args.cross)
    except (BuildError, OSError) as exc:
        print(f"emc-fmu: error: {exc}", file=sys.stderr)
        return 1
    for w in caught:
        if issubclass(w.category, (BuildWarning, NativeBuildWarning)):
            print(f"emc-fmu: warning: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    for p in paths:
        print(f"  {p}")
    kinds = KINDS if args.kind == "all" else (args.kind,)
    hashes = ", ".join(f"{k} {kind_source_hash(k)}" for k in kinds)
    print(f"built {len(paths)} FMU(s) from sources {hashes} in {time.perf_counter() - start:.2f} s")
    return 0
