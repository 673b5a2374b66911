"""Directions as people write them: ``THETA,PHI`` in degrees or ``X,Y,Z``, a leading minus included; the one parser of every verb."""

from __future__ import annotations

from ..errors import ArgumentError

#: The options whose values are directions (``THETA,PHI`` or ``X,Y,Z``), in every verb that has them. Their
#: values may begin with a minus sign (``--light -0.1,0.2,0.97``, ``--view -30,0``), which argparse would take
#: for an option: :func:`join_direction_values` hands them over as ``--light=-0.1,...`` first.
DIRECTION_OPTIONS = ("--light", "--view")


def join_direction_values(argv):
    """``argv`` with every ``OPTION VALUE`` of :data:`DIRECTION_OPTIONS` whose VALUE starts with a minus
    sign and a digit written as ``OPTION=VALUE``, so argparse reads it as the option's value.

    argparse takes a token starting with ``-`` for an option unless it is a single negative number, so
    ``-0.1,0.2,0.97`` and ``-30,0`` would fail with "expected one argument"; ``--light=-0.1,0.2,0.97``
    always worked. Only a value that cannot be an option (``-`` followed by a digit or ``.digit``) is
    joined, and nothing after ``--``.
    """
    import re

    argv = list(argv)
    out, i = [], 0
    while i < len(argv):
        token = argv[i]
        if token == "--":
            out += argv[i:]
            break
        if token in DIRECTION_OPTIONS and i + 1 < len(argv) and re.match(r"-\.?\d", argv[i + 1]):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def parse_direction(text: str, what: str, *, index: bool = True):
    """A direction option as the user types it: ``INDEX``, ``THETA,PHI`` (degrees) or ``X,Y,Z``.

    The one direction parser of the CLI (``import --view``, ``export --light/--view``, ``render
    --light/--view``). The rule: a direction lies in the closed upper hemisphere of the sample frame
    (z >= 0, the horizon included, as :class:`~linbtf.sampling.Sampling` and clamped measured lights
    have it). ``THETA,PHI``: the polar angle from the normal and the azimuth from +x towards +y, degrees,
    with ``-90 <= THETA <= 90``; a negative THETA is the direction mirrored through the normal,
    ``(-THETA, PHI + 180)``, as gonioreflectometers write angles in the plane of incidence. ``X,Y,Z``:
    any non-zero vector with ``Z >= 0``, normalised.

    Returns
    -------
    int or ndarray, shape (3,)
        The index (where ``index`` allows one), or a unit vector in the
        sample frame (z = normal).

    Raises
    ------
    ArgumentError
        Anything else; the message names the option and the rule.
    """
    import numpy as np

    from ..sampling import spherical_to_cartesian

    parts = [p for p in str(text).replace(" ", ",").split(",") if p]
    if index and len(parts) == 1:
        try:
            return int(parts[0])
        except ValueError:
            raise ArgumentError(f"{what} {text!r}: an index is an integer") from None
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ArgumentError(
            f"{what} {text!r}: expected {'INDEX, ' if index else ''}THETA,PHI in degrees or X,Y,Z"
        ) from None
    if len(vals) == 2 and all(np.isfinite(vals)):
        if not -90 <= vals[0] <= 90:
            raise ArgumentError(f"{what} {text!r}: theta must lie in [-90, 90] degrees (the upper hemisphere)")
        theta, phi = np.deg2rad(vals)
        v = np.asarray(spherical_to_cartesian(theta, phi), dtype=np.float64).reshape(3)
        if abs(vals[0]) == 90:
            v[2] = 0.0  # cos(pi / 2) is 6e-17, not 0: theta = 90 is the horizon itself
        return v
    if len(vals) == 3 and all(np.isfinite(vals)) and np.linalg.norm(vals) > 0:
        if vals[2] < 0:
            raise ArgumentError(f"{what} {text!r}: Z must not be negative (the upper hemisphere, z = normal)")
        v = np.asarray(vals, dtype=np.float64)
        return v / np.linalg.norm(v)
    raise ArgumentError(
        f"{what} {text!r}: expected {'INDEX, ' if index else ''}THETA,PHI in degrees or X,Y,Z (not all zero)"
    )


def direction_angles(text: str, what: str) -> tuple[float, float]:
    """(theta, phi) in degrees, theta in [0, 90], of a direction option, by the CLI's one direction parser."""
    import numpy as np

    from ..sampling import cartesian_to_spherical

    theta, phi = cartesian_to_spherical(parse_direction(text, what, index=False))
    return float(np.rad2deg(theta)), float(np.rad2deg(phi))
