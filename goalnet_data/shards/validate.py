"""``goalnet-data validate``: every manifest field against the shards and the totals, reporting every problem.

The checks are the ones every reader runs (:mod:`goalnet_data.shards.verify`); ``validate`` collects all of
them instead of stopping at the first, and can pin the dataset id a consumer trusts (``--expect-id``).
"""

from __future__ import annotations

from goalnet_data.errors import GoalnetError
from goalnet_data.shards.dataset import ShardDataset, open_dataset
from goalnet_data.shards.manifest import MANIFEST_NAME
from goalnet_data.shards.verify import iter_problems


def validate_dataset(uri: str, expect_id: str | None = None) -> tuple[ShardDataset | None, list[str]]:
    """Check a dataset; returns it (None if the manifest itself is unusable) and the problems found."""
    try:
        ds = open_dataset(uri)
    except GoalnetError as exc:
        return None, [str(exc)]
    problems: list[str] = []
    if expect_id is not None and ds.manifest.dataset_id != expect_id:
        where = ds.location.join(MANIFEST_NAME)
        problems.append(f"{where}: field dataset_id: {ds.manifest.dataset_id}, expected {expect_id}")
    try:
        problems.extend(iter_problems(ds))
    except GoalnetError as exc:
        problems.append(str(exc))
    return ds, problems
