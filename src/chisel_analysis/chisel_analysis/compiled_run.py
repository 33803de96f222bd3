"""The simulator's compiled fast path: :meth:`Simulation.run` on the compiled cycle.

Used by :class:`~chisel_analysis.simulator.Simulation` when its drive is ideal
and numba is available (docs/design.md, *Compiled cores*). Scripted samples
(or an open-loop operator's) without a sensor model run the whole loop
compiled; so does a hand operator (:mod:`chisel_analysis.compiled_hand`); another
closed-loop operator, and the sensor model, stay Python and are called once per
cycle between compiled cycles.
"""

import numpy as np

from chisel_force_sensor.operator import ScriptedOperator

from . import compiled, compiled_hand
from .run_data import RunData

__all__ = ['run_compiled']


def run_compiled(sim, samples, operator, n, start_ns=0, disturbance=None):
    """Run ``n`` cycles of ``sim`` (reset here) on the compiled cycle; return the RunData.

    Parameters
    ----------
    sim : Simulation
    samples : numpy.ndarray, shape (n, 6), or None
        The sensor samples, when scripted.
    operator : Operator or None
        The operator in the loop (already reset), when ``samples`` is None.
    n : int
    start_ns : int
    disturbance : array_like, shape (n, A), optional
        Drive input disturbance per cycle and axis [m/s].
    """
    cycle, loop = compiled.ensure_compiled()
    sim.reset()
    p = compiled.pack(sim)
    a = p.num_axes
    cols = compiled.out_columns(a)
    out = np.zeros((n, cols['drive_velocity_m_s'].stop))
    dist = np.zeros((n, a)) if disturbance is None else \
        np.ascontiguousarray(np.broadcast_to(np.asarray(disturbance, float), (n, a)))
    args = (p.ms, p.vec, p.sc, p.coef, p.pax, p.psc, p.columns)
    sensor = sim.sensor
    if sensor is not None and sensor.ideal:
        sensor = None   # every effect off: its step returns its input (no tare here)
    dt_s = sim.config['drive_sim']['control_period_s']
    if isinstance(operator, ScriptedOperator) and sensor is None:
        # Its samples are Scenario.samples' rows, bit for bit: taken at once,
        # and the whole loop runs compiled.
        samples = operator.scenario.samples(operator.dt_s)[:n]
        operator = None
    elif operator is not None and not operator.closed_loop and sensor is None:
        # An open-loop operator ignores the drive (Operator.closed_loop): its
        # samples are taken up front.
        zero = np.zeros(3)
        samples = np.array([operator.sample(k, k * dt_s, zero, zero) for k in range(n)],
                           dtype=float).reshape(n, 6)
        operator = None
    if operator is None and sensor is None:
        loop(np.ascontiguousarray(samples, dtype=float), dist, *args, out)
    elif sensor is None and compiled_hand.supports(operator):
        # The hand operator in the compiled loop (chisel_analysis.compiled_hand).
        loop_hand = compiled_hand.ensure_compiled()
        h = compiled_hand.pack_hand(operator, n, dt_s)
        loop_hand(h.open, h.x_int, h.v_int, h.hp, h.mp, h.blow_t, h.blow_v, h.state, dt_s,
                  dist, *args, out)
    else:
        x, v = p.vec[4], p.vec[5]
        for k in range(n):
            if operator is None:
                sample = samples[k]
            else:
                sample = operator.sample(k, k * dt_s, x[:3].copy(), v[:3].copy())
            if sensor is not None:
                sample = sensor.step(sample, v.copy())
            cycle(np.asarray(sample, dtype=float), dist[k], *args, out[k])
    run = RunData.empty(n, meta={'controller': sim.law.controller}, num_axes=a)
    run.t_ns[:] = start_ns + np.arange(n, dtype=np.int64) * sim.dt_ns
    for name, columns in cols.items():
        target = getattr(run, name)
        values = out[:, columns]
        target[...] = values.reshape(target.shape).astype(target.dtype)
    run.meta['rejected_samples'] = int(p.sc[6])
    # The Python drive ends where the compiled one did (a caller may read it).
    sim.drive.position, sim.drive.velocity = p.vec[4].copy(), p.vec[5].copy()
    sim.model.rejected_samples = int(p.sc[6])
    return run
