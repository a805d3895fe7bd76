"""The C compilers of the native FMUs: the host's for linux64, Zig's clang for win64/darwin64.

The FMI 2.0 binaries of one FMU are built on one Linux machine: linux64 with the system C
compiler (``$CC``, ``cc``, ``gcc``), win64 and darwin64 cross-compiled with ``zig cc`` (pip
package ``ziglang``). Nothing here can run the Windows or macOS results, so every library
that :func:`compile_shared` writes is read back with :func:`.binfmt.inspect` and checked:
format, machine, a shared library, nothing needed but the platform's C runtime.

What Zig does that matters here (zig 0.17.1, measured):

* win64 (``x86_64-windows-gnu``) DLLs import KERNEL32.dll and the Universal CRT's
  ``api-ms-win-crt-*.dll`` (heap, runtime, stdio, string, math, ...); mingw's own libm and
  winpthreads are linked statically. Export with ``__declspec(dllexport)``: a DLL without
  any dllexport exports every global symbol linked, the CRT's too. Zig also writes
  ``<first source>.lib`` and ``<output>.pdb`` next to the output, so concurrent builds into
  one folder would overwrite each other's: every build here links into a private temporary
  folder and moves the library alone into place.
* darwin64 dylibs need only ``/usr/lib/libSystem.B.dylib``. Zig's default minimum macOS is
  its newest (15.0 here), and ``-mmacosx-version-min`` is ignored: the version is pinned in
  the target, ``x86_64-macos.11.0``.
* A failed Mach-O link leaves a 0-byte output: never reuse an output after an error.
* The cache (``$ZIG_GLOBAL_CACHE_DIR``, default ``~/.cache/zig``) is safe to share between
  concurrent compiles (zig locks it); the first win64 link builds mingw's CRT there (70-95 s
  on 2 cores), the first darwin64 one ~4 s, later ones a fraction of a second.
  :func:`zig_cache_dir` moves it under the system temp dir when the default is not writable.
"""

from __future__ import annotations

import fnmatch
import importlib.util
import os
import platform as _host
import shlex
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Iterable, Mapping, Sequence

from .binfmt import BinaryFormatError, BinaryInfo, inspect

__all__ = ["CFLAGS", "CHECK_FLAGS", "MACOS_MIN", "PLATFORMS", "Platform", "ToolchainError",
           "check_binary", "compile_check", "compile_shared", "compiler_command",
           "host_compiler", "unavailable", "zig_cache_dir", "zig_compiler", "zig_environment"]

CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden")
CHECK_FLAGS = ("-O2", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
MACOS_MIN = "11.0"
TIMEOUT = 900.0                 # seconds for one compiler run (a cold win64 link: 70-95 s)


class ToolchainError(RuntimeError):
    """No compiler for a platform, a compile that failed, or a binary that is not as expected."""


@dataclass(frozen=True)
class Platform:
    """How to build a shared library for one FMI platform folder, and what it must look like.

    ``zig_target`` is the Zig target triple; ``host`` says the host compiler builds it when
    the machine is that platform (else Zig does). ``allowed_needed`` are the only libraries
    (``fnmatch`` patterns, case-insensitive) the library may need: the C runtime.
    """

    name: str
    extension: str
    format: str
    machine: str
    bits: int
    zig_target: str
    host: bool
    flags: tuple[str, ...]
    libs: tuple[str, ...]
    allowed_needed: tuple[str, ...]


PLATFORMS: Mapping[str, Platform] = MappingProxyType({
    "linux64": Platform(
        "linux64", ".so", "ELF", "x86_64", 64, "x86_64-linux-gnu", True,
        ("-shared", "-fPIC", "-Wl,-z,defs"), ("-lm",),
        ("libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "ld-linux-x86-64.so.2")),
    "win64": Platform(
        "win64", ".dll", "PE", "x86_64", 64, "x86_64-windows-gnu", False,
        ("-shared",), (), ("kernel32.dll", "api-ms-win-crt-*.dll")),
    "darwin64": Platform(
        "darwin64", ".dylib", "Mach-O", "x86_64", 64, f"x86_64-macos.{MACOS_MIN}", False,
        ("-shared",), (), ("/usr/lib/libSystem.B.dylib",)),
})


def host_compiler() -> list[str] | None:
    """The host C compiler: ``$CC`` (shlex-split, may carry flags), else ``cc``, else ``gcc``."""
    env = os.environ.get("CC", "").strip()
    if env:
        return shlex.split(env)
    for name in ("cc", "gcc"):
        found = shutil.which(name)
        if found:
            return [found]
    return None


def zig_compiler() -> list[str] | None:
    """``zig cc``: from the ``ziglang`` pip package if it is installed (found, not imported),
    else a ``zig`` on the PATH, else None."""
    if importlib.util.find_spec("ziglang") is not None:
        return [sys.executable, "-m", "ziglang", "cc"]
    found = shutil.which("zig")
    return [found, "cc"] if found else None


def _default_zig_cache() -> Path:
    """Where zig itself puts its global cache when ``$ZIG_GLOBAL_CACHE_DIR`` is unset."""
    if sys.platform == "win32":
        return Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local")) / "zig"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "zig"
    xdg = os.environ.get("XDG_CACHE_HOME")
    home = Path(os.environ.get("HOME", "~")).expanduser()
    return Path(xdg) / "zig" if xdg else home / ".cache" / "zig"


def _writable_dir(path: Path, private: bool = False) -> bool:
    """Create ``path`` if needed; True if it is a directory we can write (and own, if private)."""
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700 if private else 0o777)
        st = path.stat()
    except (OSError, RuntimeError):
        return False
    owned = not private or not hasattr(os, "getuid") or st.st_uid == os.getuid()
    return path.is_dir() and owned and os.access(path, os.W_OK | os.X_OK)


def zig_cache_dir() -> Path:
    """Zig's global cache: ``$ZIG_GLOBAL_CACHE_DIR`` if set, else zig's default if it is
    writable, else a folder of this user's under the system temp dir (HOME read-only or
    missing, as in some CI sandboxes). Created if needed."""
    env = os.environ.get("ZIG_GLOBAL_CACHE_DIR", "").strip()
    if env:
        return Path(env)
    default = _default_zig_cache()
    if _writable_dir(default):
        return default
    user = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    fallback = Path(tempfile.gettempdir()) / f"emc_fmu-zig-cache-{user}"
    if _writable_dir(fallback, private=True):
        return fallback
    return Path(tempfile.mkdtemp(prefix="emc_fmu-zig-cache-"))


def zig_environment() -> dict[str, str]:
    """The environment for a zig run: both cache variables set, to :func:`zig_cache_dir`
    unless the caller set them. One shared cache is safe: zig locks its entries."""
    env = dict(os.environ)
    cache = str(zig_cache_dir())
    env["ZIG_GLOBAL_CACHE_DIR"] = env.get("ZIG_GLOBAL_CACHE_DIR") or cache
    env["ZIG_LOCAL_CACHE_DIR"] = env.get("ZIG_LOCAL_CACHE_DIR") or cache
    return env


def unavailable(platform: str | Platform) -> str | None:
    """Why nothing here can build for ``platform`` (what to install), or None if it can."""
    try:
        compiler_command(platform)
    except ToolchainError as exc:
        return str(exc)
    return None


def _platform(platform: str | Platform) -> Platform:
    if isinstance(platform, Platform):
        return platform
    try:
        return PLATFORMS[platform]
    except KeyError:
        raise ToolchainError(f"unknown platform {platform!r}: expected one of"
                             f" {', '.join(PLATFORMS)}") from None


def _host_is(plat: Platform) -> bool:
    machine = {"AMD64": "x86_64", "arm64": "aarch64"}.get(_host.machine(), _host.machine())
    system = {"ELF": "linux", "PE": "win32", "Mach-O": "darwin"}[plat.format]
    return plat.host and sys.platform.startswith(system) and machine == plat.machine


def compiler_command(platform: str | Platform) -> tuple[list[str], bool]:
    """(the compiler command with its target flags, True if it is zig) for ``platform``:
    the host compiler on the platform itself, else zig with ``-target``. Raises
    :class:`ToolchainError` naming what to install when neither is there."""
    plat = _platform(platform)
    if _host_is(plat):
        cc = host_compiler()
        if cc is not None:
            return cc, False
    zig = zig_compiler()
    if zig is not None:
        return zig + ["-target", plat.zig_target], True
    wanted = "a C compiler (gcc, or set CC) or " if _host_is(plat) else ""
    raise ToolchainError(f"no compiler for {plat.name}: install {wanted}Zig"
                         f" (python3 -m pip install ziglang, or zig on the PATH) to build for"
                         f" target {plat.zig_target}")


def _run(cmd: Sequence[str], zig: bool, what: str) -> str:
    """Run one compiler command; its stderr (warnings) when it succeeds."""
    try:
        run = subprocess.run(list(cmd), capture_output=True, text=True, timeout=TIMEOUT,
                             env=zig_environment() if zig else None, stdin=subprocess.DEVNULL)
    except OSError as exc:
        raise ToolchainError(f"{what}: cannot run {cmd[0]!r}: {exc}") from None
    except subprocess.TimeoutExpired:
        raise ToolchainError(f"{what}: no result after {TIMEOUT:.0f} s:"
                             f" {shlex.join(cmd)}") from None
    if run.returncode != 0:
        raise ToolchainError(f"{what} failed (exit status {run.returncode}):\n"
                             f"  {shlex.join(cmd)}\n{(run.stderr or run.stdout).rstrip()}")
    return run.stderr


def _options(include_dirs: Iterable, defines: Iterable) -> list[str]:
    """-I and -D options; a define is 'NAME', 'NAME=VALUE' or a (name, value) pair."""
    options = [f"-I{Path(d)}" for d in include_dirs]
    for define in defines:
        options.append(f"-D{define}" if isinstance(define, str) else f"-D{define[0]}={define[1]}")
    return options


def compile_shared(platform: str | Platform, sources: Iterable[str | Path], out: str | Path, *,
                   include_dirs: Iterable[str | Path] = (), defines: Iterable = (),
                   extra_flags: Iterable[str] = ()) -> Path:
    """Compile ``sources`` into the shared library ``out`` for ``platform`` (a key of
    :data:`PLATFORMS`, or a :class:`Platform` for another target) with :data:`CFLAGS`.

    The link goes to a private temporary folder next to ``out`` and only the checked library
    is moved to ``out`` (zig's .lib/.pdb side files are dropped; a failed or concurrent
    build never leaves a half-written ``out``). A dylib's install name is
    ``@rpath/<out name>``, not the temporary path. Raises :class:`ToolchainError` with the
    command and the compiler's messages, or when :func:`check_binary` finds it wrong.
    """
    plat = _platform(platform)
    cc, zig = compiler_command(plat)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=out.parent) as tmp:
        built = Path(tmp) / out.name
        install_name = [f"-Wl,-install_name,@rpath/{out.name}"] if plat.format == "Mach-O" else []
        cmd = [*cc, *plat.flags, *install_name, *CFLAGS, *_options(include_dirs, defines),
               *extra_flags, "-o", str(built), *map(str, sources), *plat.libs]
        _run(cmd, zig, f"compiling {out.name} for {plat.name}")
        check_binary(plat, built)
        os.replace(built, out)
    return out


def compile_check(target: str | None, sources: Iterable[str | Path], *,
                  flags: Iterable[str] = CHECK_FLAGS, include_dirs: Iterable[str | Path] = (),
                  defines: Iterable = ()) -> str:
    """Compile each of ``sources`` to an object (thrown away) for the zig ``target`` (e.g.
    'arm-linux-musleabihf'; None: the host compiler) with ``flags``: proof that an embeddable
    core builds there warning-free under ``-Werror``. Returns the compilers' warnings ('' if
    none); raises :class:`ToolchainError`. Pass no link-only flag (``-lm``): clang's
    -Wunused-command-line-argument then fails the build under -Werror."""
    if target is None:
        cc, zig = host_compiler(), False
        if cc is None:
            raise ToolchainError("no host C compiler for compile_check (install gcc, or set CC)")
    else:
        found = zig_compiler()
        if found is None:
            raise ToolchainError(f"no Zig for compile_check on {target} (python3 -m pip"
                                 " install ziglang, or zig on the PATH)")
        cc, zig = found + ["-target", target], True
    warnings = []
    with tempfile.TemporaryDirectory(prefix="emc_fmu_check_") as tmp:
        for i, source in enumerate(sources):
            cmd = [*cc, *flags, *_options(include_dirs, defines), "-c", "-o",
                   str(Path(tmp) / f"{i}.o"), str(source)]
            warnings.append(_run(cmd, zig, f"compiling {Path(source).name} for"
                                           f" {target or 'the host'}"))
    return "".join(warnings)


def check_binary(platform: str | Platform, path: str | Path, *,
                 exports: Iterable[str] = ()) -> BinaryInfo:
    """Read ``path`` and check it is a ``platform`` shared library that needs nothing but
    ``platform.allowed_needed`` and exports every name in ``exports``; its
    :class:`~.binfmt.BinaryInfo`, or :class:`ToolchainError` saying what is wrong."""
    plat = _platform(platform)
    try:
        info = inspect(path)
    except BinaryFormatError as exc:
        raise ToolchainError(f"{plat.name}: {exc}") from None
    problems = []
    found = (info.format, info.machine, info.bits)
    if found != (plat.format, plat.machine, plat.bits):
        problems.append(f"is {found}, expected {(plat.format, plat.machine, plat.bits)}")
    if not info.is_shared_library:
        problems.append("is not a shared library")
    foreign = [n for n in info.needed
               if not any(fnmatch.fnmatch(n.lower(), p.lower()) for p in plat.allowed_needed)]
    if foreign:
        problems.append(f"needs {', '.join(foreign)} (allowed: {', '.join(plat.allowed_needed)})")
    missing = sorted(set(exports) - info.exports)
    if missing:
        problems.append(f"does not export {', '.join(missing)}")
    if problems:
        raise ToolchainError(f"{path} ({plat.name}): " + "; ".join(problems))
    return info
