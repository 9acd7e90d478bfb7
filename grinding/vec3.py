"""3-vector math for the per-tick code, without numpy's general-purpose overhead.

``numpy.cross`` handles any axes and broadcasting and costs about 25 us per
call on two 3-vectors; the control and process blocks call it every tick.
"""

from __future__ import annotations

import numpy as np


def Cross(a, b) -> np.ndarray:
    """a x b for two 3-vectors (equal to ``numpy.cross(a, b)``)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def Inverse3(A) -> np.ndarray:
    """The inverse of a 3x3 matrix by its adjugate (``numpy.linalg.inv`` costs
    several times more on one 3x3 matrix).

    A is first scaled by its largest entry, so that the determinant neither
    underflows nor overflows whatever A's scale.

    Raises:
        numpy.linalg.LinAlgError: A is singular (zero determinant).
    """
    A = np.asarray(A, float)
    scale = float(np.abs(A).max())
    if not scale > 0.0:
        raise np.linalg.LinAlgError("singular 3x3 matrix")
    (a, b, c), (d, e, f), (g, h, i) = (A / scale).tolist()
    co = (e * i - f * h, f * g - d * i, d * h - e * g)
    det = a * co[0] + b * co[1] + c * co[2]
    if det == 0.0:
        raise np.linalg.LinAlgError("singular 3x3 matrix")
    return np.array([[co[0], c * h - b * i, b * f - c * e],
                     [co[1], a * i - c * g, c * d - a * f],
                     [co[2], b * g - a * h, a * e - b * d]]) / (det * scale)
