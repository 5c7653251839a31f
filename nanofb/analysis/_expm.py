"""Batched matrix exponential (scaling and squaring, Pade 13) for stacks of small matrices.

``scipy.linalg.expm`` accepts stacks but runs a Python-level loop per matrix
(about 80 us for a 4x4); the Floquet regions need 1e6 of them. This is the
same algorithm (Higham 2005, with the ``||A^k||^(1/k)`` scaling of Al-Mohy and
Higham 2009) vectorized over the stack. Agreement with ``scipy.linalg.expm``
is tested.

References
----------
.. [1] N. J. Higham, "The scaling and squaring method for the matrix
   exponential revisited", SIAM J. Matrix Anal. Appl. 26 (2005) 1179-1193.
.. [2] A. H. Al-Mohy and N. J. Higham, "A new scaling and squaring algorithm
   for the matrix exponential", SIAM J. Matrix Anal. Appl. 31 (2009) 970-989.
"""

from __future__ import annotations

import numpy as np

__all__ = ["expm_batch"]

_B13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
        129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
        40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def _norm1(X: np.ndarray) -> np.ndarray:
    return np.abs(X).sum(axis=-2).max(axis=-1)


def expm_batch(A: np.ndarray) -> np.ndarray:
    """Matrix exponential of every matrix in a stack.

    Parameters
    ----------
    A : ndarray
        ``(..., n, n)``, finite.

    Returns
    -------
    ndarray
        ``exp(A)`` with the same shape.
    """
    A = np.asarray(A, dtype=float)
    if not np.all(np.isfinite(A)):
        raise ValueError("expm_batch: matrices must be finite")
    shape = A.shape
    n = shape[-1]
    A = A.reshape(-1, n, n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    with np.errstate(divide="ignore"):
        d6 = _norm1(A6) ** (1 / 6)
        d8 = _norm1(A4 @ A4) ** (1 / 8)
        d10 = _norm1(A4 @ A6) ** (1 / 10)
        eta = np.minimum(np.maximum(d6, d8), np.maximum(d8, d10))
        s = np.maximum(0, np.ceil(np.log2(eta / _THETA13))).astype(int)
    f = (2.0 ** -s)[:, None, None]
    A, A2, A4, A6 = A * f, A2 * f**2, A4 * f**4, A6 * f**6
    b = _B13
    eye = np.eye(n)
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    R = np.linalg.solve(V - U, V + U)
    for j in range(int(s.max(initial=0))):
        idx = np.nonzero(s > j)[0]
        if idx.size == R.shape[0]:
            R = R @ R
        else:
            R[idx] = R[idx] @ R[idx]
    return R.reshape(shape)
