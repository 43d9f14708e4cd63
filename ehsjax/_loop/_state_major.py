"""diffrax's explicit Runge-Kutta methods with their stages stored state-major: ehsjax's
default solver (`StateMajorDopri8`) and its siblings, `diffrax` solvers that any
`diffrax.diffeqsolve` can use."""

from __future__ import annotations

import functools
from typing import ClassVar

import diffrax
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np


# The stage axis is padded with zero stages to a multiple of this: XLA's CPU code for a
# weighted sum over a contiguous last axis is faster when that axis fills whole vector
# registers (8 float64 lanes with AVX-512; Dopri8's 14 stages become 16; docs/benchmarks.md,
# "The sweep against the compiled peer, round by round"). The zero stages carry zero weight
# everywhere, so every sum is the same arithmetic plus zeros.
_LANES = 8


def _padded(n: int) -> int:
    return -(-n // _LANES) * _LANES


@functools.cache
def _coefficients(base: type) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`a` (lower-triangular, one row per stage, its columns padded to `_padded(stages)`), the
    nodes `c` and the error weights (padded alike) of `base`'s tableau."""
    tab = base.tableau
    if not (tab.fsal and tab.ssal and tab.c1 == 0.0):
        raise ValueError(f"{base.__name__}: a state-major solver needs a first-same-as-last, "
                         "solution-same-as-last explicit tableau")
    s = tab.num_stages
    a = np.zeros((s, _padded(s)))
    for i, row in enumerate(tab.a_lower):
        a[i + 1, : i + 1] = row
    b_error = np.zeros(_padded(s))
    b_error[:s] = tab.b_error
    return a, np.concatenate([[tab.c1], tab.c]), b_error


def _stage_sum(k, w):
    """`sum_j w[j] k[..., j]` for stages stored along the last axis."""
    return jnp.dot(k, w.astype(k.dtype), precision=jax.lax.Precision.HIGHEST)


class _StateMajorERK(diffrax.AbstractERK):
    """The step shared by the state-major solvers: `base`'s tableau, error estimate and
    first-same-as-last stage, each state leaf's stages along a new last axis."""

    # Each solver names the diffrax solver whose method it is (`base`).

    def order(self, terms):
        return self.base().order(terms)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        a_np, c_np, b_error = _coefficients(self.base)
        n_stages = a_np.shape[0]
        first_step, f0 = solver_state
        control = terms.contr(t0, t1)
        dt = t1 - t0
        # The first stage is the previous step's last one, except on the first step and
        # after a jump; then (for the whole batch, as diffrax does) it is evaluated here.
        evaluate_first = eqxi.unvmap_any(first_step | made_jump)
        f0 = jtu.tree_map(lambda x: jnp.where(evaluate_first, jnp.zeros_like(x), x), f0)
        k0, treedef = jtu.tree_flatten(terms.prod(f0, control))
        ks = [jnp.zeros(k.shape + (a_np.shape[1],), k.dtype).at[..., 0].set(k) for k in k0]
        a, c = jnp.asarray(a_np), jnp.asarray(c_np)

        def stage(val):
            i, ks, _, _ = val
            # Unwritten stages are zero and carry zero weight: reading the whole buffer is safe.
            yi = jtu.tree_map(lambda y, d: y + d, y0, treedef.unflatten([_stage_sum(k[...], a[i]) for k in ks]))
            fi = terms.vf(t0 + c[i] * dt, yi, args)
            ki = treedef.flatten_up_to(terms.prod(fi, control))
            return i + 1, [k.at[..., i].set(x) for k, x in zip(ks, ki)], yi, fi

        start = jnp.where(evaluate_first, 0, 1)
        # The last stage is evaluated at (t1, y1) (first same as last): its y is the solution.
        _, ks, y1, f1 = eqxi.while_loop(
            lambda val: val[0] < n_stages, stage, (start, ks, y0, f0), max_steps=n_stages,
            buffers=lambda val: val[1], kind="checkpointed" if self.scan_kind is None else self.scan_kind,
            checkpoints=n_stages, base=n_stages)
        ks = treedef.unflatten(ks)
        y_error = jtu.tree_map(lambda k: _stage_sum(k, jnp.asarray(b_error)), ks)
        return y1, y_error, dict(y0=y0, y1=y1, k=ks), (jnp.array(False), f1), diffrax.RESULTS.successful


# Bogacki-Shampine's 8th-order dense output, as diffrax.Dopri8 interpolates; zero rows for
# the padded stages.
_DOPRI8_DENSE = np.asarray(diffrax.Dopri8.interpolation_cls.eval_coeffs)
_DOPRI8_DENSE = np.pad(_DOPRI8_DENSE, ((0, _padded(len(_DOPRI8_DENSE)) - len(_DOPRI8_DENSE)), (0, 0)))


class StateMajorInterpolation(diffrax.AbstractLocalInterpolation):
    """Dense output of [`StateMajorDopri8`][ehsjax.StateMajorDopri8] over one step:
    diffrax.Dopri8's 8th-order interpolant on stages stored along each leaf's last axis."""

    t0: float
    t1: float
    y0: object
    k: object

    def __init__(self, *, t0, t1, y0, y1, k):
        del y1
        self.t0, self.t1, self.y0, self.k = t0, t1, y0, k

    def evaluate(self, t0, t1=None, left: bool = True):
        del left
        if t1 is not None:
            return jtu.tree_map(lambda b, a: b - a, self.evaluate(t1), self.evaluate(t0))
        span = self.t1 - self.t0
        empty = span == 0
        s = jnp.where(empty, 0.0, (t0 - self.t0) / jnp.where(empty, 1.0, span))
        w = jax.vmap(jnp.polyval, in_axes=(0, None))(jnp.asarray(_DOPRI8_DENSE, s.dtype), s) * s
        return jtu.tree_map(lambda y, k: y + _stage_sum(k, w), self.y0, self.k)


def _stage_major_dense(interpolation, n_stages: int):
    """`interpolation` (a diffrax solver's, which takes stages first) fed state-major stages
    (less the padding): one transposition per step instead of one per stage."""

    def make(*, t0, t1, y0, y1, k):
        return interpolation(t0=t0, t1=t1, y0=y0, y1=y1,
                             k=jtu.tree_map(lambda x: jnp.moveaxis(x[..., :n_stages], -1, 0), k))

    return make


class StateMajorDopri8(_StateMajorERK):
    """Dormand-Prince's 8(7) method (diffrax.Dopri8's tableau, embedded error estimate,
    first-same-as-last stage and dense output) with the stages of each state leaf stored
    along a new last axis instead of a new first one, padded with zero stages to 16.
    ehsjax's default solver.

    One step equals diffrax.Dopri8's to rounding, and whole solves agree within their
    tolerance (where the error estimate is at the level of rounding the two step
    sequences part; `tests/test_state_major.py`). What changes is the memory layout under
    `jax.vmap`: diffrax.Dopri8 holds a batch's stages as `[batch, stage, state]`, so
    every stage's weighted sum of the earlier stages first copies the whole array into
    `[stage, batch * state]`; here they are `[batch, state, stage]` and the sum is one
    contiguous matrix-vector product. On ehsjax's closed loops a vmapped sweep of 64
    configurations costs about a quarter less per configuration (docs/benchmarks.md,
    "The stages' layout under vmap"); a single solve costs the same.

    Forward- and reverse-mode differentiation work as with diffrax's own Runge-Kutta
    solvers: the stage loop is an equinox checkpointed while loop, as theirs is
    (`tests/test_tune.py` checks that the loop's reverse-mode gradients do not depend on
    the checkpoint count); `scan_kind` as for diffrax.Dopri8.
    Use it wherever diffrax.Dopri8 goes:
    `diffrax.diffeqsolve(term, ehsjax.StateMajorDopri8(), t0, t1, dt0, y0, ...)`.
    [`StateMajorTsit5`][ehsjax.StateMajorTsit5], [`StateMajorDopri5`][ehsjax.StateMajorDopri5]
    and [`StateMajorBosh3`][ehsjax.StateMajorBosh3] do the same for those methods.
    """

    base: ClassVar[type] = diffrax.Dopri8
    tableau: ClassVar[diffrax.ButcherTableau] = diffrax.Dopri8.tableau
    interpolation_cls: ClassVar = StateMajorInterpolation


class StateMajorTsit5(_StateMajorERK):
    """diffrax.Tsit5 (Tsitouras' 5(4) method) with state-major stages, as
    [`StateMajorDopri8`][ehsjax.StateMajorDopri8]; its dense output is diffrax.Tsit5's,
    given the stages transposed once per step."""

    base: ClassVar[type] = diffrax.Tsit5
    tableau: ClassVar[diffrax.ButcherTableau] = diffrax.Tsit5.tableau
    interpolation_cls: ClassVar = staticmethod(_stage_major_dense(diffrax.Tsit5.interpolation_cls,
                                                                   diffrax.Tsit5.tableau.num_stages))


class StateMajorDopri5(_StateMajorERK):
    """diffrax.Dopri5 (Dormand-Prince 5(4)) with state-major stages, as
    [`StateMajorDopri8`][ehsjax.StateMajorDopri8]; its dense output is diffrax.Dopri5's,
    given the stages transposed once per step."""

    base: ClassVar[type] = diffrax.Dopri5
    tableau: ClassVar[diffrax.ButcherTableau] = diffrax.Dopri5.tableau
    interpolation_cls: ClassVar = staticmethod(_stage_major_dense(diffrax.Dopri5.interpolation_cls,
                                                                   diffrax.Dopri5.tableau.num_stages))


class StateMajorBosh3(_StateMajorERK):
    """diffrax.Bosh3 (Bogacki-Shampine 3(2)) with state-major stages, as
    [`StateMajorDopri8`][ehsjax.StateMajorDopri8]; its dense output is diffrax.Bosh3's,
    given the stages transposed once per step."""

    base: ClassVar[type] = diffrax.Bosh3
    tableau: ClassVar[diffrax.ButcherTableau] = diffrax.Bosh3.tableau
    interpolation_cls: ClassVar = staticmethod(_stage_major_dense(diffrax.Bosh3.interpolation_cls,
                                                                   diffrax.Bosh3.tableau.num_stages))
