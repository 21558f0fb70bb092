"""The real-time site processes: ``teleop-local`` (``sites.local``) and ``teleop-remote``
(``sites.remote``), sharing the loop of ``sites.runner``."""

import teleopnet.native  # noqa: F401  (first: compiled or source, see it)
