"""The map builder: forward sampling, then a pipeline of passes over grid layers in B
(R_m, then R_o per TROI radius), checkpointed per stage and layer; and the merge of
several builds.

Public names: :class:`BuildConfig` and its records, :func:`build_maps`,
:data:`DEFAULT_PIPELINE` with :class:`Stage`, :class:`Pass` and the passes,
:func:`build_map_file` (a build saved to a file, checkpointed and atomic) and
:func:`merge_maps`. The algorithm, pass by pass: ``docs/algorithm.md``.
"""

from reachmap.builder._config import (
    BackwardConfig,
    BranchConfig,
    BuildConfig,
    CascadeConfig,
    ContinuationConfig,
    ManipConfig,
    ObsConfig,
    TurnConfig,
)
from reachmap.builder._files import build_map_file, checkpoint_dir
from reachmap.builder._passes import (
    Backward,
    Branch,
    Cascade,
    ManipForward,
    Mirror,
    ObsForward,
    Pass,
    Seeding,
    Stage,
    Step,
    Turn,
)
from reachmap.builder._pipeline import DEFAULT_PIPELINE, build_maps
from reachmap.builder.merge import merge_maps

__all__ = [
    "DEFAULT_PIPELINE", "Backward", "BackwardConfig", "Branch", "BranchConfig",
    "BuildConfig", "Cascade", "CascadeConfig", "ContinuationConfig", "ManipConfig",
    "ManipForward", "Mirror", "ObsConfig", "ObsForward", "Pass", "Seeding", "Stage", "Step",
    "Turn", "TurnConfig", "build_map_file", "build_maps", "checkpoint_dir", "merge_maps",
]
