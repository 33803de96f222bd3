"""Heat map of a ``chisel evaluate`` scorecard: where a controller loses (matplotlib).

Rows are the family's members, columns the phases. With two controllers each
cell is ``log2`` of the RMS ratio (2 DOF / conventional) on the chiseling axis,
red where 2 DOF tracks worse, blue where better, the ratio printed in the cell;
one panel for position, one for velocity. With one controller the cells are
the RMS errors themselves (mm, mm/s). A ``*`` marks a phase shorter than
:data:`~chisel_bringup.evaluate.MIN_PHASE_S` (left out of the summary).
"""

import numpy as np

from .evaluate import MIN_PHASE_S, SCORE_PHASES

__all__ = ['plot_scorecard']


def plot_scorecard(doc, path):
    """Draw the scorecard heat map to ``path`` (PNG); return the path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    controllers = doc['controllers']
    other = [c for c in controllers if c != 'conventional']
    compare = 'conventional' in controllers and bool(other)
    shown = other[0] if other else controllers[0]
    names = [m['name'] for m in doc['members']]
    phases = list(SCORE_PHASES)
    kinds = (('position', 'position_rms_m', 1e3, 'mm'),
             ('velocity', 'velocity_rms_m_s', 1e3, 'mm/s'))
    fig, axes = plt.subplots(1, 2, figsize=(12, 1.2 + 0.32 * len(names)), squeeze=False)
    for ax, (kind, key, scale, unit) in zip(axes[0], kinds):
        grid = np.full((len(names), len(phases)), np.nan)
        short = np.zeros(grid.shape, dtype=bool)
        for i, m in enumerate(doc['members']):
            for j, phase in enumerate(phases):
                fig_ = m['runs'][shown]['phases'].get(phase)
                if fig_ is None:
                    continue
                short[i, j] = fig_['duration_s'] < MIN_PHASE_S
                value = fig_[f'{kind}_rms_ratio'] if compare else fig_[key] * scale
                if value is not None:
                    grid[i, j] = value
        if compare:
            shade = np.log2(grid)
            lim = max(1.0, float(np.nanmax(np.abs(shade)))) if np.isfinite(shade).any() else 1
            image = ax.imshow(shade, cmap='RdBu_r', vmin=-lim, vmax=lim, aspect='auto')
            title = f'{kind} RMS error ratio {shown} / conventional'
            label = 'log2 ratio (red: worse than conventional)'
        else:
            image = ax.imshow(grid, cmap='viridis', aspect='auto')
            title = f'{kind} RMS error [{unit}], {shown}'
            label = unit
        for i in range(len(names)):
            for j in range(len(phases)):
                if np.isfinite(grid[i, j]):
                    mark = '*' if short[i, j] else ''
                    ax.text(j, i, f'{grid[i, j]:.2f}{mark}', ha='center', va='center',
                            fontsize=7)
        ax.set_xticks(range(len(phases)), phases, rotation=30, ha='right', fontsize=8)
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.set_title(title, fontsize=9)
        fig.colorbar(image, ax=ax, label=label, shrink=0.8)
    family = doc.get('family', {}).get('name', '')
    fig.suptitle(f'chisel evaluate {family}: chiseling axis; blank: phase not reached;'
                 f' *: phase shorter than {MIN_PHASE_S:g} s',
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
