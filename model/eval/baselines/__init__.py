"""Table-1 baselines behind the rollout controller interface (reset / act): FS-DT and MetaMorph."""

from metacontroller.model.eval.baselines.common import TokenController
from metacontroller.model.eval.baselines.fsdt import FSDT, FSDTConfig, FSDTController, train_fsdt
from metacontroller.model.eval.baselines.metamorph import (
    MetaMorph,
    MetaMorphCheckpoint,
    MetaMorphConfig,
    MetaMorphController,
    MetaMorphTrainConfig,
    finetune_metamorph,
    meta_train,
)

__all__ = [
    "FSDT",
    "FSDTConfig",
    "FSDTController",
    "MetaMorph",
    "MetaMorphCheckpoint",
    "MetaMorphConfig",
    "MetaMorphController",
    "MetaMorphTrainConfig",
    "TokenController",
    "finetune_metamorph",
    "meta_train",
    "train_fsdt",
]
