"""Heat map of a ``chisel evaluate`` scorecard: where a controller loses (matplotlib).

Rows are the family's members, columns the phases. With conventional and other
controllers, each cell is ``log2`` of the RMS ratio (e.g. 2 DOF / conventional) on
the chiseling axis, red where that controller tracks worse, blue where better,
the ratio printed in the cell; one panel for position, one for velocity, one row
of panels per controller compared. With one controller the cells are
the RMS errors themselves (mm, mm/s). A ``*`` marks a phase shorter than
:data:`~chisel_analysis.evaluate.MIN_PHASE_S` (left out of the summary).

A family of more than :data:`LABELLED_MEMBERS` members (``hand_random_1000``)
is drawn at the height of that many: its cells carry no numbers and only every
k-th member is named (the numbers are in ``scorecard.csv``) — one text per cell
of a thousand rows cost over a minute and a PNG 70 000 pixels high.
"""

import numpy as np

from .evaluate import MIN_PHASE_S, SCORE_PHASES

__all__ = ['plot_scorecard', 'LABELLED_MEMBERS']

#: Up to this many members every cell is labelled and every member named.
LABELLED_MEMBERS = 60


def plot_scorecard(doc, path):
    """Draw the scorecard heat map to ``path`` (PNG); return the path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    controllers = doc['controllers']
    other = [c for c in controllers if c != 'conventional']
    compare = 'conventional' in controllers and bool(other)
    rows = other if compare else controllers[:1]
    names = [m['name'] for m in doc['members']]
    phases = list(SCORE_PHASES)
    kinds = (('position', 'position_rms_m', 1e3, 'mm'),
             ('velocity', 'velocity_rms_m_s', 1e3, 'mm/s'))
    height = 1.2 + 0.32 * min(len(names), LABELLED_MEMBERS)
    fig, axes = plt.subplots(len(rows), 2, figsize=(12, height * len(rows)), squeeze=False)
    for row, shown in zip(axes, rows):
        for ax, kind in zip(row, kinds):
            _panel(ax, fig, doc, shown, kind, compare, names, phases)
    family = doc.get('family', {}).get('name', '')
    fig.suptitle(f'chisel evaluate {family}: chiseling axis; blank: phase not reached;'
                 f' *: phase shorter than {MIN_PHASE_S:g} s',
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _panel(ax, fig, doc, shown, kind, compare, names, phases):
    """One heat map: ``shown``'s ratios to conventional (or its errors) of one kind."""
    kind, key, scale, unit = kind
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
    labelled = len(names) <= LABELLED_MEMBERS
    for i in range(len(names) if labelled else 0):
        for j in range(len(phases)):
            if np.isfinite(grid[i, j]):
                mark = '*' if short[i, j] else ''
                v = grid[i, j]
                ax.text(j, i, f'{v:.2f}{mark}' if v >= 0.1 else f'{v:.1g}{mark}',
                        ha='center', va='center', fontsize=7)
    ax.set_xticks(range(len(phases)), phases, rotation=30, ha='right', fontsize=8)
    every = 1 if labelled else -(-len(names) // LABELLED_MEMBERS)
    ax.set_yticks(range(0, len(names), every), names[::every], fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.colorbar(image, ax=ax, label=label, shrink=0.8)
