"""Figures of the wind-guidance chapter (dissertation ch. 5) as PNG files.

* :func:`plot_wind_policy` -- Figs. 5.4 and 5.9: u(r, phi) of W1 tables, or gamma slices of W2
  tables, with the deterministic laws' switching curves (OPP's for W1, OPN's for W2) in red.
* :func:`plot_min_time` -- Fig. 5.3: level sets of the Markov-Dubins time T_DV(r, phi).
* :func:`plot_hit_probability` -- Fig. 5.5: P(hit within tau) against sigma_W.
* :func:`plot_trajectories` -- Fig. 5.11: realisations under two laws.
* :func:`plot_difference_maps` -- Figs. 5.12-5.13: E(T) and std(T) differences over (r, phi).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from sdc_guidance.app.plots import plt, save_figure  # plots sets the file-only backend
from sdc_guidance.laws import dubins
from sdc_guidance.models.geometry import wrap_to_pi_inclusive
from sdc_guidance.policy.table import PolicyTable

#: gamma slices drawn for a W2 table: tailwind and headwind (Fig. 5.9 a, b)
DEFAULT_GAMMAS = (0.0, np.pi)


def _curves(ax, curves: dict, r_limit: float) -> None:
    for name, (r, phi) in curves.items():
        if name == 'S_0':
            ax.plot([0.0, r_limit], [phi[0], phi[0]], 'r--', lw=1.0)
            continue
        # break the curve where it wraps across phi = +-pi
        jumps = np.flatnonzero(np.abs(np.diff(phi)) > np.pi) + 1
        for piece_r, piece_phi in zip(np.split(r, jumps), np.split(phi, jumps)):
            ax.plot(piece_r, piece_phi, 'r-', lw=1.2)


def _policy_panel(ax, r, phi, control, title, curves, r_limit):
    image = ax.pcolormesh(r, phi, control.T, shading='nearest', cmap='coolwarm', vmin=-1,
                          vmax=1)
    _curves(ax, curves, r_limit)
    ax.set_xlim(0.0, r_limit)
    ax.set_ylim(-np.pi, np.pi)
    ax.set_xlabel('r [m]')
    ax.set_ylabel('phi [rad]')
    ax.set_title(title)
    return image


def plot_wind_policy(tables: Sequence[PolicyTable], path: str, r_limit: float = 3.0,
                     gammas: Sequence[float] = DEFAULT_GAMMAS, overlay: bool = True) -> str:
    """Panels of u(r, phi): one per W1 table, one per gamma slice of each W2 table.

    Parameters
    ----------
    tables : sequence of PolicyTable
        ``wind_w1`` and/or ``wind_w2`` tables.
    r_limit : float
        Largest r shown, m (the dissertation's figures show the neighbourhood of the target).
    gammas : sequence of float
        gamma slices of W2 tables (nearest grid slice), rad.
    overlay : bool
        Draw OPP's (W1) or OPN's (W2) switching curves in red, as the dissertation does.
    """
    panels = []
    for table in tables:
        p = table.parameters
        rho, v = float(p['min_turn_radius']), float(p['speed'])
        r, phi = table.grid.axes[0].points, table.grid.axes[1].points
        if table.problem == 'wind_w1':
            curves = dubins.opp_switching_curves(rho) if overlay else {}
            panels.append((r, phi, table.control,
                           f"W1, sigma_W = {p['wind_intensity']:g}", curves))
        elif table.problem == 'wind_w2':
            gamma_axis = table.grid.axes[2].points
            for gamma in gammas:
                k = int(np.argmin(np.abs(wrap_to_pi_inclusive(gamma_axis - gamma))))
                curves = dubins.opn_switching_curves(gamma_axis[k], v, rho,
                                                     float(p['wind_speed'])) if overlay else {}
                panels.append((r, phi, table.control[:, :, k],
                               f"W2, sigma_theta = {p['direction_intensity']:g}, "
                               f'gamma = {gamma_axis[k]:+.2f}', curves))
        else:
            raise ValueError(f'not a wind table: {table.problem!r}')
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.4), squeeze=False)
    image = None
    for ax, (r, phi, control, title, curves) in zip(axes[0], panels):
        image = _policy_panel(ax, r, phi, control, title, curves, r_limit)
    fig.colorbar(image, ax=list(axes[0]), label='u (turn rate u v / rho_min)')
    return save_figure(fig, path)


def plot_min_time(path: str, speed: float = 1.0, min_turn_radius: float = 1.0,
                  r_limit: float = 3.0) -> str:
    """Level sets of T_DV(r, phi), the free-final-heading Markov-Dubins time (Fig. 5.3)."""
    r = np.linspace(0.01, r_limit, 300)
    phi = np.linspace(-np.pi, np.pi, 361)
    time_to_go = dubins.markov_dubins_time(r[:, None], phi[None, :], speed, min_turn_radius)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    contour = ax.contourf(r, phi, time_to_go.T, levels=20, cmap='viridis')
    _curves(ax, dubins.opp_switching_curves(min_turn_radius), r_limit)
    fig.colorbar(contour, ax=ax, label='T_DV [s]')
    ax.set_xlabel('r [m]')
    ax.set_ylabel('phi [rad]')
    ax.set_title('minimum time-to-go, still air (Fig. 5.3)')
    return save_figure(fig, path)


def plot_hit_probability(wind_intensity: np.ndarray, probability: np.ndarray,
                         standard_error: np.ndarray, path: str, within: float = 10.0,
                         initial_state=(1.0, 0.0), n_runs: int | None = None) -> str:
    """P(hit the target within ``within`` s) against sigma_W, with 95 % error bars (Fig. 5.5)."""
    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.errorbar(wind_intensity, probability, yerr=1.96 * np.asarray(standard_error), fmt='o-',
                capsize=3)
    ax.set_xlabel('sigma_W [m/sqrt(s)]')
    ax.set_ylabel(f'P(hit within {within:g} s)')
    runs = f', {n_runs} runs each' if n_runs else ''
    ax.set_title(f'from (r, phi) = {tuple(initial_state)}{runs}')
    ax.set_ylim(min(0.5, float(np.min(probability)) - 0.05), 1.01)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_trajectories(runs: dict, path: str, title: str = '', limit: float = 2.5) -> str:
    """Realisations of several laws (name -> WindRuns with recorded x, y), as in Fig. 5.11.

    Each law has its colour (blue for the first, red for the second, ...); runs that hit on
    the first pass (before the target came abeam) are drawn on top in a second colour
    (green for the first law), like the dissertation's green realisations."""
    colours = [('tab:blue', 'tab:green'), ('tab:red', 'tab:orange'), ('k', 'grey')]
    fig, ax = plt.subplots(figsize=(6.5, 6))
    items = list(runs.items())
    # the first law is the one of interest: draw it last, over the others
    for k in reversed(range(len(items))):
        name, result = items[k]
        other, first = colours[k % len(colours)]
        n = result.x.shape[1]
        hit_first = result.first_pass[:n]
        for mask, colour in ((~hit_first, other), (hit_first, first)):
            for j in np.flatnonzero(mask):
                ax.plot(result.x[:, j], result.y[:, j], '-', color=colour, lw=0.3, alpha=0.45)
        ax.plot([], [], color=other, label=f'{name}: circled round ({1 - hit_first.mean():.1%})')
        ax.plot([], [], color=first, label=f'{name}: first pass ({hit_first.mean():.1%})')
    ax.plot(0, 0, 'kx', ms=10)
    for _, result in items:
        if result.x.shape[1]:
            ax.plot(result.x[0, 0], result.y[0, 0], 'ks', ms=7, mfc='none')
            break
    ax.set_aspect('equal')
    ax.set_xlim(-limit, limit)
    ax.set_ylim(-limit, limit)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend(loc='upper right', fontsize=8)
    ax.set_title(title)
    return save_figure(fig, path)


def plot_difference_maps(r: np.ndarray, phi: np.ndarray, mean_difference: np.ndarray,
                         std_difference: np.ndarray, path: str, title: str = '',
                         labels: tuple[str, str] = ('deterministic', 'stochastic')) -> str:
    """E(T_a) - E(T_b) and std(T_a) - std(T_b) over (r, phi), as in Figs. 5.12-5.13."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, field, name in zip(axes, (mean_difference, std_difference), ('E', 'std')):
        bound = float(np.nanpercentile(np.abs(field), 99)) or 1.0
        image = ax.pcolormesh(r, phi, field.T, shading='nearest', cmap='RdBu_r', vmin=-bound,
                              vmax=bound)
        fig.colorbar(image, ax=ax, label=f'{name}(T_{labels[0]}) - {name}(T_{labels[1]}) [s]')
        ax.set_xlabel('r [m]')
        ax.set_ylabel('phi [rad]')
    fig.suptitle(title)
    return save_figure(fig, path)
