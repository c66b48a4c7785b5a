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
from torchrl_dcrl.modules.shared import (
    TRUNKS,
    SharedTrunk,
    make_actor_critic,
    make_dual_critic,
)

__all__ = [
    "GridEncoder",
    "ImageEncoder",
    "LinearDecay",
    "ObservationEncoder",
    "OracleGuidance",
    "RecordRecurrentStates",
    "SharedTrunk",
    "TRUNKS",
    "VectorEncoder",
    "collector_policy",
    "make_actor",
    "make_actor_critic",
    "make_dual_critic",
    "make_history_critic",
    "make_oracle_critic",
    "make_oracle_guiding_actor",
    "make_state_critic",
    "observation_keys",
    "recurrent_primers",
    "set_keep_probability",
]
