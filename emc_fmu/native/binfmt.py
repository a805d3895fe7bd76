"""Read what a shared library exports, imports and needs, without loading or running it.

The native FMUs are built for linux64 (ELF), win64 (PE) and darwin64 (Mach-O) on a Linux
machine that can run only the first, so the build and the tests check the other binaries by
reading their headers: right format and machine, a shared library, exactly the FMI functions
exported, nothing needed but the platform's C runtime. Standard library only (``struct``).

:func:`inspect` reads ELF32/64 (either byte order), PE32/PE32+ and thin Mach-O (32/64-bit);
a universal ("fat") Mach-O is refused with its slices listed unless ``arch=`` picks one.
Anything truncated, inconsistent or unknown raises :class:`BinaryFormatError` naming the file.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

__all__ = ["BinaryFormatError", "BinaryInfo", "inspect"]


class BinaryFormatError(ValueError):
    """The file is not a binary this module reads, or it is truncated or inconsistent."""


@dataclass(frozen=True)
class BinaryInfo:
    """What :func:`inspect` found in one binary.

    ``exports`` are the exported *function* names (what a host can look up: ELF dynamic
    symbols that are defined, global/weak and default/protected; the PE export directory;
    Mach-O external, non-private defined symbols, without the leading '_'); other exported
    symbols (data, absolute) are in ``exported_data``. ``undefined`` holds every imported
    symbol name, ``imports`` the same per library (ELF: from the symbol's version
    requirement, '' when unversioned; PE: per DLL; Mach-O: by two-level library ordinal, ''
    for flat lookup). ``undefined_versions`` maps an ELF undefined symbol to the version it
    requires ('sin' -> 'GLIBC_2.2.5'); names carry no '@version' suffix. ``needed`` is
    DT_NEEDED / the imported DLLs / the LC_LOAD_DYLIB paths, in file order. ``soname`` is
    DT_SONAME, the PE export name or the Mach-O LC_ID_DYLIB install name.
    """

    path: str
    format: str                 # 'ELF', 'PE' or 'Mach-O'
    machine: str                # 'x86_64', 'aarch64', 'arm', 'i386', ...
    bits: int                   # 32 or 64
    endian: str                 # 'little' or 'big'
    is_shared_library: bool
    exports: frozenset[str]
    exported_data: frozenset[str]
    undefined: frozenset[str]
    imports: Mapping[str, frozenset[str]] = field(hash=False, repr=False)
    undefined_versions: Mapping[str, str] = field(hash=False, repr=False)
    needed: tuple[str, ...]
    soname: str | None


class _Reader:
    """Bounds-checked access to the bytes of one binary (or one slice of a fat Mach-O)."""

    def __init__(self, path: str, data: bytes, endian: str = "<"):
        self.path, self.data, self.e = path, data, endian

    def error(self, message: str) -> BinaryFormatError:
        return BinaryFormatError(f"{self.path}: {message}")

    def unpack(self, fmt: str, offset: int, what: str) -> tuple:
        size = struct.calcsize(self.e + fmt)
        if offset < 0 or offset + size > len(self.data):
            raise self.error(f"truncated: {what} needs {size} bytes at offset {offset}, the file"
                             f" has {len(self.data)}")
        return struct.unpack_from(self.e + fmt, self.data, offset)

    def table(self, offset: int, count: int, size: int, what: str) -> range:
        """Offsets of ``count`` entries of ``size`` bytes from ``offset``, all inside the file."""
        if offset < 0 or count < 0 or size <= 0 or offset + count * size > len(self.data):
            raise self.error(f"truncated: {what} ({count} x {size} bytes at offset {offset})"
                             f" runs past the end of the file ({len(self.data)} bytes)")
        return range(offset, offset + count * size, size)

    def cstr(self, offset: int, what: str, end: int | None = None) -> str:
        """The NUL-terminated string at ``offset`` (which must end before ``end``)."""
        end = len(self.data) if end is None else min(end, len(self.data))
        stop = self.data.find(b"\0", offset, end) if 0 <= offset < end else -1
        if stop < 0:
            raise self.error(f"{what}: no NUL-terminated string at offset {offset}")
        return self.data[offset:stop].decode("utf-8", "backslashreplace")


def _info(r: _Reader, fmt: str, machine: str, bits: int, shared: bool, exports, data,
          imports: dict[str, set[str]], versions: dict[str, str], needed, soname) -> BinaryInfo:
    return BinaryInfo(
        path=r.path, format=fmt, machine=machine, bits=bits,
        endian="big" if r.e == ">" else "little", is_shared_library=shared,
        exports=frozenset(exports), exported_data=frozenset(data),
        undefined=frozenset().union(*imports.values()),
        imports=MappingProxyType({k: frozenset(v) for k, v in imports.items()}),
        undefined_versions=MappingProxyType(dict(versions)),
        needed=tuple(dict.fromkeys(needed)), soname=soname)


_BY_BITS = {("riscv", 32): "riscv32", ("riscv", 64): "riscv64", ("s390", 64): "s390x",
            ("mips", 64): "mips64"}            # the names platform.machine() gives


_ELF_MACHINES = {2: "sparc", 3: "i386", 8: "mips", 20: "ppc", 21: "ppc64", 22: "s390",
                 40: "arm", 43: "sparc64", 62: "x86_64", 183: "aarch64", 243: "riscv",
                 258: "loongarch"}
_SHT_DYNAMIC, _SHT_DYNSYM, _SHT_VERNEED, _SHT_VERSYM = 6, 11, 0x6FFFFFFE, 0x6FFFFFFF
_DT_NEEDED, _DT_SONAME, _DT_FLAGS_1, _DF_1_PIE = 1, 14, 0x6FFFFFFB, 0x08000000


def _elf_sections(r: _Reader, bits: int, shoff: int, shnum: int, shentsize: int) -> list:
    """(type, offset, size, link, info, entsize) of each section header."""
    fmt = "IIQQQQIIQQ" if bits == 64 else "IIIIIIIIII"
    if shoff == 0:
        return []
    if shnum == 0:                       # extended numbering: the count is in section 0
        shnum = r.unpack(fmt, shoff, "section header 0")[5]
    sections = []
    for off in r.table(shoff, shnum, max(shentsize, struct.calcsize(fmt)), "section headers"):
        _, typ, _, _, offset, size, link, info, _, entsize = r.unpack(fmt, off, "section header")
        sections.append((typ, offset, size, link, info, entsize))
    return sections


def _elf_verneed(r: _Reader, sections: list) -> dict[int, tuple[str, str]]:
    """Version index -> (library file, version name) from the GNU version requirements."""
    found: dict[int, tuple[str, str]] = {}
    for typ, off, _, link, count, _ in sections:
        if typ != _SHT_VERNEED or not 0 <= link < len(sections):
            continue
        strtab = sections[link][1]
        for _ in range(count):
            _, cnt, file_, aux, nxt = r.unpack("HHIII", off, "version requirement")
            library, a = r.cstr(strtab + file_, "verneed file"), off + aux
            for _ in range(cnt):
                _, _, index, name, anext = r.unpack("IHHII", a, "version requirement entry")
                found[index] = (library, r.cstr(strtab + name, "verneed name"))
                a += anext
            if nxt == 0:
                break
            off += nxt
    return found


def _elf_dynamic(r: _Reader, bits: int, sections: list) -> tuple[list[str], str | None, int]:
    """DT_NEEDED names, DT_SONAME and DT_FLAGS_1 from the dynamic section."""
    needed, soname, flags_1 = [], None, 0
    fmt = "qQ" if bits == 64 else "iI"
    for typ, off, size, link, _, _ in sections:
        if typ != _SHT_DYNAMIC or not 0 <= link < len(sections):
            continue
        strtab, step = sections[link][1], struct.calcsize(fmt)
        for entry in r.table(off, size // step, step, "dynamic section"):
            tag, val = r.unpack(fmt, entry, "dynamic entry")
            if tag == 0:
                break
            if tag == _DT_NEEDED:
                needed.append(r.cstr(strtab + val, "DT_NEEDED"))
            elif tag == _DT_SONAME:
                soname = r.cstr(strtab + val, "DT_SONAME")
            elif tag == _DT_FLAGS_1:
                flags_1 = val
    return needed, soname, flags_1


def _elf_symbols(r: _Reader, bits: int, sections: list, versions: dict) -> tuple:
    """(function exports, data exports, imports by library, versions of undefined symbols)."""
    fmt = "IBBHQQ" if bits == 64 else "IIIBBH"
    funcs, data, imports, required = set(), set(), {}, {}
    for typ, off, size, link, _, entsize in sections:
        if typ != _SHT_DYNSYM or not 0 <= link < len(sections):
            continue
        strtab, step = sections[link][1], entsize or struct.calcsize(fmt)
        versym = next((s[1] for s in sections if s[0] == _SHT_VERSYM), None)
        for i, entry in enumerate(r.table(off, size // step, step, "dynamic symbols")):
            fields = r.unpack(fmt, entry, "dynamic symbol")
            name_off, info, other, shndx = ((fields[0], fields[1], fields[2], fields[3])
                                            if bits == 64 else (fields[0], *fields[3:6]))
            bind, kind, vis = info >> 4, info & 0xF, other & 3
            name = r.cstr(strtab + name_off, "symbol name") if name_off else ""
            if not name or bind not in (1, 2, 10):          # GLOBAL, WEAK, GNU_UNIQUE
                continue
            if shndx == 0:
                index = r.unpack("H", versym + 2 * i, "symbol version")[0] & 0x7FFF if versym else 0
                library, version = versions.get(index, ("", ""))
                imports.setdefault(library, set()).add(name)
                if version:
                    required[name] = version
            elif vis in (0, 3):                            # DEFAULT, PROTECTED
                (funcs if kind in (2, 10) else data).add(name)   # FUNC, GNU_IFUNC
    return funcs, data, imports, required


def _elf(path: str, data: bytes) -> BinaryInfo:
    r = _Reader(path, data)
    ident = r.unpack("4sBB", 0, "ELF identification")
    bits = {1: 32, 2: 64}.get(ident[1])
    r.e = {1: "<", 2: ">"}.get(ident[2], "")
    if bits is None or not r.e:
        raise r.error(f"ELF class {ident[1]} / data encoding {ident[2]}: expected 1-2 / 1-2")
    fmt = "HHIQQQIHHHHHH" if bits == 64 else "HHIIIIIHHHHHH"
    (e_type, e_machine, _, _, phoff, shoff, _, _, phentsize, phnum, shentsize, shnum,
     _) = r.unpack(fmt, 16, "ELF header")
    sections = _elf_sections(r, bits, shoff, shnum, shentsize)
    has_dynamic = any(s[0] == _SHT_DYNAMIC for s in sections) or any(
        r.unpack("I", off, "program header")[0] == 2 for off in
        (r.table(phoff, phnum, max(phentsize, 1), "program headers") if phoff else ()))
    needed, soname, flags_1 = _elf_dynamic(r, bits, sections)
    funcs, exported, imports, required = _elf_symbols(r, bits, sections, _elf_verneed(r, sections))
    shared = e_type == 3 and has_dynamic and not flags_1 & _DF_1_PIE
    machine = _ELF_MACHINES.get(e_machine, f"elf-machine-{e_machine}")
    machine = _BY_BITS.get((machine, bits), machine)
    return _info(r, "ELF", machine, bits, shared, funcs, exported, imports, required, needed,
                 soname)


_PE_MACHINES = {0x14C: "i386", 0x8664: "x86_64", 0xAA64: "aarch64", 0x1C0: "arm", 0x1C4: "arm",
                0x5032: "riscv", 0x5064: "riscv"}
_SCN_CODE = 0x20 | 0x20000000                 # IMAGE_SCN_CNT_CODE | IMAGE_SCN_MEM_EXECUTE


def _rva(r: _Reader, sections: list, rva: int, what: str = "") -> tuple[int, int] | None:
    """(file offset, section flags) of a relative virtual address; None if it is in no
    section (an error if ``what`` names what was looked for)."""
    for va, vsize, raw_size, raw_ptr, flags in sections:
        if va <= rva < va + max(vsize, raw_size):
            return raw_ptr + rva - va, flags
    if what:
        raise r.error(f"{what}: RVA {rva:#x} is in no section")
    return None


def _pe_exports(r: _Reader, secs: list, rva: int, size: int) -> tuple[set, set, str | None]:
    """(function names, data names, DLL name) from the export directory."""
    def at(address: int, what: str) -> int:
        return _rva(r, secs, address, what)[0]

    funcs, data = set(), set()
    (_, _, _, _, name_rva, _, nfuncs, nnames, funcs_rva, names_rva,
     ords_rva) = r.unpack("IIHHIIIIIII", at(rva, "export directory"), "export directory")
    dll = r.cstr(at(name_rva, "export name"), "export name") if name_rva else None
    names = r.table(at(names_rva, "export names"), nnames, 4, "export names") if nnames else ()
    for i, entry in enumerate(names):
        name = r.cstr(at(r.unpack("I", entry, "export name")[0], "export"), "export")
        ordinal = r.unpack("H", at(ords_rva, "export ordinals") + 2 * i, "export ordinal")[0]
        if ordinal >= nfuncs:
            raise r.error(f"export {name!r}: ordinal index {ordinal} >= {nfuncs} functions")
        target = r.unpack("I", at(funcs_rva, "export table") + 4 * ordinal, "export")[0]
        section = _rva(r, secs, target)
        forwarder = rva <= target < rva + size
        (funcs if forwarder or (section and section[1] & _SCN_CODE) else data).add(name)
    return funcs, data, dll


def _pe_imports(r: _Reader, secs: list, rva: int, bits: int) -> tuple[dict, list[str]]:
    """Imported names per DLL and the DLLs in file order, from the import directory."""
    imports, needed = {}, []
    thunk_fmt, flag = ("Q", 1 << 63) if bits == 64 else ("I", 1 << 31)
    desc = _rva(r, secs, rva, "import directory")[0]
    while True:
        lookup, _, _, name_rva, first = r.unpack("IIIII", desc, "import descriptor")
        if not (lookup or name_rva or first):
            break
        dll = r.cstr(_rva(r, secs, name_rva, "import DLL name")[0], "import DLL name")
        needed.append(dll)
        names = imports.setdefault(dll, set())
        thunk = _rva(r, secs, lookup or first, f"imports from {dll}")[0]
        while (value := r.unpack(thunk_fmt, thunk, f"import from {dll}")[0]) != 0:
            if value & flag:
                names.add(f"#{value & 0xFFFF}")                  # by ordinal
            else:
                hint_name = _rva(r, secs, value & 0x7FFFFFFF, f"import from {dll}")[0]
                names.add(r.cstr(hint_name + 2, f"import from {dll}"))
            thunk += struct.calcsize(thunk_fmt)
        desc += 20
    return imports, needed


def _pe(path: str, data: bytes) -> BinaryInfo:
    r = _Reader(path, data)
    (lfanew,) = r.unpack("I", 0x3C, "DOS header")
    if r.unpack("4s", lfanew, "PE signature")[0] != b"PE\0\0":
        raise r.error("an MZ file without a PE signature (DOS program?)")
    machine, nsections, _, _, _, opt_size, characteristics = r.unpack("HHIIIHH", lfanew + 4,
                                                                      "COFF header")
    opt = lfanew + 24
    magic = r.unpack("H", opt, "optional header")[0]
    bits, ndirs_at = {0x10B: (32, 92), 0x20B: (64, 108)}.get(magic, (0, 0))
    if not bits:
        raise r.error(f"PE optional header magic {magic:#x}: expected 0x10b or 0x20b")
    ndirs = r.unpack("I", opt + ndirs_at, "optional header")[0]
    dirs = [r.unpack("II", opt + ndirs_at + 4 + 8 * i, "data directory") for i in
            range(min(ndirs, 16))] + [(0, 0)] * 2
    sections = [r.unpack("8sIIIIIIHHI", off, "section header") for off in
                r.table(opt + opt_size, nsections, 40, "section headers")]
    secs = [(s[2], s[1], s[3], s[4], s[9]) for s in sections]
    funcs, exported, dll = _pe_exports(r, secs, *dirs[0]) if dirs[0][0] else (set(), set(), None)
    imports, needed = _pe_imports(r, secs, dirs[1][0], bits) if dirs[1][0] else ({}, [])
    machine = _PE_MACHINES.get(machine, f"pe-machine-{machine:#x}")
    machine = _BY_BITS.get((machine, bits), machine)
    return _info(r, "PE", machine, bits, bool(characteristics & 0x2000), funcs, exported,
                 imports, {}, needed, dll)


_MACHO_CPUS = {7: "i386", 0x01000007: "x86_64", 12: "arm", 0x0100000C: "aarch64",
               0x0200000C: "aarch64", 18: "ppc", 0x01000012: "ppc64"}
_MACHO_THIN = {b"\xcf\xfa\xed\xfe": ("<", 64), b"\xce\xfa\xed\xfe": ("<", 32),
               b"\xfe\xed\xfa\xcf": (">", 64), b"\xfe\xed\xfa\xce": (">", 32)}
_LC_DYLIBS = {0xC, 0x20, 0x80000018, 0x8000001F, 0x80000023}   # LOAD, LAZY, WEAK, REEXPORT, UPWARD
_LC_SYMTAB, _LC_ID_DYLIB, _LC_SEGMENT, _LC_SEGMENT_64 = 0x2, 0xD, 0x1, 0x19
_S_CODE = 0x80000000 | 0x400                  # S_ATTR_PURE_INSTRUCTIONS | S_ATTR_SOME_INSTRUCTIONS


def _macho_commands(r: _Reader, bits: int, ncmds: int) -> tuple:
    """(dylib paths, section flags in order, LC_SYMTAB fields, install name)."""
    off = 32 if bits == 64 else 28
    dylibs, section_flags, symtab, install_name = [], [], None, None
    for _ in range(ncmds):
        cmd, size = r.unpack("II", off, "load command")
        if size < 8:
            raise r.error(f"load command {cmd:#x} at offset {off}: cmdsize {size} < 8")
        if cmd in _LC_DYLIBS or cmd == _LC_ID_DYLIB:
            name = r.cstr(off + r.unpack("I", off + 8, "dylib command")[0], "dylib", off + size)
            if cmd == _LC_ID_DYLIB:
                install_name = name
            else:
                dylibs.append(name)
        elif cmd == _LC_SYMTAB:
            symtab = r.unpack("IIII", off + 8, "LC_SYMTAB")
        elif cmd in (_LC_SEGMENT, _LC_SEGMENT_64):
            nsects_at, first, step, flags_at = ((64, 72, 80, 64) if cmd == _LC_SEGMENT_64
                                                else (48, 56, 68, 56))
            nsects = r.unpack("I", off + nsects_at, "segment command")[0]
            for sect in r.table(off + first, nsects, step, "sections"):
                section_flags.append(r.unpack("I", sect + flags_at, "section")[0])
        off += size
    return dylibs, section_flags, symtab, install_name


def _macho(r: _Reader, bits: int) -> BinaryInfo:
    cpu, _, filetype, ncmds, _, flags = r.unpack("iiIIII", 4, "Mach-O header")
    dylibs, section_flags, symtab, install_name = _macho_commands(r, bits, ncmds)
    funcs, exported, imports = set(), set(), {}
    symoff, nsyms, stroff, strsize = symtab or (0, 0, 0, 0)
    fmt = "IBBHQ" if bits == 64 else "IBBHI"
    for entry in r.table(symoff, nsyms, struct.calcsize(r.e + fmt), "symbol table"):
        strx, ntype, sect, desc, value = r.unpack(fmt, entry, "symbol")
        if ntype & 0xE0 or not ntype & 0x01:          # debugging (N_STAB) or not external
            continue
        name = r.cstr(stroff + strx, "symbol name", stroff + strsize)
        name = name[1:] if name.startswith("_") else name
        kind = ntype & 0x0E
        if kind == 0 and value == 0:                   # N_UNDF (value != 0: a common symbol)
            ordinal = desc >> 8 & 0xFF
            library = (dylibs[ordinal - 1] if flags & 0x80 and 1 <= ordinal <= len(dylibs)
                       else "")                        # MH_TWOLEVEL
            imports.setdefault(library, set()).add(name)
        elif not ntype & 0x10:                         # not N_PEXT (private extern)
            code = kind == 0x0E and 1 <= sect <= len(section_flags) and (
                section_flags[sect - 1] & _S_CODE)
            (funcs if code else exported).add(name)
    return _info(r, "Mach-O", _MACHO_CPUS.get(cpu, f"mach-o-cpu-{cpu:#x}"), bits,
                 filetype in (6, 8), funcs, exported, imports, {}, dylibs, install_name)


def _fat(path: str, data: bytes, arch: str | None) -> BinaryInfo:
    """One slice of a universal binary: the one whose machine is ``arch``."""
    r = _Reader(path, data, ">")
    wide = data[3] == 0xBF
    nfat = r.unpack("I", 4, "fat header")[0]
    fmt = "iiQQII" if wide else "iiIII"
    slices = {}
    for off in r.table(8, nfat, struct.calcsize(">" + fmt), "fat architectures"):
        cpu, _, offset, size = r.unpack(fmt, off, "fat architecture")[:4]
        slices[_MACHO_CPUS.get(cpu, f"mach-o-cpu-{cpu:#x}")] = (offset, size)
    if arch not in slices:
        raise r.error(f"a universal (fat) Mach-O with slices {', '.join(slices)}: pass"
                      f" arch= one of them" + (f" (not {arch!r})" if arch else ""))
    offset, size = slices[arch]
    r.table(offset, 1, max(size, 1), f"{arch} slice")
    endian, bits = _MACHO_THIN.get(data[offset:offset + 4], ("", 0))
    if not bits:
        raise r.error(f"the {arch} slice is not a thin Mach-O")
    return _macho(_Reader(path, data[offset:offset + size], endian), bits)


def inspect(path: str | Path, *, arch: str | None = None) -> BinaryInfo:
    """Read the ELF, PE or Mach-O binary ``path`` (never loading it); see :class:`BinaryInfo`.

    ``arch`` picks a slice of a universal Mach-O ('x86_64', 'aarch64'); without it such a
    file is refused, the message listing its slices. Raises :class:`BinaryFormatError` for
    a file that is empty, truncated, inconsistent or of another format, and ``OSError``
    when it cannot be read at all.
    """
    name = str(path)
    data = Path(path).read_bytes()
    magic = data[:4]
    try:
        if magic == b"\x7fELF":
            return _elf(name, data)
        if magic[:2] == b"MZ":
            return _pe(name, data)
        if magic in _MACHO_THIN:
            return _macho(_Reader(name, data, _MACHO_THIN[magic][0]), _MACHO_THIN[magic][1])
        if magic in (b"\xca\xfe\xba\xbe", b"\xca\xfe\xba\xbf") and len(data) >= 8 and \
                int.from_bytes(data[4:8], "big") < 32:   # a Java class has a version >= 45 there
            return _fat(name, data, arch)
    except (struct.error, IndexError, UnicodeError, OverflowError, RecursionError) as exc:
        raise BinaryFormatError(f"{name}: malformed binary ({type(exc).__name__}:"
                                f" {exc})") from None
    what = "an empty file" if not data else f"starts with {data[:8].hex(' ')}"
    raise BinaryFormatError(f"{name}: not an ELF, PE or Mach-O binary ({what})")

