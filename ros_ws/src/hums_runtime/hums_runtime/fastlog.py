from __future__ import annotations

import sys


class FastLog:
    """A node's rcutils logger without rclpy's per-call caller lookup, for lines logged while data
    flows (the MMAE node's decision every revolution).

    ``RcutilsLogger.log`` builds a ``CallerId`` on every call with ``inspect.getframeinfo``,
    which reads the caller's source file: ~5 ms per line measured in the MMAE node (scipy and
    numba imported), which held up the sample stream once per revolution. This passes the
    caller's function, file and line straight from its frame to the same rcutils call, so the
    console format and /rosout are unchanged. Falls back to the node's logger if that private
    call is not there (another rclpy version).
    """

    def __init__(self, node):
        from rclpy.impl.logging_severity import LoggingSeverity

        self.logger = node.get_logger()
        self.name = self.logger.name
        self.severity = LoggingSeverity
        try:
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

            self._emit = _rclpy.rclpy_logging_rcutils_log
            self._enabled = _rclpy.rclpy_logging_logger_is_enabled_for
        except (ImportError, AttributeError):
            self._emit = None

    def _log(self, severity, message: str) -> None:
        if self._emit is None:
            self.logger.log(message, severity)
            return
        if not self._enabled(self.name, severity):
            return
        f = sys._getframe(2)
        self._emit(severity, self.name, message, f.f_code.co_name, f.f_code.co_filename,
                   f.f_lineno)

    def info(self, message: str) -> None:
        self._log(self.severity.INFO, message)

    def warning(self, message: str) -> None:
        self._log(self.severity.WARN, message)
