"""In-place dense updates C ← α A Bᵀ + β C through BLAS ``dgemm``.

CMA-ES (rank-one + rank-μ covariance update) and xNES (B ← B·expm(…)) add a product of
thin matrices to a d×d matrix every generation.  At d = 1656 a numpy expression such as
``C = beta * C + A @ B.T`` allocates and page-faults two 22 MB temporaries and streams the
matrix three times; ``dgemm`` with ``beta`` writes the result into C in one pass.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import blas

__all__ = ["gemm_update"]


def gemm_update(c: np.ndarray, a: np.ndarray, b: np.ndarray, alpha: float = 1.0,
                beta: float = 1.0) -> np.ndarray:
    """Overwrite ``c`` (n×m, C-contiguous float64) with α·a·bᵀ + β·c and return it.

    ``a`` is n×r and ``b`` is m×r.  The row-major ``c`` is handed to BLAS as its
    column-major transpose, cᵀ ← α·b·aᵀ + β·cᵀ, so no copy of ``c`` is made.
    """
    if c.dtype != np.float64 or not c.flags.c_contiguous:
        raise ValueError("gemm_update needs a C-contiguous float64 matrix")
    n, m = c.shape
    if a.shape[0] != n or b.shape[0] != m or a.shape[1] != b.shape[1]:
        raise ValueError(f"shapes {a.shape} and {b.shape} do not fit a {c.shape} update")
    if a.shape[1] == 0:
        c *= beta
        return c
    ct = c.T
    result = blas.dgemm(alpha, np.asfortranarray(b), np.asfortranarray(a), beta=beta, c=ct,
                        trans_b=True, overwrite_c=True)
    if not np.shares_memory(result, c):     # BLAS wrapper made a copy: keep the contract
        c[...] = result.T
    return c
