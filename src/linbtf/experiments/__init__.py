"""The paper's experiments and the ones its open questions ask for.

Each experiment writes figures, a ``results.json`` and a small HTML report into
an output folder; the CLI runs them as ``linbtf experiment NAME``.
"""

from . import bases, open_questions

__all__ = ["bases", "open_questions"]
