"""Scale: BTFs larger than memory, and databases on a Dask cluster.

The algorithms are the engine's (:mod:`linbtf.linalg.algorithms`); this
package holds the data providers and the planning around them:

- :mod:`.source`: column sources over the native store, a lazy ``.btf`` or
  any matrix, and memory budgets;
- :mod:`.blocks`: the column-block provider of the pass interface (memory
  budget, prefetch, checkpoints, scratch files);
- :mod:`.outofcore`: the out-of-core truncated SVD and Gram matrix, and the
  block plan (:func:`~.outofcore.plan_blocks`);
- :mod:`.distributed`: the dask-array provider, clusters and tree sums;
- :mod:`.database`: per-material fits and common-basis training over many
  stores, locally or on a cluster;
- :mod:`.planning`: a time and memory model of a whole database on N machines.
"""

from .outofcore import OutOfCoreInfo, plan_blocks, svd
from .source import ColumnSource, as_source, memory_budget

__all__ = ["svd", "plan_blocks", "OutOfCoreInfo", "ColumnSource", "as_source", "memory_budget"]
