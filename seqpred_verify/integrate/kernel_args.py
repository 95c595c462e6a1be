"""The compiled kernel's arguments as typed bundles (numba takes NamedTuples of arrays and numbers).

Kept apart from :mod:`._lanes` so that building them does not import numba.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["KernelPlan", "LureModel", "UserModel", "work_rows"]


class KernelPlan(NamedTuple):
    """What every closed-loop kernel needs, whatever the model: the schedule of reads, the step, the method.

    Built by :mod:`seqpred_verify.control.fast` from the closed loop's
    :class:`~seqpred_verify.integrate.ring.ReadPlan` objects (the numpy engine's own) and the
    :data:`~seqpred_verify.integrate.tableau.RK4` tableau. Delays are in steps (every one aligned).

    Attributes
    ----------
    nsteps, save_every : int
    h : float
    L : int
        Ring slots, ``2 K_max + 3``.
    n, p, q : int
        State, input and output dimensions of one block.
    Kin : ndarray of int, (blocks,)
        Input delay of each block (the last block's is 0).
    Kd : ndarray of int, (k,)
        State delays.
    c0 : int
        First coupled block.
    Ks : int
        Prediction spacing.
    gain : float
    obs_blk : int
        Observer block (-1: none).
    Ktau : int
        The plant's output delay (0 for state feedback).
    threshold : float
        Blow-up threshold (max norm).
    a, bw, mw : ndarray
        RK4's sub-diagonal coefficients (a21, a32, a43), weights and dense-output weights at the midpoint.
    """

    nsteps: int
    save_every: int
    h: float
    L: int
    n: int
    p: int
    q: int
    Kin: np.ndarray
    Kd: np.ndarray
    c0: int
    Ks: int
    gain: float
    obs_blk: int
    Ktau: int
    threshold: float
    a: np.ndarray
    bw: np.ndarray
    mw: np.ndarray


class LureModel(NamedTuple):
    """The matrices of a Lur'e plant, linear controller and Luenberger observer (``fast.supports`` says when).

    ``A`` and ``C`` are the structure's ``A`` ((k + 1, n, n)) and ``C`` ((k + 1, r, n)) stacked by rows:
    ``A[j * n + i] = A_j[i]``, ``C[j * r + ri] = C_j[ri]``, so that the kernel reads every coefficient of
    a 2-D array in place.
    """

    A: np.ndarray
    Bm: np.ndarray
    E: np.ndarray
    C: np.ndarray
    phic: np.ndarray
    Kc: np.ndarray
    Hm: np.ndarray
    Lg: np.ndarray


class UserModel(NamedTuple):
    """A user's functions carry no arrays: they are compiled into the kernel (:mod:`.trace`); this names them."""

    key: int


def work_rows(n: int, k: int, p: int, q: int) -> tuple[int, int, int, int, int, int, int]:
    """The rows of the traced kernels' work matrix (one column per block and lane): the first row of the state
    ``x`` (``n`` rows), of the delayed states ``xd`` (``k n``, row ``j n + i`` for ``xd[j, i]``), the input ``u``
    (``p``), the output ``y`` (``q``), the controller's (then the output map's) argument ``z`` (``n``) and the
    result ``out`` (``n``), and the number of rows. The traced functions read and write these rows
    (:mod:`.trace`); the kernel fills and reads them (:func:`._lanes._rhs_user`)."""
    xd = n
    u = xd + k * n
    y = u + p
    z = y + q
    out = z + n
    return 0, xd, u, y, z, out, out + n
