"""Batched projection and its Jacobian with respect to the pose (shared by refine and resect).

Pose perturbation (the one parametrisation used for refinement and covariances):
``R' = expm(skew(dtheta)) @ R`` and ``C' = C + dC``, parameters ordered
``(dC_x, dC_y, dC_z, dtheta_x, dtheta_y, dtheta_z)``: metres in the map frame, then radians
about the *camera-frame* axes (left multiplication rotates after ``R``). Projections are in
*ideal normalized* image coordinates (x/z, y/z, no distortion); multiply by the focal length for
ideal pixels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..rotation import skew

__all__ = ["project_normalized", "projection_jacobian"]


def project_normalized(
    R: NDArray[np.float64], C: NDArray[np.float64], X: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Project points through a batch of poses.

    Parameters
    ----------
    R : (..., 3, 3) array
        World->camera rotations.
    C : (..., 3) array
        Camera centres, metres.
    X : (m, 3) or (..., m, 3) array
        Map points, metres.

    Returns
    -------
    xy : (..., m, 2) array
        Ideal normalized coordinates (NaN-free; points behind the camera give finite values,
        check ``z``).
    z : (..., m) array
        Depth along the optical axis (metres); <= 0 means behind the camera.
    """
    Xc = np.einsum("...ij,...mj->...mi", R, X - C[..., None, :])
    z = Xc[..., 2]
    zs = np.where(np.abs(z) < 1e-12, 1e-12, z)
    return Xc[..., :2] / zs[..., None], z


def projection_jacobian(
    R: NDArray[np.float64], C: NDArray[np.float64], X: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Normalized projections and their Jacobians with respect to the pose perturbation.

    Parameters are as in :func:`project_normalized`.

    Returns
    -------
    xy : (..., m, 2) array
    z : (..., m) array
    J : (..., m, 2, 6) array
        d xy / d (dC, dtheta), see the module docstring.
    """
    d = X - C[..., None, :]
    Xc = np.einsum("...ij,...mj->...mi", R, d)
    x, y, z = Xc[..., 0], Xc[..., 1], Xc[..., 2]
    zs = np.where(np.abs(z) < 1e-12, 1e-12, z)
    iz = 1.0 / zs
    xy = Xc[..., :2] * iz[..., None]
    # d xy / d Xc  (..., m, 2, 3)
    zero = np.zeros_like(iz)
    P = np.stack(
        [
            np.stack([iz, zero, -x * iz * iz], axis=-1),
            np.stack([zero, iz, -y * iz * iz], axis=-1),
        ],
        axis=-2,
    )
    # Xc' = (I + [dt]x) R (X - C - dC)  =>  dXc/d dC = -R,  dXc/d dt = [dt]x Xc = -[Xc]x dt.
    dXc_dtheta = -skew(Xc)
    JC = -np.einsum("...mij,...jk->...mik", P, R)
    Jt = np.einsum("...mij,...mjk->...mik", P, dXc_dtheta)
    return xy, z, np.concatenate([JC, Jt], axis=-1)
