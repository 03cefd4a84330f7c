"""No leaks: 10,000 instantiate/free cycles and 10^6 doSteps in one process.

A small C driver, compiled here, loads the FMU binary with dlopen and runs

1. 10,000 life cycles: instantiate, set q, enter/exit initialization, two doSteps, get,
   serialize, deserialize and free an FMU state, terminate, free;
2. 10^6 doSteps of one instance (inputs changing every step; FMI 3: 10^5, the step code is
   shared with FMI 2).  Robot: the three-finger hand (the smaller, faster one).

It reads its resident set size (``/proc/self/statm``) after each half of each phase and
prints the figures; the test asserts the growth over the second half of each phase (the
first half is warm-up: allocator pools, page faults of the library) stays below 1 MB.

Under ``tests/sanitize.sh`` (``$FMU_SANITIZE_RUNTIME`` set) the driver is built with
ASan + UBSan and run with LeakSanitizer on instead (10x fewer iterations; RSS is not
meaningful with ASan's quarantine): any leaked block fails the test.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_controller.build import fmi_include_dir
from fmu_controller.package import platform_folder
from fmu_helpers import ROBOTS, Driver, start_pose, unzipped

SANITIZE_RT = os.environ.get("FMU_SANITIZE_RUNTIME", "")
CYCLES = 10_000 if not SANITIZE_RT else 1_000
#: doSteps per FMI version: 10^6 for FMI 2; FMI 3 shares the step code (fmu_common.c) and
#: runs 10^5 to keep the test near a minute.
STEPS = {2: 1_000_000, 3: 100_000} if not SANITIZE_RT else {2: 100_000, 3: 20_000}
RSS_LIMIT_KB = 1024

_DRIVER = r"""
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#if FMI_V == 2
#include "fmi2FunctionTypes.h"
#else
#include "fmi3FunctionTypes.h"
#endif

static long rss_kb(void) {
    long pages = 0, res = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (!f || fscanf(f, "%ld %ld", &pages, &res) != 2) { if (f) fclose(f); return -1; }
    fclose(f);
    return res * (sysconf(_SC_PAGESIZE) / 1024);
}

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "missing %s\n", name); exit(2); }
    return p;
}
#define LOAD(T, name) T *name##_ = NULL; *(void **)&name##_ = sym(lib, #name)
#define CHECK(x) do { int s_ = (int)(x); if (s_ > 1) { fprintf(stderr, "%s -> %d (line %d)\n", #x, s_, __LINE__); return 3; } } while (0)

#if FMI_V == 2
static void lg(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; fprintf(stderr, "FMU: %s\n", m);
}
#else
static void lg(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m) {
    (void)e; (void)s; (void)c; fprintf(stderr, "FMU: %s\n", m);
}
#endif

int main(int argc, char **argv) {
    /* argv: lib token cycles steps nq vr0 [vr1 ...] q0_1 ... q0_nq */
    void *lib = dlopen(argv[1], RTLD_NOW);
    const char *token = argv[2];
    long cycles = atol(argv[3]), steps = atol(argv[4]), k;
    int nq = atoi(argv[5]), nvr = FMI_V == 2 ? nq : 1, i;
    unsigned int vr[64];
    double q0[64], q[64], h = 0.0005, t;
    long r[6] = {0, 0, 0, 0, 0, 0};
    if (argc < 7) { fprintf(stderr, "usage: lib token cycles steps nq vrs... q0...\n"); return 1; }
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    for (i = 0; i < nvr; i++) vr[i] = (unsigned int)atol(argv[6 + i]);
    for (i = 0; i < nq; i++) q0[i] = atof(argv[6 + nvr + i]);
#if FMI_V == 2
    fmi2CallbackFunctions cb = {lg, calloc, free, NULL, NULL};
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate); LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance);
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode);
    LOAD(fmi2DoStepTYPE, fmi2DoStep); LOAD(fmi2SetRealTYPE, fmi2SetReal); LOAD(fmi2GetRealTYPE, fmi2GetReal);
    LOAD(fmi2TerminateTYPE, fmi2Terminate); LOAD(fmi2GetFMUstateTYPE, fmi2GetFMUstate);
    LOAD(fmi2FreeFMUstateTYPE, fmi2FreeFMUstate); LOAD(fmi2SerializedFMUstateSizeTYPE, fmi2SerializedFMUstateSize);
    LOAD(fmi2SerializeFMUstateTYPE, fmi2SerializeFMUstate); LOAD(fmi2DeSerializeFMUstateTYPE, fmi2DeSerializeFMUstate);
#define INSTANTIATE() fmi2Instantiate_("leak", fmi2CoSimulation, token, "", &cb, fmi2False, fmi2False)
#define ENTER(c) (fmi2SetupExperiment_(c, 0, 0.0, 0.0, 0, 0.0) > 1 ? 3 : fmi2EnterInitializationMode_(c))
#define STEP(c, t) fmi2DoStep_(c, t, h, fmi2True)
#define SETQ(c) fmi2SetReal_(c, vr, nvr, q)
#define GETQ(c, out) fmi2GetReal_(c, vr, nvr, out)
    typedef fmi2Component Comp; typedef fmi2FMUstate State;
#define GETSTATE fmi2GetFMUstate_
#define FREESTATE fmi2FreeFMUstate_
#define SIZE fmi2SerializedFMUstateSize_
#define SERIALIZE fmi2SerializeFMUstate_
#define DESERIALIZE fmi2DeSerializeFMUstate_
#define EXIT fmi2ExitInitializationMode_
#define TERMINATE fmi2Terminate_
#define FREE fmi2FreeInstance_
    typedef char Byte;
#else
    LOAD(fmi3InstantiateCoSimulationTYPE, fmi3InstantiateCoSimulation); LOAD(fmi3FreeInstanceTYPE, fmi3FreeInstance);
    LOAD(fmi3EnterInitializationModeTYPE, fmi3EnterInitializationMode);
    LOAD(fmi3ExitInitializationModeTYPE, fmi3ExitInitializationMode);
    LOAD(fmi3DoStepTYPE, fmi3DoStep); LOAD(fmi3SetFloat64TYPE, fmi3SetFloat64); LOAD(fmi3GetFloat64TYPE, fmi3GetFloat64);
    LOAD(fmi3TerminateTYPE, fmi3Terminate); LOAD(fmi3GetFMUStateTYPE, fmi3GetFMUState);
    LOAD(fmi3FreeFMUStateTYPE, fmi3FreeFMUState); LOAD(fmi3SerializedFMUStateSizeTYPE, fmi3SerializedFMUStateSize);
    LOAD(fmi3SerializeFMUStateTYPE, fmi3SerializeFMUState); LOAD(fmi3DeserializeFMUStateTYPE, fmi3DeserializeFMUState);
    fmi3Boolean b1, b2, b3; fmi3Float64 last;
#define INSTANTIATE() fmi3InstantiateCoSimulation_("leak", token, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, lg, NULL)
#define ENTER(c) fmi3EnterInitializationMode_(c, fmi3False, 0.0, 0.0, fmi3False, 0.0)
#define STEP(c, t) fmi3DoStep_(c, t, h, fmi3True, &b1, &b2, &b3, &last)
#define SETQ(c) fmi3SetFloat64_(c, vr, 1, q, (size_t)nq)
#define GETQ(c, out) fmi3GetFloat64_(c, vr, 1, out, (size_t)nq)
    typedef fmi3Instance Comp; typedef fmi3FMUState State;
#define GETSTATE fmi3GetFMUState_
#define FREESTATE fmi3FreeFMUState_
#define SIZE fmi3SerializedFMUStateSize_
#define SERIALIZE fmi3SerializeFMUState_
#define DESERIALIZE fmi3DeserializeFMUState_
#define EXIT fmi3ExitInitializationMode_
#define TERMINATE fmi3Terminate_
#define FREE fmi3FreeInstance_
    typedef unsigned char Byte;
#endif
    memcpy(q, q0, sizeof q);
    r[0] = rss_kb();
    for (k = 0; k < cycles; k++) {
        Comp c = INSTANTIATE();
        State s = NULL, s2 = NULL;
        size_t n = 0;
        Byte *buf;
        double out[64];
        if (!c) { fprintf(stderr, "instantiate failed at cycle %ld\n", k); return 3; }
        CHECK(ENTER(c));
        CHECK(SETQ(c));
        CHECK(EXIT(c));
        CHECK(STEP(c, 0.0));
        CHECK(STEP(c, h));
        CHECK(GETQ(c, out));
        CHECK(GETSTATE(c, &s));
        CHECK(SIZE(c, s, &n));
        buf = (Byte *)malloc(n);
        CHECK(SERIALIZE(c, s, buf, n));
        CHECK(DESERIALIZE(c, buf, n, &s2));
        free(buf);
        CHECK(FREESTATE(c, &s));
        CHECK(FREESTATE(c, &s2));
        CHECK(TERMINATE(c));
        FREE(c);
        if (k == cycles / 2 - 1) r[1] = rss_kb();
    }
    r[2] = rss_kb();
    {
        Comp c = INSTANTIATE();
        if (!c) return 3;
        CHECK(ENTER(c));
        CHECK(SETQ(c));
        CHECK(EXIT(c));
        r[3] = rss_kb();
        for (k = 0, t = 0.0; k < steps; k++, t += h) {
            for (i = 0; i < nq; i++) q[i] = q0[i] + 1e-3 * (double)((k + 7 * i) % 100) / 100.0;
            CHECK(SETQ(c));
            CHECK(STEP(c, t));
            if (k == steps / 2 - 1) r[4] = rss_kb();
        }
        r[5] = rss_kb();
        CHECK(TERMINATE(c));
        FREE(c);
    }
    printf("RSS_KB %ld %ld %ld %ld %ld %ld\n", r[0], r[1], r[2], r[3], r[4], r[5]);
    dlclose(lib);
    return 0;
}
"""


def _build_driver(tmp_path: Path, version: int) -> Path:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    assert cc, "no C compiler"
    src = tmp_path / f"leak{version}.c"
    src.write_text(_DRIVER)
    exe = tmp_path / f"leak{version}"
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-DFMI_V={version}"]
    if SANITIZE_RT:
        flags += ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"]
    cmd = [cc, *flags, "-I", str(fmi_include_dir(version)), "-o", str(exe), str(src), "-ldl"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return exe


@pytest.mark.parametrize("version", [2, 3])
def test_instantiate_free_cycles_and_long_run_do_not_grow_rss(version, tmp_path):
    robot = "three_finger_hand" if "three_finger_hand" in ROBOTS else ROBOTS[0]
    unz = unzipped(robot, version)
    md = read_model_description(unz)
    folder, ext = platform_folder(version)
    lib = Path(unz) / "binaries" / folder / (md.coSimulation.modelIdentifier + ext)
    d = Driver(robot, version)
    vrs, nq = d.vr("q"), d.size("q")
    d.free()
    q0 = start_pose(robot, nq)
    exe = _build_driver(tmp_path, version)
    token = md.guid if version == 2 else md.instantiationToken
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)  # the driver is not Python: with ASan it is linked against it
    if SANITIZE_RT:
        env["ASAN_OPTIONS"] = "detect_leaks=1:abort_on_error=0:halt_on_error=1"
    args = [str(exe), str(lib), token, str(CYCLES), str(STEPS[version]), str(nq), *map(str, vrs), *map(repr, map(float, q0))]
    res = subprocess.run(args, capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, f"rc {res.returncode}\n{res.stderr[-4000:]}"
    m = re.search(r"RSS_KB (-?\d+) (-?\d+) (-?\d+) (-?\d+) (-?\d+) (-?\d+)", res.stdout)
    assert m, res.stdout
    r = np.array([int(x) for x in m.groups()])
    assert np.all(r > 0), r
    cyc_growth, step_growth = r[2] - r[1], r[5] - r[4]
    print(f"\nFMI {version} {robot}: {CYCLES} instantiate/free cycles: RSS {r[0]} -> {r[1]} -> {r[2]} kB "
          f"(second half +{cyc_growth} kB); {STEPS[version]} doSteps: RSS {r[3]} -> {r[4]} -> {r[5]} kB "
          f"(second half +{step_growth} kB)")
    if SANITIZE_RT:
        return  # LeakSanitizer ran at exit (rc 0: no leak); RSS is not meaningful under ASan
    assert cyc_growth < RSS_LIMIT_KB, r
    assert step_growth < RSS_LIMIT_KB, r
