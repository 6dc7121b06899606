"""dmeda_ctrl.models: symbolic CasADi models of the robot, observer, controllers and closed loop.

Modules
-------
plant        reduced differential-drive dynamics M̄ V̇ + Sᵀ(F + ε_d) = B̄ τ (paper Eq. 7-8)
lagrange     Lagrangian mechanics of any system: T, V, D, constraints -> MechanicalModel
mechanics    MechanicalModel: M, Christoffel C, G, B, A, S, reduced dynamics, ode(x, u, p)
derivation   the robot's Lagrange derivation (M(q), V_m, B, A, S, the reduction with S(q))
reference    line / circle / table reference trajectories, reference files
disturbance  time-varying disturbance profiles and the CLI specs
eso          linear and ``fal`` extended state observer (paper Eq. 9-11), ESO design of any order
adrc         linear ADRC around any ode(x, u, p) model
entry        one model entry point (``--model robot|cartpole|FILE.py:FUNC``) -> ModelLoop
robot_loops  the robot's tracking loop about its reference with the common loop protocol
user_model   a user's model with names, ControllerSpec, the model's TOML file
model_file   running FILE.py:FUNC (the loader of every --model option)
operating_point  the closed loop's equilibrium from the plant's, trim
builtin      built-in example models (the cart-pole)
adrc_parts   an ADRC loop's plant inputs and its controller alone (FMU export)
loop_run     any loop's set-point step and input disturbance (``track --model``)
sampled_loop the same with the discrete ADRC controller held between samples (``--period``)
choices      the option values the parsers read without CasADi (methods, forms, durations)
loop_checks  the divergence checks of a loop run (bounds, RK4 region, step doubling)
loop_metrics step-response metrics of any loop (rise/settling time, overshoot, IAE/ITAE)
kinematic    Kanayama kinematic controller and its exact time derivative (paper Eq. 12)
velocity     pluggable velocity-controller interface and registry
baselines    the paper's baselines PSO-GA-PID, ACO-NN, GA-SMC
dme_da       DME-DA dynamic (velocity) controller with ESO compensation (paper Eq. 13)
tracking_loop  plant + ESO + controllers assembled into named CasADi Functions (closed_loop)
tracking_loop_layouts  the closed loop's parameter/output layouts, delayed channels, ClosedLoopOptions
tracking_loop_graph  the closed loop's signal flow as CasADi Functions, the Padé delay model
simulation   compiled fixed-step RK4 and CVODES simulation, SimulationResult
fixed_step   the cached compiled chunk simulator (states and outputs recorded per step)
monitor      the divergence / validity monitor of every simulation path
batch        many parameter sets of one closed loop (groups of runs on worker threads)
results      SimulationResult and its assembly (outputs, metrics, columns)
integrators  the one RK4 step (symbolic and numeric)
evaluate     zero-copy CasADi evaluation on NumPy buffers
compiled     C code generation + cached compilation of CasADi Functions
metrics      the robot's tracking metrics, whole series or chunk by chunk (compiled sums)
plots        tracking figures
benchmark    speed benchmark of the closed-loop simulation

Every public name of these modules is re-exported here and imported lazily on first use
(so ``import dmeda_ctrl.models`` stays cheap), e.g.
``from dmeda_ctrl.models import ClosedLoopOptions, circle_reference, closed_loop, robot_loop, simulate``.
"""

from __future__ import annotations

from dmeda_ctrl._lazy import lazy_exports

_EXPORTS: dict[str, tuple[str, ...]] = {
    "plant": (
        "STATE_NAMES",
        "INPUT_NAMES",
        "PARAMETER_NAMES",
        "DISTURBANCE_INPUT_NAMES",
        "PlantModel",
        "plant_model",
        "plant_rhs",
        "lumped_disturbance",
        "control_acceleration",
        "reduced_yaw_inertia",
    ),
    "lagrange": ("LagrangianSystem",),
    "mechanics": ("MechanicalModel", "christoffel_matrix", "lagrange_terms", "kkt_solution"),
    "derivation": ("DerivedRobotModel", "derive_robot"),
    "adrc": ("ADRCLoop", "ADRCSimulation", "adrc_controller", "controller_gains"),
    "entry": ("ModelLoop", "resolve_model", "model_names", "with_observer_bandwidth", "robot_model_loop"),
    "robot_loops": ("RobotLoop", "robot_loop", "ROBOT_LOOP_STATES", "ROBOT_LOOP_OUTPUTS"),
    "user_model": ("NamedModel", "named_model", "ControllerSpec", "load_model_config"),
    "adrc_parts": ("ControllerAlone", "controller_alone", "plant_inputs"),
    "loop_run": ("InputDisturbance", "LoopSimulation", "simulate_loop"),
    "sampled_loop": ("simulate_sampled_loop", "samples_per_period"),
    "loop_metrics": ("StepMetrics", "step_metrics"),
    "reference": (
        "REFERENCE_NAMES",
        "TABLE_KEYS",
        "REFERENCE_FORMAT",
        "Reference",
        "line_reference",
        "circle_reference",
        "table_reference",
        "reference_from_table",
        "load_reference",
        "save_reference",
        "reference_from_spec",
    ),
    "disturbance": (
        "DEFAULT_EDGE_HORIZON",
        "DISTURBANCE_SPECS",
        "DisturbancePart",
        "DisturbanceProfile",
        "DisturbanceSpec",
        "zero",
        "step",
        "square_wave",
        "sine",
        "acceleration",
        "channel_index",
        "disturbance_from_spec",
    ),
    "metrics": (
        "TrackingMetrics",
        "frame_errors",
        "position_error",
        "estimation_mask",
        "overshoot_percent",
        "tracking_metrics",
        "MetricsAccumulator",
    ),
    "plots": ("tracking_figure", "comparison_figure", "disturbance_figure", "save_figure"),
    "eso": (
        "ESO_STATE_NAMES",
        "ESOModel",
        "eso_model",
        "eso_rhs",
        "fal",
        "eso_error_poles",
        "ESODesign",
        "design_eso",
        "bandwidth_gains",
    ),
    "kinematic": (
        "KinematicModel",
        "kinematic_model",
        "kinematic_law",
        "kinematic_rate",
        "tracking_errors",
        "wrap_angle",
        "reference_rate",
    ),
    "velocity": (
        "VELOCITY_CONTROLLER_INPUTS",
        "VELOCITY_CONTROLLER_OUTPUTS",
        "VelocityControllerModel",
        "velocity_controller_model",
        "VELOCITY_CONTROLLERS",
        "register_velocity_controller",
        "get_velocity_controller",
        "available_velocity_controllers",
        "nominal_input_matrix",
    ),
    "dme_da": ("DME_DA_PARAMETERS", "DME_DA_PARAM_NAMES", "dme_da_controller", "dme_da_torque"),
    "tracking_loop": (
        "ClosedLoopOptions",
        "ClosedLoop",
        "closed_loop",
        "KINEMATIC_PARAM_NAMES",
        "ESO_PARAM_NAMES",
        "OUTPUT_NAMES",
        "pade_delay",
    ),
    "simulation": ("simulate", "check_run"),
    "fixed_step": ("FixedStepSimulator", "fixed_step_simulator", "loop_digest", "clear_cache"),
    "monitor": (
        "MonitorOptions",
        "DivergenceBounds",
        "DivergenceMonitor",
        "divergence_monitor",
        "rk4_amplification",
    ),
    "batch": ("BatchResult", "simulate_batch", "parameter_matrix"),
    "results": (
        "SimulationResult",
        "assemble_result",
        "record_result",
        "output_function",
        "evaluate_outputs",
    ),
    "integrators": ("END_FRACTION", "rk4_expr", "rk4_step", "rk4_numeric"),
    "evaluate": ("call_into", "BufferedFunction"),
    "compiled": ("CompiledFunction", "compile_function", "compile_cached", "cache_dir", "DEFAULT_FLAGS"),
    "benchmark": ("speed_benchmark", "numpy_closed_loop_rhs", "PaperLoopConstants"),
}

__all__, __getattr__, __dir__ = lazy_exports(
    __name__, {name: module for module, names in _EXPORTS.items() for name in names}
)
