"""The paper's experiments and the ones its open questions ask for.

Each experiment writes figures, a ``results.json`` and a small HTML report into
an output folder; the CLI runs them as ``linbtf experiment NAME``:
:mod:`.bases` (the paper's section 3.2 protocol), :mod:`.open_questions`,
:mod:`.sparse` (section 4.1) and :mod:`.multiplex` (section 4.2). The last two
are imported on demand (``from linbtf.experiments import sparse``), as their
acquisition modules are.
"""

from . import bases, open_questions

__all__ = ["bases", "open_questions"]
