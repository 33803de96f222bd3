"""Parameters of the virtual model node (one description for node and simulator)."""

from chisel_common.params import ParamSpec, ParameterError, graph_parameters
from chisel_common.topics import AXES

from .chiseling import ChiselingModel
from .rotation import RotationalModel
from .supported_object import BlowDetector, SupportedObject
from .virtual_model import ModelParameters, Walls

__all__ = ['VIRTUAL_MODEL_PARAMETERS', 'make_chiseling_model', 'make_rotational_model']

_POS = dict(min=0.0, min_exclusive=True)

VIRTUAL_MODEL_PARAMETERS = (
    *graph_parameters(
        'Control period [s].',
        'realtime: compute on each wrench with the latest drive state; lockstep: compute'
        ' step k once wrench k and joint state k are both in.'),
    ParamSpec('chiseling_axis', 'y', 'Axis the tissue lies along.', choices=AXES,
              read_only=True),
    ParamSpec('low_pass.cutoff_rad_s', 10.0, 'Low-pass cut-off w_f [rad/s] (paper Eq 17).',
              max=1e4, **_POS),
    ParamSpec('contact.mass_kg', 100.0, 'Situation (a), contacting tissue: mass m [kg].',
              max=1e6, **_POS),
    ParamSpec('contact.damping_ns_m', 1.2e4, 'Situation (a): damping c [N s/m].',
              min=0.0, max=1e9),
    ParamSpec('contact.stiffness_n_m', 3.6e5, 'Situation (a): stiffness k [N/m].',
              min=0.0, max=1e10),
    ParamSpec('air.mass_kg', 2.0, 'Situation (b), chisel in air: mass m [kg].',
              max=1e6, **_POS),
    ParamSpec('air.damping_ns_m', 20.0, 'Situation (b): damping c [N s/m] (no spring).',
              min=0.0, max=1e9),
    ParamSpec('tissue.width_m', 0.01, 'Tissue width delta [m]; its entry surface is at 0.',
              max=0.29, **_POS),
    ParamSpec('blow.dead_band_n', 30.0, 'Mallet blow dead band F_d [N] (paper Eq 16).',
              max=1e4, **_POS),
    ParamSpec('blow.hysteresis_n', 2.0, 'A blow ends when the force falls below F_d - h [N].',
              min=0.0, max=1e4),
    ParamSpec('blow.advance_slope_m_per_n', 6.38e-5, 'Eq 15 slope [m/N].', min=0.0, max=1.0),
    ParamSpec('blow.advance_offset_m', -3.81e-4, 'Eq 15 offset [m].', min=-1.0, max=1.0),
    ParamSpec('blow.contact_tolerance_m', 2e-5,
              "Eq 16's z <= x_d holds when the drive is at most this far before z [m]: a"
              ' chisel held lightly against the tissue bounces by about 10 um about its'
              ' surface (docs/design.md, "Blows, the supported object, the situation").',
              min=0.0, max=1e-3),
    ParamSpec('situation.exit_lookahead_s', 0.02,
              "Eq 14's exit: a drive moving out of the tissue is in contact while its"
              ' stopping point x_d + tau v_d is at or past z [s]; 0 is the printed Eq 14,'
              ' which lets the 2 DOF drive chatter about a lightly held surface'
              ' (docs/design.md, "Contact without chatter").', min=0.0, max=0.1),
    ParamSpec('situation.model_contact', True,
              'The reference model is also in contact while its own position is in the'
              ' tissue, so its spring engages and releases at zero compression; false is the'
              ' printed Eq 14 (docs/design.md, "Contact without chatter").'),
    ParamSpec('situation.entry_sync', True,
              "When Eq 14 switches to contact, conventional control's feed-forward model is"
              ' put where the drive will rest, x_d + situation.entry_sync_lag_s v_d, so its'
              ' spring renders the drive\'s penetration; false is the printed model, whose lead'
              ' over a friction-slowed drive makes a relay (docs/design.md, "Contact without'
              ' chatter").'),
    ParamSpec('situation.entry_sync_lag_s', 0.0054,
              'The drive\'s lag behind the feed-forward model as the model sees it [s]: T_m'
              ' (4.91 ms on y) and half a control period (the command is held).', min=0.0,
              max=0.1),
    ParamSpec('workspace.walls', True,
              'Workspace walls at the travel ends in every model (docs/design.md).',
              read_only=True),
    ParamSpec('workspace.min_m', (-0.14, -0.14, -0.14),
              'Lower wall per axis x, y, z [m] (5 mm before the drive\'s hard stop).',
              min=-0.29, max=0.29, read_only=True),
    ParamSpec('workspace.max_m', (0.14, 0.14, 0.14), 'Upper wall per axis x, y, z [m].',
              min=-0.29, max=0.29, read_only=True),
    ParamSpec('workspace.stiffness_n_m', 1.0e5, 'Wall stiffness [N/m].', max=1e9, **_POS),
    ParamSpec('workspace.damping_ns_m', 900.0,
              'Wall damping [N s/m] (with the air mass, about critical).', min=0.0, max=1e9),
    ParamSpec('force_range_n', 2000.0,
              'Sensor range [N]: samples beyond it, or non-finite, are rejected.',
              max=1e6, **_POS),
    # The rotations phi_y, phi_z (axes: 5). The paper gives no values: these
    # are chosen in docs/design.md, "Five axes", after the translations'.
    ParamSpec('rotation.contact.inertia_kg_m2', 0.36,
              'Rotation in the cut: inertia J [kg m^2].', max=1e4, **_POS),
    ParamSpec('rotation.contact.damping_nms_rad', 14.4,
              'Rotation in the cut: damping [N m s/rad].', min=0.0, max=1e7),
    ParamSpec('rotation.contact.stiffness_nm_rad', 144.0,
              'Rotation in the cut: stiffness about the angle the cut began at [N m/rad].',
              min=0.0, max=1e8),
    ParamSpec('rotation.air.inertia_kg_m2', 0.05, 'Rotation in air: inertia J [kg m^2].',
              max=1e4, **_POS),
    ParamSpec('rotation.air.damping_nms_rad', 0.5, 'Rotation in air: damping [N m s/rad].',
              min=0.0, max=1e7),
    ParamSpec('rotation.workspace.min_rad', (-1.047198, -1.047198),
              'Lower rotation wall per axis phi_y, phi_z [rad] (60 deg, 5 deg before the'
              ' drive\'s hard stop).', min=-1.5, max=1.5, read_only=True),
    ParamSpec('rotation.workspace.max_rad', (1.047198, 1.047198),
              'Upper rotation wall per axis phi_y, phi_z [rad].', min=-1.5, max=1.5,
              read_only=True),
    ParamSpec('rotation.workspace.stiffness_nm_rad', 2500.0, 'Rotation wall stiffness'
              ' [N m/rad].', max=1e8, **_POS),
    ParamSpec('rotation.workspace.damping_nms_rad', 22.0,
              'Rotation wall damping [N m s/rad] (with the air inertia, about critical).',
              min=0.0, max=1e7),
    ParamSpec('rotation.torque_limit_nm', 7.5,
              'Display torque range [N m]: the rotational model is driven by the torque'
              ' clipped to +-this (device maximum 7.5).', max=1e3, **_POS),
    ParamSpec('rotation.torque_range_nm', 100.0,
              'Sensor torque range [N m]: samples beyond it, or non-finite, are rejected.',
              max=1e6, **_POS),
    ParamSpec('stale_timeout_s', 0.005,
              'Realtime mode: drive state older than this is stale (counted in diagnostics)'
              ' [s].', max=1.0, **_POS),
)


def make_chiseling_model(params):
    """Build a :class:`ChiselingModel` from resolved parameters.

    Raises
    ------
    ParameterError
        If the combination is inconsistent (e.g. hysteresis >= dead band).
    """
    try:
        contact = ModelParameters(params['contact.mass_kg'], params['contact.damping_ns_m'],
                                  params['contact.stiffness_n_m'])
        air = ModelParameters(params['air.mass_kg'], params['air.damping_ns_m'], 0.0)
        blows = BlowDetector(params['blow.dead_band_n'], params['blow.hysteresis_n'])
        tissue = SupportedObject(params['tissue.width_m'], params['blow.advance_slope_m_per_n'],
                                 params['blow.advance_offset_m'],
                                 contact_tolerance_m=params['blow.contact_tolerance_m'],
                                 exit_lookahead_s=params['situation.exit_lookahead_s'],
                                 model_contact=params['situation.model_contact'])
        walls = Walls(params['workspace.min_m'], params['workspace.max_m'],
                      params['workspace.stiffness_n_m'], params['workspace.damping_ns_m']) \
            if params['workspace.walls'] else None
        rotation = make_rotational_model(params) if params['axes'] == 5 else None
        return ChiselingModel(contact, air, params['low_pass.cutoff_rad_s'],
                              params['control_period_s'],
                              AXES.index(params['chiseling_axis']), blows, tissue,
                              params['force_range_n'], walls=walls, rotation=rotation,
                              torque_range_n_m=params['rotation.torque_range_nm'],
                              entry_sync_lag_s=params['situation.entry_sync_lag_s']
                              if params['situation.entry_sync'] else None)
    except ValueError as exc:
        raise ParameterError(f'virtual_model: {exc}') from None


def make_rotational_model(params):
    """Build the :class:`RotationalModel` of phi_y, phi_z from resolved parameters."""
    contact = ModelParameters(params['rotation.contact.inertia_kg_m2'],
                              params['rotation.contact.damping_nms_rad'],
                              params['rotation.contact.stiffness_nm_rad'])
    air = ModelParameters(params['rotation.air.inertia_kg_m2'],
                          params['rotation.air.damping_nms_rad'], 0.0)
    walls = Walls(params['rotation.workspace.min_rad'], params['rotation.workspace.max_rad'],
                  params['rotation.workspace.stiffness_nm_rad'],
                  params['rotation.workspace.damping_nms_rad']) \
        if params['workspace.walls'] else None
    return RotationalModel(contact, air, params['low_pass.cutoff_rad_s'],
                           params['control_period_s'], walls, params['rotation.torque_limit_nm'])
