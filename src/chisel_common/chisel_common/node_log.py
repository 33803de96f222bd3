"""A node logger for the 1 kHz paths: throttling and the caller's location without ``inspect``.

rclpy's ``RcutilsLogger.log`` finds its caller with ``inspect.getframeinfo``
and ``os.path.realpath`` on every call, *including* the calls a throttle
then suppresses: 0.5-0.7 ms a call on the 2-core machine (measured,
docs/results.md "Logging on the hot path"), half a control period. A
watchdog that warns "throttled to 1 Hz" on every stale cycle therefore made
each stale cycle longer, and a loaded loop fell further behind the more it
warned. :class:`NodeLog` keeps the throttle state per call site itself
(``sys._getframe``: the code object and line, a few hundred nanoseconds) and
hands an emitted line to rcutils through the same C function rclpy's logger
ends in, with the caller's function, file and line as rclpy would give them:
the console format, ``/rosout`` and the log files see the same record.

If that function is not in the installed rclpy, every line goes through the
node's own rclpy logger instead (correct, only slow) and the first one says
so in a warning: the fallback is loud, never silent.
"""

import sys
import time

__all__ = ['NodeLog', 'fast_path_available']

try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    _EMIT = _rclpy.rclpy_logging_rcutils_log
except (ImportError, AttributeError):  # pragma: no cover - depends on rclpy
    _EMIT = None


def fast_path_available():
    """Return whether lines go to rcutils directly (the pinned rclpy's path)."""
    return _EMIT is not None


class NodeLog:
    """``debug``/``info``/``warning``/``error`` of a node, cheap when throttled.

    Parameters
    ----------
    logger : rclpy.impl.rcutils_logger.RcutilsLogger
        The node's logger (``node.get_logger()``): its name and level are used.
    clock_s : callable
        Monotonic seconds for the throttle (default ``time.monotonic``).
    """

    # rcutils severities (rclpy.logging.LoggingSeverity).
    DEBUG, INFO, WARN, ERROR = 10, 20, 30, 40

    def __init__(self, logger, clock_s=time.monotonic):
        self._logger = logger
        self.name = logger.name
        self._clock_s = clock_s
        self._last_s = {}
        self._warned_slow = False
        #: Lines a throttle suppressed so far.
        self.suppressed = 0

    def debug(self, message, throttle_s=None):
        """Log ``message`` at DEBUG; at most once per ``throttle_s`` seconds from the call site."""
        return self._log(self.DEBUG, message, throttle_s)

    def info(self, message, throttle_s=None):
        """Log ``message`` at INFO; at most once per ``throttle_s`` seconds from the call site."""
        return self._log(self.INFO, message, throttle_s)

    def warning(self, message, throttle_s=None):
        """Log ``message`` at WARN; at most once per ``throttle_s`` seconds from the call site."""
        return self._log(self.WARN, message, throttle_s)

    def error(self, message, throttle_s=None):
        """Log ``message`` at ERROR; at most once per ``throttle_s`` seconds from the call site."""
        return self._log(self.ERROR, message, throttle_s)

    def _log(self, severity, message, throttle_s):
        """Return whether the line was emitted."""
        caller = sys._getframe(2)
        if throttle_s is not None:
            key = (caller.f_code, caller.f_lineno)
            now = self._clock_s()
            last = self._last_s.get(key)
            if last is not None and now - last < throttle_s:
                self.suppressed += 1
                return False
            self._last_s[key] = now
        if not self._logger.is_enabled_for(severity):
            return False
        if _EMIT is None:  # pragma: no cover - depends on rclpy
            return self._log_slow(severity, message)
        code = caller.f_code
        _EMIT(severity, self.name, message, code.co_name, code.co_filename, caller.f_lineno)
        return True

    def _log_slow(self, severity, message):  # pragma: no cover - depends on rclpy
        if not self._warned_slow:
            self._warned_slow = True
            self._logger.warning('rclpy has no rclpy_logging_rcutils_log: each log line costs'
                                 ' ~0.5 ms of the control loop (chisel_common.node_log)')
        return self._logger.log(message, severity)
