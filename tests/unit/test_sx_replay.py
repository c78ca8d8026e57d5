"""The SX replay (climbopt_plugins.backends.sx_replay, what the pyomo backend writes its
expressions with) against CasADi's own evaluation: every operation it claims, on Python floats
(everything folds to numbers) and on numpy arrays through an algebra of numpy functions (nothing
folds: the algebra's functions and the Python operators do the work), the tail model's derived
functions, partial folding with numeric parameters, the ``cse`` hook, and the errors."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from climbopt_plugins.backends.sx_replay import Algebra, program, replay

import climbopt
from climbopt.mechanics.derive import symbolic_model
from climbopt.plugin.registry import registry

RTOL = 1e-12
NUMPY = Algebra(np.sin, np.cos, np.tan, np.exp, np.log, np.sqrt, np.tanh, np.arctan,
                np.arcsin, np.arccos, np.abs)
# every operation the replay has a rule for (sx_replay: the binary and unary tables, the
# algebra's functions), besides OP_INPUT, OP_CONST and OP_OUTPUT
SUPPORTED = ("OP_ADD", "OP_SUB", "OP_MUL", "OP_DIV", "OP_POW", "OP_CONSTPOW", "OP_NEG", "OP_SQ",
             "OP_TWICE", "OP_INV", "OP_ASSIGN", "OP_SIN", "OP_COS", "OP_TAN", "OP_EXP",
             "OP_LOG", "OP_SQRT", "OP_TANH", "OP_ATAN", "OP_ASIN", "OP_ACOS", "OP_FABS")
# CasADi 3.8's SX front end emits no OP_ASSIGN for any expression tried (copies, repeated
# outputs, expanded MX): its rule (the identity) is checked only where it occurs
NOT_EMITTED = {"OP_ASSIGN"}
OPNAME = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}

x, y, z = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("z")
v = ca.SX.sym("v", 3)
SYMS = {"x": x, "y": y, "z": z, "v": v}
POINT = {"x": 0.7, "y": 1.3, "z": -0.4, "v": np.array([0.3, -1.1, 0.8])}  # in every domain
# (name, input names, outputs)
CASES = [
    ("polynomial", "xy", [3 * x**3 - 2 * x**2 * y + 0.5 * y - 7, x**5 + y**4, -x,
                          (x - 1) * y, 1 - y, (y + 1) / 1.5]),
    ("division", "xy", [x / y, 1 / x, (x + 1) / (y - 3), 2 * x / (x * y + 4)]),
    ("powers", "xy", [x**y, y**x, ca.constpow(x, 2.5), x**-1.5, ca.sqrt(x * y)]),
    ("trig", "xy", [ca.sin(x) * ca.cos(y), ca.tan(x - y), ca.atan(x * y), ca.asin(x / 2),
                    ca.acos(y / 3), ca.tanh(2 * x)]),
    ("exp_log", "xy", [ca.exp(-x * y), ca.log(x + y), ca.exp(ca.log(y) * x)]),
    ("abs", "xy", [ca.fabs(x - y), ca.fabs(y - x) * ca.sin(x)]),
    ("vector", "vz", [ca.dot(v, v) * z, ca.cross(v, ca.vertcat(1, z, 2)),
                      ca.mtimes(ca.DM([[1, 2, 3], [4, 5, 6]]), v) / z, ca.vertcat(v[0], z)]),
    ("matrix_out", "v", [ca.diag(v) + ca.sin(v) @ v.T]),
    ("shared", "xy", [(_t := ca.sin(x) + y) ** 2 + _t * x, _t, ca.exp(_t) / _t]),
    ("constants", "x", [ca.SX(2.5), x * 0 + 1, ca.vertcat(x, 3.0)]),
]


def _fn(name, ins, outs):
    return ca.Function(name, [SYMS[i] for i in ins], outs, list(ins),
                       [f"o{k}" for k in range(len(outs))])


def _casadi(fn, args) -> list[np.ndarray]:
    res = fn(*args)
    res = res if isinstance(res, (list, tuple)) else [res]
    return [np.array(ca.DM(r).nonzeros()) for r in res]  # the replay's order: column-major


def _close(got, want, what):
    got = np.asarray(got, float)
    scale = max(np.abs(want).max(), 1.0) if want.size else 1.0
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * scale, err_msg=what)


def _args(ins):
    return [POINT[i] for i in ins]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_floats_match_casadi(case):
    name, ins, outs = case
    fn = _fn(name, ins, outs)
    args = _args(ins)
    got = replay(fn, args)
    want = _casadi(fn, args)
    assert [len(g) for g in got] == [w.size for w in want]
    for k, (g, w) in enumerate(zip(got, want)):
        assert all(isinstance(e, float) for e in g), (name, k)  # folded to numbers
        _close(g, w, f"{name} output {k}")


class _Batch:
    """An argument whose entries are numpy arrays (one value per sample): never a number, so
    every instruction goes through the algebra and the operators."""

    def __init__(self, columns):
        self.columns = [np.asarray(c, float) for c in columns]

    def elements(self):
        return list(self.columns)


def _samples(ins, n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for i in ins:
        base = np.atleast_1d(POINT[i])
        out.append(base[:, None] + rng.uniform(-0.05, 0.05, (base.size, n)))
    return out


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_numpy_algebra_matches_casadi_per_sample(case):
    name, ins, outs = case
    fn = _fn(name, ins, outs)
    cols = _samples(ins, 16, 1)
    got = replay(fn, [_Batch(c) for c in cols], NUMPY)
    for s in range(16):
        want = _casadi(fn, [c[:, s] if c.shape[0] > 1 else c[0, s] for c in cols])
        for k, (g, w) in enumerate(zip(got, want)):
            vals = [np.broadcast_to(e, (16,))[s] for e in g]  # constants stay numbers
            _close(vals, w, f"{name} output {k} sample {s}")


def test_every_claimed_operation_is_exercised():
    seen = set()
    for name, ins, outs in CASES:
        fn = _fn(name, ins, outs)
        seen |= {OPNAME[fn.instruction_id(k)] for k in range(fn.n_instructions())}
    assert set(SUPPORTED) - NOT_EMITTED <= seen, set(SUPPORTED) - NOT_EMITTED - seen


@pytest.mark.parametrize("bad", [ca.fmin(x, y), ca.atan2(x, y), ca.if_else(x > y, x, y),
                                 ca.floor(x), ca.sinh(x)],
                         ids=["fmin", "atan2", "if_else", "floor", "sinh"])
def test_an_operation_without_a_rule_is_refused_by_name(bad):
    fn = ca.Function("unsupported", [x, y], [bad])
    ops = {fn.instruction_id(k) for k in range(fn.n_instructions())}
    named = [OPNAME[o] for o in ops if OPNAME[o] not in SUPPORTED
             and OPNAME[o] not in ("OP_INPUT", "OP_CONST", "OP_OUTPUT")]
    assert named, "the case uses only supported operations"
    with pytest.raises(NotImplementedError, match="unsupported: SX operation"):
        replay(fn, [0.3, 0.4])


# -- the morphology's derived functions ------------------------------------------------------
@pytest.fixture(scope="module")
def tail():
    sm = symbolic_model(registry().get("morphology", "tail")())
    p = climbopt.morphology("tail").param_vector()
    return sm, p, np.random.default_rng(7)


def test_derived_model_functions(tail):
    """Every function of the tail's symbolic model (M, f_cg, u, J, Jdqd, T, V, points, ...) at
    random states with the Table II parameters (the last input of those that take them)."""
    sm, p, rng = tail
    assert {"M", "f_cg", "J", "Jdqd", "T", "V"} <= set(sm.functions)
    for name, fn in sorted(sm.functions.items()):
        for _ in range(3):
            args = [rng.normal(size=fn.nnz_in(i)) * 2 for i in range(fn.n_in())]
            if fn.nnz_in(fn.n_in() - 1) == len(sm.param_names):
                args[-1] = p
            for k, (g, w) in enumerate(zip(replay(fn, args), _casadi(fn, args))):
                _close(g, w, f"{name} output {k}")


def test_mass_matrix_with_numeric_parameters_and_symbolic_pose(tail):
    """The pyomo backend's case: parameters are numbers (they fold away), the pose is not."""
    sm, p, rng = tail
    fn = sm.functions["M"]
    q = rng.normal(size=(sm.n, 8))
    got = replay(fn, [_Batch(q), p], NUMPY)
    for s in range(8):
        want = _casadi(fn, [q[:, s], p])[0]
        _close([np.broadcast_to(e, (8,))[s] for e in got[0]], want, f"M sample {s}")
    M = np.array(ca.DM(fn.sparsity_out(0), [float(np.broadcast_to(e, (8,))[0])
                                            for e in got[0]]))
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_dynamics_residual_of_a_stance_phase(tail):
    sm, p, rng = tail
    contacts = tuple(sm.contact_names[:3])
    fn = sm.dynamics_residual(contacts)
    args = [rng.normal(size=sm.n), rng.normal(size=sm.n), rng.normal(size=sm.n),
            rng.normal(size=sm.n), 0.01, rng.normal(size=len(sm.actuated)),
            rng.normal(size=len(contacts)), p]
    _close(replay(fn, args)[0], _casadi(fn, args)[0], "dyn")


# -- folding, cse, argument handling ---------------------------------------------------------
class _Sym:
    """A stand-in symbolic algebra: records the expression as text."""

    def __init__(self, s):
        self.s = s

    def _op(self, o, a, b):
        return _Sym(f"({_txt(a)}{o}{_txt(b)})")

    def __add__(self, o): return self._op("+", self, o)  # noqa: E704
    def __radd__(self, o): return self._op("+", o, self)  # noqa: E704
    def __sub__(self, o): return self._op("-", self, o)  # noqa: E704
    def __rsub__(self, o): return self._op("-", o, self)  # noqa: E704
    def __mul__(self, o): return self._op("*", self, o)  # noqa: E704
    def __rmul__(self, o): return self._op("*", o, self)  # noqa: E704
    def __truediv__(self, o): return self._op("/", self, o)  # noqa: E704
    def __rtruediv__(self, o): return self._op("/", o, self)  # noqa: E704
    def __neg__(self): return _Sym(f"-{self.s}")  # noqa: E704


def _txt(a):
    return a.s if isinstance(a, _Sym) else repr(a)


SYM = Algebra(*(lambda a, n=n: _Sym(f"{n}({a.s})") for n in
                ("sin", "cos", "tan", "exp", "log", "sqrt")))


class _Vec:
    def __init__(self, *entries):
        self.entries = list(entries)

    def elements(self):
        return self.entries


def test_numbers_fold_and_trivial_operations_vanish():
    a, b = _Sym("a"), _Sym("b")
    fn = ca.Function("f", [x, y, z], [x * y + z, x * z, (y + x) * z, z - y, z / y])
    out = [o[0] for o in replay(fn, [_Vec(a), 2.0, 0.0], SYM)]
    assert _txt(out[0]) == "(a*2.0)"  # + 0 dropped
    assert out[1] == 0.0  # * 0 is the number 0
    assert out[2] == 0.0
    assert out[3] == -2.0 and out[4] == 0.0  # all numbers: folded
    one = [o[0] for o in replay(fn, [_Vec(a), 1.0, _Vec(b)], SYM)]
    assert _txt(one[0]) == "(a+b)" and _txt(one[1]) == "(a*b)"  # * 1 dropped
    assert _txt(one[4]) == "b"  # / 1 dropped
    folded = _txt(replay(ca.Function("g", [x, y], [ca.sin(y) * x + ca.sqrt(y)]),
                         [_Vec(a), 4.0], SYM)[0][0])
    assert repr(math.sin(4.0)) in folded and "2.0" in folded and "(" in folded
    assert "sin" not in folded and "sqrt" not in folded  # the numeric branch folded


def test_cse_is_called_once_on_every_shared_non_number():
    calls = []

    def cse(e):
        calls.append(e)
        return _Sym(f"[{e.s}]")

    a = _Sym("a")
    t = ca.sin(x) + y  # one node, read twice (SX shares only what is built once)
    fn = ca.Function("f", [x, y], [t**2 * x + t * y + ca.sin(x), ca.cos(y)])
    out = replay(fn, [_Vec(a), 0.5], SYM, cse=cse)
    # t is read twice, the two sin(x) are separate nodes (each read once); inputs and
    # numbers are never wrapped
    assert [c.s for c in calls] == ["(sin(a)+0.5)"]
    assert "[(sin(a)+0.5)]" in out[0][0].s and out[1][0] == math.cos(0.5)
    plain = replay(fn, [0.3, 0.5])  # floats: cse is not needed and results are the same
    np.testing.assert_allclose(np.concatenate([np.ravel(o) for o in plain]),
                               np.concatenate(_casadi(fn, [0.3, 0.5])), rtol=RTOL)


def test_arguments_scalars_broadcast_and_mx_is_expanded():
    fn = _fn("vector", "vz", [ca.dot(v, v) * z])
    assert replay(fn, [0.5, 2.0])[0][0] == pytest.approx(3 * 0.25 * 2.0, rel=RTOL)
    assert replay(fn, [[0.5], 2.0])[0][0] == pytest.approx(1.5, rel=RTOL)  # one entry, 3 slots
    X = ca.MX.sym("X", 2)
    mx = ca.Function("mx", [X], [ca.sin(X[0]) * X[1], ca.sumsqr(X)])
    assert not mx.is_a("SXFunction")
    got = replay(mx, [np.array([0.2, 3.0])])
    _close([got[0][0], got[1][0]], np.concatenate(_casadi(mx, [np.array([0.2, 3.0])])), "mx")
    assert program(mx) is program(mx)  # decoded once per Function


def test_argument_errors():
    fn = _fn("vector", "vz", [ca.dot(v, v) * z])
    with pytest.raises(ValueError, match="2 inputs"):
        replay(fn, [1.0])
    with pytest.raises(ValueError, match="3 entries"):
        replay(fn, [np.ones(2), 1.0])
    s = ca.SX.sym("s", ca.Sparsity.diag(2))
    with pytest.raises(ValueError, match="sparse"):
        replay(ca.Function("sp", [s], [ca.sum1(ca.sum2(s))]), [np.ones(2)])
