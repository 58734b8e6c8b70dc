"""Theorem 1 of the paper as a checkable certificate.

Theorem 1 gives *sufficient* conditions on β (Eq. 22) for the error system
(Eqs. 20-21) to be stable. They are not necessary: a design can be stable
while they fail. The exact verdict is :func:`scanvib.analysis.stability.is_stable` (the
closed-loop poles). This module evaluates the conditions honestly.

The error system (derived here; Eqs. 15, 18, 20, 21 with signs rebuilt)
-----------------------------------------------------------------------
x = [x̃̇_t, x̃̈_t]ᵀ (m/s, m/s²). With F(s) = 1/(Ts+1)², the filter states are
z = [z₁, z₂, z₃, z₄]ᵀ with z₁ = T² F x̃_s (= (Ts/(Ts+1))² X̃_s/s²) and
z_{k+1} = ż_k, so that z₃ = ∫w dt = T q₂ and z₄ = w = q₁ − q₂ (Eq. 11).
V_td = [v_td, v̇_td, v̈_td]ᵀ. From Eqs. (1), (5), (11), (12) (Appendices A, B)::

    ẋ = A x + B (u̇ + βu) + C z + D V_td                                   (15)
    ż = A_z z + B_z x + D_z V_td                                          (16)

    A   = [[0, 1], [−β c_t/m_t, −(β + c_t/m_t − α)]]      B = [[0], [b_t/m_t]]
    C   = [[0, 0, 0, 0],
           [αA₁, αA₂, α(A₃ − β c_t/m_t), α(A₄ − β − c_t/m_t)]]
    D   = [[0, 0, 0], [−β c_t/m_t, α − β − c_t/m_t, −1]]
    A_z = companion of s⁴ + A₄s³ + A₃s² + A₂s + A₁ (Eq. 14; docs/model.md, section 7)
    B_z = [[0, 0], [0, 0], [0, 0], [0, −1]]     D_z = [[0, 0, 0]]*3 + [[0, −1, 0]]

With Eq. (17), B(u̇ + βu) = −[[0, 0], [β², 2β]] x (Eq. 18), and with
x_β = diag(1, 1/β) x::

    ẋ_β = A_β x_β + β B_β x_β + β⁻¹ C z + β⁻¹ D V_td                       (20)
    ż   = A_z z + β B_z x_β + D_z V_td                                     (21)
    A_β = [[0, 0], [−c_t/m_t, α − c_t/m_t]],   B_β = [[0, 1], [−1, −3]]

``tests/test_theorem1.py`` checks that [[A_β + βB_β in x-coordinates, C],
[B_z, A_z]] has exactly the closed-loop poles and that its trajectories equal
x and z computed from a simulation of the loop.

The conditions (Eqs. 22-23)
---------------------------
P_x B_β + B_βᵀ P_x = −Q_β and P_z A_z + A_zᵀ P_z = −Q_z (SciPy), then::

    ρ̄11 = 2‖P_x A_β‖, ρ̄1 = 2‖P_x P_xᵀ‖, ρ̄2 = ‖CᵀC‖, ρ̄4 = ‖DᵀD‖,
    ρ̄5 = ‖B_zᵀB_z‖, ρ̄6 = 2‖P_z P_zᵀ‖, ρ̄8 = ‖D_zᵀD_z‖, ρ̄14 = ρ̄4 + ρ̄8
    ρ̄12 = λmin[Q_β] − β⁻¹ρ̄11 − 2β⁻²ρ̄1 − ρ̄5 > 0
    ρ̄13 = λmin[Q_z] − ρ̄2 − ρ̄6 > 0

Readings chosen where the paper is ambiguous
--------------------------------------------
1. ‖·‖ is the spectral norm (largest singular value); λmin is the smallest
   eigenvalue of the symmetric Q.
2. C and D contain β (through β c_t/m_t and β). The paper calls ρ̄2 and ρ̄4
   independent of β; here they are evaluated at the β being tested, so ρ̄13
   depends on β (and grows worse with it).
3. D_z is the matrix on V_td in ż; the paper prints it as C_z in (15)-(16) and
   names it D_z in the proof. B_z acts on x (2 columns); its sign was derived.
4. A_z is the companion matrix of Eq. (14) (docs/model.md, section 7; α in
   A₄), not the printed one, which places α differently.
5. ρ̄12 is used as printed in Theorem 1 (with 2β⁻²ρ̄1). The proof's Eq. (26)
   also shows ρ̄3 and ρ̄7, which Theorem 1 never defines; they are left out.
6. The matrices are those of the paper's loop without feed-forward. The
   feed-forward option changes only the input terms (D), never A_β, B_β, C,
   A_z or B_z, so it does not change ρ̄12 or ρ̄13.
7. The smallest β is searched on a geometric grid over the range and refined
   by bisection between the last failing and first passing grid points; it is
   the first crossing on that grid, not a proof that all larger β pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanvib.analysis.stability import a_z, error_dynamics, gs_coefficients
from scanvib.config.params import Config
from scanvib.errors import ParameterError

__all__ = [
    "BETA_SEARCH_LIMITS",
    "DEFAULT_BETA_RANGE",
    "READINGS",
    "WEIGHT_LIMITS",
    "ErrorSystem",
    "Theorem1Result",
    "check_beta_range",
    "check_weight",
    "error_system",
    "residual_floor",
    "solve_lyapunov",
    "theorem1",
]

#: Default β search range for the smallest β satisfying Eq. (22), in 1/s.
DEFAULT_BETA_RANGE = (0.1, 1.0e5)

READINGS = (
    "‖·‖ is the spectral norm; λmin the smallest eigenvalue of the symmetric Q.",
    "C and D contain β; ρ̄2 and ρ̄4 are evaluated at the β being tested (the paper "
    "calls them independent of β).",
    "D_z is the matrix on V_td = [v_td, v̇_td, v̈_td] in ż (printed as C_z in Eqs. 15-16); "
    "B_z acts on x; signs derived.",
    "A_z is the companion matrix of Eq. (14) (docs/model.md), not the printed one.",
    "ρ̄12 as printed in Theorem 1 (2β⁻²ρ̄1); ρ̄3, ρ̄7 of Eq. (26) are undefined and left out.",
    "Matrices of the paper's loop without feed-forward (it changes only D).",
    "Smallest β: first crossing on a geometric grid, refined by bisection.",
)


@dataclass(frozen=True)
class ErrorSystem:
    """Matrices of the error system, Eqs. (15)-(16), (18) and (20)-(21).

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        Eq. (15): ẋ = A x + B(u̇ + βu) + C z + D V_td (shapes 2×2, 2×1, 2×4, 2×3).
    A_closed : numpy.ndarray
        Eq. (18): ẋ = A_closed x + C z + D V_td with Eq. (17) substituted.
    A_z, B_z, D_z : numpy.ndarray
        Eq. (16): ż = A_z z + B_z x + D_z V_td (shapes 4×4, 4×2, 4×3).
    A_beta, B_beta : numpy.ndarray
        Eq. (21), for x_β = diag(1, 1/β) x.
    beta : float
        The β the matrices were built for, in 1/s.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    A_closed: np.ndarray
    A_z: np.ndarray
    B_z: np.ndarray
    D_z: np.ndarray
    A_beta: np.ndarray
    B_beta: np.ndarray
    beta: float

    def joint_matrix(self) -> np.ndarray:
        """The 6×6 matrix of (x, z) with Eq. (17) closed: [[A_closed, C], [B_z, A_z]]."""
        return np.block([[self.A_closed, self.C], [self.B_z, self.A_z]])


def error_system(config: Config) -> ErrorSystem:
    """Build the error system of this design (see the module docstring)."""
    p, c = config.plant, config.controller
    bt, ct, alpha, beta = p.bt_mt, p.ct_mt, c.alpha, c.beta
    a = gs_coefficients(config)
    A = np.array([[0.0, 1.0], [-beta * ct, -(beta + ct - alpha)]])  # Eq. (15)
    B = np.array([[0.0], [bt]])  # Eq. (15)
    C = np.zeros((2, 4))
    C[1] = [
        alpha * a["A1"],
        alpha * a["A2"],
        alpha * (a["A3"] - beta * ct),
        alpha * (a["A4"] - beta - ct),
    ]  # Eq. (15)
    D = np.array([[0.0, 0.0, 0.0], [-beta * ct, alpha - beta - ct, -1.0]])  # Eq. (15)
    # Eq. (17): u̇ + βu = −(m_t/b_t)(β² x₁ + 2β x₂)  →  Eq. (18)
    A_closed = A + B @ (-np.array([[beta**2, 2.0 * beta]]) / bt)
    B_z = np.zeros((4, 2))
    B_z[3, 1] = -1.0  # Eq. (16): z₄' = … − x̃̈_t − v̇_td
    D_z = np.zeros((4, 3))
    D_z[3, 1] = -1.0
    A_beta, B_beta = error_dynamics(config)
    return ErrorSystem(A, B, C, D, A_closed, a_z(config), B_z, D_z, A_beta, B_beta, beta)


#: Eigenvalue range of a Lyapunov weight: Eq. (22) squares P, which scales with Q.
WEIGHT_LIMITS = (1e-100, 1e100)
#: Range of the β search, 1/s: Eq. (22) divides by β², and the error system
#: holds β² (the controller's own range is only β > 0).
BETA_SEARCH_LIMITS = (1e-6, 1e9)


def check_weight(Q: Any, n: int, name: str) -> np.ndarray:
    """A validated Lyapunov weight: n×n, finite, symmetric, positive definite.

    Parameters
    ----------
    Q : array_like or None
        The weight; a scalar q means q·I, None the identity.
    n : int
        Its size (2 for Q_β, 4 for Q_z).
    name : str
        The argument's name, for the message (``"Q_beta"``, ``"Q_z"``).

    Raises
    ------
    ParameterError
        Naming ``name`` and what is allowed.

    Examples
    --------
    >>> check_weight(2.0, 2, "Q_beta")
    array([[2., 0.],
           [0., 2.]])
    >>> check_weight(-1.0, 2, "Q_beta")
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: Q_beta has smallest eigenvalue -1; allowed: ... (> 0)
    """
    if Q is None:
        return np.eye(n)
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 0:
        Q = float(Q) * np.eye(n)
    if Q.shape != (n, n):
        raise ParameterError(f"{name} has shape {Q.shape}; allowed: a {n}x{n} matrix")
    if not np.all(np.isfinite(Q)):
        raise ParameterError(f"{name} has non-finite entries; allowed: finite numbers")
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=0.0):
        raise ParameterError(
            f"{name} is not symmetric; allowed: a symmetric positive definite matrix"
        )
    eig = np.linalg.eigvalsh(Q)
    lam = float(np.min(eig))
    if not lam > 0.0:
        raise ParameterError(
            f"{name} has smallest eigenvalue {lam:g}; allowed: a positive definite matrix (> 0)"
        )
    lo, hi = WEIGHT_LIMITS
    if not (lo <= lam and float(np.max(eig)) <= hi):
        raise ParameterError(
            f"{name} has eigenvalues {lam:g} .. {float(np.max(eig)):g}; allowed: from {lo:g} to "
            f"{hi:g} (the Lyapunov solution scales with the weight and its square must stay a "
            "finite, non-zero number)"
        )
    return Q


def solve_lyapunov(M: np.ndarray, Q: np.ndarray, refine: int = 4) -> tuple[np.ndarray, float]:
    """Solve P M + Mᵀ P = −Q (Eq. 23) with SciPy, plus iterative refinement.

    A_z is badly scaled (its last row reaches (k_s/m_s)/T²), so the first
    Bartels-Stewart solution can carry a relative residual near 1e-8. Each
    refinement step computes R = P M + Mᵀ P + Q in extended precision
    (``numpy.longdouble``) and solves the same equation for the correction
    with ``solve_continuous_lyapunov``; it stops when R no longer shrinks.

    Returns
    -------
    P : numpy.ndarray
        The solution (symmetric; positive definite iff M is Hurwitz).
    residual : float
        ‖P M + Mᵀ P + Q‖_F / ‖Q‖_F of the returned P, in float64.
    """

    def resid(P: np.ndarray) -> np.ndarray:
        Pl = P.astype(np.longdouble)
        return (Pl @ M + M.T @ Pl + Q).astype(float)

    from scipy.linalg import solve_continuous_lyapunov  # lazy: ~0.3 s of start-up

    P = solve_continuous_lyapunov(M.T, -Q)  # solves Mᵀ P + P M = −Q
    P = 0.5 * (P + P.T)
    R = resid(P)
    for _ in range(refine):
        P_new = P + solve_continuous_lyapunov(M.T, -R)
        P_new = 0.5 * (P_new + P_new.T)
        R_new = resid(P_new)
        if not np.linalg.norm(R_new) < np.linalg.norm(R):
            break
        P, R = P_new, R_new
    residual = float(np.linalg.norm(P @ M + M.T @ P + Q) / np.linalg.norm(Q))
    return P, residual


def residual_floor(M: np.ndarray, P: np.ndarray, Q: np.ndarray) -> float:
    """Rounding floor of the relative residual: ε‖|P||M| + |Mᵀ||P|‖_F / ‖Q‖_F.

    No float64 P can be verified below roughly this level; it is ~1e-10 for
    the paper's design and grows like 1/T⁴ for a fast estimator.
    """
    eps = np.finfo(float).eps
    big = np.abs(P) @ np.abs(M) + np.abs(M.T) @ np.abs(P)
    return float(eps * np.linalg.norm(big) / np.linalg.norm(Q))


def _norm(M: np.ndarray) -> float:
    return float(np.linalg.norm(M, 2))


@dataclass(frozen=True)
class Theorem1Result:
    """Theorem 1 evaluated for one design.

    Attributes
    ----------
    beta : float
        β of the design, in 1/s.
    constants : dict
        ρ̄1, ρ̄2, ρ̄4, ρ̄5, ρ̄6, ρ̄8, ρ̄11, ρ̄14 and the condition values ρ̄12, ρ̄13.
    holds : bool
        Both conditions of Eq. (22) hold (sufficient for stability, not necessary).
    P_x, P_z : numpy.ndarray
        Solutions of Eq. (23).
    residuals : dict
        Relative residuals of the two Lyapunov equations.
    residual_floors : dict
        Their float64 rounding floors (:func:`residual_floor`).
    positive_definite : dict
        Whether P_x and P_z are positive definite.
    minimal_beta : float or None
        Smallest β in ``beta_range`` satisfying both conditions, or None.
    beta_range : tuple of float
        The search range, in 1/s.
    best_over_scale : dict
        The largest ρ̄12 (at this β) and ρ̄13 reachable by scaling Q_β and Q_z by
        any q > 0 (the conditions are quadratic in q).
    """

    beta: float
    constants: dict[str, float]
    holds: bool
    P_x: np.ndarray
    P_z: np.ndarray
    residuals: dict[str, float]
    residual_floors: dict[str, float]
    positive_definite: dict[str, bool]
    minimal_beta: float | None
    beta_range: tuple[float, float]
    best_over_scale: dict[str, float]
    readings: tuple[str, ...] = field(default=READINGS)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        k = self.constants
        return {
            "kind": "sufficient conditions (not necessary); the exact answer is the poles",
            "conditions": {
                "rho12 = lambda_min(Q_beta) - rho11/beta - 2*rho1/beta^2 - rho5 > 0": {
                    "value": k["rho12"],
                    "holds": k["rho12"] > 0.0,
                },
                "rho13 = lambda_min(Q_z) - rho2 - rho6 > 0": {
                    "value": k["rho13"],
                    "holds": k["rho13"] > 0.0,
                },
            },
            "holds": self.holds,
            "beta": self.beta,
            "constants": dict(k),
            "lyapunov_residuals": dict(self.residuals),
            "lyapunov_residual_floors": dict(self.residual_floors),
            "positive_definite": dict(self.positive_definite),
            "minimal_beta": self.minimal_beta,
            "beta_search_range": list(self.beta_range),
            "best_over_scale_of_Q": dict(self.best_over_scale),
            "readings": list(self.readings),
        }


def _constants(
    sys: ErrorSystem, P_x: np.ndarray, P_z: np.ndarray, Q_beta: np.ndarray, Q_z: np.ndarray
) -> dict[str, float]:
    beta = sys.beta
    rho = {
        "rho1": 2.0 * _norm(P_x @ P_x.T),  # Eq. (22)
        "rho2": _norm(sys.C.T @ sys.C),
        "rho4": _norm(sys.D.T @ sys.D),
        "rho5": _norm(sys.B_z.T @ sys.B_z),
        "rho6": 2.0 * _norm(P_z @ P_z.T),
        "rho8": _norm(sys.D_z.T @ sys.D_z),
        "rho11": 2.0 * _norm(P_x @ sys.A_beta),
    }
    rho["rho14"] = rho["rho4"] + rho["rho8"]
    lam_b = float(np.min(np.linalg.eigvalsh(Q_beta)))
    lam_z = float(np.min(np.linalg.eigvalsh(Q_z)))
    rho["rho12"] = lam_b - rho["rho11"] / beta - 2.0 * rho["rho1"] / beta**2 - rho["rho5"]
    rho["rho13"] = lam_z - rho["rho2"] - rho["rho6"]
    rho["lambda_min_Q_beta"], rho["lambda_min_Q_z"] = lam_b, lam_z
    return rho


def _passes(rho: dict[str, float]) -> bool:
    return rho["rho12"] > 0.0 and rho["rho13"] > 0.0


def check_beta_range(beta_range: tuple[float, float]) -> tuple[float, float]:
    """The β search range (start, stop) in 1/s, checked against :data:`BETA_SEARCH_LIMITS`.

    Raises
    ------
    ParameterError
        Unless ``1e-6 <= start < stop <= 1e9``, both finite.

    Examples
    --------
    >>> check_beta_range((1, 1000))
    (1.0, 1000.0)
    """
    try:
        lo, hi = (float(v) for v in beta_range)
    except (TypeError, ValueError):
        raise ParameterError(
            f"theorem1 beta range = {beta_range!r} is invalid; allowed: (start, stop), two "
            "numbers in 1/s"
        ) from None
    low, high = BETA_SEARCH_LIMITS
    if not (math.isfinite(lo) and math.isfinite(hi) and low <= lo < hi <= high):
        raise ParameterError(
            f"theorem1 beta range = {lo!r}:{hi!r} is invalid; allowed: {low:g} <= start < stop "
            f"<= {high:g} (1/s)"
        )
    return lo, hi


def theorem1(
    config: Config,
    Q_beta: Any = None,
    Q_z: Any = None,
    beta_range: tuple[float, float] = DEFAULT_BETA_RANGE,
    n_search: int = 241,
) -> Theorem1Result:
    """Evaluate Theorem 1 (Eqs. 22-23) for a design.

    Parameters
    ----------
    config : Config
        The design; β, α, T and the plant ratios are read from it.
    Q_beta, Q_z : array_like, optional
        Symmetric positive definite weights (2×2 and 4×4; a scalar means that
        multiple of I). Default: identity.
    beta_range : (float, float)
        Search range for the smallest β satisfying Eq. (22), in 1/s.
    n_search : int
        Number of geometric grid points of the search.

    Returns
    -------
    Theorem1Result

    Raises
    ------
    ParameterError
        For an invalid weight or search range.
    """
    lo, hi = check_beta_range(beta_range)
    Q_beta = check_weight(Q_beta, 2, "Q_beta")
    Q_z = check_weight(Q_z, 4, "Q_z")
    sys = error_system(config)
    P_x, res_x = solve_lyapunov(sys.B_beta, Q_beta)
    P_z, res_z = solve_lyapunov(sys.A_z, Q_z)
    pd = {
        "P_x": bool(np.min(np.linalg.eigvalsh(P_x)) > 0.0),
        "P_z": bool(np.min(np.linalg.eigvalsh(P_z)) > 0.0),
    }
    floors = {
        "P_x": residual_floor(sys.B_beta, P_x, Q_beta),
        "P_z": residual_floor(sys.A_z, P_z, Q_z),
    }
    rho = _constants(sys, P_x, P_z, Q_beta, Q_z)

    def rho_at(beta: float) -> dict[str, float]:
        return _constants(
            error_system(config.with_values("controller", beta=beta)), P_x, P_z, Q_beta, Q_z
        )

    minimal = None
    if all(pd.values()):
        grid = np.geomspace(lo, hi, max(2, int(n_search)))
        ok = [_passes(rho_at(float(b))) for b in grid]
        if any(ok):
            k = ok.index(True)
            if k == 0:
                minimal = float(grid[0])
            else:
                a, b = float(grid[k - 1]), float(grid[k])
                for _ in range(60):
                    mid = math.sqrt(a * b)
                    a, b = (a, mid) if _passes(rho_at(mid)) else (mid, b)
                minimal = b

    # Q → qQ scales P linearly: ρ̄12(q) = q(λ_b − ρ̄11/β) − q²·2ρ̄1/β² − ρ̄5,
    # ρ̄13(q) = q λ_z − q² ρ̄6 − ρ̄2. Their maxima over q > 0:
    lin12 = rho["lambda_min_Q_beta"] - rho["rho11"] / sys.beta
    quad12 = 2.0 * rho["rho1"] / sys.beta**2
    best12 = (max(lin12, 0.0) ** 2 / (4.0 * quad12) if quad12 > 0 else math.inf) - rho["rho5"]
    quad13 = 4.0 * rho["rho6"]
    best13 = (rho["lambda_min_Q_z"] ** 2 / quad13 if quad13 > 0 else math.inf) - rho["rho2"]
    return Theorem1Result(
        beta=sys.beta,
        constants=rho,
        holds=all(pd.values()) and _passes(rho),
        P_x=P_x,
        P_z=P_z,
        residuals={"P_x": res_x, "P_z": res_z},
        residual_floors=floors,
        positive_definite=pd,
        minimal_beta=minimal,
        beta_range=(lo, hi),
        best_over_scale={"rho12": best12, "rho13": best13},
    )
