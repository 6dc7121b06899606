"""dmeda_ctrl.registry: the one name -> implementation mechanism (lazy entries, aliases,
"did you mean")."""

from __future__ import annotations

import json
import math
import os.path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.registry import Registry, normalise, resolve_entry

_WORDS = st.lists(st.sampled_from("abcxyz"), min_size=1, max_size=6).map("".join)
_NAMES = st.lists(_WORDS, min_size=1, max_size=3).map("-".join)


@settings(deadline=None)  # timing is not what is tested (shared, loaded machines)
@given(_NAMES)
def test_normalise_is_idempotent_and_reads_every_spelling(name):
    spellings = (name, name.upper(), name.replace("-", "_"), " " + name.replace("-", " ") + " ")
    assert {normalise(s) for s in spellings} == {name}
    assert normalise(normalise(name)) == normalise(name)


@settings(deadline=None)  # timing is not what is tested (shared, loaded machines)
@given(st.lists(_NAMES, min_size=1, max_size=6, unique=True))
def test_registered_entries_come_back_under_any_spelling(names):
    reg: Registry[int] = Registry("thing")
    for i, name in enumerate(names):
        reg.register(name, i)
    assert reg.names() == tuple(names) and len(reg) == len(names) and list(reg) == list(names)
    for i, name in enumerate(names):
        assert reg[name.upper().replace("-", "_")] == i
        assert reg.canonical(name.replace("-", " ")) == name


def test_lazy_entries_are_imported_once_and_cached():
    reg: Registry[object] = Registry("function")
    reg.register("sqrt", "math:sqrt", aliases=("root",), help="square root")
    reg.register("join", "os:path.join")  # dotted attribute
    reg.register("json", "json")  # a bare module
    assert reg._entries["sqrt"] == "math:sqrt"  # nothing imported at registration
    assert reg.get("root") is math.sqrt and reg._entries["sqrt"] is math.sqrt
    assert reg["join"] is os.path.join and reg["json"] is json
    assert reg.describe("ROOT") == "square root" and reg.aliases() == {"root": "sqrt"}
    assert reg.items()[0] == ("sqrt", math.sqrt)
    assert "Root" in reg and "cube" not in reg and 3 not in reg
    assert repr(reg) == "Registry('function', ['sqrt', 'join', 'json'])"


def test_decorator_registration():
    reg: Registry[type] = Registry("shape")

    @reg.register("unit-square", aliases=("square",))
    class Square:
        pass

    assert reg["square"] is Square


def test_unknown_names_raise_the_registry_error_with_a_suggestion():
    reg: Registry[int] = Registry("controller", error=ModelError)
    reg.register("dme-da", 1)
    reg.register("ga-smc", 2)
    with pytest.raises(
        ModelError,
        match=r"unknown controller 'dme_db'; did you mean 'dme-da'\? valid controllers: dme-da, ga-smc",
    ):
        reg["dme_db"]
    with pytest.raises(ModelError, match=r"unknown controller 'zzz'; valid controllers"):
        reg.describe("zzz")


def test_registration_errors():
    reg: Registry[int] = Registry("planner")
    reg.register("astar", 1, aliases=("a-star",))
    with pytest.raises(ConfigError, match="planner 'ASTAR' is already registered"):
        reg.register("ASTAR", 2)
    with pytest.raises(ConfigError, match="planner 'a_star' is already registered"):
        reg.register("a_star", 2)  # an alias is taken too
    with pytest.raises(ConfigError, match="planner name must not be empty"):
        reg.register("  ", 3)
    with pytest.raises(ConfigError, match="alias 'astar' of planner 'mmas' is itself a planner"):
        reg.register("mmas", 4, aliases=("astar",))
    with pytest.raises(ConfigError, match="alias 'a-star' of planner 'mmas' already names planner 'astar'"):
        reg.register("mmas", 4, aliases=("a-star",))
    with pytest.raises(ConfigError, match="an alias of planner 'mmas' is empty"):
        reg.register("mmas", 4, aliases=("_",))
    assert "mmas" not in reg  # a refused registration changes nothing
    reg.register("astar", 5, replace=True)
    assert reg["a-star"] == 5


def test_exact_names_without_normalisation():
    reg: Registry[int] = Registry("command", normalise_names=False)
    reg.register("Plan", 1)
    assert reg["Plan"] == 1 and "plan" not in reg
    with pytest.raises(ConfigError, match="unknown command 'plan'; did you mean 'Plan'"):
        reg["plan"]


@pytest.mark.parametrize("spec", ["", ":sqrt", "math:"])
def test_resolve_entry_refuses_malformed_specs(spec):
    with pytest.raises(ConfigError, match="registry entry must be 'module' or 'module:attribute'"):
        resolve_entry(spec)


def test_resolve_entry_missing_targets_name_the_target():
    with pytest.raises(ModuleNotFoundError, match="no_such_module_xyz"):
        resolve_entry("no_such_module_xyz:f")
    with pytest.raises(AttributeError, match="no_such_function"):
        resolve_entry("math:no_such_function")
