"""emc_fmu/native/binfmt.py and toolchain.py: build tiny C libraries for linux64 (gcc), win64
and darwin64 (zig cc), and for 32-bit ARM and big-endian targets, then read them back without
running them; cross-check the ELF reader against readelf (and the PE one against objdump) on
real libraries; truncated, corrupted and foreign files; missing and failing compilers."""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import random
import re
import shutil
import struct
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from emc_fmu.native import toolchain
from emc_fmu.native.binfmt import BinaryFormatError, BinaryInfo, inspect
from emc_fmu.native.toolchain import PLATFORMS, ToolchainError

EXPORTS = frozenset({"fmi2GetVersion", "fmi2DoStep"})
HIDDEN = "emc_hidden_helper"
SOURCE = r"""
#include <math.h>
#if defined(_WIN32)
#  define EXPORT __declspec(dllexport)
#else
#  define EXPORT __attribute__((visibility("default")))
#endif
double emc_hidden_helper(double x);            /* external linkage, hidden visibility */
double emc_hidden_helper(double x) { return 2.0 * sin(x); }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT int fmi2DoStep(void *c, double t, double h, int n) {
    (void)c; (void)n; return emc_hidden_helper(t + h) > 0.0;
}
"""
NO_LIBC_SOURCE = '__attribute__((visibility("default"))) int fmi2DoStep(int x) { return x + 1; }\n'
WERROR = ("-Wall", "-Wextra", "-Wpedantic", "-Werror")
# what zig 0.17.1 links into a small x86_64-windows-gnu DLL (measured): KERNEL32 and the
# Universal CRT (mingw's libm, winpthreads and compiler-rt are static: sin is not imported)
WIN64_DLLS = {"KERNEL32.dll", "api-ms-win-crt-runtime-l1-1-0.dll",
              "api-ms-win-crt-stdio-l1-1-0.dll", "api-ms-win-crt-heap-l1-1-0.dll",
              "api-ms-win-crt-string-l1-1-0.dll"}
LIBSYSTEM = "/usr/lib/libSystem.B.dylib"
ZIG = toolchain.zig_compiler() is not None
needs_zig = pytest.mark.skipif(not ZIG, reason="zig cc not available (pip install ziglang)")


def other_target(name: str, target: str, machine: str, bits: int, fmt: str = "ELF",
                 flags: tuple[str, ...] = ("-shared", "-fPIC"), libs=("-lm",)):
    """A Platform outside PLATFORMS, built by zig for ``target``."""
    ext = {"ELF": ".so", "PE": ".dll", "Mach-O": ".dylib"}[fmt]
    return toolchain.Platform(name, ext, fmt, machine, bits, target, False, flags, libs, ())


ARM32 = other_target("arm-linux", "arm-linux-musleabihf", "arm", 32)
DARWIN_ARM64 = dataclasses.replace(PLATFORMS["darwin64"], name="darwin-arm64", machine="aarch64",
                                   zig_target=f"aarch64-macos.{toolchain.MACOS_MIN}")


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("src") / "fmu_lib.c"
    path.write_text(SOURCE)
    return path


@pytest.fixture(scope="module")
def built(tmp_path_factory, source):
    """built(platform) -> the test library compiled for it (once per module)."""
    done: dict = {}

    def get(platform):
        key = platform if isinstance(platform, str) else platform.name
        if key not in done:
            if key != "linux64" and not ZIG:
                pytest.skip("zig cc not available (pip install ziglang)")
            plat = PLATFORMS.get(key, platform)
            out = tmp_path_factory.mktemp(key) / f"fmu_lib{plat.extension}"
            done[key] = toolchain.compile_shared(platform, [source], out, extra_flags=WERROR)
        return done[key]
    return get


# ------------------------------------------------------------------------ the three platforms

def test_linux64_library_built_by_gcc(built):
    assert toolchain.host_compiler() is not None, "no C compiler: install gcc or set CC"
    info = inspect(built("linux64"))
    assert (info.format, info.machine, info.bits, info.endian) == ("ELF", "x86_64", 64, "little")
    assert info.is_shared_library
    assert info.exports == EXPORTS
    assert HIDDEN not in info.exports | info.exported_data
    assert "libm.so.6" in info.needed and set(info.needed) <= {"libm.so.6", "libc.so.6"}
    assert "sin" in info.undefined and "sin" in info.imports["libm.so.6"]
    assert info.undefined_versions["sin"].startswith("GLIBC_2.")
    assert not any("@" in name for name in info.undefined | info.exports)
    with pytest.raises(dataclasses.FrozenInstanceError):
        info.exports = frozenset()                       # type: ignore[misc]
    with pytest.raises(TypeError):
        info.imports["x"] = frozenset()                  # type: ignore[index]


def test_default_visibility_would_export_the_helper(source, tmp_path):
    """The control: without -fvisibility=hidden the helper leaks, and inspect() sees it."""
    out = toolchain.compile_shared("linux64", [source], tmp_path / "leaky.so",
                                   extra_flags=["-fvisibility=default"])
    assert inspect(out).exports == EXPORTS | {HIDDEN}


@needs_zig
def test_win64_dll_built_by_zig(built):
    info = inspect(built("win64"))
    assert (info.format, info.machine, info.bits, info.endian) == ("PE", "x86_64", 64, "little")
    assert info.is_shared_library
    assert info.exports == EXPORTS and not info.exported_data
    assert info.soname == "fmu_lib.dll"
    assert set(info.needed) == WIN64_DLLS, info.needed
    assert set(info.imports) == WIN64_DLLS
    assert "sin" not in info.undefined                  # mingw's libm is linked in
    assert {"calloc", "free"} <= info.imports["api-ms-win-crt-heap-l1-1-0.dll"]
    assert not {"msvcrt.dll", "libwinpthread-1.dll"} & {n.lower() for n in info.needed}


@needs_zig
def test_win64_without_dllexport_exports_crt_symbols_too(tmp_path):
    """Why the export macro must be __declspec(dllexport) on Windows: with no dllexport at all
    the mingw linker exports every global symbol it links, the CRT's included."""
    src = tmp_path / "plain.c"
    src.write_text(NO_LIBC_SOURCE)
    info = inspect(toolchain.compile_shared("win64", [src], tmp_path / "plain.dll"))
    assert "fmi2DoStep" in info.exports and info.exports - {"fmi2DoStep"}, info.exports


@needs_zig
def test_darwin64_dylib_built_by_zig(built):
    info = inspect(built("darwin64"))
    assert (info.format, info.machine, info.bits, info.endian) == ("Mach-O", "x86_64", 64,
                                                                    "little")
    assert info.is_shared_library
    assert info.exports == EXPORTS
    assert HIDDEN not in info.exports | info.exported_data
    assert info.needed == (LIBSYSTEM,)
    assert "sin" in info.imports[LIBSYSTEM] and set(info.imports) == {LIBSYSTEM}
    assert not any(name.startswith("_") for name in info.exports)
    assert info.soname == "@rpath/fmu_lib.dylib"          # not the temporary link path


@needs_zig
def test_universal_macho_refused_unless_a_slice_is_picked(built, tmp_path):
    thin = {"x86_64": built("darwin64").read_bytes(), "aarch64": built(DARWIN_ARM64).read_bytes()}
    cpus = {"x86_64": 0x01000007, "aarch64": 0x0100000C}
    header, body, offset = struct.pack(">II", 0xCAFEBABE, 2), b"", 4096
    for arch, data in thin.items():
        header += struct.pack(">iiIII", cpus[arch], 3 if arch == "x86_64" else 0, offset,
                              len(data), 12)
        body += data + b"\0" * (-len(data) % 4096)
        offset += len(data) + (-len(data) % 4096)
    fat = tmp_path / "universal.dylib"
    fat.write_bytes(header.ljust(4096, b"\0") + body)
    with pytest.raises(BinaryFormatError, match=r"universal.*x86_64, aarch64") as err:
        inspect(fat)
    assert str(fat) in str(err.value)
    for arch in thin:
        info = inspect(fat, arch=arch)
        assert (info.format, info.machine, info.exports) == ("Mach-O", arch, EXPORTS)
    with pytest.raises(BinaryFormatError, match="not 'ppc'"):
        inspect(fat, arch="ppc")


# ------------------------------------------------------------------ ARM and big-endian targets

@needs_zig
def test_c99_compiles_for_32bit_arm(source, tmp_path):
    assert toolchain.compile_check("arm-linux-musleabihf", [source],
                                   flags=toolchain.CHECK_FLAGS) == ""
    bad = tmp_path / "unused.c"
    bad.write_text("int f(void) { int unused = 1; return 0; }\n")
    with pytest.raises(ToolchainError, match=r"(?s)-Werror.*unused"):
        toolchain.compile_check("arm-linux-musleabihf", [source, bad])
    assert "unused" in toolchain.compile_check("arm-linux-musleabihf", [bad],
                                               flags=("-std=c99", "-Wall"))


@needs_zig
def test_32bit_arm_shared_object(built):
    info = inspect(built(ARM32))
    assert (info.format, info.machine, info.bits, info.endian) == ("ELF", "arm", 32, "little")
    assert info.is_shared_library and info.exports == EXPORTS
    assert info.needed == ()                             # zig links musl in statically


BIG_ENDIAN = [("s390x-linux-musl", "s390x", 64), ("powerpc-linux-musl", "ppc", 32)]


@pytest.fixture(scope="module")
def big_endian_libs(tmp_path_factory):
    if not ZIG:
        pytest.skip("zig cc not available (pip install ziglang)")
    tmp = tmp_path_factory.mktemp("be")
    src = tmp / "be.c"
    src.write_text(NO_LIBC_SOURCE)
    platform = {target: other_target(target, target, machine, bits, libs=(),
                                     flags=("-shared", "-fPIC", "-nostdlib"))
                for target, machine, bits in BIG_ENDIAN}
    return {machine: toolchain.compile_shared(platform[target], [src], tmp / f"{target}.so")
            for target, machine, _ in BIG_ENDIAN}


@pytest.mark.parametrize("target, machine, bits", BIG_ENDIAN)
def test_big_endian_elf(big_endian_libs, target, machine, bits):
    info = inspect(big_endian_libs[machine])
    assert (info.format, info.machine, info.bits, info.endian) == ("ELF", machine, bits, "big")
    assert info.is_shared_library and info.exports == {"fmi2DoStep"}


# --------------------------------------------------------------- cross-checks with binutils

def _readelf(path) -> dict:
    """What readelf says about the dynamic symbols and the dynamic section of ``path``."""
    text = subprocess.run(["readelf", "-W", "--dyn-syms", "-d", str(path)], check=True,
                          capture_output=True, text=True).stdout
    found = {"exports": set(), "exported_data": set(), "undefined": set(), "versions": {},
             "needed": re.findall(r"\(NEEDED\)\s+Shared library: \[(.*)\]", text),
             "soname": (re.findall(r"\(SONAME\)\s+Library soname: \[(.*)\]", text) or [None])[0]}
    row = re.compile(r"^\s*\d+:\s+[0-9a-f]+\s+\S+\s+(\w+)\s+(\w+)\s+(\w+)\s+(\w+)\s+(\S+)")
    for line in text.splitlines():
        m = row.match(line)
        if not m or m[2] not in ("GLOBAL", "WEAK", "UNIQUE"):
            continue
        name, _, version = m[5].partition("@")
        if m[4] == "UND":
            found["undefined"].add(name)
            if version:
                found["versions"][name] = version.split(" ")[0]
        elif m[3] in ("DEFAULT", "PROTECTED"):
            found["exports" if m[1] in ("FUNC", "IFUNC") else "exported_data"].add(name)
    return found


def _system_elf_libraries() -> list:
    mapped = [line.split()[-1] for line in Path("/proc/self/maps").read_text().splitlines()
              if line.count(" ") >= 5 and "/" in line]
    paths = {}
    for prefix in ("libm.so", "libc.so"):
        hits = [p for p in mapped if Path(p).name.startswith(prefix)] or sorted(
            str(p) for d in ("/lib", "/usr/lib") for p in Path(d).glob(f"**/{prefix}.6"))
        if hits:
            paths[prefix] = hits[0]
    import _ctypes
    paths["_ctypes"] = _ctypes.__file__
    numpy = importlib.util.find_spec("numpy")
    if numpy and numpy.origin:
        found = sorted(Path(numpy.origin).parent.rglob("_multiarray_umath*.so"))
        if found:
            paths["numpy"] = str(found[0])
    return [pytest.param(p, id=k) for k, p in paths.items()]


@pytest.mark.skipif(shutil.which("readelf") is None, reason="readelf not installed")
@pytest.mark.parametrize("path", _system_elf_libraries())
def test_elf_reader_agrees_with_readelf(path):
    want, info = _readelf(path), inspect(path)
    assert info.is_shared_library
    assert info.exports == want["exports"]
    assert info.exported_data == want["exported_data"]
    assert info.undefined == want["undefined"]
    assert dict(info.undefined_versions) == want["versions"]
    assert list(info.needed) == want["needed"] and info.soname == want["soname"]


@pytest.mark.skipif(shutil.which("readelf") is None, reason="readelf not installed")
@pytest.mark.parametrize("which", ["linux64", "arm32", "s390x", "ppc"])
def test_built_elf_agrees_with_readelf(which, built, request):
    if which in ("s390x", "ppc"):
        path = request.getfixturevalue("big_endian_libs")[which]
    else:
        path = built("linux64" if which == "linux64" else ARM32)
    want, info = _readelf(path), inspect(path)
    assert (info.exports, info.exported_data, info.undefined) == (
        want["exports"], want["exported_data"], want["undefined"])
    assert list(info.needed) == want["needed"]


@needs_zig
@pytest.mark.skipif(shutil.which("objdump") is None, reason="objdump not installed")
def test_pe_reader_agrees_with_objdump(built):
    path = built("win64")
    run = subprocess.run(["objdump", "-p", str(path)], capture_output=True, text=True)
    if run.returncode != 0:
        pytest.skip(f"this objdump does not read PE: {run.stderr.strip()[:200]}")
    dlls = re.findall(r"DLL Name: (\S+)", run.stdout)
    exports = re.findall(r"^\s+\[\s*\d+\] (\S+)$", run.stdout, flags=re.M)
    info = inspect(path)
    assert list(info.needed) == dlls and info.exports == set(exports)


# ---------------------------------------------------------------------- bad and foreign files

ALL_BUILT = ["linux64", pytest.param("win64", marks=needs_zig),
             pytest.param("darwin64", marks=needs_zig)]


@pytest.mark.parametrize("platform", ALL_BUILT)
def test_truncated_library_is_a_clear_error(platform, built, tmp_path):
    data = built(platform).read_bytes()
    for cut in (0, 1, 3, 4, 8, 16, 24, 40, 63, 64, 100, 255, len(data) // 2):
        path = tmp_path / f"cut{cut}{PLATFORMS[platform].extension}"
        path.write_bytes(data[:cut])
        with pytest.raises(BinaryFormatError) as err:
            inspect(path)
        assert str(path) in str(err.value), (cut, err.value)


@pytest.mark.parametrize("platform", ALL_BUILT)
def test_corrupted_library_never_raises_anything_else(platform, built, tmp_path):
    data, rng = built(platform).read_bytes(), random.Random(f"binfmt-{platform}")
    path = tmp_path / "corrupt"
    for _ in range(300):
        buf = bytearray(data[:rng.randrange(len(data)) if rng.random() < 0.2 else len(data)])
        for _ in range(rng.randint(1, 8)):
            limit = 1024 if rng.random() < 0.6 else len(buf)
            if buf:
                buf[rng.randrange(min(limit, len(buf)))] = rng.randrange(256)
        path.write_bytes(bytes(buf))
        try:
            assert isinstance(inspect(path), BinaryInfo)
        except BinaryFormatError as exc:
            assert str(path) in str(exc)


GARBAGE = {
    "empty": b"",
    "text": b"hello, world\n" * 40,
    "random": random.Random(7).randbytes(4096),
    "elf-header-only": b"\x7fELF\x02\x01\x01" + b"\0" * 9,
    "elf-bad-class": b"\x7fELF\x07\x01\x01" + b"\0" * 100,
    "mz-without-pe": b"MZ" + b"\0" * 58 + struct.pack("<I", 64) + b"\0" * 64,
    "mz-lfanew-past-end": b"MZ" + b"\0" * 58 + struct.pack("<I", 1 << 30),
    "macho-header-only": b"\xcf\xfa\xed\xfe" + b"\0" * 8,
    "macho-cmdsize-zero": b"\xcf\xfa\xed\xfe" + struct.pack("<iiIIII", 0x01000007, 3, 6, 1, 8, 0)
                          + b"\0" * 4 + struct.pack("<II", 0x19, 0),
    "java-class": b"\xca\xfe\xba\xbe\x00\x00\x00\x34" + b"\0" * 64,
    "fat-past-end": struct.pack(">IIiiIII", 0xCAFEBABE, 1, 0x01000007, 3, 1 << 20, 4096, 12),
}


@pytest.mark.parametrize("name", GARBAGE)
def test_garbage_is_a_clear_error(name, tmp_path):
    path = tmp_path / f"{name}.so"
    path.write_bytes(GARBAGE[name])
    with pytest.raises(BinaryFormatError) as err:
        inspect(path, arch="x86_64")
    assert str(path) in str(err.value) and isinstance(err.value, ValueError)


def test_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        inspect(tmp_path / "nothing.so")


# -------------------------------------------------------------------------------- toolchain

def test_compiler_discovery(monkeypatch):
    monkeypatch.setenv("CC", "ccache gcc -m64")
    assert toolchain.host_compiler() == ["ccache", "gcc", "-m64"]
    monkeypatch.delenv("CC")
    monkeypatch.setattr(toolchain.shutil, "which", lambda name: None)
    assert toolchain.host_compiler() is None
    monkeypatch.setattr(toolchain.shutil, "which",
                        lambda name: "/opt/zig/zig" if name == "zig" else None)
    monkeypatch.setattr(toolchain.importlib.util, "find_spec", lambda name: None)
    assert toolchain.zig_compiler() == ["/opt/zig/zig", "cc"]


def test_missing_compiler_is_a_clear_error(monkeypatch, source, tmp_path):
    monkeypatch.setattr(toolchain, "zig_compiler", lambda: None)
    monkeypatch.setattr(toolchain, "host_compiler", lambda: None)
    for platform in PLATFORMS:
        with pytest.raises(ToolchainError, match=f"no compiler for {platform}.*ziglang"):
            toolchain.compile_shared(platform, [source], tmp_path / f"x{platform}")
        assert "ziglang" in toolchain.unavailable(platform)
    with pytest.raises(ToolchainError, match="gcc"):
        toolchain.compile_shared("linux64", [source], tmp_path / "x.so")
    with pytest.raises(ToolchainError, match="ziglang"):
        toolchain.compile_check("arm-linux-musleabihf", [source])
    with pytest.raises(ToolchainError, match="gcc"):
        toolchain.compile_check(None, [source])
    with pytest.raises(ToolchainError, match="unknown platform 'win32'"):
        toolchain.compile_shared("win32", [source], tmp_path / "x.dll")
    assert list(tmp_path.iterdir()) == []


def test_compiler_that_cannot_run(monkeypatch, source, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(ToolchainError, match="cannot run"):
        toolchain.compile_shared("linux64", [source], tmp_path / "x.so")


@pytest.mark.parametrize("platform", ALL_BUILT)
def test_compile_error_shows_command_and_stderr(platform, tmp_path):
    bad = tmp_path / "broken.c"
    bad.write_text("int f(void) { return missing_name; }\n")
    out = tmp_path / "out" / f"broken{PLATFORMS[platform].extension}"
    with pytest.raises(ToolchainError) as err:
        toolchain.compile_shared(platform, [bad], out)
    message = str(err.value)
    assert "-std=c99" in message and "-ffp-contract=off" in message and str(bad) in message
    assert "missing_name" in message and "error" in message
    assert list(out.parent.iterdir()) == []              # no output, no temporary folder


@needs_zig
@pytest.mark.parametrize("platform", ["win64", "darwin64"])
def test_undefined_symbol_fails_the_link(platform, tmp_path):
    src = tmp_path / "undef.c"
    src.write_text("double missing_fn(double);\n" + SOURCE.replace("2.0 * sin(x)",
                                                                   "missing_fn(x)"))
    out = tmp_path / "out" / f"undef{PLATFORMS[platform].extension}"
    with pytest.raises(ToolchainError, match="missing_fn"):
        toolchain.compile_shared(platform, [src], out)
    assert not out.exists()                              # zig's Mach-O link leaves 0 bytes


def test_linux64_link_refuses_undefined_symbols(tmp_path):
    src = tmp_path / "undef.c"
    src.write_text("double missing_fn(double);\n" + SOURCE.replace("2.0 * sin(x)",
                                                                   "missing_fn(x)"))
    with pytest.raises(ToolchainError, match="missing_fn"):
        toolchain.compile_shared("linux64", [src], tmp_path / "undef.so")


def test_check_binary_says_what_is_wrong(built):
    lib = built("linux64")
    with pytest.raises(ToolchainError, match=r"expected \('PE', 'x86_64', 64\)"):
        toolchain.check_binary("win64", lib)
    with pytest.raises(ToolchainError, match="does not export fmi2Instantiate"):
        toolchain.check_binary("linux64", lib, exports=["fmi2DoStep", "fmi2Instantiate"])
    strict = dataclasses.replace(PLATFORMS["linux64"], allowed_needed=("libc.so.6",))
    with pytest.raises(ToolchainError, match="needs libm.so.6"):
        toolchain.check_binary(strict, lib)
    assert toolchain.check_binary("linux64", lib, exports=EXPORTS).exports == EXPORTS


@needs_zig
def test_linux64_falls_back_to_zig_without_a_host_compiler(monkeypatch, source, tmp_path):
    monkeypatch.setattr(toolchain, "host_compiler", lambda: None)
    cmd, is_zig = toolchain.compiler_command("linux64")
    assert is_zig and cmd[-2:] == ["-target", "x86_64-linux-gnu"]
    info = inspect(toolchain.compile_shared("linux64", [source], tmp_path / "z.so"))
    assert (info.format, info.machine, info.exports) == ("ELF", "x86_64", EXPORTS)
    assert "sin" in info.undefined


@needs_zig
def test_parallel_zig_builds_into_one_folder(source, tmp_path):
    """Three win64 links side by side into one folder: zig would write the same
    fmu_lib.lib next to each; every build links in a folder of its own instead."""
    out = tmp_path / "win64"
    with ThreadPoolExecutor(3) as pool:
        paths = list(pool.map(lambda i: toolchain.compile_shared(
            "win64", [source], out / f"M{i}.dll", defines=[("EMC_ID", str(i))]), range(3)))
    assert sorted(p.name for p in out.iterdir()) == ["M0.dll", "M1.dll", "M2.dll"]
    for p in paths:
        assert inspect(p).exports == EXPORTS and inspect(p).soname == p.name


@needs_zig
def test_cache_under_temp_when_home_is_not_writable(monkeypatch, source, tmp_path):
    """HOME a regular file (no ~/.cache possible, even for root) and no cache variable set:
    the cache goes under the system temp dir; three cold compiles share it side by side."""
    home = tmp_path / "home-is-a-file"
    home.write_text("")
    systmp = tmp_path / "systmp"
    systmp.mkdir()
    for var in ("XDG_CACHE_HOME", "ZIG_GLOBAL_CACHE_DIR", "ZIG_LOCAL_CACHE_DIR"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setattr(toolchain.tempfile, "tempdir", str(systmp))
    cache = toolchain.zig_cache_dir()
    assert cache.parent == systmp and cache.is_dir()
    if hasattr(os, "getuid"):
        assert cache.stat().st_mode & 0o777 == 0o700
    env = toolchain.zig_environment()
    assert env["ZIG_GLOBAL_CACHE_DIR"] == env["ZIG_LOCAL_CACHE_DIR"] == str(cache)
    with ThreadPoolExecutor(3) as pool:
        paths = list(pool.map(lambda i: toolchain.compile_shared(
            "darwin64", [source], tmp_path / "out" / f"M{i}.dylib"), range(3)))
    assert all(inspect(p).exports == EXPORTS for p in paths)
    assert any(cache.iterdir()) and home.read_text() == ""
    monkeypatch.setenv("ZIG_GLOBAL_CACHE_DIR", str(tmp_path / "mine"))
    assert toolchain.zig_cache_dir() == tmp_path / "mine"
    assert toolchain.zig_environment()["ZIG_LOCAL_CACHE_DIR"] == str(tmp_path / "mine")

