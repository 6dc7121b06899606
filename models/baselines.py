"""The paper's baseline velocity controllers (PSO-GA-PID, ACO-NN, GA-SMC), real implementations.

All three sit on the same plant, the same Kanayama kinematic outer loop and the same nominal
input map ``τ = B̄⁻¹ M̄ u`` as DME-DA (``u`` = commanded control acceleration); none of them
uses the ESO (``uses_eso=False``).  With the plant written as ``V̇ = x_t + u`` (``x_t`` the
lumped disturbance the ESO of :mod:`.eso` estimates) and ``e = V_c − y`` per channel:

``pso-ga-pid`` — PID on the v and ω loops with V̇_c feed-forward::

    u = V̇_c + K_p e + K_i ξ + K_d N (e − η),   ξ̇ = e (clamped, below),   η̇ = N (e − η)

  derivative through the first-order filter ``N/(s + N)``; conditional-integration
  anti-windup: ξ stops integrating in the direction that would push ``|K_i ξ|`` beyond
  ``pid_windup`` [m/s² or rad/s²].  Disturbance estimate (what the integrator has learnt):
  ``d̂ = −K_i ξ`` (at steady state ``K_i ξ = −x_t``).

``aco-nn`` — adaptive RBF-network compensator (one network per channel, 3×3 Gaussian
centres over (measured velocity, error) plus a bias unit)::

    u = V̇_c + K e + Ŵᵀ φ(y, e),   Ŵ̇ = Γ φ e − σ Ŵ

  the Lyapunov update of ``V = e²/2 + W̃ᵀΓ⁻¹W̃/2`` with σ-modification leakage ``−σŴ``
  (which keeps the weights bounded without persistent excitation).  Disturbance
  estimate: the network output, ``d̂ = −Ŵᵀφ``.

``ga-smc`` — sliding mode on the integral surface ``s = e + λ ξ`` (ξ̇ = e), boundary layer::

    u = V̇_c + λ e + η s + K sat(s/Φ)     ⇒   ṡ = −x_t − η s − K sat(s/Φ)

  Disturbance estimate: the equivalent-control estimate ``d̂ = −(η s + K sat(s/Φ))`` (on the
  surface ṡ = 0 this equals x_t).

Gains are closed-loop parameters (tuners pass new values in ``p``); each baseline's gains
and states are named :class:`~dmeda_ctrl.layouts.Layout` s (:data:`PID_PARAMETERS`, ...), and
the laws address them by name.  The factories use the
tuned gains stored in ``models/data/tuned_gains.json`` (written by
``python -m dmeda_ctrl.bench.tuning``) when present, else the untuned starting points
:data:`UNTUNED_GAINS`.  :func:`disturbance_estimate_function` gives ``d̂`` as a CasADi
Function of the controller's inputs, so benchmarks can evaluate it on a simulated run.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.io import read_text_file
from dmeda_ctrl.layouts import Layout, layout

from .velocity import VelocityControllerModel, nominal_input_matrix, velocity_controller_model

if TYPE_CHECKING:
    from .results import SimulationResult
    from .tracking_loop import ClosedLoop

__all__ = [
    "BASELINE_NAMES",
    "PID_PARAMETERS",
    "NN_PARAMETERS",
    "SMC_PARAMETERS",
    "PID_PARAM_NAMES",
    "NN_PARAM_NAMES",
    "SMC_PARAM_NAMES",
    "UNTUNED_GAINS",
    "TUNED_GAINS_PATH",
    "TUNED_GAINS_FORMAT",
    "tuned_gains",
    "baseline_gains",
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
#: The two velocity channels every baseline controls.
CHANNELS = ("v", "omega")

#: Units that differ between the channels: a gain whose unit is one of these keys gets the channel's.
_CHANNEL_UNITS = {"speed": ("m/s", "rad/s"), "accel": ("m/s2", "rad/s2")}


def _per_channel(prefix: str, gains: list[tuple[str, str, str, float]]) -> list[tuple[str, str, str, float]]:
    """Signals ``<prefix>_<gain>_<channel>``, all gains of the v loop, then of the ω loop.

    *gains* are ``(gain, unit, description, default)``; a unit naming an entry of
    :data:`_CHANNEL_UNITS` becomes that channel's unit.
    """
    out = []
    for i, ch in enumerate(CHANNELS):
        for gain, unit, what, default in gains:
            out.append(
                (
                    f"{prefix}_{gain}_{ch}",
                    _CHANNEL_UNITS.get(unit, (unit, unit))[i],
                    f"{what}, {ch} loop",
                    default,
                )
            )
    return out


#: PID gains; the defaults are the untuned, textbook starting points of the tuner.
PID_PARAMETERS = layout(
    "pid",
    [
        *_per_channel(
            "pid",
            [
                ("kp", "1/s", "proportional gain", 10.0),
                ("ki", "1/s2", "integral gain", 5.0),
                ("kd", "", "derivative gain", 0.1),
            ],
        ),
        ("pid_n", "1/s", "derivative filter corner N", 50.0),
        ("pid_windup", "", "anti-windup limit of |K_i xi| (m/s2 on v, rad/s2 on omega)", 50.0),
    ],
)
#: RBF-network compensator gains (defaults: untuned starting points).
NN_PARAMETERS = layout(
    "nn",
    [
        *_per_channel("nn", [("k", "1/s", "proportional gain", 10.0)]),
        *_per_channel("nn", [("gamma", "", "adaptation gain Gamma", 10.0)]),
        ("nn_sigma", "1/s", "sigma-modification leakage", 0.01),
        ("nn_width", "", "Gaussian width in normalised units", 1.0),
    ],
)
#: Sliding-mode gains (defaults: untuned starting points).
SMC_PARAMETERS = layout(
    "smc",
    _per_channel(
        "smc",
        [
            ("lambda", "1/s", "integral-surface slope lambda", 5.0),
            ("k", "accel", "switching gain K", 2.0),
            ("phi", "speed", "boundary-layer width Phi", 0.5),
            ("eta", "1/s", "linear reaching gain eta", 5.0),
        ],
    ),
)
PID_PARAM_NAMES = PID_PARAMETERS.names
NN_PARAM_NAMES = NN_PARAMETERS.names
SMC_PARAM_NAMES = SMC_PARAMETERS.names

#: RBF centre grid in normalised units and the per-channel scales (velocity, error).
_RBF_GRID = (-1.0, 0.0, 1.0)
_RBF_SCALE = {"v": (1.0, 0.5), "omega": (1.0, 1.0)}
_N_RBF = len(_RBF_GRID) ** 2 + 1  # + bias unit

_PID_STATES = layout(
    "pid_x",
    [
        ("pid_int_v", "m", "integral of the v error"),
        ("pid_int_omega", "rad", "integral of the omega error"),
        ("pid_filt_v", "m/s", "derivative-filter state, v loop"),
        ("pid_filt_omega", "rad/s", "derivative-filter state, omega loop"),
    ],
)
_NN_STATES = Layout.concat(
    "nn_x", **{ch: layout(f"nn_w_{ch}", [f"nn_w_{ch}_{j}" for j in range(_N_RBF)]) for ch in CHANNELS}
)
_SMC_STATES = layout(
    "smc_x",
    [("smc_int_v", "m", "integral of the v error"), ("smc_int_omega", "rad", "integral of the omega error")],
)
NN_STATE_NAMES = _NN_STATES.names

#: Stored tuning results (written by :mod:`dmeda_ctrl.bench.tuning`).
TUNED_GAINS_PATH = Path(__file__).with_name("data") / "tuned_gains.json"
#: The ``format`` field of a tuned-gains file.
TUNED_GAINS_FORMAT = "dmeda-tuned-gains"

#: ``terms(xc, y, vc, k) -> (e, feedback, xc_dot, internal)``; ``d̂ = −internal``.
_Terms = Callable[[Any, Any, Any, Any], tuple[Any, Any, Any, Any]]


def _pair(values: Mapping[str, Any], template: str) -> Any:
    """``vertcat(values[template.format("v")], values[template.format("omega")])``."""
    return ca.vertcat(*(values[template.format(ch)] for ch in CHANNELS))


@dataclass(frozen=True)
class _Baseline:
    """Everything that differs between the three baselines."""

    name: str
    terms: _Terms
    states: Layout
    parameters: Layout
    meta: dict[str, str]
    #: ``high_frequency(gains, channel) -> K_hf`` [1/s]
    high_frequency: Callable[[Mapping[str, float], str], float]
    #: gain templates scaled by the delay rule, and the capped one with its cap
    delay_scaled: tuple[str, ...]
    cap: Callable[[Mapping[str, float], str, float], tuple[str, float]] = field(repr=False)


@lru_cache(maxsize=4)
def _load_tuned(path: str) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        return {}
    text = read_text_file(p, "tuned-gains file", error=ModelError)
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ModelError(f"tuned-gains file {path!r} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != TUNED_GAINS_FORMAT:
        raise ModelError(f"{path!r} is not a {TUNED_GAINS_FORMAT} file")
    controllers = data.get("controllers", {})
    if not isinstance(controllers, dict):
        raise ModelError(f"tuned-gains file {path!r}: 'controllers' must be an object")
    return dict(controllers)


def tuned_gains(name: str, path: str | Path | None = None) -> dict[str, Any] | None:
    """The stored tuning record of baseline *name*.

    Parameters
    ----------
    name : str
        Baseline name (one of :data:`BASELINE_NAMES`).
    path : path-like, optional
        Tuned-gains file (default :data:`TUNED_GAINS_PATH`).

    Returns
    -------
    dict or None
        The record (``param_names``, ``tuned``, ``untuned``, ``algorithm``, ``seed``, ...),
        or ``None`` when the file or the record does not exist.
    """
    record = _load_tuned(str(path or TUNED_GAINS_PATH)).get(name)
    return None if record is None else dict(record)


def baseline_gains(name: str, tuned: bool = True, path: str | Path | None = None) -> dict[str, float]:
    """Gains of baseline *name*: the stored tuned ones (if *tuned* and available) or untuned.

    Parameters
    ----------
    name : str
        Baseline name (one of :data:`BASELINE_NAMES`).
    tuned : bool
        Use the stored tuned gains when there are any.
    path : path-like, optional
        Tuned-gains file (default :data:`TUNED_GAINS_PATH`).

    Returns
    -------
    dict
        ``parameter name -> value`` in the baseline's parameter order.

    Raises
    ------
    ModelError
        Unknown baseline, or a stored record whose parameter names do not match.
    """
    gains = dict(UNTUNED_GAINS[_spec(name).name])
    record = tuned_gains(name, path) if tuned else None
    if record is not None:
        try:
            stored = dict(zip(record["param_names"], record["tuned"]))
        except (KeyError, TypeError) as exc:
            raise ModelError(f"stored tuned gains of {name!r} lack 'param_names'/'tuned' ({exc})") from exc
        if set(stored) != set(gains):
            raise ModelError(
                f"stored tuned gains of {name!r} have parameters {sorted(stored)}, expected {sorted(gains)}"
            )
        gains = {k: float(stored[k]) for k in gains}
    return gains


def _torque_gain(config: Config) -> ca.DM:
    mbar, bbar = nominal_input_matrix(config)
    return ca.DM(np.linalg.solve(bbar, mbar))


def _sat(x: Any) -> Any:
    return ca.fmin(ca.fmax(x, -1.0), 1.0)


def _feedback_model(
    spec: _Baseline, config: Config | None, gains: Mapping[str, float] | None
) -> VelocityControllerModel:
    """Velocity controller ``τ = B̄⁻¹M̄ (V̇_c + fb)`` with the feedback ``fb`` of the spec's terms."""
    config = config or default_config()
    g = _torque_gain(config)
    full = _complete(spec, gains)

    def build(xc: Any, y: Any, vc: Any, dvc: Any, z: Any, k: Any) -> tuple[Any, Any]:
        _, fb, xc_dot, _ = spec.terms(xc, y, vc, k)
        return ca.mtimes(g, dvc + fb), xc_dot

    return velocity_controller_model(
        spec.name,
        build,
        state_names=spec.states.names,
        param_names=spec.parameters.names,
        p0=[full[n] for n in spec.parameters.names],
        uses_eso=False,
        meta={**spec.meta, "gains": _source(spec.name, full)},
    )


# --------------------------------------------------------------------------- PID
def _pid_terms(xc: Any, y: Any, vc: Any, k: Any) -> tuple[Any, Any, Any, Any]:
    x, g = _PID_STATES.split(xc), PID_PARAMETERS.split(k)
    e = vc - y
    xi, eta = _pair(x, "pid_int_{}"), _pair(x, "pid_filt_{}")
    kp, ki, kd = _pair(g, "pid_kp_{}"), _pair(g, "pid_ki_{}"), _pair(g, "pid_kd_{}")
    n, windup = g["pid_n"], g["pid_windup"]
    deriv = kd * n * (e - eta)
    integ = ki * xi
    # conditional integration: freeze when |Ki ξ| ≥ limit and e pushes further out
    frozen = ca.logic_and(ca.fabs(integ) >= windup, e * xi > 0)
    xi_dot = ca.if_else(frozen, 0.0, e)
    return e, kp * e + integ + deriv, ca.vertcat(xi_dot, n * (e - eta)), integ


# --------------------------------------------------------------------------- RBF NN
def rbf_features(y_i: Any, e_i: Any, width: Any, channel: str) -> Any:
    """RBF feature vector (10,) of one channel: 9 Gaussians on a 3×3 grid + a bias unit.

    Inputs are normalised by the channel scales (velocity, error) before the distance to
    the centres.

    Parameters
    ----------
    y_i, e_i : casadi scalar
        Measured velocity and velocity error of the channel.
    width : float or casadi scalar
        Gaussian width in normalised units.
    channel : str
        ``"v"`` or ``"omega"`` (selects the normalisation scales).

    Returns
    -------
    casadi expression (10,)
        ``φ(y, e)``; the last entry is the bias unit 1.
    """
    sy, se = _RBF_SCALE[channel]
    a, b = y_i / sy, e_i / se
    feats = [
        ca.exp(-((a - cy) ** 2 + (b - ce) ** 2) / (2.0 * width**2)) for cy in _RBF_GRID for ce in _RBF_GRID
    ]
    return ca.vertcat(*feats, 1.0)


def _nn_terms(xc: Any, y: Any, vc: Any, k: Any) -> tuple[Any, Any, Any, Any]:
    g = NN_PARAMETERS.split(k)
    e = vc - y
    outs, rates = [], []
    for i, ch in enumerate(CHANNELS):
        w = _NN_STATES.part(xc, ch)
        phi = rbf_features(y[i], e[i], g["nn_width"], ch)
        outs.append(ca.dot(w, phi))
        rates.append(g[f"nn_gamma_{ch}"] * phi * e[i] - g["nn_sigma"] * w)
    nn_out = ca.vertcat(*outs)
    return e, _pair(g, "nn_k_{}") * e + nn_out, ca.vertcat(*rates), nn_out


# --------------------------------------------------------------------------- SMC
def _smc_terms(xc: Any, y: Any, vc: Any, k: Any) -> tuple[Any, Any, Any, Any]:
    x, g = _SMC_STATES.split(xc), SMC_PARAMETERS.split(k)
    e = vc - y
    lam = _pair(g, "smc_lambda_{}")
    s = e + lam * _pair(x, "smc_int_{}")
    robust = _pair(g, "smc_eta_{}") * s + _pair(g, "smc_k_{}") * _sat(s / _pair(g, "smc_phi_{}"))
    return e, lam * e + robust, e, robust


_SPECS: dict[str, _Baseline] = {
    spec.name: spec
    for spec in (
        _Baseline(
            "pso-ga-pid",
            _pid_terms,
            _PID_STATES,
            PID_PARAMETERS,
            {
                "law": "u = dVc + Kp e + Ki int(e) + Kd N (e - eta); tau = B^-1 M u",
                "disturbance_estimate": "-Ki int(e)",
            },
            high_frequency=lambda g, ch: g[f"pid_kp_{ch}"] + g[f"pid_kd_{ch}"] * g["pid_n"],
            delay_scaled=("pid_kp_{}", "pid_ki_{}", "pid_kd_{}"),
            cap=lambda g, ch, k_new: (f"pid_ki_{ch}", g[f"pid_kp_{ch}"] * k_new / 4.0),
        ),
        _Baseline(
            "aco-nn",
            _nn_terms,
            _NN_STATES,
            NN_PARAMETERS,
            {
                "law": "u = dVc + K e + W^T phi(y, e); dW = Gamma phi e - sigma W",
                "centres": f"3x3 grid {_RBF_GRID} (normalised) + bias, scales {_RBF_SCALE}",
                "disturbance_estimate": "-W^T phi",
            },
            high_frequency=lambda g, ch: g[f"nn_k_{ch}"],
            delay_scaled=("nn_k_{}", "nn_gamma_{}"),
            # 10 features with |φ|² ≤ 10: Γ ≤ K'²/(4·10)
            cap=lambda g, ch, k_new: (f"nn_gamma_{ch}", k_new**2 / (4.0 * _N_RBF)),
        ),
        _Baseline(
            "ga-smc",
            _smc_terms,
            _SMC_STATES,
            SMC_PARAMETERS,
            {
                "law": "s = e + lambda int(e); u = dVc + lambda e + eta s + K sat(s/Phi)",
                "disturbance_estimate": "-(eta s + K sat(s/Phi))",
            },
            high_frequency=lambda g, ch: (
                g[f"smc_lambda_{ch}"] + g[f"smc_eta_{ch}"] + g[f"smc_k_{ch}"] / g[f"smc_phi_{ch}"]
            ),
            delay_scaled=("smc_lambda_{}", "smc_eta_{}", "smc_k_{}"),
            cap=lambda g, ch, k_new: (f"smc_lambda_{ch}", k_new / 4.0),
        ),
    )
}

#: Untuned, textbook starting points (the tuners' reference points): the layouts' defaults.
UNTUNED_GAINS: dict[str, dict[str, float]] = {
    name: spec.parameters.as_dict(spec.parameters.defaults) for name, spec in _SPECS.items()
}


def _spec(name: str) -> _Baseline:
    spec = _SPECS.get(name)
    if spec is None:
        raise ModelError(f"unknown baseline {name!r}; baselines: {', '.join(BASELINE_NAMES)}")
    return spec


# --------------------------------------------------------------------------- builders
def baseline_controller(
    name: str, config: Config | None = None, gains: Mapping[str, float] | None = None
) -> VelocityControllerModel:
    """Build baseline *name* with optional gain overrides (the laws of the module docstring).

    Parameters
    ----------
    name : str
        One of :data:`BASELINE_NAMES`.
    config : Config, optional
        Nominal robot parameters (default :func:`~dmeda_ctrl.config.default_config`).
    gains : mapping, optional
        Values for some or all of the baseline's parameters; the others are the stored
        tuned gains (else the untuned starting points).

    Returns
    -------
    VelocityControllerModel
        The velocity controller, ready for :func:`~.tracking_loop.closed_loop`.

    Raises
    ------
    ModelError
        Unknown baseline, unknown gain name, non-finite gain.
    """
    return _feedback_model(_spec(name), config, gains)


def _registry_factory(name: str, label: str) -> Callable[[Config], VelocityControllerModel]:
    """The ``factory(config)`` registered in :data:`~.velocity.VELOCITY_CONTROLLERS` for *name*."""

    def factory(config: Config) -> VelocityControllerModel:
        return baseline_controller(name, config)

    factory.__name__ = factory.__qualname__ = f"{name.replace('-', '_')}_controller"
    factory.__doc__ = f"""The {label} baseline with its stored tuned gains (registry factory).

    Parameters
    ----------
    config : Config
        Configuration (nominal robot parameters).

    Returns
    -------
    VelocityControllerModel
        The velocity controller, ready for :func:`~.tracking_loop.closed_loop`.
    """
    return factory


pso_ga_pid_controller = _registry_factory("pso-ga-pid", "PSO-GA-PID")
aco_nn_controller = _registry_factory("aco-nn", "ACO-NN")
ga_smc_controller = _registry_factory("ga-smc", "GA-SMC")


# --------------------------------------------------------------------------- helpers
def _complete(spec: _Baseline, gains: Mapping[str, float] | None) -> dict[str, float]:
    base = baseline_gains(spec.name)
    if gains is None:
        return base
    unknown = set(gains) - set(base)
    if unknown:
        raise ModelError(f"unknown {spec.name} gain(s) {sorted(unknown)}; gains: {', '.join(base)}")
    base.update({k: float(v) for k, v in gains.items()})
    if not all(np.isfinite(list(base.values()))):
        raise ModelError(f"{spec.name} gains must be finite")
    return base


def _source(name: str, gains: Mapping[str, float]) -> str:
    record = tuned_gains(name)
    if record is not None and np.allclose([gains[k] for k in record["param_names"]], record["tuned"]):
        return f"tuned ({record.get('algorithm')}, seed {record.get('seed')}, {record.get('date')})"
    if dict(gains) == UNTUNED_GAINS[name]:
        return "untuned starting point"
    return "user-supplied"


def disturbance_estimate_function(name: str) -> ca.Function:
    """The baseline's implied disturbance estimate ``d̂`` (2,) as a CasADi Function.

    PID ``−K_i ξ``; NN ``−Ŵᵀφ``; SMC ``−(η s + K sat(s/Φ))`` (module docstring).

    Parameters
    ----------
    name : str
        One of :data:`BASELINE_NAMES`.

    Returns
    -------
    casadi.Function
        ``disturbance_estimate(xc, y, vc, k) -> d_hat`` in the units of ``x_t``
        (m/s², rad/s²).
    """
    spec = _spec(name)
    xc, y, vc = spec.states.sym(name="xc"), ca.SX.sym("y", 2), ca.SX.sym("vc", 2)
    k = spec.parameters.sym(name="k")
    est = -spec.terms(xc, y, vc, k)[3]
    return ca.Function("disturbance_estimate", [xc, y, vc, k], [est], ["xc", "y", "vc", "k"], ["d_hat"])


def controller_disturbance_estimate(loop: ClosedLoop, result: SimulationResult) -> np.ndarray:
    """The velocity controller's own disturbance estimate (N, 2) along a simulated run.

    Parameters
    ----------
    loop : ClosedLoop
        The loop that was simulated.
    result : SimulationResult
        Its result.

    Returns
    -------
    ndarray (N, 2)
        DME-DA (or any controller that uses the ESO): the ESO's ``z2``.  A baseline: its
        implied estimate ``d̂`` of :func:`disturbance_estimate_function` evaluated on the
        run's controller states, measured velocities and commands, with the loop's nominal
        gains ``loop.p0``.
    """
    spec = _SPECS.get(loop.controller.name)
    if loop.controller.uses_eso or spec is None:
        return np.asarray(result.z2)
    fun = disturbance_estimate_function(spec.name).map(result.t.size)
    xc = np.array([result.state(n) for n in loop.controller.state_names])
    y = np.array([result.state(n) for n in CHANNELS])
    vc = np.asarray(result.commands).T
    k = loop.parameters.part(np.asarray(loop.p0, dtype=float), "controller")
    return np.asarray(fun(xc, y, vc, k)).T


def high_frequency_gain(name: str, gains: Mapping[str, float]) -> dict[str, float]:
    """Per-channel high-frequency proportional gain ``K_hf`` [1/s] of baseline *name*.

    PID ``K_p + K_d N``; SMC ``λ + η + K/Φ`` (inside the boundary layer); NN ``K``.  It is
    the counterpart of DME-DA's ``K_f`` (the velocity-loop bandwidth).

    Parameters
    ----------
    name : str
        One of :data:`BASELINE_NAMES`.
    gains : mapping
        The baseline's gains by name.

    Returns
    -------
    dict
        ``{"v": K_hf_v, "omega": K_hf_omega}``.
    """
    spec = _spec(name)
    return {ch: float(spec.high_frequency(gains, ch)) for ch in CHANNELS}


def delay_aware_gains(
    name: str, gains: Mapping[str, float], delay: float, margin: float = 0.5
) -> dict[str, float]:
    """Gains of baseline *name* scaled down for an actuation *delay* (the K·T rule).

    A velocity loop ``ė = −K e`` closed through a delay T is stable only for ``K·T < π/2``
    (the same bound limits DME-DA's ``K_f``).  Per channel, the loop's high-frequency gain
    :func:`high_frequency_gain` is brought to at most ``margin/T`` by one factor
    ``c = min(1, margin/(T K_hf))`` applied to that channel's feedback gains (PID K_p, K_i,
    K_d; SMC λ, η, K; NN K and Γ).  The integral-type action is then capped so that its
    corner sits at most at a quarter of the new loop gain ``K' = c K_hf``: PID
    ``K_i ≤ K_p K'/4``; SMC ``λ ≤ K'/4``; NN ``Γ ≤ K'²/(4·10)`` (10 features, |φ|² ≤ 10).

    Parameters
    ----------
    name : str
        One of :data:`BASELINE_NAMES`.
    gains : mapping
        The baseline's gains by name.
    delay : float
        Actuation delay T [s]; ``T <= 0`` returns the gains unchanged.
    margin : float
        Target ``K_hf·T`` (default 0.5, a third of the π/2 bound).

    Returns
    -------
    dict
        The scaled gains (a new dict).
    """
    spec = _spec(name)
    if delay <= 0:
        return dict(gains)
    target = margin / float(delay)
    g = dict(gains)
    for ch in CHANNELS:
        hf = float(spec.high_frequency(gains, ch))
        c = min(1.0, target / hf) if hf > 0 else 1.0
        for template in spec.delay_scaled:
            g[template.format(ch)] *= c
        key, cap = spec.cap(g, ch, c * hf)
        g[key] = min(g[key], cap)
    return g
