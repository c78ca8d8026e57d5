"""Replay a CasADi SX Function on other expression types (Pyomo expressions, floats).

An SX Function is a straight-line program: ``f.n_instructions()`` instructions, each with an
operation code (``casadi.OP_*``), the work-vector slots it reads (``instruction_input``) and the
slot it writes (``instruction_output``); ``OP_CONST`` carries ``instruction_constant``,
``OP_INPUT`` reads (input index, nonzero index) and ``OP_OUTPUT`` writes (output index, nonzero
index). Walking it with the operations of another algebra rebuilds the same expression there, so
the model's equations are written once (climbopt.mechanics.derive) and never by hand a second time.

Constants fold: where every operand is a Python number the result is a number, so the physical
parameters (numbers in the pyomo backend) vanish from the expressions. ``cse`` (optional) is
called on every intermediate that the program reads more than once and that is not a number;
the pyomo backend turns those into named Pyomo expressions (defined variables in the NL file),
so that a shared subexpression is written once instead of once per use.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from numbers import Number
from typing import Any

import casadi as ca
import numpy as np


def _num(x) -> bool:
    return isinstance(x, Number)


class Algebra:
    """The unary functions of the target algebra (binary ones use Python operators)."""

    def __init__(self, sin, cos, tan, exp, log, sqrt, tanh=None, atan=None, asin=None,
                 acos=None, fabs=abs):
        self.f = {ca.OP_SIN: sin, ca.OP_COS: cos, ca.OP_TAN: tan, ca.OP_EXP: exp,
                  ca.OP_LOG: log, ca.OP_SQRT: sqrt, ca.OP_TANH: tanh, ca.OP_ATAN: atan,
                  ca.OP_ASIN: asin, ca.OP_ACOS: acos, ca.OP_FABS: fabs}


MATH = Algebra(math.sin, math.cos, math.tan, math.exp, math.log, math.sqrt, math.tanh,
               math.atan, math.asin, math.acos, abs)
_MATHF = MATH.f

_BINARY = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_POW: lambda a, b: a ** b,
    ca.OP_CONSTPOW: lambda a, b: a ** b,
}
_UNARY_ARITH = {
    ca.OP_NEG: lambda a: -a,
    ca.OP_SQ: lambda a: a * a,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_ASSIGN: lambda a: a,
}


class Program:
    """The decoded instruction list of one SX Function (decoded once, replayed many times)."""

    def __init__(self, fn: ca.Function):
        if not fn.is_a("SXFunction"):
            fn = fn.expand()
        self.fn = fn
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self.sp_in = [fn.sparsity_in(i) for i in range(self.n_in)]
        self.sp_out = [fn.sparsity_out(i) for i in range(self.n_out)]
        for i, sp in enumerate(self.sp_in):
            if not sp.is_dense():
                raise ValueError(f"{fn.name()}: input {i} is sparse; only dense inputs replay")
        self.code = []
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            ins = list(fn.instruction_input(k))
            outs = list(fn.instruction_output(k))
            const = fn.instruction_constant(k) if op == ca.OP_CONST else None
            if op not in (ca.OP_INPUT, ca.OP_CONST) and op not in _BINARY \
                    and op not in _UNARY_ARITH and op not in _MATHF and op != ca.OP_OUTPUT:
                raise NotImplementedError(f"{fn.name()}: SX operation {op} has no replay rule")
            self.code.append((op, ins, outs, const))
        # how often each written value is read (a slot may be reused: count per definition)
        last_def: dict[int, int] = {}
        reads: dict[int, int] = {}
        for k, (op, ins, outs, _c) in enumerate(self.code):
            if op == ca.OP_INPUT or op == ca.OP_CONST:
                src = []
            elif op in _BINARY:
                src = ins[:2]
            else:
                src = ins[:1]
            for w in src:
                d = last_def.get(w)
                if d is not None:
                    reads[d] = reads.get(d, 0) + 1
            if op != ca.OP_OUTPUT:
                last_def[outs[0]] = k
        self.shared = {k for k, r in reads.items() if r > 1}
        self.n_work = fn.sz_w()


def _flat(arg, sp: ca.Sparsity) -> list:
    n = sp.nnz()
    if n == 0:
        return []
    if isinstance(arg, Number):
        return [float(arg)] * n if n > 1 else [arg]
    if hasattr(arg, "elements") and not isinstance(arg, np.ndarray):
        el = list(arg.elements())
    else:
        el = [float(v) for v in np.asarray(arg, float).ravel(order="F")]
    if len(el) == 1 and n > 1:
        el = el * n
    if len(el) != n:
        raise ValueError(f"argument of size {len(el)} where {n} entries are expected")
    return el


_PROGRAMS: dict[int, Program] = {}


def program(fn: ca.Function) -> Program:
    key = id(fn)
    prog = _PROGRAMS.get(key)
    if prog is None or prog._keep is not fn:
        prog = Program(fn)
        prog._keep = fn  # keep fn alive so its id stays unique
        _PROGRAMS[key] = prog
    return prog


def replay(fn: ca.Function, args: Sequence[Any], algebra: Algebra = MATH,
           cse: Callable[[Any], Any] | None = None) -> list[list[Any]]:
    """Evaluate ``fn`` on ``args`` (each a Python number, a numpy array, or an object with
    ``elements()`` returning its entries, column-major); returns each output's nonzeros as a
    list (dense outputs: the entries, column-major)."""
    prog = program(fn)
    if len(args) != prog.n_in:
        raise ValueError(f"{fn.name()}: {len(args)} arguments for {prog.n_in} inputs")
    flat = [_flat(a, sp) for a, sp in zip(args, prog.sp_in)]
    w: list[Any] = [0.0] * max(prog.n_work, 1)
    outs: list[list[Any]] = [[0.0] * sp.nnz() for sp in prog.sp_out]
    uf = algebra.f
    shared = prog.shared if cse is not None else ()
    for k, (op, ins, o, const) in enumerate(prog.code):
        if op == ca.OP_INPUT:
            w[o[0]] = flat[ins[0]][ins[1]]
            continue
        if op == ca.OP_CONST:
            w[o[0]] = const
            continue
        if op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = w[ins[0]]
            continue
        if op in _BINARY:
            a, b = w[ins[0]], w[ins[1]]
            if _num(a) and _num(b):
                r = _BINARY[op](float(a), float(b))
            elif op == ca.OP_MUL and (_num(a) and a == 0 or _num(b) and b == 0):
                r = 0.0
            elif op == ca.OP_MUL and _num(a) and a == 1:
                r = b
            elif op in (ca.OP_MUL, ca.OP_DIV) and _num(b) and b == 1:
                r = a
            elif op == ca.OP_ADD and _num(a) and a == 0:
                r = b
            elif op in (ca.OP_ADD, ca.OP_SUB) and _num(b) and b == 0:
                r = a
            else:
                r = _BINARY[op](a, b)
        else:
            a = w[ins[0]]
            if op in _UNARY_ARITH:
                r = _UNARY_ARITH[op](float(a) if _num(a) else a)
            elif _num(a):
                r = _MATHF[op](float(a))
            else:
                r = uf[op](a)
        if k in shared and not _num(r):
            r = cse(r)
        w[o[0]] = r
    return outs
