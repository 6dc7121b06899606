"""Bring your own model: a cart-pole from its energies to an ADRC loop, its poles and margins.

The underactuated cart-pole (cart position ``x``, pendulum angle ``theta`` from the hanging
position, force ``F`` on the cart; viscous friction on both joints) is written as a
:class:`~dmeda_ctrl.models.lagrange.LagrangianSystem` (only T, V, D and the input map are
typed in), then

1. the derived equations are linearised at the hanging equilibrium and their poles are
   compared with the textbook transfer function ``x/F = Q(s)/D_P(s)``,
   ``Q = m l² s² + b_θ s + m g l``, ``D_P = ((M + m) s² + b_x s) Q − m² l² s⁴``;
2. a linear ADRC loop (:func:`~dmeda_ctrl.models.adrc.adrc_controller`) controls the cart
   position (relative degree 2: a third-order ESO); the poles of the linearised loop are
   compared with the closed-form characteristic polynomial of plant + ESO + control law
   ``χ = s b0 P1 D_P − (Δo P2 − P1 N1) Q`` (``Δo = s³ + β1 s² + β2 s + β3``,
   ``N1 = β1 s² + β2 s + β3``, ``P1 = s² + (β1 + k2) s + k1 + k2 β1 + β2``,
   ``P2 = β1 s + β2 + k2 β1``), and its stability and loop margins (cut at the force) are
   read with :mod:`dmeda_ctrl.analysis.stability_analysis`;
3. a set-point step is simulated with the toolbox's fixed-step RK4 and with
   ``scipy.integrate.solve_ivp`` (DOP853) on the same CasADi Function;
4. the derived plant is exported as an FMI 3.0 Co-Simulation FMU (validated by FMPy) and
   co-simulated with the ADRC controller as a native block in a
   :class:`~dmeda_ctrl.fmu.System`: the sampled-data loop (zero-order hold over each
   communication step h) differs from the continuous loop by O(h), so halving h halves
   the difference.

Run ``python examples/cartpole.py OUT_DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import casadi as ca
import control
import numpy as np
from numpy.polynomial import polynomial as P
from scipy.integrate import solve_ivp

from dmeda_ctrl.analysis import linearise
from dmeda_ctrl.analysis.frequency import bode_figure, figure_png, pole_map_figure
from dmeda_ctrl.analysis.linearisation import linearise_function
from dmeda_ctrl.analysis.stability_analysis import stability, stability_margins
from dmeda_ctrl.fmu import System
from dmeda_ctrl.fmu.blocks import FMUBlock
from dmeda_ctrl.fmu.export import export_model
from dmeda_ctrl.fmu.native import NativeBlock
from dmeda_ctrl.io import atomic_write_bytes, atomic_write_text, dumps_json
from dmeda_ctrl.models.adrc import ADRCLoop, adrc_controller
from dmeda_ctrl.models.builtin import CARTPOLE_PARAMETERS, cartpole_system

__all__ = [
    "main",
    "adrc_block",
    "cartpole_system",
    "CARTPOLE_PARAMETERS",
    "plant_polynomials",
    "adrc_polynomial",
]


def plant_polynomials(p: Any) -> tuple[np.ndarray, np.ndarray]:
    """Textbook ``x/F = Q(s)/D_P(s)`` of the cart-pole linearised at the hanging position.

    Parameters
    ----------
    p : array_like
        Parameters in the order of :data:`CARTPOLE_PARAMETERS`.

    Returns
    -------
    (ndarray, ndarray)
        Coefficients of Q and D_P in increasing powers of s.
    """
    M, m, l, g, bx, bt = (float(v) for v in p)
    q = np.array([m * g * l, bt, m * l * l])
    cart = np.array([0.0, bx, M + m])
    return q, P.polysub(P.polymul(cart, q), np.array([0, 0, 0, 0, m * m * l * l]))


def adrc_polynomial(
    q: np.ndarray, d: np.ndarray, b0: float, k: tuple[float, ...], beta: tuple[float, ...]
) -> np.ndarray:
    """Closed-form characteristic polynomial of plant ``q/d`` + third-order ESO + ADRC law.

    Parameters
    ----------
    q, d : ndarray
        Plant numerator and denominator (increasing powers of s).
    b0 : float
        ESO input gain.
    k : tuple of 2 float
        Controller gains (k1, k2).
    beta : tuple of 3 float
        ESO gains.

    Returns
    -------
    ndarray
        ``χ(s) = s b0 P1 D_P − (Δo P2 − P1 N1) Q`` (increasing powers of s).
    """
    (k1, k2), (b1, b2, b3) = k, beta
    delta_o = np.array([b3, b2, b1, 1.0])
    n1 = np.array([b3, b2, b1])
    p1 = np.array([k1 + k2 * b1 + b2, b1 + k2, 1.0])
    p2 = np.array([b2 + k2 * b1, b1])
    left = P.polymul(np.array([0.0, b0]), P.polymul(p1, d))
    right = P.polymul(P.polysub(P.polymul(delta_o, p2), P.polymul(p1, n1)), q)
    return P.polysub(left, right)


def _sorted(z: np.ndarray) -> np.ndarray:
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((z.imag, z.real))]


def _loop_transfer(loop: ADRCLoop) -> Any:
    """L = −u_c/u_p of the loop cut at the force (negative-feedback convention)."""
    point = {
        "x": np.zeros(loop.states.size),
        "u_p": [0.0],
        "u": loop.inputs.defaults,
        "p": loop.parameters.defaults,
    }
    lin = linearise_function(
        loop.cut,
        point,
        states="x",
        inputs=("u_p",),
        outputs="u_c",
        state_names=loop.states,
        input_names=["F_applied"],
        output_names=["F_command"],
    )
    return control.ss(
        lin.A,
        lin.B,
        -lin.C,
        -lin.D,
        states=list(lin.state_names),
        inputs=["F_applied"],
        outputs=["minus_F_command"],
        name="L",
    )


def _simulations(loop: ADRCLoop, duration: float, dt: float, step: float) -> dict[str, Any]:
    """Set-point step: the toolbox's RK4 vs solve_ivp (DOP853, rtol 1e-11) on the same Function."""
    u = np.array([step])
    sim = loop.simulate(duration, dt, u=u)
    f, pv = loop.f, loop.parameters.defaults

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.asarray(f(x, u, pv), dtype=float).ravel()

    ref = solve_ivp(
        rhs, (0.0, sim.t[-1]), sim.states[0], method="DOP853", t_eval=sim.t, rtol=1e-11, atol=1e-12
    )
    if not ref.success:  # pragma: no cover - solve_ivp failing is a test failure
        raise RuntimeError(f"solve_ivp failed: {ref.message}")
    diff = float(np.abs(sim.states - ref.y.T).max())
    xs = sim.states[:, loop.states.index("x")]
    return {
        "step_m": step,
        "final_position_m": float(xs[-1]),
        "max_pendulum_angle_rad": float(np.abs(sim.states[:, loop.states.index("theta")]).max()),
        "max_force_N": float(np.abs(sim.outputs[:, 1]).max()),
        "rk4_vs_solve_ivp_max_abs": diff,
        "samples": int(sim.t.size),
    }


def adrc_block(loop: ADRCLoop, setpoint: float, name: str = "ctrl") -> NativeBlock:
    """The ADRC controller alone as a native co-simulation block.

    Parameters
    ----------
    loop : ADRCLoop
        The closed loop the controller is cut out of.
    setpoint : float
        Constant set point ``r`` of the controlled output.
    name : str
        Instance name.

    Returns
    -------
    NativeBlock
        Inputs: the plant's states (measured); output: the plant input (force); states:
        the ESO's, advanced by forward Euler over each step (a digital controller).
    """
    plant_names = loop.states.group("plant").names
    eso = loop.states.slice("eso")
    meas, z = ca.SX.sym("meas", len(plant_names)), ca.SX.sym("z", eso.stop - eso.start)
    t, p = ca.SX.sym("t"), ca.SX.sym("p", loop.parameters.size)
    x = ca.vertcat(meas, z)
    u = np.array(loop.inputs.defaults, dtype=float)
    u[0] = setpoint
    force = loop.control(x, ca.DM(u), p)
    xdot = loop.f(x, ca.DM(u), p)[eso]
    fun = ca.Function("adrc_block", [z, meas, t, p], [force, xdot])
    z0 = loop.x0()[eso]
    return NativeBlock(
        name, fun, inputs=plant_names, outputs=[loop.control_input], states=[f"z{i + 1}" for i in range(z.numel())],
        parameters=loop.parameters.names, x0=z0, p0=loop.parameters.defaults, discretization="euler",
    )  # fmt: skip


def _cosimulation(loop: ADRCLoop, model: Any, folder: Path, duration: float, step: float) -> dict[str, Any]:
    """Plant FMU + native ADRC block vs the continuous loop, at h and h/2."""
    fmu = export_model(model, folder / "cartpole.fmu", fmi=3, interface="cs", step=1e-4)
    plant_names = loop.states.group("plant").names
    native = loop.simulate(duration, 1e-4, u=np.array([step]))
    ref = native.states[:, : len(plant_names)]
    out: dict[str, Any] = {"fmu": fmu.path.name, "validation_problems": list(fmu.problems)}
    for h in (2e-3, 1e-3):
        conns = [(f"plant.{n}", f"ctrl.{n}") for n in plant_names]
        conns.append((f"ctrl.{loop.control_input}", f"plant.{loop.control_input}"))
        with System([FMUBlock("plant", fmu.path), adrc_block(loop, step)], connections=conns) as system:
            res = system.run(duration, h)
        got = np.column_stack([res.outputs[f"plant.{n}"] for n in plant_names])
        stride = int(round(h / 1e-4))
        diff = float(np.abs(got[:, 0] - ref[::stride, 0][: got.shape[0]]).max())
        out[f"position_difference_h{h * 1e3:g}ms_m"] = diff
    out["ratio_h2_h1"] = out["position_difference_h2ms_m"] / out["position_difference_h1ms_m"]
    return out


def main(
    out_dir: str | Path,
    show: bool = False,
    controller_bandwidth: float = 1.5,
    observer_bandwidth: float = 8.0,
    duration: float = 8.0,
    dt: float = 1e-3,
) -> dict[str, Any]:
    """Derive, control, linearise, analyse and simulate the cart-pole; write ``cartpole.json``.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (``cartpole.json``, ``cartpole_poles.png``, ``cartpole_bode.png``,
        ``cartpole.fmu``).
    show : bool
        Print the summary.
    controller_bandwidth, observer_bandwidth : float
        ω_c and ω_o of the ADRC loop [rad/s].
    duration, dt : float
        Length and step of the simulated set-point step [s].

    Returns
    -------
    dict
        Poles (linearised vs closed form, with the largest differences), stability,
        margins, the simulation cross-check and the co-simulation of the plant FMU.
    """
    model = cartpole_system().derive()
    p0 = model.p0
    plant = linearise(model)  # hanging equilibrium: x0 = 0, u0 = 0, p0 = the defaults
    q, d = plant_polynomials(p0)
    plant_closed = _sorted(np.roots(d[::-1]))
    b0 = float(plant.B[plant.find_state("dx"), 0])  # ∂ẍ/∂F at the equilibrium (= 1/M)
    loop = adrc_controller(model, "x", b0, controller_bandwidth, observer_bandwidth)
    closed = linearise(loop)
    chi = adrc_polynomial(q, d, b0, loop.gains, loop.eso.beta)
    loop_closed = _sorted(np.roots(chi[::-1]))
    loop_poles = _sorted(np.linalg.eigvals(closed.A))
    coeff = np.poly(closed.A)
    coeff_ref = chi[::-1] / chi[-1]
    L = _loop_transfer(loop)
    margins = stability_margins(L)
    st = stability(closed)
    out: dict[str, Any] = {
        "states": list(closed.state_labels),
        "inputs": list(closed.input_labels),
        "b0": b0,
        "controller_gains": list(loop.gains),
        "eso_gains": list(loop.eso.beta),
        "eso_poles": [[float(z.real), float(z.imag)] for z in loop.eso.poles()],
        "plant_poles": [[float(z.real), float(z.imag)] for z in _sorted(np.linalg.eigvals(plant.A))],
        "plant_poles_closed_form": [[float(z.real), float(z.imag)] for z in plant_closed],
        "plant_pole_max_difference": float(np.abs(_sorted(np.linalg.eigvals(plant.A)) - plant_closed).max()),
        "loop_poles": [[float(z.real), float(z.imag)] for z in loop_poles],
        "loop_pole_max_relative_difference": float(
            (np.abs(loop_poles - loop_closed) / np.maximum(1.0, np.abs(loop_closed))).max()
        ),
        "loop_polynomial_max_relative_difference": float(
            (np.abs(coeff - coeff_ref) / np.maximum(1.0, np.abs(coeff_ref))).max()
        ),
        "stability": {
            "verdict": st.verdict,
            "min_damping": st.min_damping,
            "settling_time_2pct_s": st.settling_time_2pct,
        },
        "margins": margins.to_dict(),
        "simulation": _simulations(loop, duration, dt, 0.3),
    }
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    out["cosimulation"] = _cosimulation(loop, model, directory, min(duration, 4.0), 0.3)
    poles_fig = pole_map_figure({"ADRC loop": loop_poles, "plant": plant_closed}, title="Cart-pole poles")
    atomic_write_bytes(directory / "cartpole_poles.png", figure_png(poles_fig))
    bode = bode_figure(
        {"L (cut at F)": L}, title="Cart-pole ADRC loop", margins={"L (cut at F)": out["margins"]}
    )
    atomic_write_bytes(directory / "cartpole_bode.png", figure_png(bode))
    atomic_write_text(directory / "cartpole.json", dumps_json(out, indent=2))
    if show:  # pragma: no cover
        print(dumps_json(out, indent=2))
    return out


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1] if len(sys.argv) > 1 else "example-out", show=True)
