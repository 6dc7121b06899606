"""models/choices.py: the option values the parsers read are those of the modules that use them."""

from __future__ import annotations

from dmeda_ctrl.models import choices
from dmeda_ctrl.models.builtin import BUILTIN_MODELS
from dmeda_ctrl.models.discrete import FORMS, METHODS, discretise_eso
from dmeda_ctrl.models.entry import model_names
from dmeda_ctrl.models.eso import design_eso
from dmeda_ctrl.models.track_recipe import LOOP_DURATION, ROBOT_DURATION


def test_model_names_are_the_robot_and_the_builtin_models_in_order():
    assert choices.MODEL_NAMES == model_names() == ("robot", *BUILTIN_MODELS)


def test_the_defining_modules_re_export_the_same_values():
    assert (METHODS, FORMS, ROBOT_DURATION, LOOP_DURATION) == (
        choices.METHODS,
        choices.FORMS,
        choices.ROBOT_DURATION,
        choices.LOOP_DURATION,
    )


def test_every_method_and_form_is_one_discretise_eso_takes():
    eso = design_eso(2, 1.0, bandwidth=10.0)
    for method in choices.METHODS:
        for form in choices.FORMS:
            obs = discretise_eso(eso, 0.01, method, form)
            assert (obs.method, obs.form) == (method, form) and obs.is_stable
