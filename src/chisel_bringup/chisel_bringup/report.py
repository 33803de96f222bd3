"""Text presentation of analysis results (tables for the terminal)."""

from .analysis import PHASES, compare

__all__ = ['format_analysis', 'format_comparison']

_ROWS = ('run',) + PHASES


def format_analysis(analysis, axis=None):
    """Events and per-phase error table of one run, on ``axis`` (default chiseling)."""
    axis = axis or analysis.chiseling_axis
    ev = analysis.events
    lines = [f'controller: {analysis.controller}   duration: {analysis.duration_s:.3f} s'
             f'   cycles: {analysis.samples}   axis: {axis}']
    lines.append('events: ' + ', '.join(
        [f"contact@{c['time_s']:.3f}s" for c in ev.contacts]
        + [f"blow@{b['end_s']:.3f}s {b['peak_n']:.1f}N dz={b['advance_m'] * 1e3:.2f}mm"
           for b in ev.blows]
        + ([f'split@{ev.split_s:.3f}s'] if ev.split_s is not None else ['no split'])))
    lines.append(f"{'phase':<12}{'time s':>8}{'|x err| rms mm':>16}{'max mm':>9}"
                 f"{'|v err| rms mm/s':>18}{'max mm/s':>10}")
    for phase in _ROWS:
        f = analysis.figures.get(phase)
        if f is None:
            continue
        lines.append(f'{phase:<12}{f.duration_s:>8.3f}{f.position_rms_m[axis] * 1e3:>16.4f}'
                     f'{f.position_max_m[axis] * 1e3:>9.3f}'
                     f'{f.velocity_rms_m_s[axis] * 1e3:>18.3f}'
                     f'{f.velocity_max_m_s[axis] * 1e3:>10.2f}')
    return '\n'.join(lines)


def format_comparison(first, second, axis=None):
    """Side-by-side RMS errors of two runs with ratios ``second/first``."""
    axis = axis or first.chiseling_axis
    ratios = compare(first, second, axis)
    a, b = first.controller, second.controller
    w = max(16, len(a) + 4, len(b) + 4)   # room for 'model_following x'
    lines = [f'axis {axis}: RMS |x_ref - x_d| [mm] and |v_ref - v_d| [mm/s];'
             f' ratio = {b} / {a} (< 1: {b} tracks closer)',
             f"{'phase':<12}{a + ' x':>{w}}{b + ' x':>{w}}{'ratio':>8}"
             f"{a + ' v':>{w}}{b + ' v':>{w}}{'ratio':>8}"]
    for phase in _ROWS:
        if phase not in ratios:
            continue
        fa, fb = first.figures[phase], second.figures[phase]
        r = {k: ('     n/a' if v is None else f'{v:>8.3f}') for k, v in ratios[phase].items()}
        lines.append(f'{phase:<12}{fa.position_rms_m[axis] * 1e3:>{w}.4f}'
                     f'{fb.position_rms_m[axis] * 1e3:>{w}.4f}{r["position_rms_ratio"]}'
                     f'{fa.velocity_rms_m_s[axis] * 1e3:>{w}.3f}'
                     f'{fb.velocity_rms_m_s[axis] * 1e3:>{w}.3f}{r["velocity_rms_ratio"]}')
    return '\n'.join(lines)
