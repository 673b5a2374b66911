"""The one random-generator helper of linbtf.

Every randomised public function of linbtf takes ``rng``: a
:class:`numpy.random.Generator` (used as it is, its state advanced), an
integer seed, or ``None``. Defaults are reproducible: functions default to
``rng=0`` (not ``None``), so that two calls with the same data give the same
result bit for bit, as :func:`linbtf.fit` always has; ``None`` asks for fresh
entropy from the operating system and is never a default.
"""

from __future__ import annotations

import numpy as np

from .errors import ArgumentError

__all__ = ["as_generator", "DEFAULT_SEED", "seed_of", "integer_seed"]

#: The seed every randomised function of linbtf uses by default.
DEFAULT_SEED = 0


def as_generator(rng=DEFAULT_SEED) -> np.random.Generator:
    """``rng`` as a :class:`numpy.random.Generator`.

    Parameters
    ----------
    rng : numpy.random.Generator, int, numpy.random.SeedSequence or None
        A Generator is returned as it is (so that the caller's stream goes on);
        an integer >= 0 or a SeedSequence seeds a new PCG64 generator;
        ``None`` seeds one from the operating system (not reproducible).

    Returns
    -------
    numpy.random.Generator

    Raises
    ------
    ArgumentError
        ``rng`` is none of these (a float, a negative integer, a string, a
        legacy ``RandomState``, ``True``/``False``).

    Examples
    --------
    >>> from linbtf.rng import as_generator
    >>> bool(as_generator(0).integers(10) == as_generator(0).integers(10))
    True
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, np.random.SeedSequence):
        return np.random.default_rng(rng)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        if rng < 0:
            raise ArgumentError(f"rng must be a Generator, a seed >= 0 or None, got {rng!r}")
        return np.random.default_rng(int(rng))
    raise ArgumentError(
        f"rng must be a numpy.random.Generator, an integer seed >= 0 or None, got {type(rng).__name__} {rng!r}"
    )


def seed_of(rng=DEFAULT_SEED) -> int:
    """A 63-bit integer seed drawn from ``as_generator(rng)``.

    The engine's sketches are generated block by block from an integer seed
    (so that every data provider and a resumed run draw the same numbers);
    this is how a Generator or seed becomes that integer. With an integer
    ``rng`` the result is a fixed function of it.
    """
    return int(as_generator(rng).integers(0, 2**63 - 1))


def integer_seed(rng=DEFAULT_SEED) -> int:
    """An integer seed for code that seeds by integers: an integer ``rng`` as it is, else :func:`seed_of`.

    Where a function's former ``seed=`` became ``rng=``, an integer keeps
    giving the numbers it gave (and the resume records it wrote); a Generator
    gives a seed drawn from it.
    """
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        as_generator(rng)  # the one validation (a negative seed is refused)
        return int(rng)
    return seed_of(rng)
