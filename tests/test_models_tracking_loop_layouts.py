"""The closed loop's layouts and options (``models/tracking_loop_layouts.py``): ClosedLoopOptions
accepts each valid value of its fields and refuses the others with a message naming the field and
the value (the layouts themselves are checked through the assembled loop in
``test_models_tracking_loop.py``)."""

from __future__ import annotations

import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.tracking_loop import closed_loop
from dmeda_ctrl.models.tracking_loop_layouts import ClosedLoopOptions


def test_options_accept_each_valid_value_and_refuse_others():
    """Written against a mutation-run survivor of models/tracking_loop.py."""
    for order in (1, 2):
        assert ClosedLoopOptions(pade_order=order).pade_order == order
    for order in (0, 3):
        with pytest.raises(ModelError, match=f"pade_order must be 1 or 2, got {order}"):
            ClosedLoopOptions(pade_order=order)
    assert ClosedLoopOptions(delay_signal="command").delay_signal == "command"
    with pytest.raises(ModelError, match="delay_signal must be 'torque' or 'command', got 'speed'"):
        ClosedLoopOptions(delay_signal="speed")
    assert ClosedLoopOptions(eso_input="applied").eso_input == "applied"
    with pytest.raises(ModelError, match="use_eso must be True or False, got 1"):
        ClosedLoopOptions(use_eso=1)
    assert ClosedLoopOptions(use_eso=False).use_eso is False
    assert ClosedLoopOptions(torque_limit=3).torque_limit == 3.0
    with pytest.raises(ModelError, match="options must be ClosedLoopOptions, got dict"):
        closed_loop(options={"delay": 0.1})
