"""dmeda_ctrl.fmu.block_base: the interface every block implements — a port's size, the
instance name's check, inputs and outputs by causality, direct feedthrough from the declared
dependencies, and run-time hooks that do nothing until a subclass gives them work."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu import blocks
from dmeda_ctrl.fmu.block_base import Block, Port


class _Gain(Block):
    """y = 2 u (feedthrough) beside a state output z (none)."""

    kind = "gain"

    def __init__(self) -> None:
        super().__init__("gain")
        self.variables = {
            "u": Port("u", causality="input"),
            "y": Port("y"),
            "z": Port("z", shape=(2,)),
            "k": Port("k", causality="parameter", variability="fixed"),
        }
        self._deps = {"y": {"u"}}


def test_a_port_counts_its_scalars() -> None:
    assert Port("s").size == 1
    assert Port("m", shape=(2, 3)).size == 6
    assert Port("e", shape=(0,)).size == 0


@pytest.mark.parametrize("name", ["", "1plant", "pla nt", "plant.x", "a-b"])
def test_an_instance_name_must_be_an_identifier(name: str) -> None:
    with pytest.raises(FMUInputError, match="instance name must be an identifier"):
        Block(name)


def test_underscores_and_digits_after_the_first_character_are_allowed() -> None:
    assert Block("plant_2").name == "plant_2"


def test_inputs_and_outputs_follow_causality_in_the_blocks_order() -> None:
    block = _Gain()
    assert block.inputs == ["u"]
    assert block.outputs == ["y", "z"]  # the parameter is neither


def test_feedthrough_comes_from_the_declared_dependencies() -> None:
    block = _Gain()
    assert block.depends("y") == {"u"}
    assert block.depends("z") == set()
    assert block.feedthrough
    block._deps = {}
    assert not block.feedthrough


def test_the_run_time_hooks_do_nothing_by_default() -> None:
    block = Block("b")
    assert block.inputs == [] and block.outputs == [] and not block.feedthrough
    assert block.send()(0, 0.0) is None and block.refresh()(0, 0.0) is None
    assert block.advance()(0, 0.0, 1e-3) is None
    assert block.records() == [] and block.variable_step
    assert block.summary() == {"kind": "block"} and _Gain().summary() == {"kind": "gain"}
    block.prepare(0.0, 1.0, 0.1, np.linspace(0.0, 1.0, 11), {})
    block.finish_initialization()
    block.last_step(0.05)
    block.close()
    block.close()  # idempotent


@pytest.mark.parametrize("method", ["output_array", "input_array"])
def test_a_block_without_arrays_says_so(method: str) -> None:
    with pytest.raises(NotImplementedError):
        getattr(Block("b"), method)("y")


def test_the_interface_is_still_importable_from_blocks() -> None:
    assert blocks.Block is Block and blocks.Port is Port
