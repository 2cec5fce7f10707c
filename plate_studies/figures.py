"""The paper's figures, drawn from co-simulation results (matplotlib, Agg backend)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from verification.decay import DecayFit  # noqa: E402
from cosim.results import CosimResult  # noqa: E402

__all__ = ["FIELD_LABELS", "field_snapshots", "edge_map", "observer_errors", "controls", "energy"]

FIELD_LABELS = {"w": "w", "alpha": r"\alpha", "beta": r"\beta"}


def _grid(res: CosimResult, base: str, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    F = res.group(base)  # (nt, Nxf, Ns)
    x = np.linspace(0.0, 1.0, F.shape[1])
    y = np.linspace(0.0, L, F.shape[2])
    return F, x, y


def _nearest(t: np.ndarray, times: Sequence[float]) -> list[int]:
    return [int(np.argmin(np.abs(t - s))) for s in times]


def field_snapshots(res: CosimResult, field: str, L: float, times: Sequence[float], title: str,
                    path: Path) -> Path:
    """``field(x, y)`` at several times, the actuated edge x = 1 drawn in red."""
    F, x, y = _grid(res, f"{field}_field", L)
    idx = _nearest(res.time, times)
    vmax = float(np.max(np.abs(F[idx]))) or 1.0
    fig, axes = plt.subplots(1, len(idx), figsize=(2.6 * len(idx), 3.6), sharey=True,
                             constrained_layout=True)
    for ax, k in zip(np.atleast_1d(axes), idx):
        m = ax.pcolormesh(x, y, F[k].T, shading="gouraud", cmap="RdBu_r", vmin=-vmax, vmax=vmax)
        ax.axvline(1.0, color="red", lw=3)
        ax.set_title(f"t = {res.time[k]:.2f} s")
        ax.set_xlabel("x")
        ax.set_xticks([0.0, 0.5, 1.0])
    np.atleast_1d(axes)[0].set_ylabel("y")
    fig.colorbar(m, ax=axes, shrink=0.8, label=f"${FIELD_LABELS[field]}$")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def edge_map(res: CosimResult, bases: Sequence[str], labels: Sequence[str], L: float, title: str,
             path: Path, symlog: bool = True) -> Path:
    """Station families (``w``, ``U1``, ...) as colour maps over (t, y)."""
    fig, axes = plt.subplots(len(bases), 1, figsize=(8, 2.4 * len(bases)), sharex=True,
                             constrained_layout=True)
    for ax, base, label in zip(np.atleast_1d(axes), bases, labels):
        V = res.group(base)
        y = np.linspace(0.0, L, V.shape[1])
        vmax = float(np.max(np.abs(V))) or 1.0
        norm = (matplotlib.colors.SymLogNorm(linthresh=vmax * 1e-3, vmin=-vmax, vmax=vmax)
                if symlog else matplotlib.colors.Normalize(-vmax, vmax))
        m = ax.pcolormesh(res.time, y, V.T, shading="auto", cmap="RdBu_r", norm=norm)
        ax.set_ylabel("y")
        fig.colorbar(m, ax=ax, label=label)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def observer_errors(res: CosimResult, L: float, path: Path, title: str) -> Path:
    """Observer errors ``plant field - estimate``: max over the plate against t, and at x = 1."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), constrained_layout=True,
                             gridspec_kw={"width_ratios": [1.6, 1]})
    for row, field in enumerate(("w", "alpha", "beta")):
        F, x, y = _grid(res, f"{field}_field", L)
        E = F - res.group(f"{field}_hat")
        vmax = float(np.max(np.abs(E))) or 1.0
        ax = axes[row, 0]
        m = ax.pcolormesh(res.time, y, E[:, -1, :].T, shading="auto", cmap="RdBu_r",
                          norm=matplotlib.colors.SymLogNorm(linthresh=vmax * 1e-3, vmin=-vmax, vmax=vmax))
        ax.set_ylabel("y")
        fig.colorbar(m, ax=ax, label=rf"$\tilde{{{FIELD_LABELS[field]}}}(t, 1, y)$")
        ax = axes[row, 1]
        emax = np.max(np.abs(E), axis=(1, 2))
        fmax = np.max(np.abs(F), axis=(1, 2))
        ax.semilogy(res.time, emax, label=r"max $|$error$|$")
        ax.semilogy(res.time, fmax, "--", label=r"max $|$state$|$")
        ax.set_ylabel(rf"${FIELD_LABELS[field]}$")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def controls(res: CosimResult, L: float, path: Path, title: str) -> Path:
    """The boundary loads U1, U2, U3 over (t, y)."""
    return edge_map(res, ["U1", "U2", "U3"], ["$U_1$ (shear force)", "$U_2$ (bending moment)",
                                               "$U_3$ (twisting moment)"], L, title, path)


def energy(curves: Sequence[tuple[str, np.ndarray, np.ndarray]], fits: Sequence[tuple[str, DecayFit, float]],
           designed: Sequence[tuple[str, float, float, float]], path: Path, title: str) -> Path:
    """Energy against time on a log scale, with fitted and designed rates drawn as lines.

    Parameters
    ----------
    curves : (label, t, E) triples; each label names its energy (Omega_a or mechanical).
    fits : (label, fit, E at fit.t_start) -- drawn over the fit window.
    designed : (label, rate, t0, E0) -- a line ``E0 exp(-rate (t - t0))``.
    """
    fig, ax = plt.subplots(figsize=(11, 4.8), constrained_layout=True)
    t_last = max(float(t[-1]) for _, t, _ in curves)
    for label, t, E in curves:
        ax.semilogy(t, E, label=label)
    for label, fit, E0 in fits:
        tt = np.array([fit.t_start, fit.t_end])
        ax.semilogy(tt, E0 * np.exp(-fit.rate * (tt - fit.t_start)), "k--", lw=2,
                    label=f"{label}: fitted rate {fit.rate:.3g} /s")
    for label, rate, t0, E0 in designed:
        tt = np.array([t0, min(t0 + 12.0 / max(rate, 1e-9), t_last)])
        ax.semilogy(tt, E0 * np.exp(-rate * (tt - t0)), ":", color="tab:red", lw=2,
                    label=f"{label}: designed rate {rate:.2f} /s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"energy ($\Omega_a$ or mechanical, as labelled)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
