"""The discrete controller as a CS FMU: bitwise equal to the toolbox's step, whole periods only,
co-simulated with the plant FMU against simulate_sampled, bad input."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.discrete_controller import discrete_controller_spec, export_discrete_controller_fmu
from dmeda_ctrl.models.discrete_control import discretise
from dmeda_ctrl.models.entry import resolve_model

pytestmark = pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler"
)

T = 0.01


@pytest.fixture(scope="module")
def cartpole():
    return resolve_model("cartpole")


class _Slave:
    """An FMI 2 CS FMU driven by hand (fmpy)."""

    def __init__(self, path, name, start=None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in (start or {}).items():
            self.set(k, v)
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def set(self, name, value):
        self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, name):
        return self.fmu.getReal([self.vr[name]])[0]

    def step(self, h):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def test_fmu_steps_bitwise_like_the_controller(cartpole, tmp_path):
    """10^3 samples of a random-walk measurement and a square set-point (current form, one
    sample of delay): the FMU's command equals DiscreteController.run bit for bit; a step of
    2T is two samples with the inputs held; T/2 is refused by the FMU."""
    from fmpy.fmi1 import FMICallException

    ctrl = discretise(cartpole.loop, T, "zoh", "current", delay_samples=1)
    res = export_discrete_controller_fmu(ctrl, tmp_path / "ctrl.fmu")
    assert res.problems == () and res.interface == "cs" and res.fixed_step == T
    assert res.variables == ("eso_z1", "eso_z2", "eso_z3", "u_hist0", "x", "x_ref", "F")
    rng = np.random.default_rng(3)
    K = 1000
    y, r = np.cumsum(rng.normal(0.0, 0.01, K)), np.where(np.arange(K) % 200 < 100, 1.0, -0.5)
    want, _ = ctrl.run(y, r)
    s = _Slave(tmp_path / "ctrl.fmu", "c")
    got = []
    for k in range(K):
        s.set("x", y[k])
        s.set("x_ref", r[k])
        got.append(s.get("F"))
        s.step(T)
    assert np.array_equal(np.array(got), want)
    s.step(2 * T)  # samples K and K+1 with y[K-1], r[K-1] held; F is then u[K+2]
    want2, _ = ctrl.run(np.r_[y, [y[-1]] * 3], np.r_[r, [r[-1]] * 3])
    assert s.get("F") == want2[-1]
    with pytest.raises(FMICallException, match="status 3"):
        s.step(T / 2)
    s.close()


def test_cosimulation_with_the_plant_fmu_equals_simulate_sampled(cartpole, tmp_path):
    """Controller FMU (period T) and the cart-pole plant FMU (CS, RK4 at T/4, the command held)
    stepped together by hand from theta = 0.2 rad with a 0.5 m set-point equal
    simulate_sampled (the same RK4 substeps) to 1e-9 over 300 samples."""
    from dmeda_ctrl.fmu.export import export_model
    from dmeda_ctrl.models.sampled import simulate_sampled

    loop, model = cartpole.loop, cartpole.model
    ctrl = discretise(loop, T)
    export_discrete_controller_fmu(ctrl, tmp_path / "ctrl.fmu")
    export_model(model, tmp_path / "plant.fmu", fmi="2.0", interface="cs", step=T / 4)
    plant = _Slave(tmp_path / "plant.fmu", "p", {"theta": 0.2})
    c = _Slave(tmp_path / "ctrl.fmu", "c")
    K = 300
    xs = []
    for _ in range(K):
        c.set("x", plant.get("x"))
        c.set("x_ref", 0.5)
        plant.set("F", c.get("F"))
        xs.append([plant.get(n) for n in ("x", "theta", "dx", "dtheta")])
        plant.step(T)
        c.step(T)
    xs.append([plant.get(n) for n in ("x", "theta", "dx", "dtheta")])
    plant.close()
    c.close()
    sim = simulate_sampled(
        loop,
        ctrl,
        K * T,
        substeps=4,
        plant_x0=[0.0, 0.2, 0.0, 0.0],
        controller_state=ctrl.initial_state,
        u=[0.5],
    )
    xs = np.array(xs)
    assert np.abs(xs - sim.plant_states).max() <= 1e-9 * max(1.0, np.abs(sim.plant_states).max())
    assert np.abs(sim.plant_states[-1, 0] - 0.5) < 0.1  # it is tracking, not a trivial run


def test_bad_input(cartpole, tmp_path):
    from dmeda_ctrl.fmu.build import export_spec

    with pytest.raises(FMUInputError, match="must be a DiscreteController"):
        discrete_controller_spec(cartpole.loop)
    spec = discrete_controller_spec(discretise(cartpole.loop, T))
    with pytest.raises(FMUInputError, match="Co-Simulation FMU"):
        export_spec(spec, tmp_path / "x.fmu", fmi=3, interface="me")
    assert not (tmp_path / "x.fmu").exists()


def test_robot_controller_fmu_with_the_robot_plant_fmu_equals_track_period(tmp_path):
    """The robot's discrete DME-DA (zoh, T = 10 ms, one sample of delay) as a controller FMU
    and the robot plant FMU (CS, RK4 at T/4) stepped together by hand on the circle from a
    0.1 m lateral offset equal simulate_sampled_robot (what ``dmeda track --period T --dt T/4``
    runs: the same RK4 substeps) to 1e-9 over 200 samples (2 s; measured: bit for bit); the
    first two torques (the same inputs) bit for bit."""
    from dmeda_ctrl.fmu.export import export_plant_fmu
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da
    from dmeda_ctrl.models.plant import PLANT_STATES
    from dmeda_ctrl.models.sampled_robot import simulate_sampled_robot
    from dmeda_ctrl.models.tracking_loop import closed_loop
    from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

    loop = closed_loop(reference="circle")
    x0 = loop.x0(0.1)
    ctrl = discretise_dme_da(T, delay_samples=1)
    ctrl = dataclasses.replace(ctrl, initial_state=np.r_[x0[5:9], 0.0, 0.0])
    res = export_discrete_controller_fmu(ctrl, tmp_path / "ctrl.fmu", fmi=2)
    assert res.problems == () and res.fixed_step == T
    assert res.variables[:6] == ("z1_v", "z1_omega", "z2_v", "z2_omega", "tau_r_hist0", "tau_l_hist0")
    export_plant_fmu(tmp_path / "plant.fmu", fmi=2, interface="cs", fixed_step=T / 4, initial_state=x0[:5])
    plant = _Slave(tmp_path / "plant.fmu", "p")
    c = _Slave(tmp_path / "ctrl.fmu", "c")
    K, names, torques = 200, PLANT_STATES.names, ("tau_r", "tau_l")
    xs, taus = [], []
    for k in range(K):
        x = [plant.get(n) for n in names]
        for n, v in zip(names, x):
            c.set(n, v)
        for n, v in zip(REFERENCE_LAYOUT.names, loop.reference.evaluate(k * T)):
            c.set(n, v)
        tau = [c.get(n) for n in torques]
        for n, v in zip(torques, tau):
            plant.set(n, v)
        xs.append(x)
        taus.append(tau)
        plant.step(T)
        c.step(T)
    xs.append([plant.get(n) for n in names])
    plant.close()
    c.close()
    sim = simulate_sampled_robot(loop, ctrl, K * T, substeps=4, x0=x0)
    xs, taus = np.array(xs), np.array(taus)
    assert np.abs(xs - sim.plant_states).max() <= 1e-9 * max(1.0, np.abs(sim.plant_states).max())
    assert np.abs(taus - sim.u).max() <= 1e-9 * max(1.0, np.abs(sim.u).max())
    assert np.array_equal(taus[:2], sim.u[:2])  # same inputs: the same step, bit for bit
    assert np.hypot(*(xs[-1, :2] - xs[0, :2])) > 0.5  # it drives (v_r = 0.5 m/s), not a trivial run
