"""The virtual model's outputs as bytes (the node and the simulator publish the same)."""

from chisel_common.wire import graph_layouts

from .model_kernel import ModelValues

__all__ = ['output_bytes']


def output_bytes(t_ns, out, layouts=graph_layouts(3), resyncs=0):
    """CDR bytes of the reference, feed-forward and tissue messages of one cycle.

    ``out``: a :class:`~chisel_virtual_model.chiseling.ModelOutput` (arrays),
    or the compiled cycle's :class:`~chisel_virtual_model.model_kernel.ModelValues`
    (lists of the same fields).

    In the graph's ``layouts`` (:class:`~chisel_common.wire.GraphLayouts`):

    - reference: the proper model on the raw force at ``t_k``, then at ``t_k+1``
      (``<axis>_next``); effort = the raw force, held over the period, on both;
      then the counter ``resyncs`` (position: the model's re-syncs to the drive so
      far; velocity and effort 0);
    - feedforward: both feed-forward models on F_v (modified, then proper);
      effort = F_v;
    - tissue: supported object z, situation and split as positions;
      effort[0] = peak of a blow ending now.
    """
    if type(out) is ModelValues:
        return _row_bytes(t_ns, out.row, out.force_n, out.num_axes, layouts, resyncs)

    def floats(values):  # a ModelOutput's arrays, or a compiled cycle's lists
        return values if isinstance(values, list) else values.tolist()

    f_v = floats(out.filtered_force_n)
    f = floats(out.force_n)
    return (
        layouts.reference.encode(
            t_ns, floats(out.reference_position_m) + floats(out.reference_next_position_m)
            + [float(resyncs)],
            floats(out.reference_velocity_m_s) + floats(out.reference_next_velocity_m_s)
            + [0.0],
            f + f + [0.0]),
        layouts.feedforward.encode(
            t_ns, floats(out.feedforward_position_m) + floats(out.proper_feedforward_position_m),
            floats(out.feedforward_velocity_m_s) + floats(out.proper_feedforward_velocity_m_s),
            f_v + f_v),
        layouts.tissue.encode(t_ns,
                              (out.supported_position_m, float(out.contact), float(out.split)),
                              (out.blow_peak_n, 0.0, 0.0)),
    )


def _row_bytes(t_ns, r, f, a, layouts, resyncs):
    """:func:`output_bytes` of a compiled cycle: the same fields, sliced from its output row.

    The row's blocks of ``a`` floats: filtered force, reference position,
    velocity, next position, next velocity, feed-forward position, velocity,
    proper feed-forward position, velocity; then z, contact, split, peak.
    """
    a2, a3, a4, a5, a6, a7, a8, a9 = (i * a for i in range(2, 10))
    f_v = r[:a]
    return (
        layouts.reference.encode(t_ns, r[a:a2] + r[a3:a4] + [float(resyncs)],
                                 r[a2:a3] + r[a4:a5] + [0.0], f + f + [0.0]),
        layouts.feedforward.encode(t_ns, r[a5:a6] + r[a7:a8], r[a6:a7] + r[a8:a9], f_v + f_v),
        layouts.tissue.encode(t_ns, (r[a9], 1.0 if r[a9 + 1] != 0.0 else 0.0,
                                     1.0 if r[a9 + 2] != 0.0 else 0.0),
                              (r[a9 + 3], 0.0, 0.0)),
    )
