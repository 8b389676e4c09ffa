"""Small dense linear algebra shared by the backends, on LAPACK directly.

The matrices of a control step are tiny (at most 6 x 18 here), so numpy's per-call overhead,
not arithmetic, sets the cost: these helpers call LAPACK through ``scipy.linalg.lapack``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
import scipy.linalg

__all__ = ["RowSpaceQR", "minimum_norm_split", "row_space_qr"]

_geqrf = scipy.linalg.lapack.dgeqrf
_orgqr = scipy.linalg.lapack.dorgqr
_trtrs = scipy.linalg.lapack.dtrtrs

#: Relative size of the smallest diagonal entry of ``R`` below which a matrix counts as rank
#: deficient (about 100 ulp).
RANK_TOL = 1e-14


class RowSpaceQR(NamedTuple):
    """Complete QR factorisation ``A^T = [Q_1 Q_2] [R; 0]`` of a wide ``A`` (m x k, m <= k).

    Attributes:
        r: ``R``, upper triangular, shape (m, m) (``A = R^T Q_1^T``).
        row_basis: ``Q_1``, orthonormal basis of the row space of ``A``, shape (k, m).
        null_basis: ``Q_2``, orthonormal basis of ``ker A``, shape (k, k - m).
    """

    r: np.ndarray
    row_basis: np.ndarray
    null_basis: np.ndarray

    def full_rank(self) -> bool:
        """Whether every diagonal entry of ``R`` exceeds :data:`RANK_TOL` times the largest
        (False also when ``A`` is not finite)."""
        pivots = np.abs(self.r.diagonal())
        return bool(pivots.min() > RANK_TOL * pivots.max())


def row_space_qr(matrix: np.ndarray) -> RowSpaceQR:
    """Factor ``matrix^T`` (Householder QR, LAPACK ``dgeqrf`` + ``dorgqr``).

    Args:
        matrix: ``A``, shape (m, k) with m <= k.

    Returns:
        The factorisation.
    """
    rows, size = matrix.shape
    packed, reflectors, _, _ = _geqrf(matrix.T)
    square = np.zeros((size, size))
    square[:, :rows] = packed
    q, _, _ = _orgqr(square, reflectors)
    return RowSpaceQR(packed[:rows] * _upper_mask(rows), q[:, :rows], q[:, rows:])


@functools.lru_cache(maxsize=16)
def _upper_mask(size: int) -> np.ndarray:
    """Ones on and above the diagonal, zeros below, shape (size, size) (``np.triu`` costs
    ~10 us on a 6 x 6 matrix, a product with this mask ~1 us)."""
    mask = np.triu(np.ones((size, size)))
    mask.setflags(write=False)
    return mask


def minimum_norm_split(matrix: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A^+ b`` and an orthonormal basis of ``ker A`` for a matrix of full row rank.

    From :func:`row_space_qr`: ``A^+ b = Q_1 R^-T b`` and ``ker A = range Q_2``.

    Args:
        matrix: ``A``, shape (m, k) with m <= k and rank m (m = k: ``A^-1 b``, empty basis).
        rhs: ``b``, shape (m,).

    Returns:
        ``(A^+ b, Q_2)``, shapes (k,) and (k, k - m).

    Raises:
        ValueError: ``A`` is rank deficient or not finite (see :meth:`RowSpaceQR.full_rank`).
    """
    qr = row_space_qr(matrix)
    if not qr.full_rank():
        rows, size = matrix.shape
        raise ValueError(f"the {rows} x {size} matrix does not have full row rank")
    coefficients, _ = _trtrs(qr.r, rhs, lower=0, trans=1)  # R^T y = b
    return qr.row_basis @ coefficients, qr.null_basis
