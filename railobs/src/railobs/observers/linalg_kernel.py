"""Small dense linear algebra for the compiled filters (:mod:`.ekf_pe_kernel`,
:mod:`.ekf_mu_kernel`): on 5 x 5 to 9 x 9 matrices NumPy's per-call cost is most of the work,
so these run compiled by Numba, in loops. Compiled lazily for the types of their first call,
which is an entry point's compilation at import."""

from __future__ import annotations

import math

import numpy as np

from railobs.arrays import FloatArray
from railobs.compiled import compiled


@compiled()
def times_vector(matrix: FloatArray, vector: FloatArray) -> FloatArray:
    """``matrix @ vector``."""
    rows, columns = matrix.shape
    product = np.zeros(rows)
    for i in range(rows):
        for k in range(columns):
            product[i] += matrix[i, k] * vector[k]
    return product


@compiled()
def sandwich(outer: FloatArray, inner: FloatArray) -> FloatArray:
    """``outer @ inner @ outer.T`` (square)."""
    n = outer.shape[0]
    left = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            for j in range(n):
                left[i, j] += outer[i, k] * inner[k, j]
    product = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            for k in range(n):
                product[i, j] += left[i, k] * outer[j, k]
    return product


@compiled()
def inverse(matrix: FloatArray) -> FloatArray:
    """``matrix^-1`` by Gauss-Jordan elimination with partial pivoting.

    ``I - h J`` is nonsingular for the plant's Jacobian (its eigenvalues have
    non-positive real parts); a zero pivot still gives non-finite values,
    which the observer base rejects.
    """
    n = matrix.shape[0]
    work = matrix.copy()
    inverse = np.eye(n)
    for column in range(n):
        pivot_row = column
        for row in range(column + 1, n):
            if abs(work[row, column]) > abs(work[pivot_row, column]):
                pivot_row = row
        if pivot_row != column:
            for k in range(n):
                work[column, k], work[pivot_row, k] = work[pivot_row, k], work[column, k]
                inverse[column, k], inverse[pivot_row, k] = (
                    inverse[pivot_row, k],
                    inverse[column, k],
                )
        pivot = work[column, column]
        for k in range(n):
            work[column, k] /= pivot
            inverse[column, k] /= pivot
        for row in range(n):
            if row != column:
                factor = work[row, column]
                for k in range(n):
                    work[row, k] -= factor * work[column, k]
                    inverse[row, k] -= factor * inverse[column, k]
    return inverse


@compiled()
def cholesky(s: FloatArray) -> FloatArray:
    """The lower Cholesky factor of ``s``; empty if ``s`` is not positive definite."""
    n = s.shape[0]
    factor = np.zeros((n, n))
    for j in range(n):
        pivot = s[j, j]
        for k in range(j):
            pivot -= factor[j, k] * factor[j, k]
        if not pivot > 0.0:
            return np.empty((0, 0))
        factor[j, j] = math.sqrt(pivot)
        for i in range(j + 1, n):
            value = s[i, j]
            for k in range(j):
                value -= factor[i, k] * factor[j, k]
            factor[i, j] = value / factor[j, j]
    return factor


@compiled()
def cholesky_solve(factor: FloatArray, rhs: FloatArray) -> FloatArray:
    """``S^-1 rhs`` for ``S = L L^T``: forward then back substitution, column by column."""
    n, m = rhs.shape
    solution = rhs.copy()
    for c in range(m):
        for i in range(n):
            value = solution[i, c]
            for k in range(i):
                value -= factor[i, k] * solution[k, c]
            solution[i, c] = value / factor[i, i]
        for i in range(n - 1, -1, -1):
            value = solution[i, c]
            for k in range(i + 1, n):
                value -= factor[k, i] * solution[k, c]
            solution[i, c] = value / factor[i, i]
    return solution


@compiled()
def innovation_and_covariance(
    x_prior: FloatArray,
    p_prior: FloatArray,
    measurements: FloatArray,
    used: np.ndarray,
    noise_diagonal: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """For states measured directly (``H`` selects the ``used`` ones): the innovation
    ``r = y - H x`` and its covariance ``S = H P H^T + diag(noise)`` over the used rows."""
    n = used.size
    innovation = np.empty(n)
    s = np.empty((n, n))
    for a in range(n):
        innovation[a] = measurements[used[a]] - x_prior[used[a]]
        for b in range(n):
            s[a, b] = p_prior[used[a], used[b]]
        s[a, a] += noise_diagonal[used[a]]
    return innovation, s


@compiled()
def kalman_gain(factor: FloatArray, p_prior: FloatArray, used: np.ndarray) -> FloatArray:
    """``K = P H^T S^-1`` from ``S``'s Cholesky factor (``S`` symmetric: ``(S^-1 H P)^T``)."""
    p_rows = np.empty((used.size, p_prior.shape[0]))  # H P
    for a in range(used.size):
        p_rows[a] = p_prior[used[a]]
    return np.ascontiguousarray(cholesky_solve(factor, p_rows).T)


@compiled()
def joseph_covariance(
    p_prior: FloatArray, gain: FloatArray, used: np.ndarray, noise_diagonal: FloatArray
) -> FloatArray:
    """``P^+ = (I - K H) P (I - K H)^T + K Z K^T`` for states measured directly (``H``
    selects the ``used`` ones, ``Z`` diagonal): positive semi-definite for any gain."""
    n = p_prior.shape[0]
    i_kh = np.eye(n)
    for a in range(used.size):
        for i in range(n):
            i_kh[i, used[a]] -= gain[i, a]
    p_post = sandwich(i_kh, p_prior)
    for a in range(used.size):
        for i in range(n):
            for j in range(n):
                p_post[i, j] += gain[i, a] * noise_diagonal[used[a]] * gain[j, a]
    return p_post
