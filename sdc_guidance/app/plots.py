"""Figures: policy tables (dissertation Figs. 4.3, 4.5-4.6) and tracking runs (Figs. 4.7-4.8), as
PNG."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use('Agg')  # files only; no display on robots and CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sdc_guidance.analysis.tracking import REFERENCE_OBSERVATION, TrackingSeries  # noqa: E402
from sdc_guidance.policy.table import PolicyTable  # noqa: E402


def plot_policy(tables: list[PolicyTable], path: str, titles: list[str] | None = None) -> str:
    """Control u(r, phi) of (r, phi) tables side by side, as in the dissertation's Fig. 4.3."""
    fig, axes = plt.subplots(1, len(tables), figsize=(5.5 * len(tables), 4.5), squeeze=False)
    for k, (table, ax) in enumerate(zip(tables, axes[0])):
        r_axis, phi_axis = table.grid.axes[:2]
        u_max = float(np.nanmax(np.abs(table.control_set)))
        image = ax.pcolormesh(r_axis.points, phi_axis.points, table.control.T, shading='nearest',
                              cmap='coolwarm', vmin=-u_max, vmax=u_max)
        ax.set_xlabel(f'{r_axis.name} [{r_axis.unit}]')
        ax.set_ylabel(f'{phi_axis.name} [{phi_axis.unit}]')
        p = table.parameters
        ax.set_title(titles[k] if titles else
                     f"sigma={p.get('target_noise', '?')}, eps={p.get('control_penalty', '?')}")
        if 'nominal_distance' in p:
            ax.axvline(p['nominal_distance'], color='k', lw=0.8, ls='--')
        fig.colorbar(image, ax=ax, label='turn rate u [rad/s]')
    fig.tight_layout()
    return save_figure(fig, path)


#: tau slices of the dissertation's Figs. 4.5-4.6, s.
SEED_TAU_SLICES = (0.0, 2.1, 8.6, 15.0, 21.4, 27.9, 34.3, 40.7, 47.1, 53.6, 57.9)


def plot_tau_slices(table: PolicyTable, path: str, taus=SEED_TAU_SLICES,
                    continuous: PolicyTable | None = None) -> str:
    """u(r, phi, tau) of an observation-loss table at several tau, as in the dissertation's Figs.
    4.5-4.6.

    The nearest stored tau slice is drawn (its tau is in the panel title).  With
    ``continuous`` the continuous-observation table comes first, as panel (a) of Fig. 4.5.
    """
    r_axis, phi_axis, tau_axis = table.grid.axes
    panels = ([('continuous observation', continuous.control)] if continuous is not None
              else [])
    for tau in taus:
        k = int(np.clip(np.rint((tau - tau_axis.lower) / tau_axis.spacing), 0, tau_axis.n - 1))
        panels.append((f'tau = {tau_axis.points[k]:.1f} s', table.control[:, :, k]))
    columns = 4
    rows = int(np.ceil(len(panels) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False,
                             constrained_layout=True)
    u_max = float(np.nanmax(np.abs(table.control_set)))
    p = table.parameters
    for ax, (title, control) in zip(axes.ravel(), panels):
        source = continuous if title == 'continuous observation' else table
        ra, pa = source.grid.axes[:2]
        image = ax.pcolormesh(ra.points, pa.points, control.T, shading='nearest',
                              cmap='coolwarm', vmin=-u_max, vmax=u_max)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel('r [m]', fontsize=8)
        ax.set_ylabel('phi [rad]', fontsize=8)
    for ax in axes.ravel()[len(panels):]:
        ax.axis('off')
    fig.suptitle(f"anticipating observation loss: lambda_12 = {p.get('loss_rate', '?')}, "
                 f"lambda_21 = {p.get('recovery_rate', '?')} 1/s")
    fig.colorbar(image, ax=axes.ravel().tolist(), label='turn rate u [rad/s]', shrink=0.6)
    return save_figure(fig, path)


def plot_distance_to_last_seen(time: np.ndarray, curves: dict, path: str,
                               turning_radius: float | None = None,
                               nominal_distance: float | None = None) -> str:
    """Distance to the last-seen target position against time, one curve per policy (seed
    Fig. 4.7: target seen at t = 0 only).  ``curves`` maps a label to an array (n_time,)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, distance in curves.items():
        ax.plot(time, distance, lw=1.2, label=label)
    if nominal_distance is not None:
        ax.axhline(nominal_distance, color='g', ls='--', lw=0.8, label='d')
    if turning_radius is not None:
        ax.axhline(turning_radius, color='k', ls=':', lw=0.8, label='minimum turning radius')
    ax.set_xlabel('time since the only sighting [s]')
    ax.set_ylabel('distance to last-seen position [m]')
    ax.legend(loc='best')
    fig.tight_layout()
    return save_figure(fig, path)


def plot_tracking_run(series: TrackingSeries, path: str, nominal_distance: float,
                      title: str = '') -> str:
    """Trajectories (vehicle red, target blue) and r(t) against d, as in the dissertation's Fig.
    4.8."""
    fig, (ax_xy, ax_r) = plt.subplots(1, 2, figsize=(12, 5))
    ax_xy.plot(series.vehicle_x, series.vehicle_y, 'r-', lw=0.8, label='vehicle')
    # a bag without ground truth is scored against the observations: say so on the plot
    observed = series.reference == REFERENCE_OBSERVATION
    ax_xy.plot(series.target_x, series.target_y, 'b-', lw=1.0,
               label='target (last observation)' if observed else 'target')
    ax_xy.plot(series.vehicle_x[:1], series.vehicle_y[:1], 'ro')
    ax_xy.plot(series.target_x[:1], series.target_y[:1], 'bo')
    ax_xy.set_aspect('equal', adjustable='datalim')
    ax_xy.set_xlabel('x [m]')
    ax_xy.set_ylabel('y [m]')
    ax_xy.legend(loc='best')
    ax_xy.set_title(title or 'trajectories')
    d = series.distance
    ax_r.plot(series.time, d, 'k-', lw=0.8, label='r(t)')
    ax_r.axhline(nominal_distance, color='g', ls='--', label=f'd = {nominal_distance:g} m')
    ax_r.set_xlabel('t [s]')
    ax_r.set_ylabel('distance to target [m]')
    ax_r.set_title(f'mean(r) = {d.mean():.2f} m, std(r) = {d.std():.2f} m')
    ax_r.legend(loc='best')
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig, path: str) -> str:
    """Write ``fig`` as the PNG ``path`` (its folder made) and close it; returns ``path``.

    Every figure of the package is saved here: one resolution (110 dpi), and closed so that
    a long series of figures does not hold them all in memory.
    """
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
