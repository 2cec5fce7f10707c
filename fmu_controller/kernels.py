"""Backstepping kernels K, L (on the triangle 0 <= y <= x <= 1) and Phi (on [0, 1]).

The transformation (``eq_bactr``)::

    sigma = Z - int_0^x K(x,y) Z(y) dy - int_0^x L(x,y) Y(y) dy - Phi(x) X

maps the Riemann form of a mode (:mod:`fmu_controller.riemann`) to the target
system ``sigma_t = Sigma sigma_x + Omega(x) sigma``, ``sigma(1) = 0``,
``X' = E1 X + Sigma sigma(0)``, ``E1 = -diag(delta)``, if (``eq_kernel``)::

    Sigma K_x + K_y Sigma = K Gzz(y) + L Gyz(y) - Omega(x) K - F14(x,y)
                            + int_y^x K(x,s) F14(s,y) + L(x,s) F24(s,y) ds
    Sigma L_x - L_y Sigma = K Gzy(y) + L Gyy(y) - Omega(x) L - F15(x,y)
                            + int_y^x K(x,s) F15(s,y) + L(x,s) F25(s,y) ds
    Sigma Phi' = Phi A - F13 - Omega Phi + L(x,0) Sigma D + int_0^x K F13 + L F23 dy

with ``Sigma L(x,x) + L(x,x) Sigma = -Gzy(x)``,
``Sigma K(x,x) - K(x,x) Sigma = -Gzz(x) + Omega(x)``,
``K(x,0) Sigma - L(x,0) Sigma C = Phi(x) Sigma`` and
``Phi(0) = Sigma^-1 (-diag(delta) - A)`` (the paper's ``eq_ker`` has ``-n pi``
in entry (3,2); the correct value is ``-n pi / L``). The derivation is in
``docs/kernels.md``; labels such as ``eq_bactr`` are the paper's equation labels
(``docs/model.md``, which also lists the corrections in section 3).

Numerical method
----------------
A marching semi-Lagrangian scheme in x: every entry ``K_ij`` (``L_ij``) is
carried along its characteristic ``dx : dy = lambda_i : lambda_j``
(``lambda_i : -lambda_j``) from the previous x-level (cubic Lagrange
interpolation at the foot) or from the boundary it meets inside the step
(``y = 0`` for ``K_ij``, ``j > i``; the diagonal for ``L``), with the
trapezoidal rule (Heun predictor, two corrections) for the right-hand side.
The Volterra terms are trapezoidal sums on the level; ``Phi`` is integrated by
the trapezoidal rule. Rows are coupled only through ``Omega K`` with rows below,
so all rows march together.

The entries ``K_ij``, ``j < i``, whose diagonal datum and ``y = 0`` datum
disagree at the origin (``K_21`` and ``K_32``) jump by a constant ``J_ij``
across their own characteristic through the origin, ``y = (lambda_j/lambda_i) x``
(constant because ``Gzz`` has a zero diagonal, so the jump does not feed
itself). The solver writes ``K_ij = Kc_ij + J_ij H(y - (lambda_j/lambda_i) x)``
with a continuous ``Kc``; the Heaviside part enters the other equations as a
known discontinuous source, which is integrated exactly over the part of each
characteristic step that lies above the line, and as exact (Gauss) integrals in
the Volterra terms. What remains are kinks on the three lines
``y = (lambda_j/lambda_i) x``, ``j < i``: values on them are carried as extra
"line nodes", interpolation never crosses a line and a step that crosses one
is split there. The gains and the L2 residual converge at second order
(``tests/test_kernels.py``, ``docs/kernels.md``).
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmu_controller.cache import cached_arrays, default_cache_dir
from fmu_controller.kernel_common import (Jump, KernelResidualsBase, KernelSolutionBase, centred_differences,
                                          interior_nodes_away, jumps_from_array, jumps_to_array, kernel_cache_key,
                                          max_abs, target_coupling)
from fmu_controller.riemann import RiemannModel
from fmu_common.parameters import ParameterError, PlateParameters, check_mode, check_positive

__all__ = [
    "SOLVER_VERSION",
    "StateFeedbackDesign",
    "Jump",
    "KernelResiduals",
    "KernelSolution",
    "FeedbackGains",
    "solve_kernels",
    "kernel_residuals",
    "feedback_gains",
    "default_cache_dir",
]

#: Bumped whenever the discretization changes; part of the cache key.
SOLVER_VERSION = "sl-cubic-heun-1"

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(8)


@dataclass(frozen=True)
class StateFeedbackDesign:
    """Design of the state feedback: the assigned decay rates of ``X``.

    Parameters
    ----------
    delta : tuple of 3 floats
        ``(delta1, delta2, delta3)``, each finite and > 0. The closed loop has
        ``X' = -diag(delta) X`` once the target state ``sigma`` has vanished
        (``t >= sqrt(eps)``), so ``x_i(t) ~ exp(-delta_i t)``.
    """

    delta: tuple[float, float, float] = (5.0, 5.0, 5.0)

    def __post_init__(self) -> None:
        try:
            vals = tuple(self.delta)
        except TypeError as exc:
            raise ParameterError(f"delta = {self.delta!r} must be a sequence of 3 numbers") from exc
        if len(vals) != 3:
            raise ParameterError(f"delta = {self.delta!r} must have exactly 3 entries (delta1, delta2, delta3)")
        out = [check_positive(f"delta{i}", v, f"it is the assigned decay rate of x{i} (E1 = -diag(delta) "
                                              "must be Hurwitz)") for i, v in enumerate(vals, start=1)]
        object.__setattr__(self, "delta", tuple(out))


@dataclass(frozen=True)
class KernelResiduals(KernelResidualsBase):
    """Residuals of the kernel equations, computed from the solution alone.

    PDE residuals use centred differences on the grid and trapezoidal
    quadrature (the Heaviside parts exactly), at interior points whose stencil
    stays at least two cells away from the lines ``y = (lambda_j/lambda_i) x``
    where the kernels jump or have kinks. Every value is a maximum of absolute
    values; ``scale`` is the largest kernel entry, for relative statements.
    ``pde_max`` is the largest of ``pde_K``, ``pde_L``, ``ode_Phi``; ``bc_max``
    of the boundary-condition and ``omega_definition`` residuals.
    """

    _PDE_FIELDS = ("pde_K", "pde_L", "ode_Phi")
    _BC_FIELDS = ("bc_L_diagonal", "bc_K_diagonal", "bc_y0", "bc_Phi0", "omega_definition")

    pde_K: float
    pde_L: float
    ode_Phi: float
    pde_rms: float
    bc_L_diagonal: float
    bc_K_diagonal: float
    bc_y0: float
    bc_Phi0: float
    omega_definition: float
    jumps_measured: tuple[float, ...]
    jumps_predicted: tuple[float, ...]
    scale: float


@dataclass(frozen=True)
class KernelSolution(KernelSolutionBase):
    """Kernels of one mode on the grid ``x_m = m/N``.

    Attributes
    ----------
    params, n, design :
        What the kernels were computed for.
    x : ndarray (N+1,)
        Grid in x and in y (the same nodes).
    Kc : ndarray (N+1, N+1, 3, 3)
        Continuous part of ``K``: ``K(x_m, y_k) = Kc[m, k] + sum of jumps``.
        Entries with ``k > m`` (outside the triangle) are NaN.
    K, L : ndarray (N+1, N+1, 3, 3)
        The kernels at the nodes (a node exactly on a jump line takes the
        value below the line); NaN outside the triangle.
    Phi : ndarray (N+1, 3, 3)
    Omega : ndarray (N+1, 3, 3)
        Strictly upper triangular target coupling ``omega_ij(x)``.
    jumps : tuple of Jump
        Jumps of ``K_ij`` (``i > j``) across ``y = slope x``; ``value`` is
        ``K_ij`` above the line minus below.
    gain_K, gain_L : ndarray (N+1, 3, 3)
        ``K(1, y_k)``, ``L(1, y_k)``; ``gain_Kc`` is the continuous part.
    gain_Phi : ndarray (3, 3)
    residuals : KernelResiduals
    solve_s : float
        Wall time of the solve (without the residual evaluation).
    """

    design: StateFeedbackDesign
    Kc: np.ndarray
    L: np.ndarray
    Phi: np.ndarray
    residuals: KernelResiduals
    K: np.ndarray = field(repr=False)

    @property
    def N(self) -> int:
        """Grid cells."""
        return self.x.size - 1

    @property
    def gain_K(self) -> np.ndarray:
        return self.K[-1]

    @property
    def gain_Kc(self) -> np.ndarray:
        return self.Kc[-1]

    @property
    def gain_L(self) -> np.ndarray:
        return self.L[-1]

    @property
    def gain_Phi(self) -> np.ndarray:
        return self.Phi[-1]

    def gains(self) -> "FeedbackGains":
        """The part the control law needs (``x = 1``)."""
        return FeedbackGains(
            params=self.params, n=self.n, design=self.design, y=self.x.copy(),
            Kc=self.Kc[-1].copy(), L=self.L[-1].copy(), Phi=self.Phi[-1].copy(), jumps=self.jumps,
            solve_s=self.solve_s, kernel_residual=self.residuals.pde_max, from_cache=False,
        )


@dataclass(frozen=True)
class FeedbackGains:
    """``K(1, .)``, ``L(1, .)``, ``Phi(1)`` of one mode (what :mod:`state_feedback` needs).

    ``K(1, y) = Kc(y) + sum_jumps J H(y - slope)``: ``Kc`` is continuous and
    piecewise smooth on the nodes ``y``; the jumps sit at ``y = slope``.
    """

    params: PlateParameters
    n: int
    design: StateFeedbackDesign
    y: np.ndarray
    Kc: np.ndarray
    L: np.ndarray
    Phi: np.ndarray
    jumps: tuple[Jump, ...]
    solve_s: float
    kernel_residual: float
    from_cache: bool = False

    @property
    def dx(self) -> float:
        return 1.0 / (self.y.size - 1)

    def K_at(self, y: np.ndarray) -> np.ndarray:
        """``K(1, y)`` at arbitrary points (linear interpolation of ``Kc`` plus jumps)."""
        y = np.asarray(y, dtype=float)
        out = np.empty(y.shape + (3, 3))
        for i in range(3):
            for j in range(3):
                out[..., i, j] = np.interp(y, self.y, self.Kc[:, i, j])
        for jp in self.jumps:
            out[..., jp.i, jp.j] += jp.value * (y > jp.slope)
        return out

    def L_at(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, dtype=float)
        out = np.empty(y.shape + (3, 3))
        for i in range(3):
            for j in range(3):
                out[..., i, j] = np.interp(y, self.y, self.L[:, i, j])
        return out


# --------------------------------------------------------------------------- helpers
def _validate(params: PlateParameters, n: object, design: StateFeedbackDesign, dx: float) -> tuple[int, int]:
    """Checked ``(n, N)`` with ``N = ceil(1/dx)``; warns when the Riemann weights make the kernels inaccurate."""
    if not isinstance(params, PlateParameters):
        raise ParameterError(f"params = {params!r} must be a PlateParameters instance")
    if not isinstance(design, StateFeedbackDesign):
        raise ParameterError(f"design = {design!r} must be a StateFeedbackDesign instance")
    n = check_mode(n)
    try:
        dxf = float(dx)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"dx = {dx!r} is not a number") from exc
    if not (math.isfinite(dxf) and 0.0 < dxf <= 0.25):
        raise ParameterError(f"dx = {dx!r} must be finite and in (0, 0.25] (at least 4 cells on [0, 1])")
    N = int(math.ceil(1.0 / dxf - 1e-9))
    if params.riemann_weight_max > 1e6:
        warnings.warn(
            f"Riemann weight exp(sqrt(eps) c1bar) = {params.riemann_weight_max:.3g} at x = 1: the "
            "kernels (and the gains) span that many orders of magnitude and lose accuracy "
            "(docs/model.md, section 2.3)", RuntimeWarning, stacklevel=3)
    return n, N


def _lagrange_points(pos: np.ndarray, vals: np.ndarray, t: np.ndarray, E: np.ndarray, npt: int = 4) -> np.ndarray:
    """Lagrange interpolation on sorted nodes ``pos`` with ``vals[node, entry, q]``.

    Point ``r`` (position ``t[r]``) belongs to entry ``E[r]``; the ``npt``
    consecutive nodes around it are used (fewer if there are fewer).
    """
    npt = min(npt, pos.size)
    i0 = np.clip(np.searchsorted(pos, t) - npt // 2, 0, pos.size - npt)
    idx = i0[:, None] + np.arange(npt)[None, :]
    P = pos[idx]
    out = np.zeros((t.size, vals.shape[-1]))
    for q in range(npt):
        w = np.ones_like(t)
        for l in range(npt):
            if l != q:
                w = w * (t - P[:, l]) / (P[:, q] - P[:, l])
        out += w[:, None] * vals[idx[:, q], E]
    return out


def _segments(m: int, walls: np.ndarray):
    """Split level m at the lines ``walls`` (units of h): node positions and sources per segment.

    Each segment runs from one wall (or the end node 0) to the next (or the
    end node m). Its nodes are its two bounding nodes (a line node or an end
    grid node) and the grid nodes inside that keep half a cell from a line,
    so interpolation never crosses a line and stays well conditioned.
    Returns a list of ``(lo, hi, pos, src)`` where ``src >= 0`` is a grid
    index and ``src < 0`` encodes line ``-src - 1``.
    """
    order = np.argsort(walls)
    bounds = [(0.0, 0)] + [(float(walls[l]), -int(l) - 1) for l in order] + [(float(m), m)]
    segs = []
    for (lo, slo), (hi, shi) in zip(bounds[:-1], bounds[1:]):
        g = np.arange(m + 1)
        clo = 0.5 if slo < 0 else 0.0
        chi = 0.5 if shi < 0 else 0.0
        inner = g[(g > lo + clo) & (g < hi - chi)] if hi > lo else g[:0]
        pos = np.concatenate([[lo], inner.astype(float), [hi]]) if hi > lo else np.array([lo])
        src = np.concatenate([[slo], inner, [shi]]) if hi > lo else np.array([slo])
        segs.append((lo, hi, pos, src))
    return segs


def _segment_gather(Vg: np.ndarray, Vl: np.ndarray, segs: list, t: np.ndarray) -> np.ndarray:
    """Interpolate level data at feet ``t[r, e]`` without ever interpolating across a line.

    ``Vg[k, e, q]`` are the grid values of level m (k = 0..m) of entry ``e``,
    ``Vl[l, e, q]`` the values on the lines; ``segs`` from :func:`_segments`.
    """
    m = Vg.shape[0] - 1
    shp = t.shape
    if m == 0:
        return np.broadcast_to(Vg[0], shp + Vg.shape[-1:]).copy()
    tf = np.clip(t, 0.0, float(m)).ravel()
    E = np.broadcast_to(np.arange(shp[1])[None, :], shp).ravel()
    out = np.empty((tf.size, Vg.shape[-1]))
    done = np.zeros(tf.size, bool)
    for lo, hi, pos, src in segs:
        sel = (~done) & (tf >= lo) & (tf <= hi)
        if not np.any(sel):
            continue
        vals = np.where((src >= 0)[:, None, None], Vg[np.maximum(src, 0)], Vl[np.maximum(-src - 1, 0)])
        out[sel] = _lagrange_points(pos, vals, tf[sel], E[sel])
        done |= sel
    return out.reshape(shp + Vg.shape[-1:])


class _WallValues:
    """Values on the lines of a function that is continuous there (kinked): ``(n_lines, ...)``.

    One-sided cubic extrapolation from the larger neighbouring segment (its
    grid nodes only). Not transported from step to step, so it cannot amplify.
    The weights depend on the level only and are built once per level.
    """

    def __init__(self, m: int, walls: np.ndarray, segs: list | None = None) -> None:
        self.m = m
        self.nl = walls.size
        self.W = np.zeros((walls.size, m + 1))
        if m == 0:
            self.W[:, 0] = 1.0
            return
        segs = _segments(m, walls) if segs is None else segs
        for l in range(walls.size):
            best = None
            for lo, hi, pos, src in segs:
                if -l - 1 in src:
                    g = src[src >= 0]
                    if best is None or g.size > best[1].size:
                        best = (lo == walls[l], g)
            left_is_wall, g = best
            g = g[:4] if left_is_wall else g[-4:]
            if g.size == 0:       # lines closer than a cell to each other and to the ends (first steps)
                g = np.unique(np.clip(np.arange(int(walls[l]) - 1, int(walls[l]) + 3), 0, m))
            for q in range(g.size):
                w = 1.0
                for r in range(g.size):
                    if r != q:
                        w *= (walls[l] - g[r]) / (g[q] - g[r])
                self.W[l, g[q]] += w

    def __call__(self, Vg: np.ndarray) -> np.ndarray:
        return (self.W @ Vg.reshape(self.m + 1, -1)).reshape((self.nl,) + Vg.shape[1:])


def _kink_crossings(phi0: list, phi1: list, valid: np.ndarray):
    """Parameters ``tau`` in (0, 1) where a step crosses each line (1 where it does not)."""
    taus = []
    for p0, p1 in zip(phi0, phi1):
        cross = valid & ((p0 > 0.0) != (p1 > 0.0)) & (np.abs(p1) > 1e-14) & (np.abs(p0) > 1e-14)
        with np.errstate(divide="ignore", invalid="ignore"):
            taus.append(np.where(cross, p0 / (p0 - p1), 1.0))
    return np.array(taus)


class _SplitTrapezoid:
    """``int_0^1 R dt`` by the trapezoidal rule split at the kinks ``tau[l]`` (values ``Rc[l]``).

    ``R`` is continuous but kinked where the step crosses a line; one
    trapezoid across the kink would leave an O(h^2) error that differs from
    node to node. Non-crossings carry ``tau = 1`` (zero length). The ordering
    is fixed per step, the values change with the corrector sweeps.
    """

    def __init__(self, tau: np.ndarray) -> None:
        self.n = tau.shape[0]
        if self.n:
            self.order = np.argsort(tau, axis=0)
            T = np.take_along_axis(tau, self.order, axis=0)
            t = np.concatenate([np.zeros((1,) + T.shape[1:]), T, np.ones((1,) + T.shape[1:])])
            self.dt = t[1:] - t[:-1]

    def __call__(self, R0: np.ndarray, R1: np.ndarray, Rc: np.ndarray) -> np.ndarray:
        if self.n == 0:
            return 0.5 * (R0 + R1)
        V = np.take_along_axis(Rc, self.order, axis=0)
        v = np.concatenate([R0[None], V, R1[None]])
        return 0.5 * np.sum(self.dt * (v[1:] + v[:-1]), axis=0)


def _crossing_fraction(phi0, phi1):
    """For ``int_0^1 H(phi(t)) c(t) dt`` with linear ``phi`` and ``c``: returns ``(length, midpoint)``.

    The integral is then ``length * (c0 + midpoint * (c1 - c0))``, exact.
    """
    above0 = phi0 > 0.0
    above1 = phi1 > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(above0 != above1, phi0 / (phi0 - phi1), 0.0)
    ta = np.where(above0 & above1, 0.0, np.where(above1, tau, 0.0))
    tb = np.where(above0 & above1, 1.0, np.where(above1, 1.0, np.where(above0, tau, 0.0)))
    return tb - ta, 0.5 * (ta + tb)


class _Setup:
    """Coefficients on the grid, shared by the solver and the residual check."""

    def __init__(self, model: RiemannModel, N: int) -> None:
        self.model = model
        self.N = N
        self.h = 1.0 / N
        x = np.linspace(0.0, 1.0, N + 1)
        self.x = x
        self.lam = model.lam.copy()
        self.Sig = model.Sigma
        self.Sinv = np.diag(1.0 / self.lam)
        self.Gzz, self.Gzy = model.Gzz(x), model.Gzy(x)
        self.Gyz, self.Gyy = model.Gyz(x), model.Gyy(x)
        self.F13, self.F23 = model.F13(x), model.F23(x)
        XX, YY = np.meshgrid(x, x, indexing="ij")
        tri = (np.arange(N + 1)[:, None] >= np.arange(N + 1)[None, :])[..., None, None]
        self.tri = tri[..., 0, 0]
        self.F14full, self.F15full = model.F14(XX, YY), model.F15(XX, YY)
        self.F24full, self.F25full = model.F24(XX, YY), model.F25(XX, YY)
        self.F14 = np.where(tri, self.F14full, 0.0)
        self.F15 = np.where(tri, self.F15full, 0.0)
        self.F24 = np.where(tri, self.F24full, 0.0)
        self.F25 = np.where(tri, self.F25full, 0.0)
        lam = self.lam
        self.lsum = lam[:, None] + lam[None, :]
        self.ldif = lam[:, None] - lam[None, :]
        self.Ldiag = -self.Gzy / self.lsum                    # L(x,x)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.Kdiag = np.where(np.tril(np.ones((3, 3)), -1).astype(bool), -self.Gzz / self.ldif, 0.0)
        self.SigD = self.Sig @ model.D
        self.SigC = self.Sig @ model.C

    def K_y0(self, Phi: np.ndarray, L0: np.ndarray) -> np.ndarray:
        """``K(x,0)`` from ``K(x,0) Sigma - L(x,0) Sigma C = Phi Sigma``."""
        return (Phi @ self.Sig + L0 @ self.SigC) @ self.Sinv

    def jumps(self, Phi0: np.ndarray) -> tuple[Jump, ...]:
        """Jumps of ``K_ij`` (``i > j``): the diagonal datum minus the ``y = 0`` datum at the origin."""
        K0 = self.K_y0(Phi0, self.Ldiag[0])
        out = []
        for i in range(3):
            for j in range(i):
                J = self.Kdiag[0, i, j] - K0[i, j]
                scale = max(1.0, abs(self.Kdiag[0, i, j]), abs(K0[i, j]))
                if abs(J) > 1e-13 * scale:
                    out.append(Jump(i, j, float(self.lam[j] / self.lam[i]), float(J)))
        return tuple(out)

    def jump_integrals(self, jumps: tuple[Jump, ...]):
        """Heaviside parts of the Volterra terms, exactly (Gauss) on the grid.

        Returns ``JK[a,k] = sum_jumps J e_i (int_{max(y_k, r x_a)}^{x_a} F14(s, y_k) ds)[j, :]``,
        the same ``JL`` with F15, and ``JP[a] = sum J e_i (int_{r x_a}^{x_a} F13(y) dy)[j, :]``.
        """
        N, x, m = self.N, self.x, self.model
        JK = np.zeros((N + 1, N + 1, 3, 3))
        JL = np.zeros_like(JK)
        JP = np.zeros((N + 1, 3, 3))
        XX, YY = np.meshgrid(x, x, indexing="ij")
        for jp in jumps:
            lo = np.maximum(YY, jp.slope * XX)
            half = 0.5 * np.maximum(XX - lo, 0.0)
            s = lo[..., None] + half[..., None] * (1.0 + _GAUSS_X)
            yb = np.broadcast_to(YY[..., None], s.shape)
            w = (half[..., None] * _GAUSS_W)[..., None]
            JK[:, :, jp.i, :] += jp.value * np.sum(w * m.F14(s, yb)[..., jp.j, :], axis=2)
            JL[:, :, jp.i, :] += jp.value * np.sum(w * m.F15(s, yb)[..., jp.j, :], axis=2)
            lo1 = jp.slope * x
            half1 = 0.5 * (x - lo1)
            y1 = lo1[:, None] + half1[:, None] * (1.0 + _GAUSS_X)
            JP[:, jp.i, :] += jp.value * np.sum((half1[:, None] * _GAUSS_W)[..., None] * m.F13(y1)[..., jp.j, :],
                                                axis=1)
        JK *= self.tri[..., None, None]
        JL *= self.tri[..., None, None]
        return JK, JL, JP


# --------------------------------------------------------------------------- the solver
def _volterra_factors(F: np.ndarray, tol: float = 1e-12):
    """Write each entry of ``F[a, k, p, j]`` (all a, k) as ``f[a, p, j] g[k, p, j]`` if it is rank one.

    The Riemann coefficients ``F14..F25`` are products of a function of x and
    a function of y, which turns the Volterra sums into cumulative sums
    (O(N) per level instead of O(N^2)). Returns ``None`` if any entry is not
    separable (then the dense path is used).
    """
    f = np.zeros((F.shape[0], 3, 3))
    g = np.zeros((F.shape[1], 3, 3))
    for p in range(3):
        for j in range(3):
            M = F[:, :, p, j]
            amax = np.max(np.abs(M))
            if amax == 0.0:
                continue
            a, k = np.unravel_index(np.argmax(np.abs(M)), M.shape)
            fa, gk = M[:, k] / M[a, k], M[a, :]
            if np.max(np.abs(M - np.outer(fa, gk))) > tol * amax:
                return None
            f[:, p, j], g[:, p, j] = fa, gk
    return f, g


class _LevelVolterra:
    """Trapezoidal Volterra sums on one x-level, for the K and the L equations at once.

    ``int_{y_k}^{x_m} K(x,s) F(s,y_k) + L(x,s) G(s,y_k) ds`` with ``(F, G)`` =
    ``(F14, F24)`` (K equations) and ``(F15, F25)`` (L equations). When every
    entry of ``F14..F25`` is separable (:func:`_volterra_factors`) the sums are
    cumulative sums; otherwise a dense weighted product.

    Parameters
    ----------
    S : _Setup
    """

    def __init__(self, S: _Setup) -> None:
        N, h = S.N, S.h
        self.h = h
        fac = [_volterra_factors(F) for F in (S.F14full, S.F24full, S.F15full, S.F25full)]
        self.separable = all(x is not None for x in fac)
        if self.separable:
            # f_all[a, src, p, tgt, j], g_all[k, src, p, tgt, j]: src in (K, L) integrands,
            # tgt in (K, L) equations: (K,K) = F14, (L,K) = F24, (K,L) = F15, (L,L) = F25
            f_all = np.zeros((N + 1, 2, 3, 2, 3))
            g_all = np.zeros_like(f_all)
            for (src, tgt), (f, g) in zip([(0, 0), (1, 0), (0, 1), (1, 1)], fac):
                f_all[:, src, :, tgt, :], g_all[:, src, :, tgt, :] = f, g
            self.f_all, self.g_all = f_all, g_all
        else:
            big = np.zeros((N + 1, 2, 3, N + 1, 2, 3))
            big[:, 0, :, :, 0, :] = S.F14.transpose(0, 2, 1, 3)
            big[:, 1, :, :, 0, :] = S.F24.transpose(0, 2, 1, 3)
            big[:, 0, :, :, 1, :] = S.F15.transpose(0, 2, 1, 3)
            big[:, 1, :, :, 1, :] = S.F25.transpose(0, 2, 1, 3)
            Fraw = big.reshape(6 * (N + 1), 6 * (N + 1)).copy()
            wdiag = np.ones((N + 1, N + 1))
            np.fill_diagonal(wdiag, 0.5)
            self.Fraw = Fraw
            self.Fw = Fraw * (h * np.repeat(np.repeat(wdiag, 6, axis=0), 6, axis=1))

    def __call__(self, m: int, Kv: np.ndarray, Lv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sums at the nodes ``k = 0..m`` of level m, for the K and the L equations.

        Parameters
        ----------
        m : int
            The level.
        Kv, Lv : ndarray (m+1, 3, 3)
            ``K(x_m, y_k)``, ``L(x_m, y_k)``.
        """
        h = self.h
        if self.separable:
            f_all, g_all = self.f_all, self.g_all
            V = np.stack([Kv, Lv], axis=2)                                   # (a, i, src, p)
            T = V[:, :, :, :, None, None] * f_all[:m + 1, None]               # (a, i, src, p, tgt, j)
            C = np.cumsum(T[::-1], axis=0)[::-1] - 0.5 * T - 0.5 * T[m][None]  # trapezoid over a >= k
            I = h * np.einsum("kisptj,ksptj->kitj", C, g_all[:m + 1])
            return I[:, :, 0], I[:, :, 1]
        Fw, Fraw = self.Fw, self.Fraw
        n6 = 6 * (m + 1)
        V = np.concatenate([Kv, Lv], axis=2).transpose(1, 0, 2).reshape(3, n6)
        I = (V @ Fw[:n6, :n6]) - V[:, 6 * m:] @ (Fraw[6 * m:n6, :n6] * 0.5 * h)
        I = I.reshape(3, m + 1, 2, 3)
        return I[:, :, 0, :].transpose(1, 0, 2), I[:, :, 1, :].transpose(1, 0, 2)


def _kink_slopes(lam: np.ndarray) -> np.ndarray:
    """Slopes ``lambda_j / lambda_i`` (``j < i``) of the kink lines through the origin, sorted.

    Every ``K_ij``, ``j < i``, is continuous but kinked along its own
    characteristic through the origin (``K_21``, ``K_32`` also jump there;
    that part is in the jumps), and the other kernels are kinked where they
    cross these lines. Lines that coincide (special speed ratios) are merged.
    """
    slopes = []
    for i in range(3):
        for j in range(i):
            sl = lam[j] / lam[i]
            if all(abs(sl - o) > 1e-12 for o in slopes):
                slopes.append(sl)
    return np.array(sorted(slopes))


def _pack(V: np.ndarray, R: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Stack per node ``[value, R, forcing coefficient 1, ...]`` on a new last axis."""
    return np.concatenate([V[..., None], R[..., None], np.moveaxis(C, 0, -1)], axis=-1)


class _StepGeometry:
    """Where the characteristics of one x-step ``x_m -> x_{m+1}`` start, and what they cross.

    The heads are the grid nodes of level ``m+1``, then its line nodes. For
    every head and entry: the start of its characteristic (on level m, on
    ``y = 0`` for ``K_ij``, ``j > i``, or on the diagonal for ``L``), its
    length in t, the level-m data interpolated at the foot (one gather for K
    and L), the crossings of the kink lines (:class:`_SplitTrapezoid`) and the
    part above each jump line (:func:`_crossing_fraction`).

    Parameters
    ----------
    mr : _Marcher
        The march (its level-m data are read).
    m : int
        The level the step starts from.
    """

    def __init__(self, mr: _Marcher, m: int) -> None:
        S, h, slopes = mr.S, mr.S.h, mr.slopes
        m1 = m + 1
        self.m, self.m1, self.ng = m, m1, m1 + 1
        self.x0, self.x1 = m * h, m1 * h
        # heads: the grid nodes of level m1, then the line nodes
        self.kh = np.concatenate([np.arange(self.ng, dtype=float), slopes * m1])[:, None, None]
        self.nH = self.kh.shape[0]
        shp = (self.nH, 3, 3)
        self.grid0 = np.zeros(shp, bool)
        self.grid0[0] = True
        self.diag = np.zeros(shp, bool)
        self.diag[m1] = True
        self._feet_K(mr)
        self._feet_L(mr)
        self._gather(mr)
        Gd = S.model.Gzy(np.where(self.fromdg_L, self.xsL, self.x1))
        # L(x*, x*) exactly
        self.Ldg = -Gd[np.arange(self.nH)[:, None, None], mr.Ia, mr.Ja, mr.Ia, mr.Ja] / S.lsum
        self._crossings(mr)
        self.walls1 = _WallValues(m1, slopes * m1)
        # Gzz, Gzy at the line heads (for their forcing coefficients)
        yl = slopes * self.x1
        self.Gzz_l, self.Gzy_l = S.model.Gzz(yl), S.model.Gzy(yl)

    def _feet_K(self, mr: _Marcher) -> None:
        """K: characteristics ``dx : dy = lam_i : lam_j``; starts on level m or on ``y = 0``."""
        h, lam, kh, x0, rK = mr.S.h, mr.S.lam, self.kh, self.x0, mr.rK
        self.tK = tK = kh - rK
        self.fromy0_K = fromy0_K = (tK < -1e-12) & ~self.grid0        # meets y = 0 inside the step (j > i)
        self.fromlvl_K = ~fromy0_K & ~self.grid0 & ~(self.diag & mr.lower)
        self.dsK = np.where(fromy0_K, kh * h / lam[None, :], h / lam[:, None])
        self.thK = thK = np.where(fromy0_K, 1.0 - kh / rK, 0.0)        # (x* - x_m)/h of the start on y = 0
        self.xsK = np.where(fromy0_K, x0 + thK * h, x0)
        self.ysK = np.where(fromy0_K, 0.0, np.maximum(tK, 0.0) * h)

    def _feet_L(self, mr: _Marcher) -> None:
        """L: characteristics ``dx : dy = lam_i : -lam_j``; starts on level m or on the diagonal."""
        S, h, lam, kh, m, x0, x1 = mr.S, mr.S.h, mr.S.lam, self.kh, self.m, self.x0, self.x1
        self.tL = tL = kh + mr.rK
        self.fromdg_L = fromdg_L = (tL > m + 1e-12) & ~self.diag      # meets the diagonal inside the step
        sL = (x1 - kh * h) / S.lsum
        self.dsL = np.where(fromdg_L, sL, h / lam[:, None])
        self.xsL = xsL = np.where(fromdg_L, x1 - lam[:, None] * sL, x0)
        self.ysL = np.where(fromdg_L, xsL, np.minimum(tL, m) * h)
        self.thL = np.where(fromdg_L, (xsL - x0) / h, 0.0)

    def _gather(self, mr: _Marcher) -> None:
        """Level-m data ``[value, R, C...]`` at the feet of K and L (one gather, 18 entries)."""
        m, m1, nH, nL, nq = self.m, self.m1, self.nH, mr.slopes.size, mr.nq
        SK, SL, LK, LLn = mr.SK, mr.SL, mr.LK, mr.LLn
        segs0 = _segments(m, mr.slopes * m)
        g = _segment_gather(np.concatenate([SK[m, :m1].reshape(m1, 9, nq), SL[m, :m1].reshape(m1, 9, nq)], axis=1),
                            np.concatenate([LK[m].reshape(nL, 9, nq), LLn[m].reshape(nL, 9, nq)], axis=1), segs0,
                            np.concatenate([np.maximum(self.tK, 0.0).reshape(nH, 9),
                                            np.minimum(self.tL, float(m)).reshape(nH, 9)], axis=1))
        self.gK = g[:, :9].reshape(nH, 3, 3, nq)
        self.gL = g[:, 9:].reshape(nH, 3, 3, nq)

    def _crossings(self, mr: _Marcher) -> None:
        """Jump-line fractions and kink-line crossings of every step."""
        slopes, jslopes, x1, h, x0 = mr.slopes, mr.jslopes, self.x1, mr.S.h, self.x0
        xsK, ysK, xsL, ysL = self.xsK, self.ysK, self.xsL, self.ysL
        # Heaviside level sets phi = y - s x (jump lines) at starts and heads
        yh = np.broadcast_to(self.kh * h, (self.nH, 3, 3))
        phiK0 = [ysK - sl * xsK for sl in jslopes]
        phiH = [yh - sl * x1 for sl in jslopes]
        phiL0 = [ysL - sl * xsL for sl in jslopes]
        # crossings of the kink lines inside the step (only for starts on level m: a start on a
        # boundary is next to the origin, where all lines meet)
        self.tauK = tauK = _kink_crossings([ysK - sl * xsK for sl in slopes], [yh - sl * x1 for sl in slopes],
                                           ~self.fromy0_K & self.fromlvl_K)
        self.tauL = tauL = _kink_crossings([ysL - sl * xsL for sl in slopes], [yh - sl * x1 for sl in slopes],
                                           ~self.fromdg_L & ~self.diag)
        self.thcK = (xsK + tauK * (x1 - xsK) - x0) / h     # (x_c - x_m)/h at the crossings
        self.thcL = (xsL + tauL * (x1 - xsL) - x0) / h
        self.splitK, self.splitL = _SplitTrapezoid(tauK), _SplitTrapezoid(tauL)
        self.frK = [_crossing_fraction(a, b) for a, b in zip(phiK0, phiH)]
        self.frL = [_crossing_fraction(a, b) for a, b in zip(phiL0, phiH)]


class _Marcher:
    """The semi-Lagrangian march in x of ``K`` (continuous part), ``L`` and ``Phi``.

    The method is the module docstring's (``docs/kernels.md``, section 2).
    Per node the march stores ``[value, R, C_1..C_nl]``: the value, the
    continuous right-hand side and the coefficients of the Heaviside sources
    of every jump, on the grid nodes (``SK``, ``SL``) and on the line nodes
    of the kink lines (``LK``, ``LLn``).

    Parameters
    ----------
    S : _Setup
    Phi0 : ndarray (3, 3)
        ``Phi(0)``.
    jumps : tuple of Jump
    n_corr : int
        Corrector sweeps per step.
    """

    def __init__(self, S: _Setup, Phi0: np.ndarray, jumps: tuple[Jump, ...], n_corr: int = 2) -> None:
        N, lam = S.N, S.lam
        self.S, self.Phi0, self.jumps, self.n_corr = S, Phi0, jumps, n_corr
        self.JK, self.JL, self.JP = S.jump_integrals(jumps)
        self.nl = len(jumps)
        self.nq = nq = 2 + self.nl                     # stacked per node: value, R, forcing coefficients
        self.Kc = np.full((N + 1, N + 1, 3, 3), np.nan)
        self.L = np.full_like(self.Kc, np.nan)
        self.Phi = np.zeros((N + 1, 3, 3))
        self.SK = np.zeros((N + 1, N + 1, 3, 3, nq))   # [Kc, RK, CK_1..] on the grid
        self.SL = np.zeros_like(self.SK)
        self.RP = np.zeros((N + 1, 3, 3))
        self.Om = np.zeros((N + 1, 3, 3))
        # Interpolating across a kink costs O(h) at every crossing, so values ON the kink lines
        # are carried as extra nodes ("line nodes") and no interpolation stencil crosses a line.
        self.slopes = _kink_slopes(lam)
        nL = self.slopes.size
        self.LK = np.zeros((N + 1, nL, 3, 3, nq))      # line nodes, same stacking
        self.LLn = np.zeros_like(self.LK)
        self.volterra = _LevelVolterra(S)
        self.rK = lam[None, :] / lam[:, None]          # |dy/dx| along the characteristics of K_ij and L_ij
        self.lower = np.tril(np.ones((3, 3), bool), -1)
        self.jump_sub = np.zeros((3, 3))
        for jp in jumps:
            self.jump_sub[jp.i, jp.j] += jp.value
        self.jslopes = np.array([jp.slope for jp in jumps])
        self.Ia, self.Ja = np.arange(3)[None, :, None], np.arange(3)[None, None, :]

    def forcing(self, Gzz_y: np.ndarray, Gzy_y: np.ndarray, Om_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients of the Heaviside sources at points with the given ``Gzz(y)``, ``Gzy(y)``.

        Jump (p, q) adds J Gzz(y)[q, :] to row p of the K equations, J Gzy(y)[q, :] to row p of
        the L equations (from K Gzz, K Gzy), and -J omega_ip(x) to K_iq, i < p (from Omega K).
        """
        ck = np.zeros((self.nl, Gzz_y.shape[0], 3, 3))
        cl = np.zeros_like(ck)
        for l, jp in enumerate(self.jumps):
            ck[l, :, jp.i, :] = jp.value * Gzz_y[:, jp.j, :]
            cl[l, :, jp.i, :] = jp.value * Gzy_y[:, jp.j, :]
            for i in range(jp.i):
                ck[l, :, i, jp.j] -= jp.value * Om_m[i, jp.i]
        return ck, cl

    def rhs(self, m: int, Kv: np.ndarray, Lv: np.ndarray, Ph: np.ndarray):
        """Continuous right-hand sides on grid level m (nodes 0..m) and the forcing coefficients.

        Returns
        -------
        Rk, Rl : ndarray (m+1, 3, 3)
            Right-hand sides of the K and L equations.
        Rp : ndarray (3, 3)
            Right-hand side of ``Sigma Phi' = ...``.
        ck, cl : ndarray (nl, m+1, 3, 3)
            Heaviside forcing coefficients (:meth:`forcing`).
        Om_m : ndarray (3, 3)
            ``Omega(x_m)``.
        """
        S, h, JK, JL, JP = self.S, self.S.h, self.JK, self.JL, self.JP
        ks = np.arange(m + 1)
        Om_m = target_coupling(S.ldif, Kv[m], S.Gzz[m], "upper")
        IK, IL = self.volterra(m, Kv, Lv)
        Rk = Kv @ S.Gzz[ks] + Lv @ S.Gyz[ks] - np.einsum("ip,kpj->kij", Om_m, Kv) - S.F14[m, ks] + IK + JK[m, ks]
        Rl = Kv @ S.Gzy[ks] + Lv @ S.Gyy[ks] - np.einsum("ip,kpj->kij", Om_m, Lv) - S.F15[m, ks] + IL + JL[m, ks]
        wy = np.full(m + 1, h)
        wy[[0, m]] *= 0.5
        if m == 0:
            wy[:] = 0.0
        Ix = np.einsum("k,kip,kpj->ij", wy, Kv, S.F13[ks]) + np.einsum("k,kip,kpj->ij", wy, Lv, S.F23[ks])
        Rp = Ph @ S.model.A - S.F13[m] - Om_m @ Ph + Lv[0] @ S.SigD + Ix + JP[m]
        ck, cl = self.forcing(S.Gzz[ks], S.Gzy[ks], Om_m)
        return Rk, Rl, Rp, ck, cl, Om_m

    def start(self) -> None:
        """Level 0 (the origin): ``Phi(0)``, ``L(0,0)``, ``K(0,0)`` from the y = 0 condition."""
        S, Phi0, Kc, L, Phi = self.S, self.Phi0, self.Kc, self.L, self.Phi
        Phi[0] = Phi0
        L[0, 0] = S.Ldiag[0]
        Kc[0, 0] = S.K_y0(Phi0, S.Ldiag[0])
        Rk, Rl, Rp, ck, cl, self.Om[0] = self.rhs(0, Kc[0, :1], L[0, :1], Phi[0])
        self.SK[0, :1], self.SL[0, :1], self.RP[0] = _pack(Kc[0, :1], Rk, ck), _pack(L[0, :1], Rl, cl), Rp
        self.LK[0] = self.SK[0, 0][None]
        self.LLn[0] = self.SL[0, 0][None]

    def _head_L(self, G: _StepGeometry, RLh: np.ndarray, CLh: np.ndarray) -> np.ndarray:
        """``L`` at the heads by the trapezoidal rule along the characteristics (one sweep)."""
        m, m1, ng, thL = G.m, G.m1, G.ng, G.thL
        SL = self.SL
        Rs = np.where(G.fromdg_L, (1 - thL) * SL[m, m, ..., 1] + thL * RLh[m1], G.gL[..., 1])
        Vs = np.where(G.fromdg_L, G.Ldg, G.gL[..., 0])
        Rc = (1 - G.thcL) * self.LLn[m][:, None, :, :, 1] + G.thcL * RLh[ng:][:, None]
        Rc = np.where(G.tauL < 1.0, Rc, RLh[None])
        Lh = Vs + G.dsL * G.splitL(Rs, RLh, Rc)
        for l in range(self.nl):
            c0 = np.where(G.fromdg_L, (1 - thL) * SL[m, m, ..., 2 + l] + thL * CLh[l, m1], G.gL[..., 2 + l])
            Lh = Lh + G.dsL * G.frL[l][0] * (c0 + G.frL[l][1] * (CLh[l] - c0))
        Lh[m1] = self.S.Ldiag[m1]
        return Lh

    def _y0_datum(self, G: _StepGeometry, Ky0: np.ndarray) -> np.ndarray:
        """``K`` on ``y = 0`` between the levels, at the starts of the characteristics that begin there.

        Cubic in x through levels m-2..m+1 (linear at the start); a linear one
        would leave O(h^2) errors that vary from node to node.
        """
        m, thK, Kc = G.m, G.thK, self.Kc
        if m >= 2:
            nodes = (-2.0, -1.0, 0.0, 1.0)
            vals = (Kc[m - 2, 0], Kc[m - 1, 0], Kc[m, 0], Ky0)
            Vy0 = 0.0
            for q, vq in enumerate(vals):
                w = 1.0
                for r_, nr in enumerate(nodes):
                    if r_ != q:
                        w = w * (thK - nr) / (nodes[q] - nr)
                Vy0 = Vy0 + w * vq
        else:
            Vy0 = (1 - thK) * Kc[m, 0] + thK * Ky0
        return Vy0

    def _head_K(self, G: _StepGeometry, Ph1: np.ndarray, Lh: np.ndarray,
                RKh: np.ndarray, CKh: np.ndarray) -> np.ndarray:
        """``Kc`` at the heads by the trapezoidal rule along the characteristics (one sweep)."""
        m, m1, ng, thK = G.m, G.m1, G.ng, G.thK
        S, SK = self.S, self.SK
        Ky0 = S.K_y0(Ph1, Lh[0])
        Rs = np.where(G.fromy0_K, (1 - thK) * SK[m, 0, ..., 1] + thK * RKh[0], G.gK[..., 1])
        Vy0 = self._y0_datum(G, Ky0)
        Vs = np.where(G.fromy0_K, Vy0, G.gK[..., 0])
        Rc = (1 - G.thcK) * self.LK[m][:, None, :, :, 1] + G.thcK * RKh[ng:][:, None]
        Rc = np.where(G.tauK < 1.0, Rc, RKh[None])
        Kh = Vs + G.dsK * G.splitK(Rs, RKh, Rc)
        for l in range(self.nl):
            c0 = np.where(G.fromy0_K, (1 - thK) * SK[m, 0, ..., 2 + l] + thK * CKh[l, 0], G.gK[..., 2 + l])
            Kh = Kh + G.dsK * G.frK[l][0] * (c0 + G.frK[l][1] * (CKh[l] - c0))
        Kh[0] = Ky0
        Kh[m1] = np.where(self.lower, S.Kdiag[m1] - self.jump_sub, Kh[m1])
        return Kh

    def step(self, m: int) -> None:
        """Advance from level m to m+1: Heun predictor and ``n_corr`` corrections, then store."""
        G = _StepGeometry(self, m)
        m1, ng, h, S = G.m1, G.ng, self.S.h, self.S
        SK, SL, LK, LLn, RP, Phi = self.SK, self.SL, self.LK, self.LLn, self.RP, self.Phi
        # initial guess of the head level: the level-m data
        guessK = np.concatenate([SK[m, :m1], SK[m, m:m1], LK[m]], axis=0)
        guessL = np.concatenate([SL[m, :m1], SL[m, m:m1], LLn[m]], axis=0)
        RKh, CKh = guessK[..., 1], np.moveaxis(guessK[..., 2:], -1, 0)
        RLh, CLh = guessL[..., 1], np.moveaxis(guessL[..., 2:], -1, 0)
        RPh = RP[m]
        for _ in range(self.n_corr + 1):
            Ph1 = Phi[m] + 0.5 * h * S.Sinv @ (RP[m] + RPh)
            Lh = self._head_L(G, RLh, CLh)
            Kh = self._head_K(G, Ph1, Lh, RKh, CKh)
            # right-hand sides at the head level; on the lines from one side (they are continuous)
            Rk, Rl, RPh, ck, cl, Om1 = self.rhs(m1, Kh[:ng], Lh[:ng], Ph1)
            Rk_l, Rl_l = G.walls1(np.stack([Rk, Rl], axis=1)).transpose(1, 0, 2, 3)
            ck_l, cl_l = self.forcing(G.Gzz_l, G.Gzy_l, Om1)
            RKh = np.concatenate([Rk, Rk_l], axis=0)
            RLh = np.concatenate([Rl, Rl_l], axis=0)
            CKh = np.concatenate([ck, ck_l], axis=1)
            CLh = np.concatenate([cl, cl_l], axis=1)
        self.Kc[m1, :ng], self.L[m1, :ng], Phi[m1], self.Om[m1], RP[m1] = Kh[:ng], Lh[:ng], Ph1, Om1, RPh
        SK[m1, :ng] = _pack(Kh[:ng], RKh[:ng], CKh[:, :ng])
        SL[m1, :ng] = _pack(Lh[:ng], RLh[:ng], CLh[:, :ng])
        LK[m1] = _pack(Kh[ng:], RKh[ng:], CKh[:, ng:])
        LLn[m1] = _pack(Lh[ng:], RLh[ng:], CLh[:, ng:])


def _march(S: _Setup, Phi0: np.ndarray, jumps: tuple[Jump, ...], n_corr: int = 2):
    """March the kernel equations from the origin to ``x = 1``.

    Parameters
    ----------
    S : _Setup
    Phi0 : ndarray (3, 3)
        ``Phi(0) = Sigma^-1 (-diag(delta) - A)``.
    jumps : tuple of Jump
        From :meth:`_Setup.jumps`.
    n_corr : int
        Corrector sweeps per step (2 gives second order).

    Returns
    -------
    Kc, L : ndarray (N+1, N+1, 3, 3)
        Continuous part of K, and L; NaN outside the triangle.
    Phi, Omega : ndarray (N+1, 3, 3)
    """
    mr = _Marcher(S, Phi0, jumps, n_corr)
    mr.start()
    for m in range(S.N):
        mr.step(m)
    return mr.Kc, mr.L, mr.Phi, mr.Om


def _full_K(S: _Setup, Kc: np.ndarray, jumps: tuple[Jump, ...]) -> np.ndarray:
    """``K = Kc + sum_jumps J H(y - slope x)`` on the grid (a node on a line takes the value below)."""
    K = Kc.copy()
    X, Y = np.meshgrid(S.x, S.x, indexing="ij")
    for jp in jumps:
        K[:, :, jp.i, jp.j] += jp.value * (Y > jp.slope * X + 1e-12)
    return K


# --------------------------------------------------------------------------- residuals
def _volterra_terms(S: _Setup, KcZ: np.ndarray, Lz: np.ndarray, jumps: tuple[Jump, ...]):
    """The Volterra terms of the three kernel equations at every node, from the solution.

    Trapezoidal sums over the continuous parts (``KcZ``, ``Lz``: NaN replaced
    by 0) plus the Heaviside parts integrated exactly (:meth:`_Setup.jump_integrals`).

    Returns
    -------
    IK, IL : ndarray (N+1, N+1, 3, 3)
        ``int_y^x K F14 + L F24 ds`` and ``int_y^x K F15 + L F25 ds``.
    IP : ndarray (N+1, 3, 3)
        ``int_0^x K F13 + L F23 dy``.
    """
    N, h = S.N, S.h
    JK, JL, JP = S.jump_integrals(jumps)
    wt = np.tril(np.ones((N + 1, N + 1)))        # wt[a_s, k]: s >= k
    IK = np.zeros((N + 1, N + 1, 3, 3))
    IL = np.zeros_like(IK)
    IP = np.zeros((N + 1, 3, 3))
    for m in range(1, N + 1):
        sl = slice(0, m + 1)
        w = wt[sl, sl].copy() * h
        w[np.arange(m + 1), np.arange(m + 1)] *= 0.5
        w[m, :] *= 0.5
        w[m, m] = 0.0
        Ks, Ls = KcZ[m, sl], Lz[m, sl]
        IK[m, sl] = np.einsum("sk,sip,skpj->kij", w, Ks, S.F14[sl, sl]) + \
            np.einsum("sk,sip,skpj->kij", w, Ls, S.F24[sl, sl])
        IL[m, sl] = np.einsum("sk,sip,skpj->kij", w, Ks, S.F15[sl, sl]) + \
            np.einsum("sk,sip,skpj->kij", w, Ls, S.F25[sl, sl])
        wy = np.full(m + 1, h)
        wy[[0, m]] *= 0.5
        IP[m] = np.einsum("k,kip,kpj->ij", wy, Ks, S.F13[sl]) + np.einsum("k,kip,kpj->ij", wy, Ls, S.F23[sl])
    IK += JK
    IL += JL
    IP += JP
    return IK, IL, IP


def _pde_residuals(S: _Setup, Kn: np.ndarray, Lz: np.ndarray, Omega: np.ndarray, IK: np.ndarray,
                   IL: np.ndarray, _debug: dict | None):
    """Residuals of the K and L equations at interior nodes away from the jump and kink lines.

    ``Kn``, ``Lz`` are the full kernels with NaN replaced by 0. The nodes keep
    2.5 cells from the lines ``y = (lambda_j/lambda_i) x``, ``j < i``
    (:func:`fmu_controller.kernel_common.interior_nodes_away`).
    """
    N, h, lam = S.N, S.h, S.lam
    ks = np.arange(N + 1)
    RK = Kn @ S.Gzz[None, ks] + Lz @ S.Gyz[None, ks] - np.einsum("mip,mkpj->mkij", Omega, Kn) - S.F14 + IK
    RL = Kn @ S.Gzy[None, ks] + Lz @ S.Gyy[None, ks] - np.einsum("mip,mkpj->mkij", Omega, Lz) - S.F15 + IL
    m_i, k_i = interior_nodes_away(N, h, [lam[j] / lam[i] for i in range(3) for j in range(i)], anchor=0.0)
    lam_i = lam[:, None]
    lam_j = lam[None, :]
    Kx, Ky = centred_differences(Kn, m_i, k_i, h)
    Lx, Ly = centred_differences(Lz, m_i, k_i, h)
    resK = lam_i * Kx + Ky * lam_j - RK[m_i, k_i]
    resL = lam_i * Lx - Ly * lam_j - RL[m_i, k_i]
    if _debug is not None:
        _debug.update(m=m_i, k=k_i, resK=resK, resL=resL)
    return resK, resL


def _boundary_residuals(S: _Setup, design: StateFeedbackDesign, Kn: np.ndarray, Lz: np.ndarray,
                        Phi: np.ndarray, Omega: np.ndarray) -> dict[str, np.ndarray]:
    """Residuals of every boundary condition and of the definition of ``Omega`` (arrays).

    Keys: ``bc_L_diagonal``, ``bc_K_diagonal`` (lower triangle and diagonal,
    without the origin, which belongs to both data), ``bc_y0``, ``bc_Phi0``,
    ``omega_definition``.
    """
    ks = np.arange(S.N + 1)
    Ld = Lz[ks, ks]
    Kd = Kn[ks, ks]
    bcL = S.Sig @ Ld + Ld @ S.Sig + S.Gzy
    bcKd = (S.Sig @ Kd - Kd @ S.Sig + S.Gzz - Omega)[1:]   # the origin belongs to both data
    bc0 = Kn[ks, 0] @ S.Sig - Lz[ks, 0] @ S.SigC - Phi @ S.Sig
    E1 = S.Sig @ Phi[0] + S.model.A
    bcP0 = E1 + np.diag(design.delta)
    om_def = Omega - target_coupling(S.ldif, Kd, S.Gzz, "upper")
    lowr = np.tril(np.ones((3, 3), bool), -1)
    return {"bc_L_diagonal": bcL, "bc_K_diagonal": bcKd[:, lowr | np.eye(3, dtype=bool)], "bc_y0": bc0,
            "bc_Phi0": bcP0, "omega_definition": om_def}


def _measured_jumps(Kn: np.ndarray, h: float, jumps: tuple[Jump, ...]) -> tuple[list[float], list[float]]:
    """Jump sizes measured at ``x = 1`` by quadratic extrapolation from each side, and the predicted ones."""
    N = Kn.shape[0] - 1
    meas, pred = [], []
    for jp in jumps:
        yline = jp.slope
        k_lo = int(math.floor(yline / h + 1e-9))
        k_hi = k_lo + 1
        col = Kn[N, :, jp.i, jp.j]
        below = [k_lo - 2, k_lo - 1, k_lo]
        above = [k_hi, k_hi + 1, k_hi + 2]
        if abs(k_lo * h - yline) < 1e-9:       # a node on the line belongs below
            above = [k_lo + 1, k_lo + 2, k_lo + 3]
        vb = np.polyval(np.polyfit(np.array(below) * h, col[below], 2), yline)
        va = np.polyval(np.polyfit(np.array(above) * h, col[above], 2), yline)
        meas.append(float(va - vb))
        pred.append(jp.value)
    return meas, pred


def kernel_residuals(params: PlateParameters, n: int, design: StateFeedbackDesign, x: np.ndarray,
                     Kc: np.ndarray, L: np.ndarray, Phi: np.ndarray, Omega: np.ndarray,
                     jumps: tuple[Jump, ...], _debug: dict | None = None) -> KernelResiduals:
    """Residuals of ``eq_kernel`` and of every boundary condition, from the solution only.

    Independent of the marching scheme: centred differences in x and y (and
    for ``Phi``), trapezoidal sums for the Volterra terms with the Heaviside
    parts integrated exactly, evaluated at interior nodes whose stencil keeps
    two cells away from the three lines ``y = (lambda_j/lambda_i) x`` (jumps
    and kinks). The jump sizes are measured at ``x = 1`` by quadratic
    extrapolation from each side of the line. The equations are stated in the
    module docstring and derived in ``docs/kernels.md``, section 1.
    """
    model = RiemannModel(params, n)
    N = x.size - 1
    S = _Setup(model, N)
    h, lam = S.h, S.lam
    K = _full_K(S, Kc, jumps)
    Lz = np.nan_to_num(L)
    IK, IL, IP = _volterra_terms(S, np.nan_to_num(Kc), Lz, jumps)
    Kn = np.nan_to_num(K)
    resK, resL = _pde_residuals(S, Kn, Lz, Omega, IK, IL, _debug)
    # Phi
    RP = Phi @ model.A - S.F13 - Omega @ Phi + Lz[np.arange(N + 1), 0] @ S.SigD + IP
    dPhi = (Phi[2:] - Phi[:-2]) / (2 * h)
    resP = lam[:, None] * dPhi - RP[1:-1]
    bc = _boundary_residuals(S, design, Kn, Lz, Phi, Omega)
    meas, pred = _measured_jumps(Kn, h, jumps)
    return KernelResiduals(
        pde_K=max_abs(resK), pde_L=max_abs(resL), ode_Phi=max_abs(resP),
        pde_rms=float(np.sqrt(np.mean(np.concatenate([resK.ravel(), resL.ravel()]) ** 2))),
        **{k: max_abs(v) for k, v in bc.items()},
        jumps_measured=tuple(meas), jumps_predicted=tuple(pred),
        scale=max(max_abs(np.nan_to_num(K)), max_abs(Lz), max_abs(Phi)),
    )


def solve_kernels(params: PlateParameters, n: int, design: StateFeedbackDesign | None = None,
                  dx: float = 0.01, *, n_corr: int = 2, residuals: bool = True) -> KernelSolution:
    """Solve the kernel equations of mode ``n`` on a grid of spacing ``dx`` (rounded to 1/N).

    Parameters
    ----------
    params : PlateParameters
    n : int
        Mode, ``n >= 0`` (:func:`fmu_common.check_mode`).
    design : StateFeedbackDesign, optional
        Decay rates; ``delta = (5, 5, 5)`` by default.
    dx : float
        Grid spacing in x and y, in (0, 0.25]; ``N = ceil(1/dx)`` cells.
    n_corr : int
        Corrector sweeps per x-step (2 gives second order).
    residuals : bool
        Evaluate :class:`KernelResiduals` (costs about as much as the solve).
    """
    design = StateFeedbackDesign() if design is None else design
    n, N = _validate(params, n, design, dx)
    t0 = time.perf_counter()
    model = RiemannModel(params, n)
    S = _Setup(model, N)
    Phi0 = S.Sinv @ (-np.diag(design.delta) - model.A)
    jumps = S.jumps(Phi0)
    Kc, L, Phi, Om = _march(S, Phi0, jumps, n_corr=n_corr)
    K = _full_K(S, Kc, jumps)
    solve_s = time.perf_counter() - t0
    if residuals:
        res = kernel_residuals(params, n, design, S.x, Kc, L, Phi, Om, jumps)
    else:
        nan = float("nan")
        res = KernelResiduals(nan, nan, nan, nan, nan, nan, nan, nan, nan, (), (), nan)
    return KernelSolution(params=params, n=n, design=design, x=S.x, Kc=Kc, L=L, Phi=Phi, Omega=Om,
                          jumps=jumps, residuals=res, solve_s=solve_s, K=K)


# --------------------------------------------------------------------------- gain cache
def _cache_key(params: PlateParameters, n: int, design: StateFeedbackDesign, N: int) -> str:
    """Key of the gains file: plate parameters, mode, ``delta``, grid and :data:`SOLVER_VERSION`."""
    return kernel_cache_key(params, n, SOLVER_VERSION, delta=list(design.delta), N=N)


def feedback_gains(params: PlateParameters, n: int, design: StateFeedbackDesign | None = None,
                   dx: float = 0.01, cache_dir: str | Path | None = None, use_cache: bool = True) -> FeedbackGains:
    """Gains ``K(1,.)``, ``L(1,.)``, ``Phi(1)`` of mode ``n``, from the disk cache when possible.

    The cache file is ``<cache_dir>/gains-<key>.npz`` (:mod:`fmu_controller.cache`)
    where the key hashes every input the gains depend on (all plate parameters,
    ``n``, ``delta``, the grid and :data:`SOLVER_VERSION`). A missing or
    unreadable file is recomputed.
    """
    design = StateFeedbackDesign() if design is None else design
    n, N = _validate(params, n, design, dx)

    def compute() -> dict[str, np.ndarray]:
        # the residual check costs as much as the solve and the controller does not use it:
        # verification evaluates it (solve_kernels(..., residuals=True), benchmarks/state_feedback.py)
        g = solve_kernels(params, n, design, 1.0 / N, residuals=False).gains()
        return {"y": g.y, "Kc": g.Kc, "L": g.L, "Phi": g.Phi, "jumps": jumps_to_array(g.jumps),
                "solve_s": np.array(g.solve_s), "kernel_residual": np.array(g.kernel_residual)}

    z, hit = cached_arrays("gains", _cache_key(params, n, design, N), compute, cache_dir, use_cache)
    jumps = jumps_from_array(z["jumps"])
    return FeedbackGains(params=params, n=n, design=design, y=z["y"], Kc=z["Kc"], L=z["L"], Phi=z["Phi"],
                         jumps=jumps, solve_s=float(z["solve_s"]), kernel_residual=float(z["kernel_residual"]),
                         from_cache=hit)
