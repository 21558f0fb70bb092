"""The real-time site processes: ``teleop-local`` (``sites.local``) and ``teleop-remote``
(``sites.remote``), sharing the loop of ``sites.runner``."""
