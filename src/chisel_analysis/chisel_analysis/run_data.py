"""One run of the force display as arrays, from the simulator or from any bag.

:class:`RunData` is what analysis and plotting work on. The simulator fills it
directly; :func:`read_run` decodes it from the six signal topics of a bag, so
graph-recorded and simulator-written bags are analysed by the same code.
"""

from dataclasses import dataclass, field, fields

import numpy as np

from chisel_bag.info import bag_info
from chisel_bag.reader import messages_by_stamp
from chisel_common import topics, wire

__all__ = ['RunData', 'read_run', 'bag_custom_data', 'meta_from_custom_data']


@dataclass
class RunData:
    """Signals of a run, one row per control cycle ``k`` (time ``t_ns[k]``).

    Per-axis arrays have shape ``(N, A)``: x, y, z [m, m/s, N], and with five
    axes then phi_y, phi_z [rad, rad/s, N m] (``filtered_force_n`` holds the
    filtered torque there); scalar signals ``(N,)``. ``reference_next_*`` is
    the reference at ``t_k+1`` as the model computed it in cycle ``k`` (the
    model-following law's input); NaN when read from a bag recorded before the
    reference message carried it.
    """

    t_ns: np.ndarray
    wrench: np.ndarray                       # (N, 6) fx fy fz tx ty tz, raw
    filtered_force_n: np.ndarray
    reference_position_m: np.ndarray
    reference_velocity_m_s: np.ndarray
    reference_next_position_m: np.ndarray    # the reference at t_k+1 (NaN: not recorded)
    reference_next_velocity_m_s: np.ndarray
    feedforward_position_m: np.ndarray       # modified model P~_V(F_v)
    feedforward_velocity_m_s: np.ndarray
    proper_feedforward_position_m: np.ndarray
    proper_feedforward_velocity_m_s: np.ndarray
    supported_position_m: np.ndarray         # z
    contact: np.ndarray                      # bool, chiseling axis in situation (a)
    split: np.ndarray                        # bool
    blow_peak_n: np.ndarray                  # peak of a blow ending at k, else 0
    command_m_s: np.ndarray
    drive_position_m: np.ndarray
    drive_velocity_m_s: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def num_samples(self):
        """Number of control cycles."""
        return int(self.t_ns.shape[0])

    @property
    def num_axes(self):
        """Number of axes (3 or 5)."""
        return int(self.drive_position_m.shape[1])

    @property
    def axis_names(self):
        """The joint names of the per-axis columns."""
        return topics.joint_names(self.num_axes)

    @property
    def time_s(self):
        """Sample times relative to the first sample [s]."""
        return (self.t_ns - self.t_ns[0]) * 1e-9

    def arrays(self):
        """Name -> array for every signal (not ``meta``)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != 'meta'}

    @classmethod
    def empty(cls, n, meta=None, num_axes=3):
        """Zero-filled arrays for ``n`` cycles of ``num_axes`` axes."""
        kw = {}
        for f in fields(cls):
            if f.name == 'meta':
                continue
            if f.name == 't_ns':
                kw[f.name] = np.zeros(n, dtype=np.int64)
            elif f.name in ('contact', 'split'):
                kw[f.name] = np.zeros(n, dtype=bool)
            elif f.name in ('supported_position_m', 'blow_peak_n'):
                kw[f.name] = np.zeros(n)
            elif f.name == 'wrench':
                kw[f.name] = np.zeros((n, 6))
            else:
                kw[f.name] = np.zeros((n, num_axes))
        return cls(meta=dict(meta or {}), **kw)


def bag_custom_data(config, controller, source):
    """Return the facts analysis needs from a bag, for its metadata ``custom_data``."""
    model = config['virtual_model']
    return {
        'chisel.controller': controller,
        'chisel.source': source,
        'chisel.chiseling_axis': model['chiseling_axis'],
        'chisel.tissue_width_m': repr(model['tissue.width_m']),
        'chisel.dead_band_n': repr(model['blow.dead_band_n']),
        'chisel.control_period_s': repr(config['drive_sim']['control_period_s']),
        'chisel.axes': str(config['drive_sim']['axes']),
    }


def meta_from_custom_data(custom_data):
    """Run facts from a bag's ``custom_data`` (``chisel.<name>`` keys, string values)."""
    return {k[len('chisel.'):]: v for k, v in (custom_data or {}).items()
            if k.startswith('chisel.')}


def read_run(bag_path):
    """Decode a bag's six signal topics into a :class:`RunData`.

    Messages are aligned by header stamp (the stamp of sensor sample ``k``),
    one per stamp and topic, the first received winning
    (:func:`chisel_bag.reader.messages_by_stamp`); only cycles present
    on every model-side topic are kept, so a run cut short
    (a killed recorder) still decodes. The drive's joint states carry the
    drive's own sample time: equal to ``t_k`` in lock-step and in the
    simulator. In a realtime run the drive state has its own stamps and the
    controller may skip a cycle under load; each model cycle ``t_k`` then takes
    the latest command and drive state stamped at or before ``t_k`` (what was in
    effect), and ``meta['alignment']`` says which alignment was used.

    Raises
    ------
    ValueError
        If a signal topic is missing from the bag or a message does not decode.
    """
    info = bag_info(bag_path)
    present = {t.name for t in info.topics}
    missing = [t for t in topics.GRAPH_TOPICS if t not in present]
    if missing:
        raise ValueError(f'{bag_path}: bag lacks signal topics {missing}')

    # Bytes by topic and stamp; decoded below, once the axes are known.
    by_topic = messages_by_stamp(bag_path, topics.GRAPH_TOPICS)
    # The model publishes wrench-stamped outputs for every sample it takes;
    # the command and the drive state are joined "as of" t_k (see above).
    asof = (topics.COMMAND, topics.JOINT_STATES)
    stamps = sorted(set.intersection(*(set(d) for t, d in by_topic.items() if t not in asof)))
    exact = {t: all(k in by_topic[t] for k in stamps) for t in asof}
    for topic in asof:
        if exact[topic]:
            continue
        have = np.array(sorted(by_topic[topic]), dtype=np.int64)
        pick = np.searchsorted(have, np.array(stamps, dtype=np.int64), side='right') - 1
        keep = pick >= 0
        stamps = [t for t, ok in zip(stamps, keep) if ok]
        pick = pick[keep]
        by_topic[topic] = {t: by_topic[topic][int(have[j])] for t, j in zip(stamps, pick)}
    meta = meta_from_custom_data(getattr(info, 'custom_data', None))
    meta['alignment'] = 'by stamp' if all(exact.values()) else \
        'command and drive state: latest at or before t_k'
    if not stamps:
        raise ValueError(f'{bag_path}: no cycle is present on every signal topic')
    # The axes are the joints the drive reports (x y z, or with phi_y phi_z).
    first = _decode(bag_path, topics.JOINT_STATES, stamps[0],
                    by_topic[topics.JOINT_STATES][stamps[0]], wire.decode_joint_state)
    num_axes = 5 if topics.ROTATION_AXES[0] in first['name'] else 3
    layouts = wire.graph_layouts(num_axes)
    reference = layouts.reference
    first = _decode(bag_path, topics.REFERENCE, stamps[0],
                    by_topic[topics.REFERENCE][stamps[0]], wire.decode_joint_state)
    has_next = topics.next_joints(layouts.names)[0] in first['name']
    if not has_next:  # recorded before the reference carried its next state
        reference = wire.JointStateLayout(layouts.names)
    elif topics.RESYNC_JOINT not in first['name']:  # nor its re-sync counter
        reference = wire.JointStateLayout(layouts.names + topics.next_joints(layouts.names))

    def column(topic, layout):
        """Decode the topic at ``stamps``: its filled fields, each an (N, joints) array."""
        decoded = [_decode(bag_path, topic, t, by_topic[topic][t], layout.decode_all)[1]
                   for t in stamps]
        return [np.array([d[j] for d in decoded], dtype=float).reshape(len(stamps), -1)
                for j in range(len(layout.fields))]

    a = num_axes
    run = RunData.empty(len(stamps), meta=meta, num_axes=a)
    run.t_ns[:] = stamps
    wrench = wire.WrenchLayout(topics.SENSOR_FRAME)
    run.wrench[:] = [_decode(bag_path, topics.WRENCH, t, by_topic[topics.WRENCH][t],
                             wrench.decode)[1] for t in stamps]
    position, velocity, _ = column(topics.REFERENCE, reference)
    run.reference_position_m[:] = position[:, :a]
    run.reference_velocity_m_s[:] = velocity[:, :a]
    if has_next:
        run.reference_next_position_m[:] = position[:, a:2 * a]
        run.reference_next_velocity_m_s[:] = velocity[:, a:2 * a]
    else:
        run.reference_next_position_m[:] = np.nan
        run.reference_next_velocity_m_s[:] = np.nan
    position, velocity, effort = column(topics.FEEDFORWARD, layouts.feedforward)
    run.feedforward_position_m[:] = position[:, :a]
    run.feedforward_velocity_m_s[:] = velocity[:, :a]
    run.proper_feedforward_position_m[:] = position[:, a:]
    run.proper_feedforward_velocity_m_s[:] = velocity[:, a:]
    run.filtered_force_n[:] = effort[:, :a]
    position, effort = column(topics.TISSUE, layouts.tissue)
    run.supported_position_m[:] = position[:, 0]
    run.contact[:] = position[:, 1] > 0.5
    run.split[:] = position[:, 2] > 0.5
    run.blow_peak_n[:] = effort[:, 0]
    run.command_m_s[:] = column(topics.COMMAND, layouts.command)[0]
    run.drive_position_m[:], run.drive_velocity_m_s[:] = column(topics.JOINT_STATES,
                                                                layouts.joint_states)
    return run


def _decode(bag_path, topic, t_ns, data, decoder):
    """``decoder(data)``; a message that does not decode is a ValueError naming it."""
    try:
        return decoder(data)
    except wire.CdrError as exc:
        raise ValueError(f'{bag_path}: the message on {topic} stamped {t_ns} ns is not'
                         f' a valid {topics.TOPIC_TYPES[topic].split("/")[-1]}'
                         f' (CDR decoding failed: {exc})') from None
