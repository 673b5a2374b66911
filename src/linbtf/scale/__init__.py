"""Scale: BTFs larger than memory, and databases on a Dask cluster.

- :mod:`.source`: column sources over the native store (or any matrix) and
  memory budgets;
- :mod:`.outofcore`: truncated SVD in bounded memory (streamed Gram,
  blocked randomized), resumable from checkpoints;
- :mod:`.distributed`: the same operations on ``dask.distributed``;
- :mod:`.database`: per-material fits and common-basis training over a
  database of stores (:func:`~.database.fit_store`, :func:`~.database.train_basis`),
  on one machine or a cluster;
- :mod:`.planning`: a model of the time and memory of fitting a database and
  training a global basis on N machines, from measured rates.
"""

from .outofcore import OutOfCoreInfo, svd
from .source import ColumnSource, as_source, memory_budget

__all__ = ["svd", "OutOfCoreInfo", "ColumnSource", "as_source", "memory_budget"]
