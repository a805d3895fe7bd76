"""The README's firmware example of the EMC core: compiled with the strict flags, run against
the motor core as a simulated plant (irregular sampling, lost measurements), and compiled for
32-bit ARM. The block is read from README.md, so the README cannot drift from what works."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from emc_fmu.native import toolchain

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "emc_fmu" / "native" / "core"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-ffp-contract=off"]

HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include "motor_core.h"

int control_init(void);
void control_sample(void);

static motor plant;
static double now, applied;
static unsigned long rng = 12345u;

static unsigned next(void) { rng = rng * 1103515245u + 12345u; return (unsigned)(rng >> 16) & 0x7fffu; }
double clock_s(void) { return now; }
int read_speed(double *y) { if (next() % 10u == 0u) return 0; *y = plant.omega_meas; return 1; }
double reference(double t) { return t < 5.0 ? 6.0 : -4.0; }
void apply_voltage(double u) { applied = u; }

int main(void) {
    motor_params p;
    core_problem why;
    double before_step = 0.0;
    int k;
    motor_default_params(&p);
    if (motor_init(&plant, &p, 0.0, 0.0, &why) != CORE_OK) return 2;
    if (control_init() != 0) return 3;
    for (k = 0; now < 10.0; k++) {
        double h = 0.01 + 0.02 * (double)(next() % 1000u) / 1000.0;   /* 10 to 30 ms */
        control_sample();
        if (motor_step(&plant, h, applied, 0.0, 1) != CORE_OK) return 4;
        now += h;
        if (now < 5.0) before_step = plant.omega;
    }
    printf("%d %.6f %.6f %.6f\n", k, before_step, plant.omega, applied);
    return 0;
}
"""


def example() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- firmware-example -->\n```c\n(.*?)```", text, re.S)
    assert m, "README.md has no firmware example block"
    return m.group(1)


def test_the_firmware_example_controls_a_simulated_motor(tmp_path):
    cc = toolchain.host_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    (tmp_path / "task.c").write_text(example())
    (tmp_path / "rig.c").write_text(HARNESS)
    exe = tmp_path / "rig"
    subprocess.run([*cc, *STRICT, "-O2", f"-I{CORE}", "-o", str(exe), str(tmp_path / "task.c"),
                    str(tmp_path / "rig.c"), str(CORE / "emc_core.c"), str(CORE / "motor_core.c"),
                    str(CORE / "pyrandom.c"), "-lm"], check=True, capture_output=True, text=True)
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    steps, before, end, u = map(float, run.stdout.split())
    assert 300 < steps < 1100                     # irregular 10-30 ms samples over 10 s
    assert abs(before - 6.0) < 0.5 and abs(end + 4.0) < 0.5, run.stdout
    assert abs(u) < 12.0                          # within the supply at the end


def test_the_firmware_example_compiles_for_32_bit_arm(tmp_path):
    if toolchain.zig_compiler() is None:
        pytest.skip("Zig is not installed (pip install ziglang)")
    (tmp_path / "task.c").write_text(example())
    warnings = toolchain.compile_check("arm-linux-musleabihf",
                                       [tmp_path / "task.c", CORE / "emc_core.c"],
                                       include_dirs=[CORE])
    assert warnings == ""                         # and an error would have raised
