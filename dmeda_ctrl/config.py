"""Configuration of the robot, the controllers and the observer.

All configuration objects are frozen dataclasses validated on construction: non-finite
values and physically impossible ones (mass <= 0, ...) raise
:class:`~dmeda_ctrl.errors.ConfigError`.  A :class:`Config` bundles them and can be read
from / written to TOML::

    [robot]
    mass = 20.0            # kg
    [kinematic]
    kx = 2.8
    [dynamic]
    kv = 100.0
    [eso]
    beta1 = 40.0
    beta2 = 400.0

Defaults are the paper's §4.2 values (robot, kinematic and dynamic gains; see
:ref:`model-robot` and :ref:`model-controllers`); the ESO default is the toolbox's
recommended bandwidth-parameterised choice, the paper's gains are :meth:`ESOGains.paper`
(why they differ: :ref:`model-eso`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from .errors import ConfigError
from .io import read_toml_file
from .layouts import Layout, layout
from .options import (
    as_float_tuple,
    check_unknown,
    from_mapping,
    require_finite,
    require_in_range,
    require_positive,
)

__all__ = [
    "RobotParameters",
    "KinematicGains",
    "DynamicGains",
    "ESOGains",
    "Config",
    "RECOMMENDED_ESO_BANDWIDTH",
    "ROBOT_PARAMETER_LAYOUT",
    "load_config",
    "config_from_dict",
    "config_to_dict",
    "config_to_toml",
    "default_config",
]

#: Recommended ESO bandwidth ω_o [rad/s]: the smallest ω_o of the observer gain study
#: (analysis.observer.recommend_bandwidth) with square-wave error <= 1 % of the edge,
#: ω_o >= 5x the kinematic natural frequency, full-loop damping >= 0.2 and <= 5 % extra
#: control-noise gain. ω_o = 20 fails the damping rule (0.07).
RECOMMENDED_ESO_BANDWIDTH = 40.0


@dataclass(frozen=True)
class RobotParameters:
    """Physical parameters of the differential-drive robot (:ref:`model-robot`).

    Parameters
    ----------
    mass : float
        Robot mass m [kg]. Default 20.
    inertia : float
        Yaw moment of inertia I_c about the centre of mass [kg·m²]. Default 0.8. (The
        reduced model's yaw inertia about the axle midpoint is I_c + m d².)
    wheel_radius : float
        Wheel radius r [m]. Default 0.04.
    track_width : float
        Distance b between the two driving wheels [m] (the paper's "lateral wheelbase").
        Default 0.25; R = b/2.
    friction : tuple of 3 float
        Coulomb friction levels F_c in q-space (x [N], y [N], θ [N·m]). Default (2.1, 1.4, 2.0).
    disturbance : tuple of 3 float
        Constant external disturbance ε_d (x [N], y [N], θ [N·m]). Default (5.0, 3.3, 4.5).
    friction_smoothing : float
        Velocity scale v_s of the smooth Coulomb law F_c·tanh(q̇/v_s) [m/s]. Default 0.01.
    com_offset : float
        Centre-of-mass offset d ahead of the axle midpoint, on the body axis [m]. Default 0.
        A plant parameter: the plant's pose (x, y) stays the axle midpoint and the reduced
        dynamics get the yaw inertia I_c + m d² and the Coriolis terms of the offset
        (:mod:`dmeda_ctrl.models.plant`).

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> robot = dc.RobotParameters(mass=25.0)
    >>> robot.as_vector()[:4]                    # the plant's parameter order
    [25.0, 0.8, 0.04, 0.25]
    """

    mass: float = 20.0
    inertia: float = 0.8
    wheel_radius: float = 0.04
    track_width: float = 0.25
    friction: tuple[float, float, float] = (2.1, 1.4, 2.0)
    disturbance: tuple[float, float, float] = (5.0, 3.3, 4.5)
    friction_smoothing: float = 0.01
    com_offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "wheel_radius", "track_width", "friction_smoothing"):
            object.__setattr__(self, name, require_positive(name, getattr(self, name)))
        object.__setattr__(self, "com_offset", require_finite("com_offset", self.com_offset))
        object.__setattr__(self, "friction", as_float_tuple("friction", self.friction, 3, nonnegative=True))
        object.__setattr__(self, "disturbance", as_float_tuple("disturbance", self.disturbance, 3))

    @property
    def half_track(self) -> float:
        """R = b/2 [m]."""
        return 0.5 * self.track_width

    def as_vector(self) -> list[float]:
        """Parameter vector in the order of :data:`ROBOT_PARAMETER_LAYOUT` (plant ``p`` input).

        Returns
        -------
        list of float
            The plant's ``p`` (twelve numbers): mass, inertia, wheel radius, track width,
            the friction and disturbance triples, the friction smoothing and the
            centre-of-mass offset.
        """
        return [
            self.mass,
            self.inertia,
            self.wheel_radius,
            self.track_width,
            *self.friction,
            *self.disturbance,
            self.friction_smoothing,
            self.com_offset,
        ]

    def layout(self) -> Layout:
        """The plant parameter layout with this instance's values as defaults.

        Returns
        -------
        Layout
            The names, units and (these) defaults of the plant's parameter vector.
        """
        return ROBOT_PARAMETER_LAYOUT.with_defaults(self.as_vector())

    @classmethod
    def from_vector(cls, values: Any) -> RobotParameters:
        """Inverse of :meth:`as_vector`.

        Parameters
        ----------
        values : array_like
            A vector in the order of :data:`ROBOT_PARAMETER_LAYOUT` (12 entries, the last
            is ``com_offset``).

        Returns
        -------
        RobotParameters
            The parameters the vector holds (order of :data:`ROBOT_PARAMETER_LAYOUT`).
        """
        d = ROBOT_PARAMETER_LAYOUT.as_dict(values)
        return cls(
            mass=d["mass"],
            inertia=d["inertia"],
            wheel_radius=d["wheel_radius"],
            track_width=d["track_width"],
            friction=(d["friction_x"], d["friction_y"], d["friction_theta"]),
            disturbance=(d["disturbance_x"], d["disturbance_y"], d["disturbance_theta"]),
            friction_smoothing=d["friction_smoothing"],
            com_offset=d["com_offset"],
        )

    #: Names of the entries of :meth:`as_vector` (also the plant FMU parameter names).
    PARAMETER_NAMES: ClassVar[tuple[str, ...]]


#: The plant parameter vector ``p``: names, units, descriptions, paper defaults.
#: Smallest value declared for strictly positive physical parameters (FMU ``min``).
POSITIVE_MINIMUM = 1e-9

ROBOT_PARAMETER_LAYOUT = layout(
    "p",
    [
        ("mass", "kg", "robot mass m", 20.0, POSITIVE_MINIMUM),
        ("inertia", "kg.m2", "yaw inertia I_c about the centre of mass", 0.8, POSITIVE_MINIMUM),
        ("wheel_radius", "m", "wheel radius r", 0.04, POSITIVE_MINIMUM),
        ("track_width", "m", "distance b between the wheels", 0.25, POSITIVE_MINIMUM),
        ("friction_x", "N", "Coulomb friction level along x", 2.1, 0.0),
        ("friction_y", "N", "Coulomb friction level along y", 1.4, 0.0),
        ("friction_theta", "N.m", "Coulomb friction level in yaw", 2.0, 0.0),
        ("disturbance_x", "N", "constant external disturbance along x", 5.0),
        ("disturbance_y", "N", "constant external disturbance along y", 3.3),
        ("disturbance_theta", "N.m", "constant external disturbance torque", 4.5),
        ("friction_smoothing", "m/s", "velocity scale v_s of the tanh friction law", 0.01, POSITIVE_MINIMUM),
        ("com_offset", "m", "centre-of-mass offset d ahead of the axle midpoint", 0.0),
    ],
)
RobotParameters.PARAMETER_NAMES = ROBOT_PARAMETER_LAYOUT.names


@dataclass(frozen=True)
class KinematicGains:
    """Gains of the Kanayama kinematic controller (:ref:`model-controllers`).

    Parameters
    ----------
    kx : float
        Longitudinal gain k_x (paper k_0) [1/s]. Default 2.8.
    ky : float
        Lateral gain k_y (paper k_t) [1/m²]. Default 50.
    ktheta : float
        Heading gain k_θ (paper k_th) [1/m]. Default 6.5.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> dc.KinematicGains(ky=30.0)
    KinematicGains(kx=2.8, ky=30.0, ktheta=6.5)
    >>> dc.KinematicGains(kx=-1.0)
    Traceback (most recent call last):
    ...
    dmeda_ctrl.errors.ConfigError: kx must be > 0, got -1.0
    """

    kx: float = 2.8
    ky: float = 50.0
    ktheta: float = 6.5

    def __post_init__(self) -> None:
        for name in ("kx", "ky", "ktheta"):
            object.__setattr__(self, name, require_positive(name, getattr(self, name)))


@dataclass(frozen=True)
class DynamicGains:
    """Gains K_f = diag(kv, komega) of the dynamic (velocity) controller [1/s].

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> dc.DynamicGains(kv=50.0)
    DynamicGains(kv=50.0, komega=100.0)
    """

    kv: float = 100.0
    komega: float = 100.0

    def __post_init__(self) -> None:
        for name in ("kv", "komega"):
            object.__setattr__(self, name, require_positive(name, getattr(self, name)))


@dataclass(frozen=True)
class ESOGains:
    """Gains of the second-order ESO on each velocity channel (:ref:`model-eso`).

    Parameters
    ----------
    beta1 : float
        Velocity-estimate gain β1 [1/s].
    beta2 : float
        Disturbance-estimate gain β2 [1/s²].
    alpha : float
        ``fal`` exponent α in (0, 1]; 1 gives the linear ESO.
    delta : float
        ``fal`` linear-zone half width δ > 0.

    Notes
    -----
    The default is the bandwidth parameterisation β1 = 2ω_o, β2 = ω_o² with
    ω_o = :data:`RECOMMENDED_ESO_BANDWIDTH`. The paper's gains are
    :meth:`ESOGains.paper` (β1 = 160, β2 = 110).

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> dc.ESOGains.from_bandwidth(40.0)          # the default: double pole at -40 rad/s
    ESOGains(beta1=80.0, beta2=1600.0, alpha=1.0, delta=0.01)
    >>> dc.ESOGains.paper().beta2
    110.0
    """

    beta1: float = 2.0 * RECOMMENDED_ESO_BANDWIDTH
    beta2: float = RECOMMENDED_ESO_BANDWIDTH**2
    alpha: float = 1.0
    delta: float = 0.01

    def __post_init__(self) -> None:
        object.__setattr__(self, "beta1", require_positive("beta1", self.beta1))
        object.__setattr__(self, "beta2", require_positive("beta2", self.beta2))
        object.__setattr__(self, "alpha", require_in_range("alpha", self.alpha, 0.0, 1.0, low_open=True))
        object.__setattr__(self, "delta", require_positive("delta", self.delta))

    @classmethod
    def from_bandwidth(cls, omega_o: float, alpha: float = 1.0, delta: float = 0.01) -> ESOGains:
        """Gains β1 = 2ω_o, β2 = ω_o² (double observer pole at −ω_o, Gao 2003)."""
        w = require_positive("eso bandwidth", omega_o)
        return cls(beta1=2.0 * w, beta2=w * w, alpha=alpha, delta=delta)

    @classmethod
    def paper(cls) -> ESOGains:
        """The paper's gains b0 = −160, bt = −110, i.e. β1 = 160, β2 = 110."""
        return cls(beta1=160.0, beta2=110.0)

    @property
    def is_linear(self) -> bool:
        """True when α = 1 (linear ESO)."""
        return math.isclose(self.alpha, 1.0)

    @property
    def linear_zone_beta2(self) -> float:
        """Effective β2·δ^(α−1) of the ``fal`` ESO inside its linear zone |e| <= δ."""
        return self.beta2 * self.delta ** (self.alpha - 1.0)


@dataclass(frozen=True)
class Config:
    """Complete configuration: robot, kinematic, dynamic and ESO sections.

    Examples
    --------
    >>> import dataclasses
    >>> import dmeda_ctrl as dc
    >>> config = dc.Config(eso=dc.ESOGains.paper())
    >>> config.robot.mass, config.eso.beta1
    (20.0, 160.0)
    >>> heavier = dataclasses.replace(config, robot=dc.RobotParameters(mass=30.0))
    >>> loop = dc.closed_loop(heavier)            # frozen: change a copy, build from it
    """

    robot: RobotParameters = field(default_factory=RobotParameters)
    kinematic: KinematicGains = field(default_factory=KinematicGains)
    dynamic: DynamicGains = field(default_factory=DynamicGains)
    eso: ESOGains = field(default_factory=ESOGains)


_SECTIONS = {"robot": RobotParameters, "kinematic": KinematicGains, "dynamic": DynamicGains, "eso": ESOGains}


def default_config() -> Config:
    """The default configuration (paper parameters, recommended ESO).

    Returns
    -------
    Config
        The paper's robot and controller gains with the recommended ESO
        (:data:`RECOMMENDED_ESO_BANDWIDTH`).

    See Also
    --------
    load_config : A configuration from a TOML file.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> config = dc.default_config()
    >>> config.kinematic
    KinematicGains(kx=2.8, ky=50.0, ktheta=6.5)
    """
    return Config()


def config_from_dict(data: Mapping[str, Any]) -> Config:
    """Build a :class:`Config` from nested mappings (e.g. parsed TOML).

    Parameters
    ----------
    data : mapping
        Sections ``robot``, ``kinematic``, ``dynamic``, ``eso`` (each optional).

    Returns
    -------
    Config
        The sections of *data* over the defaults (a missing section or key keeps its
        default).

    See Also
    --------
    config_to_dict : The inverse.
    load_config : From a TOML file.
    """
    if not isinstance(data, Mapping):
        raise ConfigError("configuration must be a table of sections")
    check_unknown(data, list(_SECTIONS), "configuration (top level)")
    parts: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        section = data.get(name, {})
        if not isinstance(section, Mapping):
            raise ConfigError(f"[{name}] must be a table, got {type(section).__name__}")
        parts[name] = from_mapping(cls, section, where=f"[{name}]")
    return Config(**parts)


def config_to_dict(config: Config) -> dict[str, dict[str, Any]]:
    """Nested plain-Python dict of *config* (tuples become lists).

    Parameters
    ----------
    config : Config
        The configuration.

    Returns
    -------
    dict
        ``{"robot": {...}, "kinematic": {...}, "dynamic": {...}, "eso": {...}}``, every
        field given.

    See Also
    --------
    config_from_dict : The inverse.
    config_to_toml : As TOML text.
    """
    out: dict[str, dict[str, Any]] = {}
    for name in _SECTIONS:
        section = dataclasses.asdict(getattr(config, name))
        out[name] = {k: list(v) if isinstance(v, tuple) else v for k, v in section.items()}
    return out


def _toml_value(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def config_to_toml(config: Config) -> str:
    """Serialise *config* to TOML text that :func:`load_config` reads back unchanged.

    Parameters
    ----------
    config : Config
        The configuration.

    Returns
    -------
    str
        TOML text that :func:`load_config` reads back to an equal configuration.

    See Also
    --------
    load_config : Reads it back.
    config_to_dict : As a plain dict.
    """
    lines: list[str] = []
    for name, section in config_to_dict(config).items():
        lines.append(f"[{name}]")
        lines.extend(f"{key} = {_toml_value(val)}" for key, val in section.items())
        lines.append("")
    return "\n".join(lines)


def load_config(path: str | os.PathLike[str]) -> Config:
    """Read a TOML configuration file (a regular UTF-8 file within the ``input_bytes`` limit).

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    Config
        The file's sections over the defaults (a section or key the file omits keeps its
        default).

    Raises
    ------
    ConfigError
        The file is not a regular file, too large, not UTF-8 text, not valid TOML (also when
        nested too deeply), or has unknown sections/keys or invalid values; the message
        names the file.
    FileNotFoundError
        The file does not exist.

    See Also
    --------
    default_config : The defaults the file's values replace.
    config_to_toml : Write a configuration in this format.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import dmeda_ctrl as dc
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = pathlib.Path(folder) / "robot.toml"
    ...     _ = path.write_text("[robot]\\nmass = 25.0\\n[eso]\\nbeta1 = 60.0\\nbeta2 = 900.0\\n")
    ...     config = dc.load_config(path)
    >>> config.robot.mass, config.robot.inertia, config.eso.beta2
    (25.0, 0.8, 900.0)
    """
    p = Path(path)
    if not os.path.lexists(p):
        raise FileNotFoundError(f"configuration file not found: {p}")
    data = read_toml_file(p, "configuration file", error=ConfigError)
    try:
        return config_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
