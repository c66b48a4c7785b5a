"""Environments that hand the learner a privileged ``state`` next to the ``observation``."""

from torchrl_dcrl.envs.factory import make_env
from torchrl_dcrl.envs.transforms import (
    STATE_KEY,
    PrivilegedState,
    RemovePrivilegedState,
    simulator_of,
)

__all__ = ["STATE_KEY", "PrivilegedState", "RemovePrivilegedState", "make_env", "simulator_of"]
