"""netem: a netem-style impairment layer (delay, loss, duplication, reordering).

Pure logic, shared by the lockstep simulator (simulated time) and the Zenoh proxy (real time):

- ``delay``    delay models drawn by send time, with the ground-truth T(t) and Ṫ at the receiver
- ``loss``     Bernoulli and Gilbert–Elliott loss
- ``channel``  :class:`Direction`, one impaired direction, and its spec :class:`DirectionSpec`
"""

import teleopnet.native  # noqa: F401  (first: compiled or source, see it)
from netem.channel import Direction, DirectionSpec, DirectionStats, GroundTruth
from netem.delay import (
    EXAMPLE_TRACE,
    ConstantDelay,
    DelayModel,
    NormalDelay,
    ParetoDelay,
    SinusoidDelay,
    StepsDelay,
    TraceDelay,
    UniformDelay,
    delay_model_from_spec,
    load_trace,
)
from netem.loss import (
    BernoulliLoss,
    GilbertElliottLoss,
    LossModel,
    NoLoss,
    loss_model_from_spec,
)

__all__ = [
    "EXAMPLE_TRACE",
    "BernoulliLoss",
    "ConstantDelay",
    "DelayModel",
    "Direction",
    "DirectionSpec",
    "DirectionStats",
    "GilbertElliottLoss",
    "GroundTruth",
    "LossModel",
    "NoLoss",
    "NormalDelay",
    "ParetoDelay",
    "SinusoidDelay",
    "StepsDelay",
    "TraceDelay",
    "UniformDelay",
    "delay_model_from_spec",
    "load_trace",
    "loss_model_from_spec",
]
