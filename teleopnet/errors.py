"""One exception base for the project; subclasses also inherit the matching builtin."""

from __future__ import annotations


class TeleopError(Exception):
    """Base of every error teleopnet raises on purpose. Its message is one line for the user."""


class ConfigError(TeleopError, ValueError):
    """A parameter, flag or scenario value is out of range or of the wrong type."""


class ScenarioError(ConfigError):
    """A scenario file cannot be read or fails validation."""


class ArmError(TeleopError, ValueError):
    """An arm cannot be loaded or does not fit (unknown name, bad URDF, DOF mismatch)."""


class DecodeError(TeleopError, ValueError):
    """A packet failed validation; it is counted and dropped, never applied."""


class WireError(DecodeError):
    """A received message (a site packet, an operator message) failed validation. ``reason`` is
    a short code (``teleopnet.wire.REASONS``, ``teleopnet.operator.messages.REASONS``): the key
    its rejection is counted under; the message is one line naming the field and the fix."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class Diverged(TeleopError, ArithmeticError):
    """The simulated teleoperator left its bounded region (state too large or not finite)."""

    def __init__(self, t_s: float, reason: str) -> None:
        super().__init__(f"diverged at t={t_s:.3f} s: {reason}")
        self.t_s = t_s
        self.reason = reason
