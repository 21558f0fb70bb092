"""netem: a netem-style impairment layer (delay, loss, duplication, reordering).

Pure logic, shared by the lockstep simulator (simulated time) and the Zenoh proxy (real time):

- ``spec``          the spec tables' schemas (msgspec Structs: units, bounds, cross-field checks)
- ``delay``         delay models drawn by send time, the ground-truth T(t) and Ṫ at the receiver
- ``delay_traces``  the ``t_s,delay_s`` CSV traces the ``trace`` delay model replays
- ``loss``          Bernoulli and Gilbert–Elliott loss
- ``channel``       :class:`Direction`, one impaired direction; its spec :class:`DirectionSpec`
"""

import teleopnet.native  # noqa: F401  (first: compiled or source, see it)
from netem.channel import Direction, DirectionSpec, DirectionStats, GroundTruth
from netem.delay import (
    ConstantDelay,
    DelayModel,
    NormalDelay,
    ParetoDelay,
    SinusoidDelay,
    StepsDelay,
    TraceDelay,
    UniformDelay,
    delay_model_from_spec,
)
from netem.delay_traces import EXAMPLE_TRACE, load_trace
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
