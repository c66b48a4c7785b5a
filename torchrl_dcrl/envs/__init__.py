"""Environments that hand the learner a privileged ``state`` next to the ``observation``."""

from torchrl_dcrl.envs.checks import EnvError, check_env
from torchrl_dcrl.envs.dials import DIALS, StateDial, make_dial
from torchrl_dcrl.envs.factory import control_task, make_env, success_threshold
from torchrl_dcrl.envs.transforms import (
    STATE_KEY,
    PrivilegedState,
    RemovePrivilegedState,
    simulator_of,
)
from torchrl_dcrl.envs.vector import batched_privileged_env
from torchrl_dcrl.keys import privileged_state_keys

__all__ = [
    "DIALS",
    "STATE_KEY",
    "EnvError",
    "PrivilegedState",
    "RemovePrivilegedState",
    "StateDial",
    "batched_privileged_env",
    "check_env",
    "control_task",
    "make_dial",
    "make_env",
    "privileged_state_keys",
    "simulator_of",
    "success_threshold",
]
