"""``chisel bode``: open-loop margins and crossovers (Fig 11), and the sampled closed loops."""

import math

from ..options import (DESIGN_AXES, UserError, add_axes_argument, add_config_argument,
                       add_device_argument, figure_path, load_config)

HELP = 'open-loop margins and crossovers (Fig 11), closed loops'


def add_arguments(parser):
    """Add the flags of ``chisel bode``."""
    add_config_argument(parser)
    add_device_argument(parser)
    parser.add_argument('--axis', choices=DESIGN_AXES, default=None,
                        help='axis (default: the chiseling axis of the config; phi_y, phi_z'
                        ' need axes 5)')
    add_axes_argument(parser)
    parser.add_argument('-o', '--output', default=None, metavar='FIG.png',
                        help='also draw the Bode diagrams to this PNG')


LABEL_WIDTH = 32  # the longest label, 'model_following worst phase m.', and two spaces


def format_margins(name, m):
    """Return one line: the crossovers and margins ``m`` of the loop ``name``."""
    gm = 'inf (phase never reaches -180 deg)' if not math.isfinite(m.gain_margin) \
        else f'{m.gain_margin_db:.2f} dB at {m.phase_crossover_rad_s:.4g} rad/s'
    return (f'{name:<{LABEL_WIDTH}}gain crossover {m.gain_crossover_rad_s:8.4f} rad/s'
            f'   phase margin {m.phase_margin_deg:7.2f} deg   gain margin {gm}')


def main(args):
    """Margins and crossovers of the open loops; the Fig 11 figure with -o."""
    from chisel_analysis.design import (FEEDBACK_LAWS, device_delay_s,  # control
                                        device_margins, loop_design, robustness)

    config = load_config(args.config, axes=args.axes, device=args.device)
    try:
        design = loop_design(config, axis=args.axis)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    p = design.parameters
    if p['rotation']:
        print(f'axis {design.axis} (rotation): J = {p["air.mass_kg"]:g} kg m^2,'
              f' c = {p["air.damping_ns_m"]:g} N m s/rad,'
              f' T_m = {p["drive.time_constant_s"] * 1e3:g} ms, K_m = {p["drive.gain"]:g}')
    print(f'axis {design.axis}: P_Dx = K_m/(s (T_m s + 1)), C = k (1 + alpha T s)/(1 + T s),'
          f' k = {p["phase_lead.gain_per_s"]:g} 1/s, alpha = {p["phase_lead.alpha"]:g},'
          f' T = {p["phase_lead.time_constant_s"]:g} s')
    print(format_margins('P_Dx C (with phase lead)', design.margins))
    print(format_margins('P_Dx k (gain only)', design.margins_gain_only))
    print(f'model following: C_mf = C + k w_i / s with k = {p["model_following.gain_per_s"]:g}'
          f' 1/s, alpha = {p["model_following.alpha"]:g},'
          f' T = {p["model_following.time_constant_s"]:g} s,'
          f' w_i = {p["model_following.integral_per_s"]:g} 1/s')
    print(format_margins('P_Dx C_mf', design.mf_margins))
    dt = config['drive_sim']['control_period_s']
    print(f'sampled at {1.0 / dt:g} Hz (exact ZOH; worst over T_m x0.7..1.3, K_m x0.8..1.2,'
          ' extra delay 0..2 ms):')
    for law in FEEDBACK_LAWS:
        r = robustness(config, law, axis=design.axis)
        print(format_margins(f'{law} nominal', r.nominal))
        for key in ('phase_margin_deg', 'gain_margin_db'):
            w = r.worst(key)
            print(format_margins(f'{law} worst {key[:5].rstrip("_")} m.', w['margins'])
                  + f'   (T_m x{w["time_constant_scale"]:g}, K_m x{w["gain_scale"]:g},'
                  f' +{w["extra_delay_s"] * 1e3:g} ms)')
        print(f'{law}: {"stable" if r.stable else "UNSTABLE"} in all {len(r.cases)} cases'
              f' (largest closed-loop pole radius'
              f' {max(c["pole_radius"] for c in r.cases):.6f})')
    if args.device:
        print(f'on the device {args.device} (its T_m, K_m; loop delay'
              f' {device_delay_s(config) * 1e3:g} ms):')
        for law in FEEDBACK_LAWS:
            print(format_margins(f'{law} on the device',
                                 device_margins(config, law, axis=design.axis)))
    if args.output:
        from chisel_analysis.plot import plot_bode  # matplotlib
        print(f'chisel bode: -> {plot_bode(design, figure_path(args.output))}')
    return 0
