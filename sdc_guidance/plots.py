"""Figures: policy tables (seed Fig. 4.3) and tracking runs (Fig. 4.8), as PNG files."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use('Agg')  # files only; no display on robots and CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sdc_guidance.analysis.tracking import TrackingSeries  # noqa: E402
from sdc_guidance.policy.table import PolicyTable  # noqa: E402


def plot_policy(tables: list[PolicyTable], path: str, titles: list[str] | None = None) -> str:
    """Control u(r, phi) of (r, phi) tables side by side, as in seed Fig. 4.3."""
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
    return _save(fig, path)


def plot_tracking_run(series: TrackingSeries, path: str, nominal_distance: float,
                      title: str = '') -> str:
    """Trajectories (vehicle red, target blue) and r(t) against d, as in seed Fig. 4.8."""
    fig, (ax_xy, ax_r) = plt.subplots(1, 2, figsize=(12, 5))
    ax_xy.plot(series.vehicle_x, series.vehicle_y, 'r-', lw=0.8, label='vehicle')
    ax_xy.plot(series.target_x, series.target_y, 'b-', lw=1.0, label='target')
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
    return _save(fig, path)


def _save(fig, path: str) -> str:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
