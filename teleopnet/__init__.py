"""teleopnet: passivity-based bilateral teleoperation over a real network.

Layout (one concept per module):

- ``arm``          Pinocchio arms (URDF, built-in ``planar2`` and ``sample6``), dynamics, integrator
- ``waves``        the scattering transformation (13) and wave power
- ``delay_rate``   Ṫ estimation from the peer's timestamps (Remark 4)
- ``packet``       the in-memory packet a law half sends and receives
- ``laws/``        one module per control law, each split in a local and a remote half
- ``human``, ``environment``  the passive terminations (A1)
- ``energy``       V₁, V₂, V₃, channel energy E(t) of (25), V(t)
- ``site``         one side of the teleoperator: arm + law half + Ṫ estimator + receive policy
- ``lockstep``     the deterministic simulator that runs both sites over a simulated channel
- ``scenario``     TOML scenarios, validated
"""

from teleopnet import native as _native  # noqa: F401  (first: compiled or source, see it)

__version__ = "0.1.0"
