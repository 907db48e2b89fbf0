"""SlidingModeController.fmu computes its constants from the parameters an importing tool set, by
the Python derivation's operations (controller/constants.py, generated into smc_constants.h):
the Python controller at those values, bit for bit."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from controller import constants, layout
from controller.base import Measurement, Reference
from controller.compiled import State
from controller.compiled import assign as compiled_assign
from controller.fmus import NOMINAL_KEYS, OUTPUTS, sliding_mode_controller
from controller.laws import Continuous, Linear, Switching, Twisting
from controller.nominal import NominalModel, nominal_parameters
from controller.sensing import Sensing
from controller.settings import SENSING_MODES
from controller.sliding import SlidingModeController
from tests.bits import same_bits
from tests.controller.test_controller_native import samples

from .fmi import Instance

pytestmark = pytest.mark.fmu
TS = 2e-4
#: Parameters changed before initialisation, away from every default the build knows.
CHANGES = {
    "gains and the nominal model": {"k1": 2800.0, "k2": 1300.0, "lam": 12.5, "u_max": 8.0, "nominal_M": 4.1,
                                    "nominal_T": 301.0, "nominal_S": 0.0047, "nominal_C_max": 2.7e-8,
                                    "nominal_phi_scale": 1.3, "nominal_psi_scale": 0.8, "nominal_b_v": 41.0},
    "continuous, third order, filtering 2, noise": {"type": 3, "k_alpha": 11.0, "eps_s": 0.02, "eps_sd": 0.6,
                                                    "order": 3, "filter": 2, "L": 3.7e4, "y_noise": 2e-6,
                                                    "p_quant": 70.0, "seed": 11},
    "second order, filtering 1, delayed": {"filter": 1, "L": 5e3, "delay_samples": 1, "y_quant": 1e-6},
    "linear filter, twisting": {"type": 0, "sensing": 2, "w_f": 1700.0, "p_noise": 40.0, "seed": 3},
    "ideal, linear law, another period": {"type": 1, "sensing": 0, "Ts": 1e-4, "nominal_V0": 3.1e-4},
}


def fmu_parameters(changes: dict) -> dict:
    return {**sliding_mode_controller().defaults(), **changes}


def python_controller(changes: dict) -> SlidingModeController:
    """The Python law at the FMU's parameters."""
    p = fmu_parameters(changes)
    Ts = p["Ts"]
    policy = {0: Twisting, 1: Linear}.get(int(p["type"]), lambda: None)() or (
        Switching(p["eps_s"], p["eps_sd"]) if p["type"] == 2 else Continuous(Ts, p["k_alpha"], p["eps_s"], p["eps_sd"]))
    sensing = Sensing(SENSING_MODES[int(p["sensing"])], Ts=Ts, L=p["L"], order=int(p["order"]), filter=int(p["filter"]),
                      w_f=p["w_f"], y_noise=p["y_noise"], y_quant=p["y_quant"], p_noise=p["p_noise"],
                      p_quant=p["p_quant"], seed=int(p["seed"]))
    nominal = NominalModel({**nominal_parameters(), **{k: p[f"nominal_{k}"] for k in NOMINAL_KEYS}})
    return SlidingModeController(policy, Ts=Ts, k1=p["k1"], k2=p["k2"], lam=p["lam"], u_max=p["u_max"],
                                 delay_samples=int(p["delay_samples"]), sensing=sensing, nominal=nominal)


@pytest.mark.parametrize("changes", CHANGES.values(), ids=list(CHANGES))
def test_parameters_set_before_initialisation_give_the_python_controllers_bits(fmus, changes):
    measured, reference = samples(1500, seed=4)
    inst = Instance(fmus["SlidingModeController"], params=changes)
    python = python_controller(changes)
    python.reset()
    h = fmu_parameters(changes)["Ts"]
    got, expected = [], []
    names = ("y", "v", "a", "p_P", "p_N", "y_ref", "dy_ref", "ddy_ref", "dddy_ref")
    for m, r in zip(measured.tolist(), reference.tolist(), strict=True):
        inst.set(**dict(zip(names, m + r, strict=True)))
        got.append(inst.get(*OUTPUTS))
        inst.step(h)
        out = python.step(0.0, Measurement._make(m), Reference._make(r))
        expected.append((out.u, out.alpha, out.sigma, out.sigma_dot, out.v_hat, out.a_hat))
    assert inst.errors() == []
    got_array, expected_array = np.array(got), np.array(expected)
    assert np.isfinite(expected_array).all() and np.ptp(expected_array[:, 0]) > 0.0  # a command that moves
    same_bits(got_array, expected_array)
    inst.free()


@pytest.mark.parametrize("changes", CHANGES.values(), ids=list(CHANGES))
def test_the_fmus_constants_are_the_python_objects_bit_for_bit(fmus, changes):
    """The smc_state the FMU derived (read from its serialized state) against the twin's, which
    holds what the Python objects computed; and the derivation on floats (constants.smc_constants)
    against both."""
    inst = Instance(fmus["SlidingModeController"], params=changes)
    state = inst.fmu.getFMUstate()
    blob = bytes(inst.fmu.serializeFMUstate(state))
    inst.fmu.freeFMUstate(state)
    inst.free()
    tail = 48 + 5 * 8  # ModelData after its smc_state: the noise generator, five doubles (sliding_mode_fmu.c)
    derived = State.from_buffer_copy(blob, len(blob) - tail - ctypes.sizeof(State))
    twin = python_controller(changes).native()._state
    p = fmu_parameters(changes)
    floats = constants.smc_constants({k: int(v) if k in ("type", "sensing", "order", "filter", "taylor",
                                                         "delay_samples") else v for k, v in p.items()})
    from_floats = State()
    for name, value in floats.items():
        compiled_assign(from_floats, name, value)
    for name in layout.CONSTANTS:
        field = getattr(State, name)
        fmu_bytes, twin_bytes, float_bytes = (ctypes.string_at(ctypes.addressof(st) + field.offset, field.size)
                                              for st in (derived, twin, from_floats))
        assert fmu_bytes == twin_bytes == float_bytes, name
