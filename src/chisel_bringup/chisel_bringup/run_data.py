"""One run of the force display as arrays, from the simulator or from any bag.

:class:`RunData` is what analysis and plotting work on. The simulator fills it
directly; :func:`read_run` decodes it from the six signal topics of a bag, so
graph-recorded and simulator-written bags are analysed by the same code.
"""

from dataclasses import dataclass, field, fields

import numpy as np

from chisel_common import topics

__all__ = ['RunData', 'read_run', 'meta_from_custom_data']


@dataclass
class RunData:
    """Signals of a run, one row per control cycle ``k`` (time ``t_ns[k]``).

    Per-axis arrays have shape ``(N, 3)`` (x, y, z); scalar signals ``(N,)``.
    """

    t_ns: np.ndarray
    wrench: np.ndarray                       # (N, 6) fx fy fz tx ty tz, raw
    filtered_force_n: np.ndarray
    reference_position_m: np.ndarray
    reference_velocity_m_s: np.ndarray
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
    def time_s(self):
        """Sample times relative to the first sample [s]."""
        return (self.t_ns - self.t_ns[0]) * 1e-9

    def arrays(self):
        """Name -> array for every signal (not ``meta``)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != 'meta'}

    @classmethod
    def empty(cls, n, meta=None):
        """Zero-filled arrays for ``n`` cycles."""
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
                kw[f.name] = np.zeros((n, 3))
        return cls(meta=dict(meta or {}), **kw)


def meta_from_custom_data(custom_data):
    """Run facts from a bag's ``custom_data`` (``chisel.<name>`` keys, string values)."""
    return {k[len('chisel.'):]: v for k, v in (custom_data or {}).items()
            if k.startswith('chisel.')}


def read_run(bag_path):
    """Decode a bag's six signal topics into a :class:`RunData`.

    Messages are aligned by header stamp (the stamp of sensor sample ``k``);
    only cycles present on every topic are kept, so a run cut short (a killed
    recorder) still decodes.

    Raises
    ------
    ValueError
        If a signal topic is missing from the bag.
    """
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from chisel_common.messages import joint_field, ns_from_stamp, wrench_values
    from .bag import bag_info, read_messages

    info = bag_info(bag_path)
    present = {t.name for t in info.topics}
    missing = [t for t in topics.GRAPH_TOPICS if t not in present]
    if missing:
        raise ValueError(f'{bag_path}: bag lacks signal topics {missing}')
    by_topic = {t: {} for t in topics.GRAPH_TOPICS}
    for rec in read_messages(bag_path, topics=topics.GRAPH_TOPICS):
        cls = WrenchStamped if rec.topic == topics.WRENCH else JointState
        msg = deserialize_message(rec.data, cls)
        by_topic[rec.topic][ns_from_stamp(msg.header.stamp)] = msg
    stamps = sorted(set.intersection(*(set(d) for d in by_topic.values())))
    meta = meta_from_custom_data(getattr(info, 'custom_data', None))
    run = RunData.empty(len(stamps), meta=meta)
    run.t_ns[:] = stamps
    axes = topics.AXES
    proper = topics.FEEDFORWARD_JOINTS[3:]
    for i, t in enumerate(stamps):
        run.wrench[i] = wrench_values(by_topic[topics.WRENCH][t])
        ref = by_topic[topics.REFERENCE][t]
        run.reference_position_m[i] = joint_field(ref, 'position', axes)
        run.reference_velocity_m_s[i] = joint_field(ref, 'velocity', axes)
        ff = by_topic[topics.FEEDFORWARD][t]
        run.feedforward_position_m[i] = joint_field(ff, 'position', axes)
        run.feedforward_velocity_m_s[i] = joint_field(ff, 'velocity', axes)
        run.proper_feedforward_position_m[i] = joint_field(ff, 'position', proper)
        run.proper_feedforward_velocity_m_s[i] = joint_field(ff, 'velocity', proper)
        run.filtered_force_n[i] = joint_field(ff, 'effort', axes)
        tissue = by_topic[topics.TISSUE][t]
        z, contact, split = joint_field(tissue, 'position', topics.TISSUE_JOINTS)
        run.supported_position_m[i] = z
        run.contact[i] = contact > 0.5
        run.split[i] = split > 0.5
        run.blow_peak_n[i] = joint_field(tissue, 'effort', topics.TISSUE_JOINTS[:1])[0]
        run.command_m_s[i] = joint_field(by_topic[topics.COMMAND][t], 'velocity', axes)
        js = by_topic[topics.JOINT_STATES][t]
        run.drive_position_m[i] = joint_field(js, 'position', axes)
        run.drive_velocity_m_s[i] = joint_field(js, 'velocity', axes)
    return run
