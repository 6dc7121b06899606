"""The paper's baseline velocity controllers (DESIGN.md §5), real implementations.

All three sit on the same plant, the same Kanayama kinematic outer loop and the same nominal
input map ``τ = B̄⁻¹ M̄ u`` as DME-DA (``u`` = commanded control acceleration); none of them
uses the ESO (``uses_eso=False``).  With the plant written as ``V̇ = x_t + u`` (``x_t`` the
lumped disturbance, DESIGN §4) and ``e = V_c − y`` per channel:

``pso-ga-pid`` — PID on the v and ω loops with V̇_c feed-forward::

    u = V̇_c + K_p e + K_i ξ + K_d N (e − η),   ξ̇ = e (clamped, below),   η̇ = N (e − η)

  derivative through the first-order filter ``N/(s + N)``; conditional-integration
  anti-windup: ξ stops integrating in the direction that would push ``|K_i ξ|`` beyond
  ``pid_windup`` [m/s² or rad/s²].  Disturbance estimate (what the integrator has learnt):
  ``d̂ = −K_i ξ`` (at steady state ``K_i ξ = −x_t``).

``aco-nn`` — adaptive RBF-network compensator (one network per channel, 3×3 Gaussian
centres over (measured velocity, error) plus a bias unit)::

    u = V̇_c + K e + Ŵᵀ φ(y, e),   Ŵ̇ = Γ φ e − σ Ŵ

  the Lyapunov update of ``V = e²/2 + W̃ᵀΓ⁻¹W̃/2`` with σ-modification leakage (the brief's
  "e-modification"; the leakage form ``−σŴ`` is used as written there).  Disturbance
  estimate: the network output, ``d̂ = −Ŵᵀφ``.

``ga-smc`` — sliding mode on the integral surface ``s = e + λ ξ`` (ξ̇ = e), boundary layer::

    u = V̇_c + λ e + η s + K sat(s/Φ)     ⇒   ṡ = −x_t − η s − K sat(s/Φ)

  Disturbance estimate: the equivalent-control estimate ``d̂ = −(η s + K sat(s/Φ))`` (on the
  surface ṡ = 0 this equals x_t).

Gains are closed-loop parameters (tuners pass new values in ``p``).  The factories use the
tuned gains stored in ``models/data/tuned_gains.json`` (written by
``python -m dmeda_ctrl.bench.tuning``) when present, else the untuned starting points
:data:`UNTUNED_GAINS`.  :func:`disturbance_estimate_function` gives ``d̂`` as a CasADi
Function of the controller's inputs, so benchmarks can evaluate it on a simulated run.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ModelError

from .velocity import VelocityControllerModel, nominal_input_matrix, velocity_controller_model

__all__ = [
    "BASELINE_NAMES",
    "PID_PARAM_NAMES",
    "NN_PARAM_NAMES",
    "SMC_PARAM_NAMES",
    "UNTUNED_GAINS",
    "TUNED_GAINS_PATH",
    "tuned_gains",
    "baseline_gains",
    "pid_controller",
    "rbf_nn_controller",
    "smc_controller",
    "baseline_controller",
    "pso_ga_pid_controller",
    "aco_nn_controller",
    "ga_smc_controller",
    "disturbance_estimate_function",
    "controller_disturbance_estimate",
    "rbf_features",
    "delay_aware_gains",
    "high_frequency_gain",
]

#: Registry names of the baselines (paper order).
BASELINE_NAMES = ("pso-ga-pid", "aco-nn", "ga-smc")

PID_PARAM_NAMES = (
    "pid_kp_v",
    "pid_ki_v",
    "pid_kd_v",
    "pid_kp_omega",
    "pid_ki_omega",
    "pid_kd_omega",
    "pid_n",
    "pid_windup",
)
NN_PARAM_NAMES = ("nn_k_v", "nn_k_omega", "nn_gamma_v", "nn_gamma_omega", "nn_sigma", "nn_width")
SMC_PARAM_NAMES = (
    "smc_lambda_v",
    "smc_k_v",
    "smc_phi_v",
    "smc_eta_v",
    "smc_lambda_omega",
    "smc_k_omega",
    "smc_phi_omega",
    "smc_eta_omega",
)

#: Untuned, textbook starting points (the tuners' reference points).
UNTUNED_GAINS: dict[str, dict[str, float]] = {
    "pso-ga-pid": dict(zip(PID_PARAM_NAMES, (10.0, 5.0, 0.1, 10.0, 5.0, 0.1, 50.0, 50.0))),
    "aco-nn": dict(zip(NN_PARAM_NAMES, (10.0, 10.0, 10.0, 10.0, 0.01, 1.0))),
    "ga-smc": dict(zip(SMC_PARAM_NAMES, (5.0, 2.0, 0.5, 5.0, 5.0, 2.0, 0.5, 5.0))),
}

#: Stored tuning results (see :mod:`.tuning`).
TUNED_GAINS_PATH = Path(__file__).with_name("data") / "tuned_gains.json"

#: RBF centre grid in normalised units and the per-channel scales (velocity, error).
_RBF_GRID = (-1.0, 0.0, 1.0)
_RBF_SCALE = {"v": (1.0, 0.5), "omega": (1.0, 1.0)}
_N_RBF = len(_RBF_GRID) ** 2 + 1  # + bias unit
NN_STATE_NAMES = tuple(f"nn_w_{ch}_{j}" for ch in ("v", "omega") for j in range(_N_RBF))


@lru_cache(maxsize=4)
def _load_tuned(path: str) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        return {}
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ModelError(f"cannot read tuned gains {p}: {exc}") from None
    if data.get("format") != "dmeda-tuned-gains":
        raise ModelError(f"{p} is not a dmeda-tuned-gains file")
    return dict(data.get("controllers", {}))


def tuned_gains(name: str, path: str | Path | None = None) -> dict[str, Any] | None:
    """The stored tuning record of baseline *name* (None when there is none)."""
    record = _load_tuned(str(path or TUNED_GAINS_PATH)).get(name)
    return None if record is None else dict(record)


def baseline_gains(name: str, tuned: bool = True, path: str | Path | None = None) -> dict[str, float]:
    """Gains of baseline *name*: the stored tuned ones (if *tuned* and available) or untuned.

    Raises
    ------
    ModelError
        Unknown baseline, or a stored record whose parameter names do not match.
    """
    if name not in UNTUNED_GAINS:
        raise ModelError(f"unknown baseline {name!r}; baselines: {', '.join(BASELINE_NAMES)}")
    gains = dict(UNTUNED_GAINS[name])
    record = tuned_gains(name, path) if tuned else None
    if record is not None:
        stored = dict(zip(record["param_names"], record["tuned"]))
        if set(stored) != set(gains):
            raise ModelError(
                f"stored tuned gains of {name!r} have parameters {sorted(stored)}, expected {sorted(gains)}"
            )
        gains = {k: float(stored[k]) for k in gains}
    return gains


def _torque_gain(config: Config) -> ca.DM:
    mbar, bbar = nominal_input_matrix(config)
    return ca.DM(np.linalg.solve(bbar, mbar))


def _sat(x):
    return ca.fmin(ca.fmax(x, -1.0), 1.0)


def _feedback_model(
    name: str,
    terms,
    config: Config | None,
    gains: dict[str, float] | None,
    state_names: tuple[str, ...],
    param_names: tuple[str, ...],
    meta: dict[str, str],
) -> VelocityControllerModel:
    """Velocity controller ``τ = B̄⁻¹M̄ (V̇_c + fb)`` with the feedback ``fb`` of *terms*."""
    config = config or default_config()
    g = _torque_gain(config)
    gains = _complete(name, gains)

    def build(xc, y, vc, dvc, z, k):
        _, fb, xc_dot, _ = terms(xc, y, vc, k)
        return ca.mtimes(g, dvc + fb), xc_dot

    return velocity_controller_model(
        name,
        build,
        state_names=state_names,
        param_names=param_names,
        p0=[gains[n] for n in param_names],
        uses_eso=False,
        meta={**meta, "gains": _source(name, gains)},
    )


# --------------------------------------------------------------------------- PID
def _pid_terms(xc, y, vc, k):
    e = vc - y
    xi, eta = xc[0:2], xc[2:4]
    kp, ki, kd = ca.vertcat(k[0], k[3]), ca.vertcat(k[1], k[4]), ca.vertcat(k[2], k[5])
    n, windup = k[6], k[7]
    deriv = kd * n * (e - eta)
    integ = ki * xi
    # conditional integration: freeze when |Ki ξ| ≥ limit and e pushes further out
    frozen = ca.logic_and(ca.fabs(integ) >= windup, e * xi > 0)
    xi_dot = ca.if_else(frozen, 0.0, e)
    return e, kp * e + integ + deriv, ca.vertcat(xi_dot, n * (e - eta)), integ


def pid_controller(
    config: Config | None = None, gains: dict[str, float] | None = None
) -> VelocityControllerModel:
    """PID velocity controller (``"pso-ga-pid"``), see the module docstring.

    Parameters
    ----------
    config : Config, optional
        Nominal robot parameters.
    gains : dict, optional
        Values for :data:`PID_PARAM_NAMES` (default: stored tuned gains, else untuned).
    """
    return _feedback_model(
        "pso-ga-pid",
        _pid_terms,
        config,
        gains,
        ("pid_int_v", "pid_int_omega", "pid_filt_v", "pid_filt_omega"),
        PID_PARAM_NAMES,
        {
            "law": "u = dVc + Kp e + Ki int(e) + Kd N (e - eta); tau = B^-1 M u",
            "disturbance_estimate": "-Ki int(e)",
        },
    )


# --------------------------------------------------------------------------- RBF NN
def rbf_features(y_i, e_i, width, channel: str):
    """RBF feature vector (10,) of one channel: 9 Gaussians on a 3×3 grid + a bias unit.

    Inputs are normalised by the channel scales (velocity, error) before the distance to
    the centres; ``width`` is the Gaussian width in normalised units.
    """
    sy, se = _RBF_SCALE[channel]
    a, b = y_i / sy, e_i / se
    feats = [
        ca.exp(-((a - cy) ** 2 + (b - ce) ** 2) / (2.0 * width**2)) for cy in _RBF_GRID for ce in _RBF_GRID
    ]
    return ca.vertcat(*feats, 1.0)


def _nn_terms(xc, y, vc, k):
    e = vc - y
    kfb = ca.vertcat(k[0], k[1])
    gamma = ca.vertcat(k[2], k[3])
    sigma, width = k[4], k[5]
    outs, rates = [], []
    for i, ch in enumerate(("v", "omega")):
        w = xc[i * _N_RBF : (i + 1) * _N_RBF]
        phi = rbf_features(y[i], e[i], width, ch)
        outs.append(ca.dot(w, phi))
        rates.append(gamma[i] * phi * e[i] - sigma * w)
    nn_out = ca.vertcat(*outs)
    return e, kfb * e + nn_out, ca.vertcat(*rates), nn_out


def rbf_nn_controller(
    config: Config | None = None, gains: dict[str, float] | None = None
) -> VelocityControllerModel:
    """Adaptive RBF-network compensator (``"aco-nn"``), see the module docstring."""
    return _feedback_model(
        "aco-nn",
        _nn_terms,
        config,
        gains,
        NN_STATE_NAMES,
        NN_PARAM_NAMES,
        {
            "law": "u = dVc + K e + W^T phi(y, e); dW = Gamma phi e - sigma W",
            "centres": f"3x3 grid {_RBF_GRID} (normalised) + bias, scales {_RBF_SCALE}",
            "disturbance_estimate": "-W^T phi",
        },
    )


# --------------------------------------------------------------------------- SMC
def _smc_terms(xc, y, vc, k):
    e = vc - y
    xi = xc[0:2]
    lam = ca.vertcat(k[0], k[4])
    kk = ca.vertcat(k[1], k[5])
    phi = ca.vertcat(k[2], k[6])
    eta = ca.vertcat(k[3], k[7])
    s = e + lam * xi
    robust = eta * s + kk * _sat(s / phi)
    return e, lam * e + robust, e, robust


def smc_controller(
    config: Config | None = None, gains: dict[str, float] | None = None
) -> VelocityControllerModel:
    """Boundary-layer sliding-mode velocity controller (``"ga-smc"``), see the module docstring."""
    return _feedback_model(
        "ga-smc",
        _smc_terms,
        config,
        gains,
        ("smc_int_v", "smc_int_omega"),
        SMC_PARAM_NAMES,
        {
            "law": "s = e + lambda int(e); u = dVc + lambda e + eta s + K sat(s/Phi)",
            "disturbance_estimate": "-(eta s + K sat(s/Phi))",
        },
    )


# --------------------------------------------------------------------------- helpers
def _complete(name: str, gains: dict[str, float] | None) -> dict[str, float]:
    base = baseline_gains(name)
    if gains is None:
        return base
    unknown = set(gains) - set(base)
    if unknown:
        raise ModelError(f"unknown {name} gain(s) {sorted(unknown)}; gains: {', '.join(base)}")
    base.update({k: float(v) for k, v in gains.items()})
    if not all(np.isfinite(list(base.values()))):
        raise ModelError(f"{name} gains must be finite")
    return base


def _source(name: str, gains: dict[str, float]) -> str:
    record = tuned_gains(name)
    if record is not None and np.allclose([gains[k] for k in record["param_names"]], record["tuned"]):
        return f"tuned ({record.get('algorithm')}, seed {record.get('seed')}, {record.get('date')})"
    if gains == UNTUNED_GAINS[name]:
        return "untuned starting point"
    return "user-supplied"


_BUILDERS = {"pso-ga-pid": pid_controller, "aco-nn": rbf_nn_controller, "ga-smc": smc_controller}
_TERMS = {
    "pso-ga-pid": (_pid_terms, 4),
    "aco-nn": (_nn_terms, len(NN_STATE_NAMES)),
    "ga-smc": (_smc_terms, 2),
}
_PARAMS = {"pso-ga-pid": PID_PARAM_NAMES, "aco-nn": NN_PARAM_NAMES, "ga-smc": SMC_PARAM_NAMES}


def baseline_controller(
    name: str, config: Config | None = None, gains: dict[str, float] | None = None
) -> VelocityControllerModel:
    """Build baseline *name* (one of :data:`BASELINE_NAMES`) with optional gain overrides."""
    if name not in _BUILDERS:
        raise ModelError(f"unknown baseline {name!r}; baselines: {', '.join(BASELINE_NAMES)}")
    return _BUILDERS[name](config, gains)


def disturbance_estimate_function(name: str) -> ca.Function:
    """The baseline's implied disturbance estimate ``d̂`` (2,) as a CasADi Function.

    ``disturbance_estimate(xc, y, vc, k) -> d_hat`` in the units of ``x_t`` (m/s², rad/s²):
    PID ``−K_i ξ``; NN ``−Ŵᵀφ``; SMC ``−(η s + K sat(s/Φ))`` (module docstring).
    """
    if name not in _TERMS:
        raise ModelError(f"unknown baseline {name!r}; baselines: {', '.join(BASELINE_NAMES)}")
    terms, n = _TERMS[name]
    xc, y, vc = ca.SX.sym("xc", n), ca.SX.sym("y", 2), ca.SX.sym("vc", 2)
    k = ca.SX.sym("k", len(_PARAMS[name]))
    est = -terms(xc, y, vc, k)[3]
    return ca.Function("disturbance_estimate", [xc, y, vc, k], [est], ["xc", "y", "vc", "k"], ["d_hat"])


def controller_disturbance_estimate(loop, result) -> np.ndarray:
    """The velocity controller's own disturbance estimate (N, 2) along a simulated run.

    DME-DA (or any controller that uses the ESO): the ESO's z2.  A baseline: its implied
    estimate d̂ of :func:`disturbance_estimate_function` evaluated on the run's controller
    states, measured velocities and commands, with the loop's nominal gains ``loop.p0``.
    """
    name = loop.controller.name
    if loop.controller.uses_eso or name not in _TERMS:
        return np.asarray(result.z2)
    fun = disturbance_estimate_function(name).map(result.t.size)
    first = loop.state_index(loop.controller.state_names[0])
    n = loop.controller.n_states
    xc = result.states[:, first : first + n].T
    y = result.states[:, 3:5].T
    vc = np.asarray(result.commands).T
    k = np.asarray(loop.p0, dtype=float)[len(loop.parameter_names) - len(loop.controller.param_names) :]
    return np.asarray(fun(xc, y, vc, k)).T


def high_frequency_gain(name: str, gains: dict[str, float]) -> dict[str, float]:
    """Per-channel high-frequency proportional gain ``K_hf`` [1/s] of baseline *name*.

    PID ``K_p + K_d N``; SMC ``λ + η + K/Φ`` (inside the boundary layer); NN ``K``.  It is
    the counterpart of DME-DA's ``K_f`` (the velocity-loop bandwidth).
    """
    out = {}
    for ch in ("v", "omega"):
        if name == "pso-ga-pid":
            out[ch] = gains[f"pid_kp_{ch}"] + gains[f"pid_kd_{ch}"] * gains["pid_n"]
        elif name == "ga-smc":
            out[ch] = (
                gains[f"smc_lambda_{ch}"]
                + gains[f"smc_eta_{ch}"]
                + gains[f"smc_k_{ch}"] / gains[f"smc_phi_{ch}"]
            )
        elif name == "aco-nn":
            out[ch] = gains[f"nn_k_{ch}"]
        else:
            raise ModelError(f"unknown baseline {name!r}; baselines: {', '.join(BASELINE_NAMES)}")
    return out


def delay_aware_gains(
    name: str, gains: dict[str, float], delay: float, margin: float = 0.5
) -> dict[str, float]:
    """Gains of baseline *name* scaled down for an actuation *delay* (the K·T rule).

    A velocity loop ``ė = −K e`` closed through a delay T is stable only for ``K·T < π/2``
    (the models-B caveat for DME-DA's K_f).  Per channel, the loop's high-frequency gain
    :func:`high_frequency_gain` is brought to at most ``margin/T`` by one factor
    ``c = min(1, margin/(T K_hf))`` applied to that channel's feedback gains (PID K_p, K_i,
    K_d; SMC λ, η, K; NN K and Γ).  The integral-type action is then capped so that its
    corner sits at most at a quarter of the new loop gain ``K' = c K_hf``: PID
    ``K_i ≤ K_p K'/4``; SMC ``λ ≤ K'/4``; NN ``Γ ≤ K'²/(4·10)`` (10 features, |φ|² ≤ 10).
    """
    if delay <= 0:
        return dict(gains)
    target = margin / float(delay)
    g = dict(gains)
    hf = high_frequency_gain(name, gains)
    for ch in ("v", "omega"):
        c = min(1.0, target / hf[ch]) if hf[ch] > 0 else 1.0
        k_new = c * hf[ch]
        if name == "pso-ga-pid":
            for k in (f"pid_kp_{ch}", f"pid_ki_{ch}", f"pid_kd_{ch}"):
                g[k] *= c
            g[f"pid_ki_{ch}"] = min(g[f"pid_ki_{ch}"], g[f"pid_kp_{ch}"] * k_new / 4.0)
        elif name == "ga-smc":
            for k in (f"smc_lambda_{ch}", f"smc_eta_{ch}", f"smc_k_{ch}"):
                g[k] *= c
            g[f"smc_lambda_{ch}"] = min(g[f"smc_lambda_{ch}"], k_new / 4.0)
        else:
            for k in (f"nn_k_{ch}", f"nn_gamma_{ch}"):
                g[k] *= c
            g[f"nn_gamma_{ch}"] = min(g[f"nn_gamma_{ch}"], k_new**2 / 40.0)
    return g


def pso_ga_pid_controller(config: Config) -> VelocityControllerModel:
    """The PSO-GA-PID baseline with its stored tuned gains (registry factory).

    Parameters
    ----------
    config : Config
        Configuration (nominal robot parameters).

    Returns
    -------
    VelocityControllerModel
    """
    return baseline_controller("pso-ga-pid", config)


def aco_nn_controller(config: Config) -> VelocityControllerModel:
    """The ACO-NN baseline with its stored tuned gains (registry factory).

    Parameters
    ----------
    config : Config
        Configuration (nominal robot parameters).

    Returns
    -------
    VelocityControllerModel
    """
    return baseline_controller("aco-nn", config)


def ga_smc_controller(config: Config) -> VelocityControllerModel:
    """The GA-SMC baseline with its stored tuned gains (registry factory).

    Parameters
    ----------
    config : Config
        Configuration (nominal robot parameters).

    Returns
    -------
    VelocityControllerModel
    """
    return baseline_controller("ga-smc", config)
