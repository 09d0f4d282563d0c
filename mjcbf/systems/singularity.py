"""Singular configurations from the eigenvalues of M(x) (paper Section III.B).

M = phi phi^T when the system is over-actuated (d < m), else phi^T phi. Either way its
eigenvalues are the squared singular values of phi; M is the smaller of the two Gram matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def gram_side(n_task: int, n_input: int) -> str:
    """'left' (M = phi phi^T, d x d) when d < m, else 'right' (M = phi^T phi, m x m)."""
    return "left" if n_task < n_input else "right"


def compute_gram(phi: np.ndarray) -> np.ndarray:
    """M(x) by the paper's rule, from phi (d, m)."""
    d, m = phi.shape
    return phi @ phi.T if d < m else phi.T @ phi


@dataclass(frozen=True)
class SingularityReport:
    """What is known about phi at one state (the result of :func:`analyze`).

    Attributes:
        phi (numpy.ndarray): phi, shape (d, m).
        singular_values (numpy.ndarray): Its singular values, descending, shape (min(d, m),).
        eigenvalues (numpy.ndarray): The eigenvalues of M, ascending.
        rank (int): The number of singular values above ``tolerance``.
        full_rank (bool): Whether ``rank`` is min(d, m).
        tolerance (float): The singular value under which a direction counts as lost.
    """

    phi: np.ndarray
    singular_values: np.ndarray
    eigenvalues: np.ndarray
    rank: int
    full_rank: bool
    tolerance: float


def analyze(phi: np.ndarray, tolerance: float | None = None) -> SingularityReport:
    """Singular values, eigenvalues of M and a rank test of phi.

    Args:
        phi: The input-to-task-velocity map at one state, shape (d, m).
        tolerance: The singular value under which a direction counts as lost [phi's unit];
            default None: numpy's ``matrix_rank`` rule, sigma_max max(d, m) machine-eps.

    Returns:
        The report: singular values, eigenvalues of M, rank.
    """
    phi = np.asarray(phi, dtype=float)
    sv = np.linalg.svd(phi, compute_uv=False)
    if tolerance is None:
        tolerance = float(sv.max(initial=0.0) * max(phi.shape) * np.finfo(float).eps)
    eig = np.linalg.eigvalsh(compute_gram(phi))
    rank = int(np.sum(sv > tolerance))
    return SingularityReport(
        phi=phi,
        singular_values=sv,
        eigenvalues=eig,
        rank=rank,
        full_rank=rank == min(phi.shape),
        tolerance=tolerance,
    )


def sigma_min(phi: np.ndarray) -> float:
    """Smallest singular value of phi."""
    return float(np.linalg.svd(phi, compute_uv=False)[-1])
