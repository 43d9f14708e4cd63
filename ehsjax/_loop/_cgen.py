"""C99 source from the jaxpr of a digital controller's step: straight-line code, no runtime.

The step `(c_flat, y, k) -> (u, c_flat_next)` is traced to a jaxpr and every array
is taken apart into its scalar elements at generation time (the controllers' arrays
have at most a few dozen entries), so the C code is one `double` (or `int64_t`,
or `int` for booleans) per element and one statement per scalar operation, in the
jaxpr's order: no loops, no allocation, no library beyond `<math.h>`.

- Float parameters of the design (the jaxpr's float constants: gains, RBF centres
  and widths, discretisation matrices, model and reference numbers) become
  `static const double` arrays; integer and boolean constants, index arithmetic and
  everything computed from constants alone are folded at generation time.
- Structural primitives (slice, reshape, broadcast, concatenate, gather, scatter
  with constant indices, ...) are resolved at generation time by applying them to
  element numbers; an index that depends on the data is refused.
- Arithmetic follows the primitives' float64 definitions (`max`/`min` propagate
  NaN, `select_n`, `integer_pow` by repeated multiplication, `round` half away from
  zero or to even as the primitive says).
"""

from __future__ import annotations

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend import core as jcore

from .._core._math import VECTOR_LOG_CALL

FLOAT, INT, BOOL = "double", "int64_t", "int"

_STRUCTURAL = {
    "slice", "squeeze", "broadcast_in_dim", "reshape", "concatenate", "stack", "split", "rev", "transpose",
    "gather", "dynamic_slice", "dynamic_update_slice", "scatter", "pad", "copy", "copy_p", "expand_dims",
}
_CALLS = {"jit", "pjit", "custom_jvp_call", "custom_vjp_call", "custom_vjp_call_jaxpr", "closed_call", "core_call",
          "remat", "checkpoint"}

_UNARY = {
    "neg": "(-{0})", "exp": "exp({0})", "log": "log({0})", "tanh": "tanh({0})", "sin": "sin({0})",
    "cos": "cos({0})", "tan": "tan({0})", "sqrt": "sqrt({0})", "rsqrt": "(1.0 / sqrt({0}))", "abs": "fabs({0})",
    "log1p": "log1p({0})", "expm1": "expm1({0})", "floor": "floor({0})", "ceil": "ceil({0})",
    "exp2": "exp2({0})", "atan": "atan({0})", "asin": "asin({0})", "acos": "acos({0})", "sinh": "sinh({0})",
    "cosh": "cosh({0})", "logistic": "(1.0 / (1.0 + exp(-{0})))", "square": "({0} * {0})", "cbrt": "cbrt({0})",
    "erf": "erf({0})",
}
_NP_UNARY = {
    "neg": np.negative, "exp": np.exp, "log": np.log, "tanh": np.tanh, "sin": np.sin, "cos": np.cos, "tan": np.tan,
    "sqrt": np.sqrt, "rsqrt": lambda v: 1.0 / np.sqrt(v), "abs": np.abs, "log1p": np.log1p, "expm1": np.expm1,
    "floor": np.floor, "ceil": np.ceil, "exp2": np.exp2, "atan": np.arctan, "asin": np.arcsin, "acos": np.arccos,
    "sinh": np.sinh, "cosh": np.cosh, "logistic": lambda v: 1.0 / (1.0 + np.exp(-v)), "square": lambda v: v * v,
    "cbrt": np.cbrt, "erf": None,
}
_BINARY = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
_COMPARE = {"lt": "<", "le": "<=", "gt": ">", "ge": ">=", "eq": "==", "ne": "!="}
_NP_BINARY = {"add": np.add, "sub": np.subtract, "mul": np.multiply, "lt": np.less, "le": np.less_equal,
              "gt": np.greater, "ge": np.greater_equal, "eq": np.equal, "ne": np.not_equal}


class CodegenError(ValueError):
    pass


def c_literal(v, ctype=FLOAT) -> str:
    if ctype == BOOL:
        return "1" if bool(v) else "0"
    if ctype == INT:
        return f"INT64_C({int(v)})"
    v = float(v)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    s = repr(v)
    if "e" not in s and "." not in s and "n" not in s:
        s += ".0"
    return s


def _ctype(dtype) -> str:
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return BOOL
    if np.issubdtype(dtype, np.integer):
        return INT
    if dtype == np.float64:
        return FLOAT
    raise CodegenError(f"dtype {dtype} is not supported by the C generator (float64, integers and booleans are)")


class _Sym(str):
    """A C expression (a variable name or an array element) standing for one scalar."""


def _is_const(v) -> bool:
    return not isinstance(v, _Sym)


class _Emitter:
    def __init__(self):
        self.lines: list[str] = []
        self.n = 0
        self.params: list[tuple[str, np.ndarray]] = []

    def tmp(self, ctype: str, expr: str) -> _Sym:
        name = f"t{self.n}"
        self.n += 1
        self.lines.append(f"    const {ctype} {name} = {expr};")
        return _Sym(name)

    def param(self, arr: np.ndarray) -> np.ndarray:
        name = f"P{len(self.params)}"
        flat = np.asarray(arr, np.float64).ravel()
        self.params.append((name, flat))
        out = np.empty(flat.shape, dtype=object)
        for i in range(flat.size):
            out[i] = _Sym(f"{name}[{i}]")
        return out.reshape(np.shape(arr))


def _objarray(values, shape) -> np.ndarray:
    out = np.empty(int(np.prod(shape, dtype=np.int64)), dtype=object)
    flat = list(values)
    for i, v in enumerate(flat):
        out[i] = v
    return out.reshape(shape)


def _concrete_value(x, dtype):
    """A numpy array from an object array of constants, else None."""
    flat = x.ravel()
    if all(_is_const(v) for v in flat):
        return np.asarray([v for v in flat], dtype=dtype).reshape(x.shape) if flat.size else np.zeros(x.shape, dtype)
    return None


def _as_expr(v, ctype) -> str:
    return str(v) if isinstance(v, _Sym) else c_literal(v, ctype)


def _const_scalar(v, dtype):
    return np.asarray(v, dtype=dtype)[()].item() if not isinstance(v, _Sym) else v


def _numpy_structural(name, params, vals):
    """The common structural primitives on object arrays directly (None: not one of them)."""
    x = vals[0] if vals else None
    if name == "slice":
        strides = params.get("strides") or (1,) * x.ndim
        return [x[tuple(slice(a, b, c) for a, b, c in zip(params["start_indices"], params["limit_indices"], strides,
                                                        strict=True))]]
    if name == "squeeze":
        return [np.squeeze(x, axis=tuple(params["dimensions"])) if params["dimensions"] else x]
    if name == "broadcast_in_dim":
        shape, bd = tuple(params["shape"]), tuple(params["broadcast_dimensions"])
        inter = [1] * len(shape)
        for src, dst in enumerate(bd):
            inter[dst] = x.shape[src]
        return [np.broadcast_to(x.reshape(inter), shape).copy()]
    if name == "reshape" and params.get("dimensions") is None:
        return [x.reshape(tuple(params["new_sizes"]))]
    if name == "concatenate":
        return [np.concatenate(vals, axis=params["dimension"])]
    if name == "rev":
        return [np.flip(x, axis=tuple(params["dimensions"]))]
    if name == "transpose":
        return [np.transpose(x, tuple(params["permutation"]))]
    if name in ("copy", "copy_p"):
        return [x]
    if name == "split":
        cuts = np.cumsum(params["sizes"])[:-1]
        return list(np.split(x, cuts, axis=params["axis"]))
    return None


class _Gen:
    def __init__(self, em: _Emitter):
        self.em = em

    # ---- environment ------------------------------------------------------------------
    def run(self, jaxpr, consts, args):
        env = {}

        def read(a):
            if isinstance(a, jcore.Literal):
                val = np.asarray(a.val)
                return _objarray([x.item() for x in val.ravel()], val.shape), val.dtype
            return env[a]

        for v, c in zip(jaxpr.constvars, consts, strict=True):
            env[v] = self.const_input(c)
        for v, a in zip(jaxpr.invars, args, strict=True):
            env[v] = a
        for eqn in jaxpr.eqns:
            ins = [read(a) for a in eqn.invars]
            outs = self.eqn(eqn, ins)
            for v, o in zip(eqn.outvars, outs, strict=True):
                env[v] = (o, np.dtype(v.aval.dtype))
        return [read(a) for a in jaxpr.outvars]

    def const_input(self, c):
        arr = np.asarray(c)
        if arr.dtype == np.float64 and arr.size > 0:
            return self.em.param(arr), arr.dtype
        if arr.dtype != np.float64:
            _ctype(arr.dtype)
        return _objarray([x.item() for x in arr.ravel()], arr.shape), arr.dtype

    # ---- one equation --------------------------------------------------------------------
    def eqn(self, eqn, ins):
        name = eqn.primitive.name
        out_avals = [v.aval for v in eqn.outvars]
        if name in ("jit", "pjit") and eqn.params.get("name") == VECTOR_LOG_CALL:
            # ehsjax's vectorised logarithm (bit operations in the jaxpr) is C's `log`
            return [self.elementwise("log", {}, [x for x, _ in ins], [d for _, d in ins], out_avals[0])]
        if name in _CALLS:
            return self.call(eqn, ins)
        vals = [x for x, _ in ins]
        dts = [d for _, d in ins]
        np_struct = _numpy_structural(name, eqn.params, vals)
        if np_struct is not None:
            return np_struct
        # everything constant: evaluate (numpy for elementwise float64 arithmetic, else JAX itself)
        conc = [_concrete_value(x, d) for x, d in ins]
        if all(c is not None for c in conc):
            fn = _NP_BINARY.get(name) or _NP_UNARY.get(name)
            if fn is not None and all(np.dtype(d) == np.float64 for d in dts) and not eqn.params:
                return [_objarray([x.item() for x in np.asarray(fn(*conc)).ravel()], out_avals[0].shape)]
            res = eqn.primitive.bind(*[jnp.asarray(c) for c in conc], **eqn.params)
            res = res if eqn.primitive.multiple_results else [res]
            return [_objarray([x.item() for x in np.asarray(r).ravel()], np.shape(r)) for r in res]
        if name in _STRUCTURAL:
            return self.structural(eqn, vals, dts, conc)
        if name == "scatter-add":
            return self.scatter_add(eqn, vals, dts, conc)
        out_t = _ctype(out_avals[0].dtype)
        if name in ("dot_general",):
            return [self.dot_general(eqn, vals, out_t)]
        if name in ("reduce_sum", "reduce_prod", "reduce_max", "reduce_min", "reduce_and", "reduce_or"):
            return [self.reduce(name, vals[0], eqn.params["axes"], out_t)]
        return [self.elementwise(name, eqn.params, vals, dts, out_avals[0])]

    def elementwise(self, name, params, vals, dts, aval):
        shape = aval.shape
        vals = [np.broadcast_to(v, shape) for v in vals]
        out = np.empty(shape, dtype=object)
        for idx in np.ndindex(*shape) if shape else [()]:
            out[idx] = self.scalar(name, params, [v[idx] for v in vals], dts, _ctype(aval.dtype))
        return out

    def call(self, eqn, ins):
        p = eqn.params
        inner = p.get("jaxpr") or p.get("call_jaxpr") or p.get("fun_jaxpr")
        if inner is None:
            raise CodegenError(f"call primitive {eqn.primitive.name!r} without a jaxpr is not supported")
        jx = getattr(inner, "jaxpr", None)
        if jx is None:
            jx, consts = inner, []
        else:
            consts = inner.consts
        outs = self.run(jx, consts, ins[: len(jx.invars)])
        return [o for o, _ in outs]

    def structural(self, eqn, vals, dts, conc):
        name = eqn.primitive.name
        index_ops = {"gather": (1,), "dynamic_slice": tuple(range(1, len(vals))), "scatter": (1,),
                     "dynamic_update_slice": tuple(range(2, len(vals)))}.get(name, ())
        flat, args = [], []
        for j, v in enumerate(vals):
            if j in index_ops:
                if conc[j] is None:
                    raise CodegenError(f"{name} with an index computed from the data is not supported")
                args.append(jnp.asarray(conc[j]))
                continue
            ids = np.arange(len(flat) + 1, len(flat) + 1 + v.size, dtype=np.float64).reshape(v.shape)
            flat += list(v.ravel())
            args.append(jnp.asarray(ids))
        params = dict(eqn.params)
        if name == "gather" and "fill_value" in params:
            params["fill_value"] = 0.0
        res = eqn.primitive.bind(*args, **params)
        res = res if eqn.primitive.multiple_results else [res]
        outs = []
        for r, aval in zip(res, (v.aval for v in eqn.outvars), strict=True):
            r = np.asarray(r)
            o = np.empty(r.shape, dtype=object)
            for idx in np.ndindex(*r.shape) if r.shape else [()]:
                i = int(r[idx])
                if i == 0:  # a gather out of bounds: its fill value
                    o[idx] = float("nan") if np.issubdtype(aval.dtype, np.inexact) else 0
                else:
                    o[idx] = flat[i - 1]
            outs.append(o)
        return outs

    def scatter_add(self, eqn, vals, dts, conc):
        operand, indices, updates = vals
        if conc[1] is None:
            raise CodegenError("scatter-add with an index computed from the data is not supported")
        out_t = _ctype(eqn.outvars[0].aval.dtype)
        out = operand.copy()
        for j in range(updates.size):
            hot = np.zeros(updates.size)
            hot[j] = 1.0
            pos = np.asarray(eqn.primitive.bind(jnp.zeros(operand.shape), jnp.asarray(conc[1]),
                                                jnp.asarray(hot.reshape(updates.shape)), **eqn.params))
            for idx in zip(*np.nonzero(pos)):
                out[idx] = self.scalar("add", {}, [out[idx], updates.ravel()[j]], [dts[0], dts[2]], out_t)
        return [out]

    def dot_general(self, eqn, vals, out_t):
        (lc, rc), (lb, rb) = eqn.params["dimension_numbers"]
        lhs, rhs = vals
        lfree = [d for d in range(lhs.ndim) if d not in lc and d not in lb]
        rfree = [d for d in range(rhs.ndim) if d not in rc and d not in rb]
        L = np.transpose(lhs, list(lb) + lfree + list(lc))
        R = np.transpose(rhs, list(rb) + rfree + list(rc))
        B = int(np.prod([lhs.shape[d] for d in lb], dtype=np.int64))
        K = int(np.prod([lhs.shape[d] for d in lc], dtype=np.int64))
        F1 = int(np.prod([lhs.shape[d] for d in lfree], dtype=np.int64))
        F2 = int(np.prod([rhs.shape[d] for d in rfree], dtype=np.int64))
        L = L.reshape(B, F1, K)
        R = R.reshape(B, F2, K)
        out = np.empty((B, F1, F2), dtype=object)
        for b in range(B):
            for i in range(F1):
                for j in range(F2):
                    acc = 0.0
                    for k in range(K):
                        prod = self.scalar("mul", {}, [L[b, i, k], R[b, j, k]], [np.float64] * 2, out_t)
                        acc = prod if k == 0 else self.scalar("add", {}, [acc, prod], [np.float64] * 2, out_t)
                    out[b, i, j] = acc
        return out.reshape(eqn.outvars[0].aval.shape)

    def reduce(self, name, x, axes, out_t):
        op = {"reduce_sum": "add", "reduce_prod": "mul", "reduce_max": "max", "reduce_min": "min",
              "reduce_and": "and", "reduce_or": "or"}[name]
        keep = [d for d in range(x.ndim) if d not in axes]
        xt = np.transpose(x, keep + list(axes))
        kshape = [x.shape[d] for d in keep]
        xt = xt.reshape(kshape + [-1])
        out = np.empty(kshape, dtype=object)
        dt = [np.float64 if out_t == FLOAT else (np.bool_ if out_t == BOOL else np.int64)] * 2
        for idx in np.ndindex(*kshape) if kshape else [()]:
            row = xt[idx]
            acc = row[0]
            for v in row[1:]:
                acc = self.scalar(op, {}, [acc, v], dt, out_t)
            out[idx] = acc
        return out

    # ---- one scalar operation -------------------------------------------------------------
    def scalar(self, name, params, args, dts, out_t):
        em = self.em
        in_t = [_ctype(d) for d in dts]
        if all(_is_const(a) for a in args):
            return self.fold(name, params, args, dts, out_t)
        e = [_as_expr(a, t) for a, t in zip(args, in_t, strict=False)]
        if name in _BINARY:
            return em.tmp(out_t, f"{e[0]} {_BINARY[name]} {e[1]}")
        if name in _UNARY:
            return em.tmp(out_t, _UNARY[name].format(e[0]))
        if name in _COMPARE:
            return em.tmp(BOOL, f"{e[0]} {_COMPARE[name]} {e[1]}")
        if name == "max":
            return em.tmp(out_t, f"EHSJAX_MAX({e[0]}, {e[1]})")
        if name == "min":
            return em.tmp(out_t, f"EHSJAX_MIN({e[0]}, {e[1]})")
        if name == "pow":
            return em.tmp(out_t, f"pow({e[0]}, (double)({e[1]}))")
        if name == "integer_pow":
            n = int(params["y"])
            if n == 0:
                return 1.0
            term = _Sym(e[0])
            acc = None
            for _ in range(abs(n)):  # x * x * ... (left to right)
                acc = term if acc is None else em.tmp(out_t, f"{acc} * {term}")
            return acc if n > 0 else em.tmp(out_t, f"1.0 / {acc}")
        if name == "sign":
            return em.tmp(out_t, f"(({e[0]}) != ({e[0]}) ? ({e[0]}) : (double)((({e[0]}) > 0) - (({e[0]}) < 0)))")
        if name == "select_n":
            pred, cases = e[0], e[1:]
            if len(cases) != 2:
                raise CodegenError("select_n with more than two cases is not supported")
            return em.tmp(out_t, f"({pred}) ? ({cases[1]}) : ({cases[0]})")
        if name == "clamp":
            lo, x, hi = e
            return em.tmp(out_t, f"EHSJAX_MIN(EHSJAX_MAX({x}, {lo}), {hi})")
        if name == "convert_element_type":
            return em.tmp(out_t, f"({out_t})({e[0]})")
        if name == "and":
            return em.tmp(out_t, f"{e[0]} && {e[1]}" if out_t == BOOL else f"{e[0]} & {e[1]}")
        if name == "or":
            return em.tmp(out_t, f"{e[0]} || {e[1]}" if out_t == BOOL else f"{e[0]} | {e[1]}")
        if name == "not":
            return em.tmp(out_t, f"!{e[0]}" if out_t == BOOL else f"~{e[0]}")
        if name == "is_finite":
            return em.tmp(BOOL, f"isfinite({e[0]})")
        if name == "round":
            method = int(getattr(params.get("rounding_method", 0), "value", params.get("rounding_method", 0)))
            return em.tmp(out_t, f"round({e[0]})" if method == 0 else f"nearbyint({e[0]})")
        if name == "rem":
            return em.tmp(out_t, f"fmod({e[0]}, {e[1]})" if out_t == FLOAT else f"{e[0]} % {e[1]}")
        if name == "atan2":
            return em.tmp(out_t, f"atan2({e[0]}, {e[1]})")
        raise CodegenError(f"primitive {name!r} is not supported by the C generator")

    def fold(self, name, params, args, dts, out_t):
        """A scalar operation on constants, by JAX's own primitive (the same float64 arithmetic)."""
        prim = {"max": jax.lax.max_p, "min": jax.lax.min_p, "add": jax.lax.add_p, "mul": jax.lax.mul_p,
                "and": jax.lax.and_p, "or": jax.lax.or_p}.get(name)
        if prim is None:
            raise CodegenError(f"internal: fold of {name!r}")
        r = prim.bind(*[jnp.asarray(a, dtype=d) for a, d in zip(args, dts, strict=True)], **params)
        return np.asarray(r).item()


def c_source(digital, prefix: str = "ehsjax_ctrl") -> tuple[str, str]:
    """`(header, source)` of the C99 controller for a [`DigitalController`][ehsjax.DigitalController].

    The API (with `prefix` `ehsjax_ctrl`):

        #define EHSJAX_CTRL_NX   // length of the state vector c
        #define EHSJAX_CTRL_NY   // length of the measurement y
        extern const double EHSJAX_CTRL_TS;           // sample period [s]
        void   ehsjax_ctrl_init(double c[NX]);         // c <- c_0
        double ehsjax_ctrl_step(double c[NX], const double y[NY], int64_t k);  // u_k; c <- c_{k+1}
    """
    if not prefix.isidentifier():
        raise ValueError(f"C prefix must be a C identifier; got prefix={prefix!r}")
    c0 = np.asarray(digital.ravel_state(digital.init()), np.float64)
    em, u, c_next = _trace_step(digital, c0)
    out_exprs = [_as_expr(c_next[i], FLOAT) for i in range(c0.size)] + [_u_expr(u)]
    _keep_needed(em, out_exprs)
    return _c_header(digital, prefix, int(c0.size)), _c_body(digital, prefix, c0, em, u, c_next)


def _u_expr(u) -> str:
    return _as_expr(u[()] if u.shape == () else u.ravel()[0], FLOAT)


def _trace_step(digital, c0):
    """The step's jaxpr run symbolically: `(emitter with every statement, u, c_next)`."""
    nx, ny = int(c0.size), digital.n_inputs
    y_spec = jnp.zeros(()) if digital.output_only else jnp.zeros((ny,))
    closed = jax.make_jaxpr(digital.flat_step)(jnp.asarray(c0), y_spec, jnp.asarray(0, jnp.int64))
    em = _Emitter()
    c_in = _objarray([_Sym(f"c_in[{i}]") for i in range(nx)], (nx,))
    y_in = _objarray([_Sym(f"y[{i}]") for i in range(ny)], () if digital.output_only else (ny,))
    k_in = _objarray([_Sym("k")], ())
    outs = _Gen(em).run(closed.jaxpr, closed.consts,
                        [(c_in, np.dtype(np.float64)), (y_in, np.dtype(np.float64)), (k_in, np.dtype(np.int64))])
    (u, _), (c_next, _) = outs
    return em, u, c_next


def _keep_needed(em, out_exprs) -> None:
    """Dead-code elimination: keep the statements (and parameter arrays) the outputs need."""
    token = re.compile(r"\b([tP]\d+)\b")
    need = set(token.findall(" ".join(out_exprs)))
    kept = []
    for line in reversed(em.lines):
        name = line.split("=", 1)[0].split()[-1]
        if name in need:
            need.update(token.findall(line.split("=", 1)[1]))
            kept.append(line)
    em.lines = kept[::-1]
    em.params = [(n, v) for n, v in em.params if n in need]


def _c_header(digital, prefix: str, nx: int) -> str:
    up = prefix.upper()
    return f"""/* Generated by ehsjax: a digital controller as straight-line C99 (no runtime).
 * {digital.controller.display_name()}, Ts = {float(digital.Ts)!r} s, method {digital.method}, delay {digital.delay}.
 */
#ifndef {up}_H
#define {up}_H
#include <stdint.h>
#define {up}_NX {nx}
#define {up}_NY {digital.n_inputs}
extern const double {up}_TS;
/* c <- the initial internal state c_0 */
void {prefix}_init(double c[{up}_NX]);
/* u_k from the measurement y_k at t_k = k Ts; c <- c_{{k+1}} (c may not alias y) */
double {prefix}_step(double c[{up}_NX], const double y[{up}_NY], int64_t k);
#endif
"""


def _c_body(digital, prefix: str, c0, em, u, c_next) -> str:
    up, nx = prefix.upper(), int(c0.size)
    lines = ["/* Generated by ehsjax from the jaxpr of DigitalController.flat_step; do not edit. */",
             f'#include "{prefix}.h"', "#include <math.h>", "#include <string.h>", "",
             "#define EHSJAX_MAX(a, b) (((a) != (a) || (b) != (b)) ? NAN : ((a) > (b) ? (a) : (b)))",
             "#define EHSJAX_MIN(a, b) (((a) != (a) || (b) != (b)) ? NAN : ((a) < (b) ? (a) : (b)))", "",
             f"const double {up}_TS = {c_literal(float(digital.Ts))};",
             f"static const double C0[{max(nx, 1)}] = {{{', '.join(c_literal(v) for v in c0)}}};"]
    for name, vals in em.params:
        lines.append(f"static const double {name}[{max(vals.size, 1)}] = {{{', '.join(c_literal(v) for v in vals)}}};")
    lines += ["", f"void {prefix}_init(double c[{up}_NX]) {{ memcpy(c, C0, sizeof C0); }}", "",
              f"double {prefix}_step(double c[{up}_NX], const double y[{up}_NY], int64_t k) {{",
              f"    double c_in[{up}_NX];", "    memcpy(c_in, c, sizeof c_in);", "    (void)y; (void)k;"]
    lines += em.lines
    for i in range(nx):
        lines.append(f"    c[{i}] = {_as_expr(c_next[i], FLOAT)};")
    lines.append(f"    return {_u_expr(u)};")
    lines.append("}")
    return "\n".join(lines) + "\n"
