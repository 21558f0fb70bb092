"""Recording runs as MCAP files: ``--record`` and ``teleop report``'s input.

- ``writer``          the bounded queue and writer thread a process records through
- ``reader``          reading a recording back, complete or cut short by a crash
- ``convert``         a lockstep run written as the sites' tick channels (``teleop sim --record``)
- ``mcap_internals``  the one module relying on ``mcap``'s private names (memory, chunk deferral)
"""
