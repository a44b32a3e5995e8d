"""Table-1 baselines behind the lockstep rollout interface (start / act_all): FS-DT and MetaMorph."""

from metacontroller.model.eval.baselines.common import TokenController
from metacontroller.model.eval.baselines.fsdt import FSDT, FSDTConfig, FSDTController, train_fsdt
from metacontroller.model.eval.baselines.metamorph import MetaMorphController, finetune_metamorph

__all__ = [
    "FSDT",
    "FSDTConfig",
    "FSDTController",
    "MetaMorphController",
    "TokenController",
    "finetune_metamorph",
    "train_fsdt",
]
