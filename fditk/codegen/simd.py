"""C emitted straight from a CasADi SX graph, for blocks of samples (structure of arrays).

CasADi's own generator writes one sample per call.  The residual's ingredients of
different samples are independent, so :func:`emit_block` writes the same
instructions (the SX algorithm, operation by operation, in CasADi's order) as the
body of one loop over a block of samples, with every input and output laid out as
``(n_nonzeros, FDITK_BLOCK)`` (structure of arrays).  Compiled with
``-O3 -march=native -fopenmp-simd`` and the vector math of glibc (``libmvec``) the
compiler evaluates 4 or 8 samples per instruction; without them it is a portable
scalar loop.  :func:`emit_scalar` writes one sample (a ``static inline`` function).

Only the elementary operations CasADi SX uses for rigid-body dynamics and the
residual recursion are emitted; another one raises :class:`CodegenError` (the
driver then keeps the per-sample path).
"""
from __future__ import annotations

import math

import casadi as ca

from fditk.errors import CodegenError

__all__ = ["emit_block", "emit_scalar", "SIMD_MATH"]

#: Functions of <math.h> the emitted code may call; declared ``omp declare simd`` (glibc
#: libmvec has their vector forms) when ``FDITK_SIMD_MATH`` is defined.
SIMD_MATH = ("sin", "cos", "exp", "log")

_BINARY = {"OP_ADD": "{0}+{1}", "OP_SUB": "{0}-{1}", "OP_MUL": "{0}*{1}",
           "OP_DIV": "{0}/{1}", "OP_LT": "{0}<{1}", "OP_LE": "{0}<={1}",
           "OP_EQ": "{0}=={1}", "OP_NE": "{0}!={1}", "OP_AND": "{0}&&{1}",
           "OP_OR": "{0}||{1}", "OP_IF_ELSE_ZERO": "({0}?{1}:0.)",
           "OP_POW": "pow({0},{1})", "OP_CONSTPOW": "pow({0},{1})",
           "OP_ATAN2": "atan2({0},{1})", "OP_FMIN": "fmin({0},{1})",
           "OP_FMAX": "fmax({0},{1})", "OP_COPYSIGN": "copysign({0},{1})"}
_UNARY = {"OP_ASSIGN": "{0}", "OP_NEG": "(-{0})", "OP_SQ": "{0}*{0}", "OP_TWICE": "2.*{0}",
          "OP_INV": "1./{0}", "OP_SQRT": "sqrt({0})", "OP_FABS": "fabs({0})",
          "OP_NOT": "(!{0})", "OP_SIN": "sin({0})", "OP_COS": "cos({0})",
          "OP_TAN": "tan({0})", "OP_EXP": "exp({0})", "OP_LOG": "log({0})",
          "OP_ATAN": "atan({0})", "OP_ASIN": "asin({0})", "OP_ACOS": "acos({0})",
          "OP_SINH": "sinh({0})", "OP_COSH": "cosh({0})", "OP_TANH": "tanh({0})",
          "OP_FLOOR": "floor({0})", "OP_CEIL": "ceil({0})"}


def _op_tables():
    binary = {getattr(ca, k): v for k, v in _BINARY.items() if hasattr(ca, k)}
    unary = {getattr(ca, k): v for k, v in _UNARY.items() if hasattr(ca, k)}
    return binary, unary


def _offsets(f, which):
    sizes = [f.nnz_in(i) if which == "in" else f.nnz_out(i)
             for i in range(f.n_in() if which == "in" else f.n_out())]
    off = [0]
    for s in sizes:
        off.append(off[-1] + s)
    return off


def _body(f, load, store, indent) -> list:
    """C statements of ``f``'s SX algorithm; ``load(flat)`` / ``store(flat)`` address I/O."""
    if not f.is_a("SXFunction"):
        raise CodegenError(f"{f.name()} is not an SX function: no block code emitted")
    binary, unary = _op_tables()
    in_off, out_off = _offsets(f, "in"), _offsets(f, "out")
    lines = []
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        i = f.instruction_input(k)
        o = f.instruction_output(k)
        if op == ca.OP_INPUT:
            lines.append(f"w{o[0]}={load(in_off[i[0]] + i[1])};")
        elif op == ca.OP_OUTPUT:
            lines.append(f"{store(out_off[o[0]] + o[1])}=w{i[0]};")
        elif op == ca.OP_CONST:
            c = float(f.instruction_constant(k))
            lit = repr(c) if math.isfinite(c) else ("NAN" if c != c else
                                                    ("INFINITY" if c > 0 else "(-INFINITY)"))
            lines.append(f"w{o[0]}={lit};")
        elif op in binary:
            lines.append(f"w{o[0]}=" + binary[op].format(f"w{i[0]}", f"w{i[1]}") + ";")
        elif op in unary:
            lines.append(f"w{o[0]}=" + unary[op].format(f"w{i[0]}") + ";")
        else:
            raise CodegenError(f"{f.name()}: operation {op} has no block form")
    decl = f"double {', '.join(f'w{j}' for j in range(max(f.sz_w(), 1)))};"
    return [indent + s for s in [decl] + lines]


def emit_block(f, name: str) -> str:
    """C of ``void name(const double *x, double *y, int m)`` over a block of samples.

    ``x`` holds the flattened inputs of ``f`` as ``(nnz_in, FDITK_BLOCK)`` (input
    nonzero ``i`` of sample ``j`` at ``x[i * FDITK_BLOCK + j]``), ``y`` the outputs
    likewise; ``m <= FDITK_BLOCK`` samples are evaluated.
    """
    body = _body(f, lambda i: f"x[{i}*FDITK_BLOCK+j]", lambda i: f"y[{i}*FDITK_BLOCK+j]",
                 "    ")
    return "\n".join([
        f"/* {f.name()}: {f.n_instructions()} SX instructions, one loop over samples */",
        f"static void {name}(const double *restrict x, double *restrict y, int m) {{",
        "  int j;",
        "#pragma omp simd",
        "  for (j = 0; j < m; ++j) {",
        *body,
        "  }",
        "}", ""])


def emit_scalar(f, name: str) -> str:
    """C of ``static inline void name(const double *x, double *y)`` for one sample."""
    body = _body(f, lambda i: f"x[{i}]", lambda i: f"y[{i}]", "  ")
    return "\n".join([f"static inline void {name}(const double *restrict x, "
                      "double *restrict y) {", *body, "}", ""])
