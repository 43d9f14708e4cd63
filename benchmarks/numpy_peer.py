"""An independent numpy + scipy re-expression of the ehsjax closed loops.

This module writes the same closed loops as `ehsjax` - the EHS plant of Section 5
(eq. (73)) under the PID, the full-state model-based command-filtered backstepping
(BSC) and the proposed observer-based RBFNN controller - in plain numpy/Python
floats, with no jax at all, and integrates them with `scipy.integrate.solve_ivp`.
It exists for two reasons:

- a cross-check: the equations are typed in a second time, from the paper's
  structure and the documented choices of ehsjax (regularised odd power, signed
  square root, theta projection, virtual-control limits, `g_floor`), so a test can
  compare the two right-hand sides at random states (`tests/test_numpy_peer.py`);
- a speed baseline: `benchmarks/sweep.py` times this peer against the batched
  ehsjax sweep.

Parameters are taken from ehsjax objects only through their public records
(`plant.parameters()`, `controller.gains()`, and the RBF bases converted to numpy,
see `peer_parameters`), so both sides use identical numbers.

Flat state layout (`state_layout(name)`), always starting with the plant's
physical state `x = (pos [m], v [m/s], P1 [Pa], P2 [Pa])`:

- `pid`:      `x(4), integral(1)`
- `bsc`:      `x(4), chi(n-1), zeta(n)`
- `proposed`: `x(4), xhat(n), eps_hat(n), theta_hat(n), chi(n-1), zeta(n)`

(`proposed-limited` is the proposed law with finite `vlimit`; it uses the
`proposed` layout and code.)
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

PLANT_NAMES = ("L", "A1", "A2", "m", "b1", "b2", "b3", "Fext", "beta", "V10", "V20", "kt", "Ps", "Pt", "Ct",
               "dp_lam", "x0", "v0", "P10", "P20")
PAPER_REFERENCE = {"offset": 0.25, "sines": [{"amplitude": 0.2, "frequency_hz": 0.5, "phase": 0.0}]}


# ---- the two smooth stand-ins (as in the ehsjax core) -----------------------------------
def odd_power(z: float, iota: float, eps: float) -> float:
    """`sign(z)|z|^iota`, regularised: `z (z^2 + eps^2)^((iota - 1)/2)`."""
    return z * math.exp(0.5 * (iota - 1.0) * math.log(z * z + eps * eps))


def signed_sqrt(dp: float, dp_lam: float) -> float:
    """`sign(dp) sqrt|dp|` with a laminar region: `dp (dp^2 + dp_lam^2)^(-1/4)`."""
    return dp / math.sqrt(math.sqrt(dp * dp + dp_lam * dp_lam))


# ---- reference --------------------------------------------------------------------
def reference(t: float, ref: dict) -> tuple[float, float]:
    """`(x1d, x1d')` of `offset + sum a sin(2 pi f t + phase)`."""
    x, dx = ref["offset"], 0.0
    for s in ref["sines"]:
        w = 2.0 * math.pi * s["frequency_hz"]
        arg = w * t + s["phase"]
        x += s["amplitude"] * math.sin(arg)
        dx += s["amplitude"] * w * math.cos(arg)
    return x, dx


# ---- the plant (73) -----------------------------------------------------------------
def volumes(p: dict, pos: float) -> tuple[float, float]:
    return p["V10"] + p["A1"] * pos, p["V20"] + p["A2"] * (p["L"] - pos)


def orifice(p: dict, P1: float, P2: float, u_sign: float) -> tuple[float, float]:
    """`(R1, R2)`: supply->1 and 2->tank for `u >= 0`, else 1->tank and supply->2."""
    if u_sign >= 0:
        return signed_sqrt(p["Ps"] - P1, p["dp_lam"]), signed_sqrt(P2 - p["Pt"], p["dp_lam"])
    return signed_sqrt(P1 - p["Pt"], p["dp_lam"]), signed_sqrt(p["Ps"] - P2, p["dp_lam"])


def plant_rhs(p: dict, x, u: float) -> list[float]:
    """`(x', v', P1', P2')` of the valve-controlled single-rod cylinder."""
    pos, v, P1, P2 = x[0], x[1], x[2], x[3]
    V1, V2 = volumes(p, pos)
    R1, R2 = orifice(p, P1, P2, u)
    Q1 = p["kt"] * u * R1
    Q2 = p["kt"] * u * R2
    qL = p["Ct"] * (P1 - P2)
    force = p["A1"] * P1 - p["A2"] * P2
    dv = (force - p["b1"] * v - p["b2"] * math.tanh(p["b3"] * v) - p["Fext"]) / p["m"]
    dP1 = p["beta"] / V1 * (Q1 - p["A1"] * v - qL)
    dP2 = p["beta"] / V2 * (-Q2 + p["A2"] * v + qL)
    return [v, dv, dP1, dP2]


def g3(p: dict, pos: float, P1: float, P2: float, u_sign: float) -> float:
    """Input gain of the force state `x3 = A1 P1 - A2 P2`."""
    V1, V2 = volumes(p, pos)
    R1, R2 = orifice(p, P1, P2, u_sign)
    return (p["A1"] / V1 * R1 + p["A2"] / V2 * R2) * p["beta"] * p["kt"]


def g3_nominal(p: dict, pos: float) -> float:
    """`g3` at `P1 = P2 = (Ps + Pt)/2`, the value an output-feedback law may know."""
    Pn = 0.5 * (p["Ps"] + p["Pt"])
    return g3(p, pos, Pn, Pn, 1.0)


def strict_feedback(p: dict, x) -> list[float]:
    return [x[0], x[1], p["A1"] * x[2] - p["A2"] * x[3]]


def true_drift(p: dict, x) -> list[float]:
    """`f_k + d_k` of the strict-feedback form: what the full-state BSC cancels."""
    pos, v, P1, P2 = x[0], x[1], x[2], x[3]
    V1, V2 = volumes(p, pos)
    qL = p["Ct"] * (P1 - P2)
    f2 = (-p["b1"] * v - p["b2"] * math.tanh(p["b3"] * v)) / p["m"]
    f3 = -(p["A1"] ** 2 / V1 + p["A2"] ** 2 / V2) * p["beta"] * v
    d2 = -p["Fext"] / p["m"]
    d3 = -(p["A1"] / V1 + p["A2"] / V2) * p["beta"] * qL
    return [0.0, f2 + d2, f3 + d3]


# ---- command-filtered finite-time backstepping (Section 4, (8), (37), (38)) --------
def backstepping(xs, x1d, dx1d, drift, g, g_last, chi, zeta, c: dict):
    """One evaluation of the recursion for n steps.

    Step k: `s_k = x_k - x_{k,c}` (`x_{1,c} = x1d`), `z_k = s_k - zeta_k`,
    `N_k = -drift_k + xdot_{k,c} - kappa_k s_k - eta_k z_k^iota - g_{k-1} s_{k-1}`;
    `alpha_k = N_k / g_k` is the virtual control for k < n (limited to `vlimit_k`
    before the filter `tau chi' = alpha_lim - chi`), and `u = N_n / g_last(N_n)`.
    Compensation: `zeta_k' = -kappa_k zeta_k + g_k (chi_k - alpha_k) + g_k zeta_{k+1}
    - g_{k-1} zeta_{k-1}` (terms that do not exist at the ends dropped).

    Returns `(u, chi_dot, zeta_dot, z)`.
    """
    n = len(xs)
    kappa, eta, iota, z_eps, tau, vlim = c["kappa"], c["eta"], c["iota"], c["z_eps"], c["tau"], c["vlimit"]
    s, z, alpha, chi_dot = [0.0] * n, [0.0] * n, [0.0] * (n - 1), [0.0] * (n - 1)
    u = 0.0
    for k in range(n):
        if k == 0:
            s[k] = xs[0] - x1d
            cdot = dx1d
        else:
            s[k] = xs[k] - chi[k - 1]
            cdot = chi_dot[k - 1]
        z[k] = s[k] - zeta[k]
        numer = -drift[k] + cdot - kappa[k] * s[k] - eta[k] * odd_power(z[k], iota, z_eps[k])
        if k > 0:
            numer -= g[k - 1] * s[k - 1]
        if k < n - 1:
            alpha[k] = numer / g[k]
            a_lim = min(max(alpha[k], -vlim[k]), vlim[k])
            chi_dot[k] = (a_lim - chi[k]) / tau[k]
        else:
            u = numer / g_last(numer)
    zeta_dot = [0.0] * n
    for k in range(n):
        zd = -kappa[k] * zeta[k]
        if k < n - 1:
            zd += g[k] * (chi[k] - alpha[k]) + g[k] * zeta[k + 1]
        if k > 0:
            zd -= g[k - 1] * zeta[k - 1]
        zeta_dot[k] = zd
    return u, chi_dot, zeta_dot, z


# ---- parameters ---------------------------------------------------------------------
def _vector(gains: dict, name: str, n: int, first: int = 1) -> list[float]:
    return [float(gains[f"{name}{k}"]) for k in range(first, first + n)]


def _iota(value) -> float:
    if isinstance(value, str):
        p, q = value.split("/")
        return int(p) / int(q)
    return float(value)


def numpy_bases(bases) -> list:
    """ehsjax `GaussianRBF`s (or None) -> `(inputs, centres (d, N), widths (N,))` in numpy."""
    out = []
    for b in bases:
        if b is None:
            out.append(None)
        else:
            out.append((tuple(int(i) for i in b.inputs), np.array(b.centres, dtype=np.float64),
                        np.array(b.widths, dtype=np.float64)))
    return out


def peer_parameters(plant, controller, reference_obj=None, bases=None) -> tuple[dict, dict]:
    """`(plant_params, gains)` for this module from ehsjax objects.

    `gains` is `controller.gains()` plus, for the proposed controller, `bases` (numpy,
    from the controller's own `bases` unless given) and
    `project_theta` (a static field, not a gain); the reference under `reference`.
    """
    plant_params = {k: float(v) for k, v in plant.parameters().items()}
    gains = dict(controller.gains())
    if controller.name == "proposed":
        if bases is None:
            bases = controller.bases
        gains["bases"] = numpy_bases(bases)
        if getattr(controller, "adaptive_law", "norm") != "norm":
            raise ValueError("the numpy peer implements the norm-estimation law only")
        gains["project_theta"] = bool(getattr(controller, "project_theta", True))
    gains["reference"] = PAPER_REFERENCE if reference_obj is None else reference_obj.to_dict()
    return plant_params, gains


def _family(controller_name: str) -> str:
    if controller_name.startswith("proposed"):
        return "proposed"
    if controller_name in ("pid", "bsc"):
        return controller_name
    raise ValueError(f"unknown controller {controller_name!r}")


def prepare(gains: dict, controller_name: str) -> dict:
    """Gains dict (as from `controller.gains()`) -> vectors per the paper's step index."""
    fam = _family(controller_name)
    c = {"family": fam, "reference": gains.get("reference", PAPER_REFERENCE)}
    if fam == "pid":
        c.update(Kp=float(gains["Kp"]), Ki=float(gains["Ki"]), Kd=float(gains["Kd"]), n=3)
        return c
    n = sum(1 for k in gains if k.startswith("kappa") and k[5:].isdigit())
    c["n"] = n
    c["kappa"] = _vector(gains, "kappa", n)
    c["eta"] = _vector(gains, "eta", n)
    c["z_eps"] = _vector(gains, "z_eps", n)
    c["tau"] = _vector(gains, "tau", n - 1, first=2)  # filters of x_{k+1,c}: named from 2
    c["vlimit"] = _vector(gains, "vlimit", n - 1, first=2)
    c["iota"] = _iota(gains["iota"])
    if fam == "bsc":
        c["g_floor"] = float(gains["g_floor"])
        return c
    c["gamma"] = _vector(gains, "gamma", n)
    c["lam"] = _vector(gains, "lambda", n)
    c["theta0"] = _vector(gains, "theta0", n)
    c["omega"] = _vector(gains, "omega", n)
    l_coeff = _vector(gains, "l_coeff", n)
    delta, sigma = float(gains["delta"]), float(gains["sigma"])
    c["obs_gain"] = [l_coeff[k] * delta ** (k + 1) / sigma for k in range(n)]  # l_k(delta)/sigma
    c["bases"] = gains["bases"]
    c["project_theta"] = bool(gains.get("project_theta", True))
    return c


def state_layout(controller_name: str, n: int = 3) -> list[tuple[str, int]]:
    """Names and sizes of the blocks of the flat state vector, in order."""
    fam = _family(controller_name)
    if fam == "pid":
        return [("x", 4), ("integral", 1)]
    if fam == "bsc":
        return [("x", 4), ("chi", n - 1), ("zeta", n)]
    return [("x", 4), ("xhat", n), ("eps_hat", n), ("theta", n), ("chi", n - 1), ("zeta", n)]


def state_scale(plant, controller, reference_obj, controller_name: str) -> np.ndarray:
    """The natural size of every state in this module's layout (`state_layout`), from
    the ehsjax objects' own `plant.state_scale()` and `controller.state_scale(plant,
    reference)`: the same `S` the ehsjax loops integrate `y / S` with, so a peer given
    `atol = rtol * state_scale(...)` tests its error as ehsjax's `rtol = atol` does."""
    xs = [float(v) for v in np.asarray(plant.state_scale(), dtype=np.float64).ravel()]
    s = controller.state_scale(plant, reference_obj)
    fam = _family(controller_name)

    def flat(a):
        return [float(v) for v in np.asarray(a, dtype=np.float64).ravel()]

    if fam == "pid":
        blocks = [s["integral"]]
    elif fam == "bsc":
        blocks = [s["chi"], s["zeta"]]
    else:
        blocks = [s["ndso"].xhat, s["ndso"].eps_hat, s["theta"], s["chi"], s["zeta"]]
    return np.array(xs + [v for b in blocks for v in flat(b)])


def initial_state(plant_params: dict, gains: dict, controller_name: str) -> np.ndarray:
    """ehsjax's initial states: plant `(x0, v0, P10, P20)`; PID integral 0; BSC
    `chi = zeta = 0`; proposed `xhat = (y0, 0, ..)`, `eps_hat = -omega xhat` (so
    `phi_hat = 0`), `theta_hat = theta0`, `chi = zeta = 0`."""
    p = plant_params
    c = prepare(gains, controller_name)
    x = [p["x0"], p["v0"], p["P10"], p["P20"]]
    n = c["n"]
    if c["family"] == "pid":
        return np.array(x + [0.0])
    if c["family"] == "bsc":
        return np.array(x + [0.0] * (n - 1) + [0.0] * n)
    xhat = [strict_feedback(p, x)[0]] + [0.0] * (n - 1)
    eps_hat = [-c["omega"][k] * xhat[k] for k in range(n)]
    return np.array(x + xhat + eps_hat + list(c["theta0"]) + [0.0] * (n - 1) + [0.0] * n)


# ---- the closed loops ---------------------------------------------------------------
def _rbf_phi_sq(basis, v) -> float:
    """`phi^T phi` of the Gaussian basis (12): `phi_j = exp(-|v - c_j|^2 / (2 mu_j)^2)`."""
    if basis is None:
        return 0.0
    inputs, centres, widths = basis
    d2 = np.zeros(centres.shape[1])
    for row, i in enumerate(inputs):
        diff = v[i] - centres[row]
        d2 += diff * diff
    phi = np.exp(-d2 / (2.0 * widths) ** 2)
    return float(phi @ phi)


def _rhs_pid(t, y, p, c):
    x = y[:4]
    x1d, dx1d = reference(t, c["reference"])
    e = x1d - x[0]
    de = dx1d - x[1]
    u = c["Kp"] * e + c["Ki"] * y[4] + c["Kd"] * de
    return plant_rhs(p, x, u) + [e], u


def _rhs_bsc(t, y, p, c):
    n = c["n"]
    x = y[:4]
    chi, zeta = y[4:4 + n - 1], y[4 + n - 1:4 + 2 * n - 1]
    xs = strict_feedback(p, x)
    x1d, dx1d = reference(t, c["reference"])
    drift = true_drift(p, x)
    g = [1.0, 1.0 / p["m"], g3(p, x[0], x[2], x[3], 1.0)]
    g_neg = g3(p, x[0], x[2], x[3], -1.0)
    floor = c["g_floor"] * g3_nominal(p, xs[0])

    def g_last(numer):
        # sign(u) = sign(numer) as g3 > 0; floored where the true g3 approaches zero
        return max(g[-1] if numer >= 0 else g_neg, floor)

    u, chi_dot, zeta_dot, _ = backstepping(xs, x1d, dx1d, drift, g, g_last, chi, zeta, c)
    return plant_rhs(p, x, u) + chi_dot + zeta_dot, u


def _rhs_proposed(t, y, p, c):
    n = c["n"]
    x = y[:4]
    o = 4
    xhat = y[o:o + n]
    eps_hat = y[o + n:o + 2 * n]
    theta = y[o + 2 * n:o + 3 * n]
    chi = y[o + 3 * n:o + 4 * n - 1]
    zeta = y[o + 4 * n - 1:o + 5 * n - 1]
    y_out = strict_feedback(p, x)[0]  # the measured output y = x1
    v = [y_out] + [float(xhat[k]) for k in range(1, n)]  # network inputs (y, xhat_2..xhat_n)
    x1d, dx1d = reference(t, c["reference"])
    g = [1.0, 1.0 / p["m"], g3_nominal(p, y_out)]  # the known g_k
    omega, L = c["omega"], c["obs_gain"]
    phisq = [_rbf_phi_sq(b, v) for b in c["bases"]]
    pp = [0.5 * theta[k] * phisq[k] for k in range(n)]  # norm-estimation positive part
    innov = y_out - xhat[0]
    ph = [eps_hat[k] + omega[k] * xhat[k] for k in range(n)]  # phi_hat (22)
    drift = [pp[k] + L[k] * innov + ph[k] for k in range(n)]
    u, chi_dot, zeta_dot, z = backstepping(v, x1d, dx1d, drift, g, lambda numer: g[-1], chi, zeta, c)
    # NDSO (18), (21)
    nxt = [float(xhat[k]) for k in range(1, n)] + [u]
    drive = [g[k] * nxt[k] for k in range(n)]
    dxhat = [pp[k] + drive[k] + L[k] * innov + ph[k] for k in range(n)]
    deps = [-omega[k] * (pp[k] + drive[k] + eps_hat[k] + omega[k] * xhat[k]) for k in range(n)]
    # adaptive laws (42), (49), (57), projected to theta_hat >= 0
    dtheta = []
    for k in range(n):
        r = 0.5 * c["gamma"][k] * z[k] * phisq[k] - c["lam"][k] * theta[k]
        if c["project_theta"] and theta[k] <= 0 and r < 0:
            r = 0.0
        dtheta.append(r)
    return plant_rhs(p, x, u) + dxhat + deps + dtheta + chi_dot + zeta_dot, u


_RHS = {"pid": _rhs_pid, "bsc": _rhs_bsc, "proposed": _rhs_proposed}


def rhs_prepared(t, y, plant_params: dict, prepared: dict) -> np.ndarray:
    """Closed-loop vector field with gains already `prepare`d (the fast path)."""
    dy, _ = _RHS[prepared["family"]](t, y, plant_params, prepared)
    return np.array(dy, dtype=np.float64)


def rhs(t, y, plant_params: dict, gains: dict, controller_name: str) -> np.ndarray:
    """Closed-loop vector field `dy/dt` on the flat state `y` (see `state_layout`)."""
    return rhs_prepared(float(t), np.asarray(y, dtype=np.float64), plant_params, prepare(gains, controller_name))


def control(t, y, plant_params: dict, gains: dict, controller_name: str) -> float:
    """The control input `u` at `(t, y)`."""
    c = prepare(gains, controller_name)
    return float(_RHS[c["family"]](float(t), np.asarray(y, dtype=np.float64), plant_params, c)[1])


# ---- simulation -----------------------------------------------------------------------
def simulate_numpy(controller_name: str, plant_params: dict, gains: dict, t1: float, rtol: float = 1e-10,
                   atol: float = 1e-12, method: str = "DOP853", t_eval=None, max_step: float = np.inf):
    """Integrate the closed loop on `[0, t1]` with `scipy.integrate.solve_ivp`.

    `t_eval` defaults to the ehsjax metric grid (1e-4 s). Returns a dict with `t`,
    `y` (states x time), `error` (`x1 - x1d` on `t`), `success`, `message`, `nfev`,
    `wall_s`, and the solver settings.
    """
    c = prepare(gains, controller_name)
    y0 = initial_state(plant_params, gains, controller_name)
    if t_eval is None:
        t_eval = np.linspace(0.0, t1, int(round(t1 / 1e-4)) + 1)
    fn = _RHS[c["family"]]

    def f(t, y):
        return fn(t, y, plant_params, c)[0]

    start = time.perf_counter()
    sol = solve_ivp(f, (0.0, float(t1)), y0, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
                    max_step=max_step)
    wall = time.perf_counter() - start
    x1d = np.array([reference(t, c["reference"])[0] for t in sol.t])
    return {
        "t": sol.t,
        "y": sol.y,
        "error": sol.y[0] - x1d,
        "success": bool(sol.success),
        "message": sol.message,
        "nfev": int(sol.nfev),
        "wall_s": wall,
        "solver": {"library": "scipy.integrate.solve_ivp", "method": method, "rtol": rtol, "atol": atol},
    }
