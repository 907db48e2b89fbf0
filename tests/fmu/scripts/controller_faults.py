"""Faults against SlidingModeController.fmu, each case in a forked child; prints one JSON report.

Run in a subprocess by tests/fmu/test_controller_fmu_faults.py, so that a crash or a hang is a
counted outcome, not a dead test run. Each case runs in a child forked from this process (the
FMU loaded and the reference state serialized once), under a wall-clock alarm; the parent reads
how it ended:

    refused   a call returned fmi2Error (FMPy raised) and logged a message
    finite    every call returned fmi2OK and every output was finite
    nan       a call returned fmi2OK with a non-finite output
    silent    a call returned fmi2Error without a logged message
    crashed   the child died of a signal (a segfault, an abort)
    hung      the child outlived the alarm

Usage: controller_faults.py FMU MODE [N SEED]
MODE ``random``: N random 8-byte corruptions (offset and bytes from SEED) of a serialized state,
each restored with fmi2DeSerializeFMUstate and fmi2SetFMUstate, then 20 samples stepped;
``words``: each aligned 8-byte word of the state replaced by each of a few hostile patterns;
``field NAME VALUE``: the smc_state field NAME (an int) set to VALUE;
``huge-input``: inputs of 1e308 and -1e308; ``huge-step``: a step of 1e12 samples.
"""

from __future__ import annotations

import ctypes
import json
import os
import random
import signal
import struct
import sys
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
from controller.compiled import State
from tests.fmu.fmi import Instance

H = 2e-4
ALARM_S = 20
OUTPUTS = ("u", "alpha", "sigma", "sigma_dot", "v_hat", "a_hat")
INPUTS = {"y": 1e-3, "v": 0.01, "a": 0.1, "p_P": 5.3e5, "p_N": 5.2e5, "y_ref": 2e-3, "dy_ref": 0.01,
          "ddy_ref": 0.1, "dddy_ref": 1.0}
#: every piece with a state: the continuous exponent, the filtering third-order differentiator,
#: noise and quantisation, the delayed command
PARAMETERS = {"type": 3, "sensing": 1, "order": 3, "filter": 2, "L": 1e5, "y_noise": 1e-6, "p_noise": 50.0,
              "y_quant": 1e-7, "p_quant": 10.0, "delay_samples": 1, "seed": 7}
#: the patterns the ``words`` mode writes into each word: NaN, infinity, a huge double, -1 as an
#: integer, a large positive integer, zero, all ones
PATTERNS = (struct.pack("<d", float("nan")), struct.pack("<d", float("inf")), struct.pack("<d", 1e300),
            struct.pack("<q", -1), struct.pack("<q", 0x7FFFFFFF), bytes(8), b"\xff" * 8)
#: The FMU state ends with the model's ModelData (sliding_mode_fmu.c), whose first member is the
#: smc_state: after it, the noise generator (four 64-bit words, a double, an int: 48 bytes) and
#: five doubles (this sample's three noise values, the two standard deviations).
MODEL_DATA_TAIL = 48 + 5 * 8


def STATE_START(blob: bytes) -> int:
    return len(blob) - MODEL_DATA_TAIL - ctypes.sizeof(State)


CODES = {0: "refused", 1: "finite", 2: "nan", 3: "silent"}


def outcome(run) -> int:
    """Run ``run(instance)`` in this (forked) process; the exit code says how it ended."""
    errors_before = len(INSTANCE.errors())
    try:
        values = run(INSTANCE)
    except FMICallException:
        return 0 if len(INSTANCE.errors()) > errors_before else 3
    return 1 if np.all(np.isfinite(values)) else 2


def in_child(run) -> tuple[str, str]:
    """How ``run`` ended in a forked child, and the last error message it logged."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read_end)
        signal.alarm(ALARM_S)
        code = 4
        try:
            code = outcome(run)
            errors = INSTANCE.errors()
            os.write(write_end, (errors[-1] if errors else "").encode()[:4000])
        finally:
            os._exit(code)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as pipe:
        message = pipe.read().decode(errors="replace")
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        return ("hung" if os.WTERMSIG(status) == signal.SIGALRM else "crashed"), message
    return CODES.get(os.WEXITSTATUS(status), "crashed"), message


def restore_and_step(blob: bytes):
    def run(inst: Instance) -> np.ndarray:
        state = inst.fmu.deSerializeFMUstate(blob)
        inst.fmu.setFMUstate(state)
        rows = [inst.get(*OUTPUTS)]
        for _ in range(20):
            inst.step(H)
            rows.append(inst.get(*OUTPUTS))
        return np.array(rows)

    return run


def huge_input(value: float):
    def run(inst: Instance) -> np.ndarray:
        inst.set(**{name: value for name in INPUTS})
        rows = [inst.get(*OUTPUTS)]
        inst.step(H)
        rows.append(inst.get(*OUTPUTS))
        return np.array(rows)

    return run


def huge_step(inst: Instance) -> np.ndarray:
    inst.fmu.doStep(currentCommunicationPoint=inst.time, communicationStepSize=1e12 * H)
    return inst.get(*OUTPUTS)


def main() -> None:
    global INSTANCE
    fmu, mode = sys.argv[1], sys.argv[2]
    INSTANCE = Instance(Path(fmu), params=PARAMETERS)
    INSTANCE.set(**INPUTS)
    for _ in range(50):  # a state away from the start: every level and the noise moved
        INSTANCE.step(H)
    state = INSTANCE.fmu.getFMUstate()
    blob = bytes(INSTANCE.fmu.serializeFMUstate(state))
    cases: list[tuple[str, object]] = []
    if mode == "random":
        n, seed = int(sys.argv[3]), int(sys.argv[4])
        rng = random.Random(seed)
        for i in range(n):
            offset = rng.randrange(len(blob) - 8)
            corrupted = bytearray(blob)
            corrupted[offset:offset + 8] = rng.randbytes(8)
            cases.append((f"case {i}: offset {offset}", restore_and_step(bytes(corrupted))))
    elif mode == "words":
        for offset in range(0, len(blob) - 7, 8):
            for i, pattern in enumerate(PATTERNS):
                corrupted = bytearray(blob)
                corrupted[offset:offset + 8] = pattern
                cases.append((f"offset {offset} pattern {i}", restore_and_step(bytes(corrupted))))
    elif mode == "field":
        name, value = sys.argv[3], int(sys.argv[4])
        corrupted = bytearray(blob)
        at = STATE_START(blob) + getattr(State, name).offset
        corrupted[at:at + 4] = struct.pack("<i", value)
        cases.append((f"{name} = {value}", restore_and_step(bytes(corrupted))))
    elif mode == "huge-input":
        cases = [("1e308", huge_input(1e308)), ("-1e308", huge_input(-1e308))]
    elif mode == "huge-step":
        cases = [("1e12 samples", huge_step)]
    else:
        raise SystemExit(f"unknown mode {mode!r}")
    cases.append(("the state itself", restore_and_step(blob)))  # the control: a finite continuation
    results = {name: in_child(run) for name, run in cases}
    print(json.dumps({"size": len(blob), "results": {k: v[0] for k, v in results.items()},
                      "messages": {k: v[1] for k, v in results.items()}}))


if __name__ == "__main__":
    main()
