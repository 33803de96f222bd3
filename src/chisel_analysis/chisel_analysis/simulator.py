"""In-process simulation of the whole force display loop (docs/design.md).

The same cores the nodes call, chained in the cycle order of docs/design.md, in
one process: the reference a lock-step graph run must reproduce to 1e-12, and
the fast path for analysis, sweeps and tests.
"""

import warnings

import numpy as np

from chisel_admittance.messages import command_bytes
from chisel_admittance.parameters import make_admittance_law
from chisel_bag.writer import BagWriter
from chisel_common import topics
from chisel_common.wire import WrenchLayout, graph_layouts
from chisel_drive_sim.messages import joint_states_bytes
from chisel_drive_sim.parameters import make_drive
from chisel_force_sensor.operator import Operator
from chisel_force_sensor.parameters import make_sensor_model
from chisel_virtual_model.messages import output_bytes
from chisel_virtual_model.parameters import make_chiseling_model

from . import compiled as compiled_cores
from .compiled_run import run_compiled
from .run_data import RunData, bag_custom_data, meta_from_custom_data

__all__ = ['Simulation', 'period_ns']


def period_ns(config):
    """Return the control period in integer nanoseconds."""
    return int(round(config['drive_sim']['control_period_s'] * 1e9))


class Simulation:
    """The closed loop: operator force -> virtual model -> controller -> drive.

    Parameters
    ----------
    config : dict
        ``{node: {name: value}}`` from :func:`chisel_analysis.config.load_config`.
    compiled : bool or None
        Run the compiled cycle (:mod:`chisel_analysis.compiled`, docs/design.md,
        *Compiled cores*): None (default) when numba is available and the
        drive is ideal, else the Python cores, with one warning line if numba
        is missing or fails to compile; True requires it; False runs the
        Python cores, the reference. :attr:`compiled` says which runs.
    """

    def __init__(self, config, compiled=None):
        self.config = config
        self.dt_ns = period_ns(config)
        self.drive = make_drive(config['drive_sim'])
        self.model = make_chiseling_model(config['virtual_model'])
        self.law = make_admittance_law(config['admittance'])
        # The sensor's own dynamics (docs/design.md, "The force sensor model");
        # None is the ideal sensor without the model.
        self.sensor = make_sensor_model(config['force_sensor'])
        self.frame_id = config['force_sensor']['frame_id']
        self.names = topics.joint_names(config['drive_sim']['axes'])
        # The nodes' codecs: a bag written here holds the bytes the graph publishes.
        self.layouts = graph_layouts(len(self.names))
        self.wrench_layout = WrenchLayout(self.frame_id)
        # The wrench columns driving the model's axes (fx fy fz, then ty tz).
        self.columns = [topics.WRENCH_COLUMNS[a] for a in self.names]
        self.compiled = _use_compiled(self, compiled)

    def reset(self):
        """Every block back to its initial state; models start at the drive."""
        self.drive.reset()
        self.model.reset(self.drive.position)
        self.law.reset()
        if self.sensor is not None:
            self.sensor.reset()

    def run(self, operator, *, start_ns=0, on_cycle=None, disturbance=None):
        """Run the loop against ``operator``, one sensor sample per cycle; return the run.

        Parameters
        ----------
        operator : Operator, or array_like, shape (N, 6)
            A :class:`chisel_force_sensor.operator.Operator` (reset here, then
            sampled in cycle ``k`` from the drive state measured at ``t_k``,
            step 2 of the cycle in docs/design.md; its ``num_samples()`` cycles),
            or the operator's sensor samples ``(fx, fy, fz, tx, ty, tz)`` for
            cycles 0..N-1 (a scripted scenario's, or a bag's recorded wrench).
        start_ns : int
            Time of cycle 0; cycle ``k`` is at ``start_ns + k*dt``.
        on_cycle : callable, optional
            ``on_cycle(t_ns, messages)`` with the cycle's ``[(topic, data), ...]``,
            ``data`` the CDR bytes the graph's nodes publish for it
            (:mod:`chisel_common.wire`), in the order the graph publishes them
            (for bag writing).
        disturbance : array_like, shape (N, A), optional
            Drive input disturbance ``d`` per cycle and axis [m/s] (A = 3 or 5).

        Returns
        -------
        RunData
        """
        dt_s = self.config['drive_sim']['control_period_s']
        if not isinstance(operator, Operator):
            samples, operator = np.asarray(operator, dtype=float), None
            if samples.ndim != 2 or samples.shape[1] != 6:
                raise ValueError(f'operator samples must have shape (N, 6), got'
                                 f' {samples.shape}')
            n = samples.shape[0]
        else:
            if operator.dt_s != dt_s:
                raise ValueError(f'the operator samples every {operator.dt_s} s, the loop runs'
                                 f' every {dt_s} s')
            operator.reset()
            n = operator.num_samples()
        if self.compiled and on_cycle is None:
            return run_compiled(self, None if operator is not None else samples, operator, n,
                                start_ns=start_ns, disturbance=disturbance)
        self.reset()
        run = RunData.empty(n, meta={'controller': self.law.controller},
                            num_axes=len(self.names))
        drive, model, law, sensor = self.drive, self.model, self.law, self.sensor
        columns, layouts, wrench_layout = self.columns, self.layouts, self.wrench_layout
        for k in range(n):
            t_ns = start_ns + k * self.dt_ns
            x_d = drive.position.copy()
            v_d = drive.velocity.copy()
            if operator is None:
                sample = samples[k]
            else:
                sample = operator.sample(k, k * dt_s, x_d[:3], v_d[:3])
            # Step 2, the sensor model: F_k as the sensor reads the hand's force;
            # the operator above has seen its own force, the rest sees F_k.
            if sensor is not None:
                sample = sensor.step(sample, v_d)
            force = [sample[c] for c in columns]
            out = model.step(force, x_d)
            cmd = law.step(out.reference_position_m, x_d, out.feedforward_velocity_m_s,
                           out.proper_feedforward_velocity_m_s, out.reference_velocity_m_s,
                           out.reference_next_velocity_m_s)
            # The force too: a compliant servo yields to it (d = c F).
            drive.step(cmd.velocity_m_s, 0.0 if disturbance is None else disturbance[k], force)
            run.t_ns[k] = t_ns
            run.wrench[k] = sample
            run.filtered_force_n[k] = out.filtered_force_n
            run.reference_position_m[k] = out.reference_position_m
            run.reference_velocity_m_s[k] = out.reference_velocity_m_s
            run.reference_next_position_m[k] = out.reference_next_position_m
            run.reference_next_velocity_m_s[k] = out.reference_next_velocity_m_s
            run.feedforward_position_m[k] = out.feedforward_position_m
            run.feedforward_velocity_m_s[k] = out.feedforward_velocity_m_s
            run.proper_feedforward_position_m[k] = out.proper_feedforward_position_m
            run.proper_feedforward_velocity_m_s[k] = out.proper_feedforward_velocity_m_s
            run.supported_position_m[k] = out.supported_position_m
            run.contact[k] = out.contact
            run.split[k] = out.split
            run.blow_peak_n[k] = out.blow_peak_n
            run.command_m_s[k] = cmd.velocity_m_s
            run.drive_position_m[k] = x_d
            run.drive_velocity_m_s[k] = v_d
            if on_cycle is not None:
                reference, feedforward, tissue = output_bytes(t_ns, out, layouts)
                on_cycle(t_ns, [
                    (topics.JOINT_STATES, joint_states_bytes(t_ns, x_d, v_d,
                                                             layouts.joint_states)),
                    (topics.WRENCH, wrench_layout.encode(t_ns, sample)),
                    (topics.REFERENCE, reference),
                    (topics.FEEDFORWARD, feedforward),
                    (topics.TISSUE, tissue),
                    (topics.COMMAND, command_bytes(t_ns, cmd.velocity_m_s, layouts.command)),
                ])
        run.meta['rejected_samples'] = model.rejected_samples
        return run


# ---------------------------------------------------------------- the compiled fast path
_WARNED = []  # the fallback is said once per process


def _use_compiled(sim, wanted):
    """Decide whether ``sim`` runs the compiled cycle (compiling it now if so)."""
    if wanted is False:
        return False
    why = compiled_cores.supports(sim)
    if why:
        if wanted:
            raise ValueError(f'compiled=True: {why}')
        return False
    try:
        compiled_cores.ensure_compiled()
    except Exception as exc:  # numba missing or the kernel failing to compile
        if wanted:
            raise RuntimeError(f'compiled=True, but the compiled cycle is unavailable: {exc}') \
                from exc
        first = (str(exc).strip().splitlines() or [''])[0]
        if _WARNED:
            return False
        _WARNED.append(True)
        warnings.warn(f'chisel_analysis: compiled cycle unavailable ({type(exc).__name__}:'
                      f' {first}); running the Python cores', RuntimeWarning, stacklevel=3)
        return False
    return True


def simulate_to_bag(config, operator, bag_dir, *, custom_data=None, start_ns=0,
                    per_message=False):
    """Run the simulation and write the six signal topics as a rosbag2 bag.

    Messages carry the stamps ``t_k``; ``log_time`` and ``publish_time`` are
    ``t_k`` too (simulated time), so the bag replays with the control timing.
    ``operator`` is an Operator or its samples, as in :meth:`Simulation.run`.
    The run is simulated first, then its arrays are encoded per topic
    (``encode_many``) and written in one batch, in the order the graph publishes
    (per cycle: the topics of :meth:`Simulation.run`'s ``on_cycle``); with
    ``per_message`` each cycle's messages are encoded and written as it runs
    (the reference the batch must equal byte for byte).

    Returns
    -------
    RunData
    """
    sim = Simulation(config)
    meta = bag_custom_data(config, sim.law.controller, source='chisel sim')
    meta.update(custom_data or {})
    with BagWriter(bag_dir, flush_interval_s=None, custom_data=meta) as writer:
        for topic in topics.GRAPH_TOPICS:
            writer.add_topic(topic, topics.TOPIC_TYPES[topic])
        if per_message:
            def write(t_ns, messages):
                for topic, data in messages:
                    writer.write(topic, data, t_ns, t_ns)

            run = sim.run(operator, start_ns=start_ns, on_cycle=write)
        else:
            run = sim.run(operator, start_ns=start_ns)
            names, datas = zip(*_cycle_messages(sim, run))
            n = run.num_samples
            interleaved = [None] * (len(datas) * n)
            for i, data in enumerate(datas):
                interleaved[i::len(datas)] = data
            writer.write_many(list(names) * n, interleaved,
                              np.repeat(run.t_ns, len(datas)))
    run.meta.update(meta_from_custom_data(meta))
    return run


def _cycle_messages(sim, run):
    """Return ``[(topic, bytes per cycle), ...]`` of ``run``, in ``on_cycle``'s order."""
    layouts, t = sim.layouts, run.t_ns
    force = _model_force_n(sim.model, run.wrench[:, sim.columns])
    twice = np.hstack  # the reference and the feed-forward carry two states' axes each
    tissue = np.column_stack([run.supported_position_m, run.contact, run.split])
    no_peak = np.zeros((run.num_samples, 2))
    none = np.zeros((run.num_samples, 1))  # the reference's re-sync counter
    return [
        (topics.JOINT_STATES, layouts.joint_states.encode_many(t, run.drive_position_m,
                                                               run.drive_velocity_m_s)),
        (topics.WRENCH, sim.wrench_layout.encode_many(t, run.wrench)),
        (topics.REFERENCE, layouts.reference.encode_many(  # no re-syncs in a simulation
            t, twice([run.reference_position_m, run.reference_next_position_m, none]),
            twice([run.reference_velocity_m_s, run.reference_next_velocity_m_s, none]),
            twice([force, force, none]))),
        (topics.FEEDFORWARD, layouts.feedforward.encode_many(
            t, twice([run.feedforward_position_m, run.proper_feedforward_position_m]),
            twice([run.feedforward_velocity_m_s, run.proper_feedforward_velocity_m_s]),
            twice([run.filtered_force_n, run.filtered_force_n]))),
        (topics.TISSUE, layouts.tissue.encode_many(
            t, tissue, np.column_stack([run.blow_peak_n, no_peak]))),
        (topics.COMMAND, layouts.command.encode_many(t, run.command_m_s)),
    ]


def _model_force_n(model, force):
    """Return the model's ``force_n`` output per cycle from its raw input ``force`` (N, A).

    What :meth:`ChiselingModel.step` reports: a sample it rejects (not finite,
    beyond the range) replaced by the last accepted one (zero before any), the
    torques clipped to the rotation's limit.
    """
    limits = np.asarray(model._limits)
    accepted = np.all(np.isfinite(force) & (np.abs(force) <= limits), axis=1)
    last = np.maximum.accumulate(np.where(accepted, np.arange(force.shape[0]), -1))
    out = np.where((last >= 0)[:, None], force[np.maximum(last, 0)], 0.0)
    if model.rotation is not None:
        n, limit = model._num_translations, model.rotation.torque_limit_nm
        out[:, n:] = np.clip(out[:, n:], -limit, limit)
    return out
