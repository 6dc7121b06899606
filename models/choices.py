"""Option values of the models' runs that the command line offers before any model is built.

The discretisation methods and observer forms of :mod:`.discrete` and the default durations
of :mod:`.track_recipe`, defined here (those modules re-export them), and the names
``--model`` accepts (:func:`.entry.model_names`, whose built-ins :mod:`.builtin` defines: the
two are tested equal), so that a command's parser — every one of them is built for
``dmeda --help`` — reads them without importing CasADi or the modules that need it.  This
module imports nothing.
"""

from __future__ import annotations

__all__ = ["METHODS", "FORMS", "ROBOT_DURATION", "LOOP_DURATION", "MODEL_NAMES"]

#: Discretisation methods of :func:`~.discrete.discretise_eso`.
METHODS = ("zoh", "tustin", "euler")
#: Observer forms: measurement used for the next sample (predictive) or for this one (current).
FORMS = ("predictive", "current")

#: Simulated time without a duration [s]: the robot's (unless its reference file has one), a loop's.
ROBOT_DURATION = 30.0
LOOP_DURATION = 10.0

#: Names ``--model NAME`` accepts: the robot, then the built-in models in the order of
#: :data:`.builtin.BUILTIN_MODELS` (equal to :func:`.entry.model_names`).
MODEL_NAMES = ("robot", "cartpole", "dcmotor")
