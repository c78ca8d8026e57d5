"""Block-structured derivatives for the casadi backend: IPOPT's Jacobian and Lagrangian Hessian
assembled from the repeated segments instead of differentiated as one expanded expression.

The NLP's stage structure (climbopt.nlp.stages) says which constraint rows belong to which
segment: :func:`row_blocks` cuts g into one block per segment stage (its own rows and the wall
clearance of the node it starts from) and one block for everything else (lift-off, impact,
touchdown, stride time, end pose). Each block gets a small SX function of the variables it
touches, g_b(x_b, p), and blocks whose functions are the same algorithm (identical
serialisation) form a group. For each group it derives, once, the block Jacobian dg_b/dx_b and
the triangle of the block Hessian of lam_b' g_b, and evaluates them with ``map`` over the group's
members. The NLP's Jacobian is then a permutation of the blocks' nonzeros (each row lives in one
block) and its Hessian a sparse sum (blocks share nodes, h and p): one constant 0/1 matrix times
the stacked block nonzeros. The objective's derivatives are taken directly (it is a short sum).

What this buys (docs/speed.md): the derivatives of a few small functions instead of one large
expression, and a set of functions whose size does not grow with the mesh.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sps

from climbopt.nlp.stages import TRANSITION_KINDS, StageStructure

TEMPLATES: dict[str, tuple] = {}  # block hash -> (fn, jac, hess, J sp, H sp), this process


def row_blocks(structure: StageStructure) -> list[np.ndarray]:
    """The rows of g cut into blocks, in order of their first row: one per segment stage (its
    own constraint rows), one for all transitions and boundary conditions."""
    blocks: dict[object, list[int]] = {}
    for c in structure.imposed():
        own = (c.stage is not None and structure.stages[c.stage].kind == "segment"
               and c.kind not in TRANSITION_KINDS)
        blocks.setdefault(c.stage if own else "rest", []).extend(c.rows)
    return [np.array(rows, int) for rows in blocks.values()]


@dataclass
class Group:
    """Blocks with one algorithm: its functions and the members' global indices."""

    key: str  # sha256 of the serialised block function
    fn: ca.Function  # (x_b, p) -> g_b
    jac: ca.Function | None  # (x_b, p) -> (g_b, nonzeros of dg_b/dx_b)
    hess: ca.Function | None  # (x_b, p, lam_b) -> nonzeros of triu(d2 (lam_b' g_b) / dx_b2)
    jac_sp: ca.Sparsity | None
    hess_sp: ca.Sparsity | None
    cols: np.ndarray  # (members, n x_b) global variable indices, in the block's order of use
    rows: np.ndarray  # (members, n g_b) global constraint rows

    @property
    def members(self) -> int:
        return int(self.cols.shape[0])


def derive(fn: ca.Function, key: str) -> tuple:
    """The block's g, (g, J nonzeros) and triu(H) nonzeros functions, named after its hash,
    with the sparsity of J and triu(H) (memoised per process in ``TEMPLATES``)."""
    if key in TEMPLATES:
        return TEMPLATES[key]
    xb = ca.SX.sym("xb", fn.size1_in(0))
    pb = ca.SX.sym("p", fn.size1_in(1))
    gb = fn(xb, pb)
    lam = ca.SX.sym("lam", gb.numel())
    J = ca.jacobian(gb, xb)
    H = ca.triu(ca.hessian(ca.dot(lam, gb), xb)[0])
    name = key[:16]
    out = (ca.Function(f"g_{name}", [xb, pb], [gb]),
           ca.Function(f"j_{name}", [xb, pb], [gb, J.nz[:] if J.nnz() else ca.SX(0, 1)]),
           ca.Function(f"h_{name}", [xb, pb, lam], [H.nz[:] if H.nnz() else ca.SX(0, 1)]),
           J.sparsity(), H.sparsity())
    if len(TEMPLATES) >= 256:
        TEMPLATES.pop(next(iter(TEMPLATES)))
    TEMPLATES[key] = out
    return out


def groups(x: ca.SX, p: ca.SX, g: ca.SX, blocks: list[np.ndarray]) -> list[Group]:
    """Group the blocks of g (row index arrays, :func:`row_blocks`) that are one algorithm;
    derivatives are left to :func:`resolve`."""
    where = {x[i].name(): i for i in range(x.numel())}
    pset = {p[i].name() for i in range(p.numel())}
    found: dict[str, list] = {}
    for rows_a in blocks:
        gb = g[rows_a.tolist()]
        # variables in order of first use: equal blocks list theirs in the same order
        syms = [s for s in ca.symvar(gb) if s.name() not in pset]
        cols = np.array([where[s.name()] for s in syms], int)
        named = ca.Function("g_named", [ca.vertcat(*syms) if syms else ca.SX(0, 1), p], [gb])
        # the same algorithm on anonymous inputs, so that equal blocks serialise equally
        xs, ps = ca.SX.sym("xb", cols.size), ca.SX.sym("p", p.numel())
        fn = ca.Function("g_block", [xs, ps], [named(xs, ps)])
        h = hashlib.sha256(fn.serialize().encode()).hexdigest()
        entry = found.setdefault(h, [fn, [], []])
        entry[1].append(cols)
        entry[2].append(rows_a)
    return [Group(h, fn, None, None, None, None, np.array(c), np.array(r))
            for h, (fn, c, r) in found.items()]


def resolve(gs: list[Group]) -> list[Group]:
    """Fill in every group's derivatives by deriving them (in-process memo)."""
    out = []
    for gr in gs:
        f, jf, hf, js, hs = derive(gr.fn, gr.key)
        out.append(Group(gr.key, f, jf, hf, js, hs, gr.cols, gr.rows))
    return out


def _call(fn: ca.Function, m: int, *args):
    return fn(*args) if m == 1 else fn.map(m, "serial")(*args)


def assemble(x: ca.SX, p: ca.SX, f: ca.SX, gs: list[Group]) -> dict[str, ca.Function]:
    """The NLP (f, g) and IPOPT's derivative functions, with nlpsol's names and signatures:
    ``nlp`` (x, p) -> (f, g), ``grad_f`` (x, p) -> (f, grad_f_x), ``jac_g`` (x, p) ->
    (g, jac_g_x), ``hess_lag`` (x, p, lam_f, lam_g) -> triu_hess_gamma_x_x, from the groups
    of :func:`groups` with their derivatives (:func:`resolve`, or compiled by :mod:`.codegen`)."""
    nx, ng = x.numel(), sum(gr.rows.size for gr in gs)
    X, P = ca.MX.sym("x", nx), ca.MX.sym("p", p.numel())
    LF, LG = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
    g_parts, gj_parts, j_parts, h_parts = [], [], [], []
    jr, jc, hr, hc = [], [], [], []
    order = []
    for gr in gs:
        m, nb = gr.cols.shape
        Xb = ca.reshape(X[gr.cols.ravel().tolist()], nb, m) if nb else ca.MX(0, m)
        Lb = ca.reshape(LG[gr.rows.ravel().tolist()], gr.rows.shape[1], m)
        g_parts.append(ca.vec(_call(gr.fn, m, Xb, P)))
        order.append(gr.rows.ravel())
        gj, jnz = _call(gr.jac, m, Xb, P)
        gj_parts.append(ca.vec(gj))
        if gr.jac_sp.nnz():
            j_parts.append(ca.vec(jnz))
            jr.append(gr.rows[:, gr.jac_sp.row()].ravel())
            jc.append(gr.cols[:, gr.jac_sp.get_col()].ravel())
        if gr.hess_sp.nnz():
            h_parts.append(ca.vec(_call(gr.hess, m, Xb, P, Lb)))
            a = gr.cols[:, gr.hess_sp.row()].ravel()
            b = gr.cols[:, gr.hess_sp.get_col()].ravel()
            hr.append(np.minimum(a, b))  # local order is not global order: keep the triangle
            hc.append(np.maximum(a, b))
    inv = np.empty(ng, int)
    inv[np.concatenate(order) if order else np.zeros(0, int)] = np.arange(ng)
    G = ca.vertcat(*g_parts)[inv.tolist()] if ng else ca.MX(0, 1)
    GJ = ca.vertcat(*gj_parts)[inv.tolist()] if ng else ca.MX(0, 1)
    # Jacobian: every (row, col) is one block's entry -> a permutation of the stacked nonzeros
    J = _sparse(ng, nx, jr, jc, j_parts)
    # Hessian: blocks share variables -> entries add up (constant 0/1 assembly matrix)
    Hg = _sparse(nx, nx, hr, hc, h_parts)
    Fx = ca.Function("f", [x, p], [f, ca.gradient(f, x), ca.triu(ca.hessian(f, x)[0])])
    F, dF, HF = Fx(X, P)
    H = LF * HF + Hg
    return {
        "nlp": ca.Function("nlp", [X, P], [F, G], ["x", "p"], ["f", "g"]),
        "grad_f": ca.Function("nlp_grad_f", [X, P], [F, dF], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [X, P], [GJ, J], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [X, P, LF, LG], [H],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }


def _sparse(n1: int, n2: int, rs: list, cs: list, vs: list) -> ca.MX:
    """The n1 x n2 sparse matrix with entries v[e] at (r[e], c[e]), duplicates summed, from
    lists of index arrays and value vectors (empty lists: structural zeros)."""
    if not rs:
        return ca.MX(n1, n2)
    r, c, v = np.concatenate(rs), np.concatenate(cs), ca.vertcat(*vs)
    k = r.size
    A = sps.coo_matrix((np.ones(k), (r, c)), shape=(n1, n2)).tocsc()
    A.sum_duplicates()
    sp = ca.Sparsity(n1, n2, A.indptr.tolist(), A.indices.tolist())
    # position of each entry among the sorted nonzeros of the result
    lin = c.astype(np.int64) * n1 + r
    uniq = np.unique(lin)  # column-major order equals CSC nonzero order
    slot = np.searchsorted(uniq, lin)
    if uniq.size == k:
        nz = np.empty(k, int)
        nz[slot] = np.arange(k)
        return ca.MX(sp, v[nz.tolist()])
    S = sps.csc_matrix((np.ones(k), (slot, np.arange(k))), shape=(uniq.size, k))
    return ca.MX(sp, ca.mtimes(ca.DM(ca.Sparsity(uniq.size, k, S.indptr.tolist(),
                                                  S.indices.tolist()), S.data.tolist()), v))
