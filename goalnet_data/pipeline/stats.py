"""Dataset statistics, accumulated per scene and merged (additive), then summarized for the manifest."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pyarrow as pa

from goalnet_data.arrow_numpy import flat_numpy
from goalnet_data.shards.selection import Selection, count_selected
from goalnet_data.shards.tensors import ragged_to_numpy

ROW_COLUMNS = (
    "num_goals",
    "goals_capped",
    "goal_followed",
    "has_full_future",
    "future_displacement_m",
    "label_valid",
    "is_parked",
)
"""The columns :meth:`BuildStats.add_rows` reads (a reader can recompute the row counters from these alone)."""


ROW_COUNTERS = (
    "rows",
    "goals",
    "goals_sq",
    "zero_goal_rows",
    "followed_rows",
    "goal_free_target_rows",
    "full_future_rows",
    "moving_rows",
    "label_valid_rows",
    "train_selected_rows",
    "eval_selected_rows",
    "goals_capped_rows",
)
"""The counters :meth:`BuildStats.add_rows` derives from the rows alone (verified against the shards on read)."""


@dataclasses.dataclass
class BuildStats:
    """Additive counters over rows of the shard schema."""

    rows: int = 0
    goals: int = 0
    goals_sq: int = 0
    zero_goal_rows: int = 0
    followed_rows: int = 0
    goal_free_target_rows: int = 0
    full_future_rows: int = 0
    moving_rows: int = 0
    label_valid_rows: int = 0
    train_selected_rows: int = 0
    eval_selected_rows: int = 0
    goals_capped_rows: int = 0
    # not recomputable from the rows (the goal search's own counts):
    truncated_actors: int = 0
    cycle_stops: int = 0
    duplicates_removed: int = 0
    agents_dropped_bad_quaternion: int = 0
    agents_dropped_position_out_of_range: int = 0
    agents_dropped_size_out_of_range: int = 0
    agents_dropped_speed_out_of_range: int = 0

    def add_rows(self, table: pa.Table | pa.RecordBatch) -> None:
        """Count rows of a batch with the shard schema."""
        if table.num_rows == 0:
            return
        n = np.asarray(flat_numpy(table.column("num_goals")), dtype=np.int64)
        values, offsets = ragged_to_numpy(table.column("goal_followed"), ())
        cum = np.concatenate([[0], np.cumsum(values.astype(np.int64))])
        any_followed = (cum[offsets[1:]] - cum[offsets[:-1]]) > 0
        full = np.asarray(flat_numpy(table.column("has_full_future")), dtype=bool)
        disp = np.asarray(flat_numpy(table.column("future_displacement_m")))
        self.rows += table.num_rows
        self.goals += int(n.sum())
        self.goals_sq += int((n * n).sum())
        self.zero_goal_rows += int((n == 0).sum())
        self.followed_rows += int(any_followed.sum())
        self.goal_free_target_rows += int((~any_followed).sum())
        self.full_future_rows += int(full.sum())
        self.moving_rows += int((full & (disp >= 1.0)).sum())
        self.label_valid_rows += int(np.asarray(flat_numpy(table.column("label_valid"))).sum())
        self.train_selected_rows += count_selected(table, Selection.TRAIN)
        self.eval_selected_rows += count_selected(table, Selection.EVAL)
        self.goals_capped_rows += int(np.asarray(flat_numpy(table.column("goals_capped"))).sum())

    def row_counters(self) -> dict[str, int]:
        """The counters :meth:`add_rows` computes (a reader can check these against the shards)."""
        return {k: getattr(self, k) for k in ROW_COUNTERS}

    def merge(self, other: BuildStats) -> None:
        """Add ``other`` into this."""
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))

    def to_dict(self) -> dict[str, int]:
        """The raw counters."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BuildStats:
        """From raw counters."""
        return cls(**{f.name: int(d.get(f.name, 0)) for f in dataclasses.fields(cls)})

    def summary(self) -> dict[str, Any]:
        """Rates and the paper's Table 1 figure (goals per actor mean +- std)."""
        n = max(self.rows, 1)
        mean = self.goals / n
        var = max(self.goals_sq / n - mean * mean, 0.0)
        return {
            "samples": self.rows,
            "goals_per_actor_mean": round(mean, 4),
            "goals_per_actor_std": round(math.sqrt(var), 4),
            "zero_goal_share": round(self.zero_goal_rows / n, 4),
            "followed_goal_share": round(self.followed_rows / n, 4),
            "goal_free_target_share": round(self.goal_free_target_rows / n, 4),
            "full_future_share": round(self.full_future_rows / n, 4),
            "train_eligible_samples": self.train_selected_rows,
            "eval_eligible_samples": self.eval_selected_rows,
            "label_valid_share": round(self.label_valid_rows / n, 4),
            "goal_paths_truncated_actors": self.truncated_actors,
            "goal_cycle_stops": self.cycle_stops,
            "goal_duplicates_removed": self.duplicates_removed,
            "goals_capped_rows": self.goals_capped_rows,
            "agents_dropped": {
                f.name.removeprefix("agents_dropped_"): getattr(self, f.name)
                for f in dataclasses.fields(self)
                if f.name.startswith("agents_dropped_")
            },
            "counters": self.to_dict(),
        }
