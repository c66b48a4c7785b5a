"""Networks as TensorDict modules: encoders, the recurrent actor, the critics, Oracle Guiding."""

from torchrl_dcrl.modules.encoders import (
    GridEncoder,
    ImageEncoder,
    ObservationEncoder,
    VectorEncoder,
)
from torchrl_dcrl.modules.memory import RecordRecurrentStates
from torchrl_dcrl.modules.networks import (
    collector_policy,
    make_actor,
    make_history_critic,
    make_oracle_critic,
    make_state_critic,
    observation_keys,
    recurrent_primers,
)
from torchrl_dcrl.modules.oracle_guiding import (
    LinearDecay,
    OracleGuidance,
    make_oracle_guiding_actor,
    set_keep_probability,
)

__all__ = [
    "GridEncoder",
    "ImageEncoder",
    "LinearDecay",
    "ObservationEncoder",
    "OracleGuidance",
    "RecordRecurrentStates",
    "VectorEncoder",
    "collector_policy",
    "make_actor",
    "make_history_critic",
    "make_oracle_critic",
    "make_oracle_guiding_actor",
    "make_state_critic",
    "observation_keys",
    "recurrent_primers",
    "set_keep_probability",
]
