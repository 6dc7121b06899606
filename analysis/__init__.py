"""dmeda_ctrl.analysis: linearisation, stability, loops, observer gain study, reports, benchmarks.

Modules
-------
linearisation  exact CasADi linearisation of named Functions -> control.StateSpace
linearisation_result  its results: LinearisationResult, TimeVaryingLinearisation
linearisation_jacobians  exact Jacobians of named Functions, central-difference check
error_models   tracking-error LTI models (kinematic loop; full loop with velocity dynamics + ESO)
stability_analysis  eigenvalues, damping, time scales, Lyapunov certificate, margins of a loop
stability_analysis_margins  margin parts: MarginResult, infinite gain margin, RHP poles, delay margin
loop_channels  one loop broken at one input: L, S, T, margins, peaks, bandwidths
model_loop     any closed loop (``--model``, the robot's too) at its operating point: margins
loops          the robot's loop analysis: the common one plus its cut coordinates, friction note
observer       ESO gain study (closed forms + python-control), recommendation
observer_linear  its closed forms: gains, state space, transfer functions, bandwidth, ‖K S‖∞
observer_sim   time-domain side of the study (square wave, friction limit cycle, noise)
frequency      frequency responses and the report's figures
report         the robot's report: the common loop report plus the robot's sections; demo stage
report_observer the robot report's ESO gain study section
report_html    what the HTML reports share: formatting, rendering, the atomic writer
loop_report    the HTML report of any closed loop (``dmeda report``, every ``--model``)
loop_observer  the observer gain study of any ADRC loop (ω_o sweep, recommendation rule)
loop_response  nonlinear set-point and disturbance responses of any loop vs the linear prediction
robustness     Monte Carlo robustness studies and worst-case search (``dmeda sweep``)

The most used functions are importable from here (loaded lazily, so importing
``dmeda_ctrl.bench`` does not pull in python-control), among them
``dmeda_ctrl.analysis.linearise(ode, x0, u0, p0)`` (any model -> named
``control.StateSpace``), ``stability``, ``stability_margins`` and ``StabilityResult``.
"""

from __future__ import annotations

from dmeda_ctrl._lazy import lazy_exports

_EXPORTS = {
    "linearise": "linearisation",
    "linearise_function": "linearisation",
    "linearise_along": "linearisation",
    "LinearisationResult": "linearisation_result",
    "kinematic_error_model": "error_models",
    "tracking_error_model": "error_models",
    "StabilityResult": "stability_analysis",
    "stability_margins": "stability_analysis",
    "MarginResult": "stability_analysis_margins",
    "lyapunov_check": "stability_analysis",
    "stability": "stability_analysis",
    "loop_analysis": "loops",
    "LoopAnalysis": "loops",
    "analyse_model_loop": "model_loop",
    "ModelLoopAnalysis": "model_loop",
    "LoopCut": "model_loop",
    "robot_loop_analysis": "loops",
    "analyse_observer": "observer",
    "observer_sweep": "observer",
    "recommend_bandwidth": "observer",
    "ObserverAnalysis": "observer",
    "write_report": "report",
    "write_loop_report": "loop_report",
    "build_loop_report": "loop_report",
    "loop_observer_study": "loop_observer",
    "loop_responses": "loop_response",
    "robustness_study": "robustness",
    "worst_case_search": "robustness",
    "LoopSpec": "robustness",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
