"""dmeda_ctrl.layouts: named signal layouts (names <-> indices/slices <-> units)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import Layout, Signal, layout

_IDENT = st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True)


@st.composite
def _parts(draw):
    """1-4 groups of unique signal names (unique across all groups, never a group name)."""
    names = draw(st.lists(_IDENT, min_size=1, max_size=12, unique=True))
    cuts = sorted(draw(st.lists(st.integers(0, len(names)), max_size=3)))
    bounds = [0, *cuts, len(names)]
    return {f"G{i}": names[a:b] for i, (a, b) in enumerate(zip(bounds, bounds[1:]))}


@settings(deadline=None)  # timing is not what is tested (shared, loaded machines)
@given(_parts())
def test_concat_groups_slice_back_to_their_parts(parts):
    lays = {g: layout(g.lower(), names) for g, names in parts.items()}
    whole = Layout.concat("v", **lays)
    flat = [n for names in parts.values() for n in names]
    assert whole.names == tuple(flat) and whole.size == len(flat)
    vec = np.arange(whole.size, dtype=float) * 1.5
    for g, names in parts.items():
        np.testing.assert_array_equal(whole.part(vec, g), [1.5 * flat.index(n) for n in names])
        assert whole.group(g).names == tuple(names)
    for i, n in enumerate(flat):
        assert whole.index(n) == i and whole.slice(n) == slice(i, i + 1)
    assert whole.as_dict(vec) == {n: 1.5 * i for i, n in enumerate(flat)}
    assert np.array_equal(whole.vector(whole.as_dict(vec)), vec)


@settings(deadline=None)  # timing is not what is tested (shared, loaded machines)
@given(st.lists(_IDENT, min_size=1, max_size=8, unique=True), st.data())
def test_vector_replaces_named_entries_of_the_defaults(names, data):
    values = data.draw(st.lists(st.floats(-1e6, 1e6), min_size=len(names), max_size=len(names)))
    lay = layout("p", [(n, "", "", v) for n, v in zip(names, values)])
    np.testing.assert_array_equal(lay.defaults, values)
    pick = data.draw(st.sampled_from(names))
    out = lay.vector({pick: 42.0})
    assert out[lay.index(pick)] == 42.0
    assert np.array_equal(np.delete(out, lay.index(pick)), np.delete(np.asarray(values), lay.index(pick)))
    np.testing.assert_array_equal(lay.with_defaults({pick: -1.0}).defaults, lay.vector({pick: -1.0}))


def test_split_sym_and_labels_on_casadi_symbols():
    lay = layout("x", [("x", "m"), ("theta", "rad"), ("v", "m/s")])
    sx, mx = lay.sym(), lay.sym(ca.MX, "state")
    assert sx.shape == (3, 1) and isinstance(mx, ca.MX) and mx.name() == "state"
    parts = lay.split(sx)
    assert str(parts["theta"]) == "x_1"
    f = ca.Function("f", [sx], [parts["v"] * 2])
    assert float(f([1.0, 2.0, 3.0])) == 6.0
    assert lay.labels() == ["x [m]", "theta [rad]", "v [m/s]"] and lay.labels(unit=False)[1] == "theta"
    assert lay.units == ("m", "rad", "m/s") and lay.signal("v").unit == "m/s"
    assert "theta" in lay and "nope" not in lay and [s.name for s in lay] == ["x", "theta", "v"]


def test_renamed_and_titled_change_names_in_messages_only():
    lay = layout("k", ["kx", "ky"]).titled("kinematic gain")
    assert lay.renamed("k").title == "kinematic gain" and lay.renamed("g").title == "g entry"
    with pytest.raises(ModelError, match="unknown kinematic gain 'kxx'; did you mean 'kx'"):
        lay.index("kxx")


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: Signal("2x"), "signal name must be an identifier"),
        (lambda: Signal("x", default=float("inf")), "default of signal 'x' must be finite"),
        (lambda: layout("v", ["a", "b", "a"]), "layout 'v': duplicate signal names a"),
        (lambda: Layout("v", (Signal("a"),), {"g": (0, 2)}), r"group 'g' = \[0, 2\) is out of range"),
        (lambda: Layout("v", (Signal("a"),), {"a": (0, 1)}), "group 'a' has the name of a signal"),
        (
            lambda: Layout.concat("v", a=layout("a", ["x"]), b=layout("a", ["y"])).group("c"),
            "unknown v entry 'c'",
        ),
        (
            lambda: Layout.concat("v", layout("a", ["x"]), layout("a", ["y"])),
            "layout 'v': duplicate group 'a'",
        ),
        (lambda: Layout.concat("v", a=layout("a", ["x"]), b=layout("b", ["x"])), "duplicate signal names x"),
    ],
)
def test_construction_errors(build, message):
    with pytest.raises(ModelError, match=message):
        build()


def test_lookup_and_vector_errors():
    lay = layout("p", ["mass", "inertia"])
    with pytest.raises(ModelError, match="unknown p entry 'mas'; did you mean 'mass'"):
        lay.vector(mas=1.0)
    with pytest.raises(ModelError, match="unknown p entry 'grp'"):
        lay.slice("grp")
    with pytest.raises(ModelError, match="p entry 'mass' must be finite"):
        lay.vector(mass=float("nan"))
    with pytest.raises(ModelError, match=r"p base must have 2 entries \(mass, inertia\), got 3"):
        lay.vector(base=[1.0, 2.0, 3.0])
    with pytest.raises(ModelError, match="p entry 'inertia' must be finite"):
        lay.with_defaults([1.0, np.inf])
    with pytest.raises(ModelError, match=r"p must have 2 entries \(mass, inertia\), got 3"):
        lay.split(ca.SX.sym("z", 3))
    with pytest.raises(ModelError, match="p must have 2 entries, got 1"):
        lay.as_dict([1.0])


def test_signal_bounds_are_checked_and_survive_new_defaults():
    sig = Signal("mass", "kg", "m", 20.0, minimum=1e-9)
    lay = layout("p", [sig, ("friction", "N", "", 1.0, 0.0)])
    assert lay.with_defaults([5.0, 2.0]).signals[0].minimum == 1e-9
    assert lay.with_defaults([5.0, 2.0]).signals[1].minimum == 0.0
    with pytest.raises(ModelError, match="default -1 of signal 'friction' lies outside its bounds"):
        lay.with_defaults([5.0, -1.0])
    with pytest.raises(ModelError, match="maximum of signal 'x' must be finite"):
        Signal("x", maximum=float("inf"))
