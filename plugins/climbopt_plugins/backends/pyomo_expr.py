"""The pyomo backend's expression layer: ``pyomo.environ`` imported on first use, the algebra
the SX replay lowers to, and :class:`PVec`, a vector of Pyomo expressions with the numpy-like
arithmetic the transcriptions use (plugins/climbopt_plugins/backends/pyomo_backend.py)."""

from __future__ import annotations

from numbers import Number

import numpy as np

from climbopt_plugins.backends.pyomo_setup import ensure_env
from climbopt_plugins.backends.sx_replay import Algebra


class _Pyomo:
    """``pyomo.environ``, imported on first use (it costs about a second, which every command
    would otherwise pay when the registry loads this plugin), after PYOMO_CONFIG_DIR is set."""

    def __getattr__(self, name):
        ensure_env()  # PYOMO_CONFIG_DIR before pyomo is imported
        import pyomo.environ

        return getattr(pyomo.environ, name)


pyo = _Pyomo()
_ALGEBRA: list[Algebra] = []


def algebra() -> Algebra:
    if not _ALGEBRA:
        _ALGEBRA.append(Algebra(pyo.sin, pyo.cos, pyo.tan, pyo.exp, pyo.log, pyo.sqrt, pyo.tanh,
                                pyo.atan, pyo.asin, pyo.acos, abs))
    return _ALGEBRA[0]


def is_num(x) -> bool:
    return isinstance(x, Number)


class PVec:
    """A vector of Pyomo expressions (or numbers) with the numpy-like arithmetic the
    transcriptions use: + - * / with broadcasting of length-1 operands, indexing, slicing."""

    __slots__ = ("v",)
    __array_ufunc__ = None  # numpy defers to our reflected operators

    def __init__(self, v):
        self.v = list(v)

    def __len__(self):
        return len(self.v)

    def numel(self):
        return len(self.v)

    def elements(self):
        return self.v

    def __iter__(self):
        return iter(self.v)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return PVec(self.v[i])
        if isinstance(i, (list, tuple, np.ndarray)):
            return PVec([self.v[int(j)] for j in i])
        return self.v[int(i)]

    def _bin(self, o, f, reflected=False):
        a, b = self.v, entries(o)
        if reflected:
            a, b = b, a
        if len(a) == len(b):
            return PVec([f(x, y) for x, y in zip(a, b)])
        if len(b) == 1:
            y = b[0]
            return PVec([f(x, y) for x in a])
        if len(a) == 1:
            x = a[0]
            return PVec([f(x, y) for y in b])
        raise ValueError(f"vector sizes {len(a)} and {len(b)} do not broadcast")

    def __add__(self, o):
        return self._bin(o, lambda x, y: x + y)

    def __radd__(self, o):
        return self._bin(o, lambda x, y: x + y, True)

    def __sub__(self, o):
        return self._bin(o, lambda x, y: x - y)

    def __rsub__(self, o):
        return self._bin(o, lambda x, y: x - y, True)

    def __mul__(self, o):
        return self._bin(o, lambda x, y: x * y)

    def __rmul__(self, o):
        return self._bin(o, lambda x, y: x * y, True)

    def __truediv__(self, o):
        return self._bin(o, lambda x, y: x / y)

    def __rtruediv__(self, o):
        return self._bin(o, lambda x, y: x / y, True)

    def __pow__(self, o):
        return self._bin(o, lambda x, y: x ** y)

    def __neg__(self):
        return PVec([-x for x in self.v])


def entries(expr) -> list:
    if isinstance(expr, PVec):
        return expr.v
    if isinstance(expr, np.ndarray):
        return [float(x) for x in expr.ravel()]
    if isinstance(expr, (list, tuple)):
        return list(expr)
    return [expr]
