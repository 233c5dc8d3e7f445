"""The C ideal drives FMU (fmu_sources/ideal_drives) through fmpy: the same bits as its Python
reference (reference.py, packaged as ideal_drives_py) over a master's calling sequence, the
physics of an ideal source written out, the table's ranges, the FMU state."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_helpers import DRIVE_ENERGY_OUTPUTS, DRIVE_OUTPUTS, Driven, built_unzipped
from fmu_sources import ideal_drives

N = 6
OUTPUTS = DRIVE_OUTPUTS + DRIVE_ENERGY_OUTPUTS


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """{name: (path, model description, unzipped directory)} of the C unit and its reference."""
    out = tmp_path_factory.mktemp("ideal_drives")
    return built_unzipped((ideal_drives.unit_spec(), ideal_drives.python_unit_spec()), out)


def unit(built, name, instance="unit", init=True):
    path, md, directory = built[name]
    return Driven(None, instance, init=init, unzipped=(md, directory))


def outputs(u: Driven) -> np.ndarray:
    return np.concatenate([np.atleast_1d(u.get(name)) for name in OUTPUTS])


def test_fmu_is_valid_with_the_references_variables(built):
    """Valid; the variables of the Python unit it replaced (same value references, so the
    same recorded messages); nothing in resources/ (no Python, no data)."""
    path, md, _ = built["ideal_drives"]
    assert validate_fmu(str(path)) == []
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canHandleVariableCommunicationStepSize
    _, md_py, _ = built["ideal_drives_py"]
    assert [(v.name, v.valueReference, v.causality, v.start) for v in md.modelVariables] == [
        (v.name, v.valueReference, v.causality, v.start) for v in md_py.modelVariables
    ]
    import zipfile

    assert not [n for n in zipfile.ZipFile(path).namelist() if n.startswith("resources/")]


def test_same_bits_as_the_python_reference(built):
    """200 steps of varying size with inputs as a master sets them: torques inside and beyond
    the peak (both signs, exactly 0), speeds of both signs (exactly 0 too); every output of the
    C unit equals the reference's bit for bit, after initialization and after every step."""
    rng = np.random.default_rng(4)
    units = [unit(built, "ideal_drives", "c"), unit(built, "ideal_drives_py", "py")]
    peak = units[0].get("tau_peak")
    got = [[outputs(u)] for u in units]
    for k in range(200):
        tau = rng.uniform(-2.0, 2.0, N) * peak
        tau[rng.uniform(size=N) < 0.1] = 0.0
        omega = rng.uniform(-300.0, 300.0, N)
        omega[rng.uniform(size=N) < 0.1] = 0.0
        h = (1e-3, 5e-4, 2e-3, 1.6e-13)[k % 4]
        for u, record in zip(units, got):
            u.set("tau_m_ref", tau)
            u.set("omega_m", omega)
            u.set("theta_m", rng.uniform(-1.0, 1.0, N))
            u.step(h)
            record.append(outputs(u))
    for u in units:
        u.close()
    assert np.array_equal(np.array(got[0]), np.array(got[1]))
    assert np.abs(np.array(got[0])).max() > 1.0  # something moved


def test_an_ideal_source_written_out(built):
    """tau_m = clip(tau_m_ref, +-tau_peak), i_q = tau_m / k_t, p_elec = tau_m omega_m, no
    losses (i_d, voltages, currents, p_copper all 0), e_dc = e_mech = sum of p_dc h."""
    u = unit(built, "ideal_drives")
    peak, k_t = u.get("tau_peak"), u.get("k_t")
    tau_ref = np.array([1.0, -3.0, 100.0, -100.0, 0.5, 0.0])
    omega = np.linspace(-100.0, 150.0, N)
    expected = np.clip(tau_ref, -peak, peak)
    energy = 0.0
    for h in (1e-3, 2e-3, 1e-4):
        u.set("tau_m_ref", tau_ref)
        u.set("omega_m", omega)
        u.step(h)
        energy += np.sum(expected * omega) * h
    assert np.array_equal(u.get("tau_m"), expected)
    assert np.allclose(u.get("i_q"), expected / k_t, rtol=1e-15, atol=0)
    assert np.allclose(u.get("p_elec"), expected * omega, rtol=1e-15, atol=0)
    for name in ("i_d", "v_d", "v_q", "i_a", "i_b", "i_c", "duty_a", "p_copper"):
        assert np.all(u.get(name) == 0.0), name
    assert u.get("e_copper") == 0.0
    assert u.get("e_dc") == u.get("e_mech") and abs(u.get("e_dc") - energy) <= 1e-12 * abs(energy)
    u.close()


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("k_t[1]", -1.0, "k_t[1] = -1: expected >= 9.9999999999999995e-07 (its min)"),
        ("tau_peak[6]", 2e6, "tau_peak[6] = 2000000: expected <= 1000000 (its max)"),
    ],
)
def test_a_parameter_outside_its_range_is_refused(built, name, value, message):
    """The C unit refuses the set; the reference the exit of initialization, in the same words."""
    c = unit(built, "ideal_drives", "bad", init=False)
    with pytest.raises(FMICallException):
        c.set(name, value)
    assert message in c.messages[-1]
    c.fmu.freeInstance()
    py = unit(built, "ideal_drives_py", "bad", init=False)
    py.set(name, value)
    py.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        py.fmu.exitInitializationMode()
    assert any(message in m for m in py.messages), py.messages
    py.fmu.freeInstance()


def test_fmu_state_repeats_the_run(built):
    u = unit(built, "ideal_drives")
    u.set("tau_m_ref", 1.0)
    u.set("omega_m", 50.0)
    u.step(1e-3)
    saved = u.fmu.getFMUState()
    u.step(1e-3)
    first = outputs(u)
    u.fmu.setFMUState(saved)
    u.t -= 1e-3
    u.step(1e-3)
    assert np.array_equal(outputs(u), first)
    u.fmu.freeFMUState(saved)
    u.close()
