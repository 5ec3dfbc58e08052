"""Piecewise affine systems and the impedance loop of thesis eqs. (5.7)-(5.9)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tomli_w
from hypothesis import example, given, settings
from hypothesis import strategies as st

from forcekit import ParameterError
from forcekit.analysis import (
    Cell,
    PiecewiseAffineSystem,
    contact_equilibrium,
    impedance_pwa,
    load_pwa_system,
)
from forcekit.models import ContactSpring, irb2000_joint1

# The worked example of thesis sec. 5.4: PI control, Kc = 0.02, Ti = 2, K = 5, D = 1,
# k = 5 N/rad, xc = 7, xr = 10.
EXAMPLE = dict(Kc=0.02, K=5.0, D=1.0, k=5.0, xc=7.0, xr=10.0)


@pytest.fixture(scope="module")
def pi_example():
    return impedance_pwa(irb2000_joint1(), controller="pi", Ti=2.0, **EXAMPLE)


def test_worked_example_reproduces_the_printed_matrices_exactly(pi_example):
    # Henriksson 2000, sec. 5.4, the matrices printed after (5.9): A1_bar = [A1 a1; 0 0] and A2.
    A1 = np.array([[0, 1, 0, 0, 0],
                   [-11546, -22, 11476, 2, 7],
                   [0, 0, 0, 1, 0],
                   [8445, 2, -8445, -9, 0],
                   [-5, -1, 0, 0, 0]], dtype=float)
    a1 = np.array([0, 105, 0, 0, 7.5])
    A2 = np.array([[0, 1, 0, 0, 0],
                   [-11546, -22, 11406, 2, 7],
                   [0, 0, 0, 1, 0],
                   [8445, 2, -8445, -9, 0],
                   [-5, -1, -5, 0, 0]], dtype=float)
    no_contact, contact = pi_example.cells
    np.testing.assert_array_equal(no_contact.A, A1)
    np.testing.assert_array_equal(no_contact.a, a1)
    np.testing.assert_array_equal(contact.A, A2)
    np.testing.assert_array_equal(contact.a, np.zeros(5))      # "a2 = 0 since region two contains the origin"
    assert (no_contact.label, contact.label) == ("no contact", "contact")
    # the partition: x3~ <= xc - x_inf = -1.5 (no contact) and x3~ >= -1.5 (contact), (5.8)/(5.9)
    np.testing.assert_array_equal(pi_example.hyperplanes, [[0, 0, 1, 0, 0, 1.5]])
    np.testing.assert_array_equal(no_contact.G, [[0, 0, -1, 0, 0]])
    np.testing.assert_array_equal(no_contact.g, [-1.5])
    assert contact.contains_origin and not no_contact.contains_origin
    assert pi_example.n == 5 and len(pi_example.state_names) == 5


def test_equilibrium_of_the_example():
    # (5.6): x_inf = (K xr + k xc)/(K + k) = 8.5 rad, F_inf = K (xr - x_inf) = 7.5 N (sec. 5.5)
    x_inf = contact_equilibrium(5.0, 5.0, 7.0, 10.0)
    assert x_inf == 8.5 and 5.0 * (10.0 - x_inf) == 7.5
    assert contact_equilibrium(5.0, 5.0, 7.0, 6.0) == 6.0   # reference in free space: rests at xr


def test_p_control_matrices_5_8():
    s = impedance_pwa(irb2000_joint1(), controller="p", **EXAMPLE)
    A1, A2 = s.cells[0].A, s.cells[1].A
    # (5.8): row 2 = [-11476 - 700 Kc K, -8 - 700 Kc D, 11476 (- 700 Kc k in contact), 2]
    np.testing.assert_array_equal(A1[1], [-11546, -22, 11476, 2])
    np.testing.assert_array_equal(A2[1], [-11546, -22, 11406, 2])
    np.testing.assert_array_equal(np.delete(A1, 1, axis=0), np.delete(irb2000_joint1().A, 1, axis=0))
    np.testing.assert_array_equal(A1 - A2, np.outer([0, 1, 0, 0], [0, 0, 70, 0]))
    np.testing.assert_array_equal(s.cells[0].a, [0, 105, 0, 0])
    np.testing.assert_array_equal(s.cells[1].a, np.zeros(4))


@pytest.mark.parametrize("controller", ["p", "pi"])
def test_both_cells_of_the_example_are_hurwitz(controller):
    s = impedance_pwa(irb2000_joint1(), controller=controller, Ti=2.0 if controller == "pi" else None,
                      **EXAMPLE)
    for c in s.cells:
        ev = np.linalg.eigvals(c.A)
        assert ev.real.max() < 0, (c.label, ev)


def _loop_field(model, x_abs, *, Kc, K, D, k, xc, xr, Ti):
    """The closed loop written directly from (4.7), (5.1), (5.2), (5.4) in absolute states."""
    spring = ContactSpring.measuring_only(k=k)        # the analysis model (5.8)
    F = float(spring.force(x_abs[2], x_abs[3], xc))
    yi = K * (xr - x_abs[0]) - D * x_abs[1] - F
    u = Kc * (yi + (x_abs[4] / Ti if Ti is not None else 0.0))
    dx = model.A @ x_abs[:4] + model.B.reshape(4) * u
    return np.append(dx, yi) if Ti is not None else dx


@settings(max_examples=40, deadline=None)
@given(Kc=st.floats(1e-3, 1.0), K=st.floats(0.1, 100), D=st.floats(0, 10), k=st.floats(0.1, 100),
       xc=st.floats(-10, 10), dx=st.floats(-5, 5), Ti=st.one_of(st.none(), st.floats(0.1, 10)),
       seed=st.integers(0, 2**31))
# the equilibrium a subnormal distance from the surface: both cells contain it
@example(Kc=1.0, K=1.0, D=0.0, k=1.0, xc=0.0, dx=2.2250738585e-313, Ti=None, seed=0)
def test_builder_agrees_with_the_loop_equations(Kc, K, D, k, xc, dx, Ti, seed):
    # two implementations: the builder's (A_i, a_i) against the loop equations evaluated directly
    model = irb2000_joint1()
    xr = xc + dx
    s = impedance_pwa(model, controller="p" if Ti is None else "pi", Kc=Kc, K=K, D=D, k=k, xc=xc,
                      xr=xr, Ti=Ti)
    x_inf = contact_equilibrium(K, k, xc, xr)
    shift = np.array([x_inf, 0, x_inf, 0, 0])[:s.n]
    rng = np.random.default_rng(seed)
    for _ in range(5):
        x = rng.normal(scale=[2, 50, 2, 50, 1][:s.n])
        want = _loop_field(model, x + shift, Kc=Kc, K=K, D=D, k=k, xc=xc, xr=xr, Ti=Ti)
        scale = (1.0 + np.abs(model.A).max() * (np.abs(x).max() + abs(x_inf))
                 + 700 * Kc * (K + k) * (10 + abs(xc)))
        np.testing.assert_allclose(s.flow(x), want, rtol=0, atol=1e-10 * scale)
    # the origin is the equilibrium, inside the cell that has a = 0
    home = s.cells[s.cell_of(np.zeros(s.n))]
    assert home.contains_origin and not np.any(home.a)


def test_free_space_equilibrium_lies_in_the_no_contact_cell():
    s = impedance_pwa(irb2000_joint1(), controller="pi", Kc=0.02, K=5, D=1, k=5, xc=7, xr=5, Ti=2)
    no_contact, contact = s.cells
    assert no_contact.contains_origin and not contact.contains_origin
    np.testing.assert_array_equal(no_contact.a, np.zeros(5))
    assert contact.a[1] > 0   # the spring pushes back: a2 = B Kc k (xc - x_inf), x_inf = xr


@pytest.mark.parametrize("kw, match", [
    (dict(controller="pid"), "controller"),
    (dict(controller="pi"), "Ti"),
    (dict(controller="p", Ti=2.0), "Ti"),
    (dict(controller="p", K=0.0), "K"),
    (dict(controller="p", k=-1.0), "k"),
    (dict(controller="p", Kc=float("nan")), "Kc"),
    (dict(controller="p", xc=float("inf")), "xc"),
])
def test_impedance_pwa_rejects_bad_parameters(kw, match):
    args = dict(EXAMPLE, **kw)
    with pytest.raises(ParameterError, match=match):
        impedance_pwa(irb2000_joint1(), **args)


def test_impedance_pwa_rejects_a_model_without_state_space():
    with pytest.raises(ParameterError, match="model"):
        impedance_pwa(object(), controller="p", **EXAMPLE)


# --- the general class -------------------------------------------------------------

def _quadrants():
    A = -np.eye(2)
    return PiecewiseAffineSystem.from_hyperplanes(
        [[1, 0, 0], [0, 1, 0]], {(1, 1): A, (-1, 1): 2 * A, (-1, -1): 3 * A, (1, -1): (4 * A, [0, 0])},
        state_names=("x1", "x2"), description="four quadrants")


def test_from_hyperplanes_builds_sign_cells():
    s = _quadrants()
    np.testing.assert_array_equal(s.signs, [[1, 1], [-1, 1], [-1, -1], [1, -1]])
    assert s.cell_of([1.0, 2.0]) == 0 and s.cell_of([-1.0, -2.0]) == 2 and s.cell_of([3, -1]) == 3
    np.testing.assert_array_equal(s.flow([-1.0, 2.0]), [2.0, -4.0])
    assert all(c.contains_origin for c in s.cells)
    assert s.cells[1].label == "-+"


def test_missing_or_empty_cells_of_an_arrangement_are_errors():
    A = -np.eye(2)
    with pytest.raises(ParameterError, match=r"signs \(1, -1\).*no dynamics"):
        PiecewiseAffineSystem.from_hyperplanes([[1, 0, 0], [0, 1, 0]],
                                               {(1, 1): A, (-1, 1): A, (-1, -1): A})
    # x1 >= 1 and x1 <= 0 at once: empty
    with pytest.raises(ParameterError, match="empty"):
        PiecewiseAffineSystem.from_hyperplanes([[1, 0, -1], [1, 0, 0]],
                                               {(1, -1): A, (1, 1): A, (-1, -1): A})
    with pytest.raises(ParameterError, match="dynamics key"):
        PiecewiseAffineSystem.from_hyperplanes([[1, 0, 0]], {(1, 0): A})


def test_overlapping_explicit_cells_are_an_error():
    A = -np.eye(2)
    c1 = Cell(A=A, a=[0, 0], G=[[1, 0]], g=[0])            # x1 >= 0
    c2 = Cell(A=A, a=[0, 0], G=[[1, 0]], g=[1])            # x1 >= -1: overlaps c1
    with pytest.raises(ParameterError, match="overlap"):
        PiecewiseAffineSystem((c1, c2))
    c3 = Cell(A=A, a=[0, 0], G=[[-1, 0]], g=[0])           # x1 <= 0: touches c1 only
    assert len(PiecewiseAffineSystem((c1, c3)).cells) == 2


@pytest.mark.parametrize("kw, match", [
    (dict(A=[[1, 2, 3]]), "square"),
    (dict(A=[[np.nan, 0], [0, -1]]), "finite"),
    (dict(a=[0, 0, 0]), "Cell.a"),
    (dict(G=[[1, 0, 0]]), "Cell.G"),
    (dict(g=[0, 0]), "Cell.g"),
    (dict(G=[[0, 0]]), "nonzero normal"),
    (dict(label=3), "label"),
    (dict(A=[[-1.0, 0], [0, -1e300]]), r"Cell\.A\[1\]\[1\] = -1e\+300: expected \|entry\| <= 1e\+15"),
    (dict(g=[2e15]), r"Cell\.g\[0\]"),
])
def test_cell_rejects_bad_input(kw, match):
    args = dict(A=-np.eye(2), a=[0, 0], G=[[1, 0]], g=[0.0], **{})
    args.update(kw)
    with pytest.raises(ParameterError, match=match):
        Cell(**args)


def test_system_rejects_mismatched_cells_and_names():
    c2 = Cell(A=-np.eye(2), a=[0, 0], G=[[1, 0]], g=[0])
    c3 = Cell(A=-np.eye(3), a=[0, 0, 0], G=[[-1, 0, 0]], g=[0])
    with pytest.raises(ParameterError, match="states"):
        PiecewiseAffineSystem((c2, c3))
    with pytest.raises(ParameterError, match="state_names"):
        PiecewiseAffineSystem((c2,), state_names=("x",))
    with pytest.raises(ParameterError, match="at least one"):
        PiecewiseAffineSystem(())
    with pytest.raises(ParameterError, match="Cell"):
        PiecewiseAffineSystem(("cell",))


def test_point_outside_every_cell():
    s = PiecewiseAffineSystem((Cell(A=-np.eye(2), a=[0, 0], G=[[1, 0]], g=[0]),))
    with pytest.raises(ParameterError, match="no cell"):
        s.cell_of([-1.0, 0.0])
    with pytest.raises(ParameterError, match="finite"):
        s.flow([np.nan, 0.0])


def test_split_cuts_the_cells_it_crosses(pi_example):
    r = pi_example.split([0, 0, 1, 0, 0, 0])          # x3~ = 0 cuts only the contact cell
    assert [c.label for c in r.cells] == ["no contact", "contact+", "contact-"]
    assert r.hyperplanes.shape == (2, 6)
    np.testing.assert_array_equal(r.cells[1].A, pi_example.cells[1].A)
    x = np.array([0.1, 0.0, -1.0, 0.0, 0.0])
    np.testing.assert_array_equal(r.flow(x), pi_example.flow(x))


def test_dict_round_trip_is_exact_and_json_friendly(pi_example):
    for s in (pi_example, _quadrants(), pi_example.split([1, 0, 0, 0, 0, 0])):
        d = json.loads(json.dumps(s.to_dict()))
        back = PiecewiseAffineSystem.from_dict(d)
        assert back.to_dict() == s.to_dict()
        for c0, c1 in zip(s.cells, back.cells):
            np.testing.assert_array_equal(c0.A, c1.A)
            np.testing.assert_array_equal(c0.G, c1.G)
    explicit = PiecewiseAffineSystem(tuple(Cell(A=c.A, a=c.a, G=c.G, g=c.g, label=c.label)
                                           for c in pi_example.cells))
    d = explicit.to_dict()
    assert "hyperplanes" not in d
    assert PiecewiseAffineSystem.from_dict(d).to_dict() == d


def test_toml_file_round_trip_and_errors(tmp_path, pi_example):
    path = tmp_path / "loop.toml"
    path.write_text(tomli_w.dumps({"system": pi_example.to_dict()}))
    assert load_pwa_system(path).to_dict() == pi_example.to_dict()
    # a hand-written file: hyperplanes with signs, a defaulting to zero
    path.write_text("""
[system]
state_names = ["x1", "x2"]
hyperplanes = [[1.0, 0.0, 0.0]]
[[system.cells]]
signs = [1]
A = [[-1.0, 1.0], [-1.0, -1.0]]
[[system.cells]]
signs = [-1]
A = [[-2.0, 1.0], [-1.0, -1.0]]
""")
    s = load_pwa_system(path)
    assert len(s.cells) == 2 and not np.any(s.cells[0].a)
    d = pi_example.to_dict()
    d["cells"][1]["A"] = [[1.0, 2.0]]
    path.write_text(tomli_w.dumps({"system": d}))
    with pytest.raises(ParameterError, match=r"system\.cells\[1\]\.A"):
        load_pwa_system(path)
    d = pi_example.to_dict()
    del d["hyperplanes"]
    for c in d["cells"]:
        del c["signs"]
    del d["cells"][0]["g"]
    path.write_text(tomli_w.dumps({"system": d}))
    with pytest.raises(ParameterError, match=r"cells\[0\]\.g"):
        load_pwa_system(path)
    path.write_text("[system\n")
    with pytest.raises(ParameterError, match="TOML"):
        load_pwa_system(path)
    with pytest.raises(ParameterError, match="cannot read"):
        load_pwa_system(tmp_path / "missing.toml")
