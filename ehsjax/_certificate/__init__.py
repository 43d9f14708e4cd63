"""Stability certificate of Theorem 2: conditions (72), rates (69), time (70), bound (71).

Theorem 2 of the paper closes the loop with the Lyapunov function
`W_n = W_0 + sum_k (z_k^2/2 + theta_tilde_k^2/(2 gamma_k) + zeta_k^2/2)`,
`W_0 = sum_k eps_tilde_k^2/2 + e^T P e / 2` (27), and arrives at (67),
`W_n' <= -Gamma1 W_n - Gamma2 W_n^((iota+1)/2) + C` (69). The closed loop is
semi-globally practically finite-time stable (Lemma 3) when the five conditions of
(72) hold:

| name         | (72) left-hand side, must be `> 0`                                  | per step |
|--------------|---------------------------------------------------------------------|----------|
| `omega`      | `2 omega_k - 7 - iota`                                               | yes      |
| `lambda`     | `lambda_k (1 - iota)`                                                | yes      |
| `observer`   | `lambda_min(Q)/sigma - ||P||^2 - (iota+1)||P||^2 - (omega_bar^2 (2 + g_bar^2) + omega_bar^4)` | no |
| `kappa`      | `2 (kappa_k - 1)`                                                    | yes      |
| `kappa_iota` | `2 kappa_k - 1 - iota`                                               | yes      |

with `A^T P + P A = -Q` for some `Q > 0` and `A` of (25), `omega_bar = max_k omega_k`,
`g_bar = max_{k<n} g_k`. This subpackage computes every left-hand side as a signed
**margin** (never only a pass/fail), as a pure, differentiable JAX function
(`margins`), and wraps it in a report (`certify` -> `Certificate`).

Files: `_conditions.py` (the margins of (72), `Gamma1`, `Gamma2`, the Lyapunov
solve, input validation), `_best_q.py` (the best-`Q` and rescaling search),
`_lemma3.py` (`C` of (69), `T_c` (70), the bound (71)), `_report.py` (`certify`,
`Certificate`). The text table of a `Certificate` is application-floor reporting:
`ehsjax._app._certificate_table.format_certificate`.

Conventions and decisions (the paper leaves them open):

- `||P||` is the **spectral norm** (largest singular value; `P` is symmetric, so
  the largest `|eigenvalue|`). It is what (32) needs:
  `e^T P Phi <= ||P e||^2/2 + |Phi|^2/2 <= ||P||_2^2 |e|^2/2 + ...`.
- The observer entry follows (72) as printed, `(2 + iota) ||P||^2`. The step (34)
  that produces the `(iota+1)` term actually yields `(iota+1) P` (a matrix, at most
  `(iota+1) lambda_max(P)`), and (61) prints it that way; (63)-(72) square it.
- **How sigma enters.** The error dynamics are `e' = (1/sigma) A e + Phi` (25), i.e.
  `e' = M e + Phi` with `M = A/sigma` (first column `-l_k/sigma`, superdiagonal
  `g_k`), the matrix the NDSO (18) actually realises. For any `t > 0`,
  `A(l, sigma) = (sigma/t) A(l t/sigma, t)`, so `P(A(l,sigma), Q) = P(A(l t/sigma, t), Q t/sigma)`
  and the observer margin at `(l, sigma, Q)` equals the margin at
  `(l t/sigma, t, Q t/sigma)`. Hence: the margin at the best `Q` depends on sigma
  only through the implemented gains `l_k(delta)/sigma`; sigma is **not an
  independent degree of freedom** of (72) ("sigma cancels" in this sense). It is
  **not neutral** at fixed `(l_coeff, delta)`: there it divides the implemented
  gains and so changes the observer and its margin; and at a fixed `Q` (such as
  `Q = I`) the margin depends on sigma (it equals the margin at `Q/sigma`,
  `sigma = 1`). `certify` checks the identity numerically and reports it.
- **Steps with no unknown part.** A step configured with `omega_k = 0`,
  `gamma_k = lambda_k = 0` and no network (the EHS's step 1: `f1 = 0`, `g1 = 1`) has
  nothing to estimate: `phi_k = 0` and `phi_hat_k` stays 0, so `eps_tilde_k = 0` and
  there is no `theta_tilde_k` in `W_n`. Its `omega` and `lambda` conditions are
  reported honestly (they fail: `-7 - iota` and `0`) but marked
  `applicable: false`, and excluded from `all_hold`, from `Gamma1`, `Gamma2` and
  from `C`. A step with an unknown part but `omega_k = 0` is applicable (and fails).
- **Non-Hurwitz `A`** is a result: `hurwitz = False`, the eigenvalues are reported,
  the observer margin is `-inf` (no `P > 0` solves the Lyapunov equation for any
  `Q > 0`); inside `margins` the Lyapunov solve then runs on a dummy Hurwitz matrix
  so values and gradients stay NaN-free (the observer-margin gradient is zero; use
  `spectral_abscissa` to steer back). `Certificate.to_dict` writes `-inf` as `None`
  with a note.
- **An upper bound no `Q` can beat.** For an eigenpair `(mu, v)` of `A`,
  `v^* Q v = -2 Re(mu) v^* P v`, so `lambda_min(Q) <= 2 a ||P||` with
  `a = -max Re mu(A)`; maximising `2 a p/sigma - (2+iota) p^2` over `p` gives
  `observer margin <= a^2 / (sigma^2 (2+iota)) - (omega_bar^2 (2+g_bar^2) + omega_bar^4)`
  for every `Q` (`observer_upper_bound_spectral`).
- **(72) is infeasible as printed.** The last column of `A` (25) has a single
  non-zero entry, `A_{n-1,n} = sigma g_{n-1}` (n >= 2), so
  `Q_nn = -2 (P A)_nn = -2 sigma g_{n-1} P_{n-1,n}` and
  `lambda_min(Q) <= Q_nn <= 2 sigma g_{n-1} ||P||`. Maximising over `||P||` as above:
  `observer margin <= g_{n-1}^2/(2+iota) - K` for every `Q`, every gain `l_k`, every
  `delta` and `sigma` (`observer_upper_bound_structural`). With
  `K >= omega_bar^2 g_{n-1}^2 + 2 omega_bar^2 + omega_bar^4` this is
  `<= g_{n-1}^2 (1/(2+iota) - omega_bar^2) - 2 omega_bar^2 - omega_bar^4 < 0` as soon
  as `omega_bar^2 >= 1/(2+iota)`; the `omega` condition needs `omega_k > (7+iota)/2`
  (3.8 at `iota = 3/5`) at every step with an unknown part. So the observer and
  `omega` conditions of (72) cannot hold together, whatever the gains, `Q` or the
  diagonal rescaling (which only changes `g`): `certify` reports this in `notes`.
  The same holds with the `(iota+1) lambda_max(P)` reading of (34): then the bound
  is `max(0, 2 g_{n-1} - 1 - iota)^2/4 - K < 0`.
  Under rescaling the bound is `-2 omega_bar^2 - omega_bar^4` (approached as
  `g~_{n-1} -> 0`) when `omega_bar^2 >= 1/(2+iota)`, else
  `a^2/(sigma^2 (2+iota)) - 2 omega_bar^2 - omega_bar^4`.
- **Best Q.** `lambda_min(cQ)/sigma - (2+iota)||P(cQ)||^2 = c l/sigma - c^2 (2+iota) p^2`
  is maximised over the scale `c` in closed form, at `c* = l/(2 sigma (2+iota) p^2)`,
  giving `r/(4 sigma^2 (2+iota)) - K` with the scale-free ratio
  `r = lambda_min(Q)^2/||P||^2`. The direction is searched by Adam over a
  trace-normalised Cholesky factor `L = diag(exp d)(I + strictly-lower B)`,
  ascending `log r`, from a few deterministic starts (`I` and diagonal `Q`s from
  the natural state scaling); the best iterate is kept, so the best-`Q` margin is
  never below the one at `Q = I`.
"""

from ._best_q import best_observer_q as best_observer_q
from ._conditions import CONDITION_NAMES as CONDITION_NAMES
from ._conditions import lyapunov_solve as lyapunov_solve
from ._conditions import margins as margins
from ._conditions import margins_of as margins_of
from ._lemma3 import constant_C as constant_C
from ._lemma3 import settling_time_bound as settling_time_bound
from ._lemma3 import ultimate_bound as ultimate_bound
from ._report import Certificate as Certificate
from ._report import certify as certify
