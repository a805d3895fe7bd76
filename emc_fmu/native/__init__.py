"""The native kind of the EMC FMUs: the same four FMUs in C, with no Python on the host.

* ``core/``: the embeddable cores (EMC, PI, motor, robot, a Python-compatible random
  generator): C99, no heap, no I/O, no global state, ``<math.h>`` only; usable in firmware.
* ``fmi2/``: the FMI 2.0 co-simulation layer, written once for every FMU.
* ``models/``: per FMU, the map from its variables onto its core (no FMI in it).
* ``codegen.py``: the C that is generated from the one interface table
  (``emc_fmu/fmi/interface.py``) at build time; ``build.py``: ``emc-fmu build --kind native``;
  ``toolchain.py``: the C compilers (the host's, Zig for Windows and macOS);
  ``binfmt.py``: reading ELF, PE and Mach-O binaries without running them.

Nothing here runs inside an FMU of the pythonfmu kind (the build leaves this folder out).
"""
