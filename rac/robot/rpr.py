"""The paper's planar RPR arm (section 6.1) in closed form.

rac's joint order is the URDF's, q = (φ1, r1, φ2); the paper writes
q = (r1, φ1, φ2) (ERRATA item 1). :func:`to_paper` and :func:`from_paper` convert
vectors, :data:`PAPER_ORDER` is the permutation.

Parameters (section 6.1, ERRATA item 3), in the paper's order:

    θ1 = m1 + m2 + mL,  θ2 = (m2/2 + mL) r2,  θ3 = (m2/3 + mL) r2²,  θ4 = m1 l1,  θ5 = m1 l1²/3

Inertia matrix in the paper's order, with s2 = sin φ2, c2 = cos φ2 (ERRATA item 2):

    D = [[θ1,      -θ2 s2,                               -θ2 s2       ],
         [-θ2 s2,  θ1 r1² - θ4 r1 + 2θ2 r1 c2 + θ3 + θ5,  θ2 r1 c2 + θ3],
         [-θ2 s2,  θ2 r1 c2 + θ3,                         θ3          ]]

Regressor (eq. (55), re-derived, ERRATA item 4). D depends on r1 and φ2 only; write
A = ∂D/∂r1 and B = ∂D/∂φ2. The Christoffel Coriolis term is

    C(q, x) y = ½ [ (x_r1 A + x_φ2 B) y + (y_r1 A + y_φ2 B) x - (xᵀA y, 0, xᵀB y) ]

(paper order), which is linear in θ. Column k of Y is D_k a + C_k(q, q̇) v, where
D_k, A_k, B_k are the coefficients of θ_k. g = 0 (gravity is normal to the plane).
The printed Y of eq. (55) uses another C (not skew-consistent) and has garbled
entries; this one satisfies Y θ = D a + C v exactly and is checked against Pinocchio.
"""

from __future__ import annotations

import math

import numpy as np

#: Table 1
M1, M2, ML, L1, R2 = 0.5, 0.3, 5.0, 1.0, 0.6



def theta_from_masses(m1: float = M1, m2: float = M2, mL: float = ML, l1: float = L1, r2: float = R2) -> np.ndarray:
    """θ (5,) of section 6.1 (paper order) for the masses and lengths of Table 1, or others."""
    return np.array([m1 + m2 + mL, (m2 / 2 + mL) * r2, (m2 / 3 + mL) * r2**2, m1 * l1, m1 * l1**2 / 3])


#: θ of section 6.1 from Table 1 (paper order); the paper rounds it to (5.8, 3.09, 1.84, 0.5, 0.17)
THETA_PAPER = theta_from_masses()

#: paper index of each rac joint: to_paper(q) = q[PAPER_ORDER]
PAPER_ORDER = np.array([1, 0, 2])

#: the paper's initial configuration q(0) = (r1, φ1, φ2) = (0.3, 0.7, -0.7), section 6.2
Q0_PAPER = np.array([0.3, 0.7, -0.7])


def to_paper(q: np.ndarray) -> np.ndarray:
    """(φ1, r1, φ2) -> (r1, φ1, φ2); also works on the last axis of arrays (…, 3)."""
    return np.asarray(q)[..., PAPER_ORDER]


def from_paper(q: np.ndarray) -> np.ndarray:
    """(r1, φ1, φ2) -> (φ1, r1, φ2) (the permutation is its own inverse)."""
    return np.asarray(q)[..., PAPER_ORDER]


def paper_inertia(q: np.ndarray, theta: np.ndarray = THETA_PAPER) -> np.ndarray:
    """D(q; θ) of section 6.1 with the ERRATA item 2 correction, in rac's order (3, 3)."""
    phi1, r1, phi2 = q
    s2, c2 = np.sin(phi2), np.cos(phi2)
    t1, t2, t3, t4, t5 = theta
    Dp = np.array([
        [t1, -t2 * s2, -t2 * s2],
        [-t2 * s2, t1 * r1**2 - t4 * r1 + 2 * t2 * r1 * c2 + t3 + t5, t2 * r1 * c2 + t3],
        [-t2 * s2, t2 * r1 * c2 + t3, t3],
    ])
    P = PAPER_ORDER
    return Dp[np.ix_(P, P)]


def paper_kinematics(q: np.ndarray) -> np.ndarray:
    """x = (r1 C1 + r2 C12, r1 S1 + r2 S12) (section 6.1), q in rac's order."""
    phi1, r1, phi2 = q
    return np.array([r1 * np.cos(phi1) + R2 * np.cos(phi1 + phi2), r1 * np.sin(phi1) + R2 * np.sin(phi1 + phi2)])


def paper_null_vector(q: np.ndarray) -> np.ndarray:
    """N_J = J₁ᵀ × J₂ᵀ = (r1 r2 S2, -r2 C2, r1 + r2 C2) (eq. (56), paper order), returned in rac's order."""
    phi1, r1, phi2 = q
    n_paper = np.array([r1 * R2 * np.sin(phi2), -R2 * np.cos(phi2), r1 + R2 * np.cos(phi2)])
    return from_paper(n_paper)


class RPRRegressor:
    """Closed-form regressor of the RPR arm on the paper's θ (5 parameters).

    ``compute(q, qd, v, a)`` takes rac-order vectors (3,) and returns Y (3, 5), rows in
    rac's joint order, columns θ1..θ5 in the paper's order, with Y θ = D a + C(q, q̇) v.
    """

    n_params = 5

    def compute(self, q: np.ndarray, qd: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        # Python floats (tolist) are much faster than numpy scalars for this scalar algebra.
        # Paper order: index 0 = r1, 1 = φ1, 2 = φ2; rac order is (φ1, r1, φ2).
        _, r1, phi2 = q.tolist()
        x1, x0, x2 = qd.tolist()
        y1, y0, y2 = v.tolist()
        a1, a0, a2 = a.tolist()
        s, c = math.sin(phi2), math.cos(phi2)
        # Each column: D_k a + ½[(x_r A_k + x_φ2 B_k) y + (y_r A_k + y_φ2 B_k) x - (xᵀA_k y, 0, xᵀB_k y)]
        # θ1: D = diag(1, r1², 0); A = 2 r1 E22; B = 0
        t1 = (a0 - r1 * x1 * y1, r1 * r1 * a1 + r1 * (x0 * y1 + y0 * x1), 0.0)
        # θ2: D = [[0,-s,-s],[-s,2 r1 c, r1 c],[-s, r1 c, 0]]
        #     A = [[0,0,0],[0,2c,c],[0,c,0]],  B = [[0,-c,-c],[-c,-2 r1 s,-r1 s],[-c,-r1 s,0]]
        rs, rc = r1 * s, r1 * c
        Ay1, Ay2 = 2 * c * y1 + c * y2, c * y1
        Ax1, Ax2 = 2 * c * x1 + c * x2, c * x1
        By0, By1, By2 = -c * (y1 + y2), -c * y0 - 2 * rs * y1 - rs * y2, -c * y0 - rs * y1
        Bx0, Bx1, Bx2 = -c * (x1 + x2), -c * x0 - 2 * rs * x1 - rs * x2, -c * x0 - rs * x1
        xAy = x1 * Ay1 + x2 * Ay2
        xBy = x0 * By0 + x1 * By1 + x2 * By2
        t2 = (
            -s * (a1 + a2) + 0.5 * (x2 * By0 + y2 * Bx0 - xAy),
            -s * a0 + 2 * rc * a1 + rc * a2 + 0.5 * (x0 * Ay1 + x2 * By1 + y0 * Ax1 + y2 * Bx1),
            -s * a0 + rc * a1 + 0.5 * (x0 * Ay2 + x2 * By2 + y0 * Ax2 + y2 * Bx2 - xBy),
        )
        # θ3: D = [[0,0,0],[0,1,1],[0,1,1]];  θ4: D = -r1 E22, A = -E22;  θ5: D = E22
        a12 = a1 + a2
        t4 = (0.5 * x1 * y1, -r1 * a1 - 0.5 * (x0 * y1 + y0 * x1), 0.0)
        # rows in rac's order (φ1, r1, φ2) = paper rows (1, 0, 2)
        return np.array([
            [t1[1], t2[1], a12, t4[1], a1],
            [t1[0], t2[0], 0.0, t4[0], 0.0],
            [t1[2], t2[2], a12, t4[2], 0.0],
        ])

    def native_spec(self, robot) -> dict:
        """This regressor as plain data for a native backend: ``{"kind": "standard_embedding",
        "embedding": E (30, 5)}`` with Y = Y_std E on ``robot`` (the RPR arm the controller uses), E
        from its base parameters and :func:`paper_transform`.

        Raises:
            ValueError: Y_std E is not this closed form on ``robot`` (checked on random states; it
                is exact for the RPR URDF).
        """
        from .regressor import StandardRegressor, base_parameters

        bp = base_parameters(robot)
        T = paper_transform(robot, bp)
        E = np.zeros((10 * robot.nq, bp.n_base))
        E[bp.indices, np.arange(bp.n_base)] = 1.0
        E = E @ T
        rng = np.random.default_rng(5)
        Ys = StandardRegressor(robot)
        for _ in range(5):
            q = robot.random_configuration(rng)
            qd, v, a = rng.standard_normal((3, robot.nq))
            Yr = self.compute(q, qd, v, a)
            if np.abs(Ys(q, qd, v, a) @ E - Yr).max() > 1e-12 * max(1.0, np.abs(Yr).max()):
                raise ValueError("the closed-form RPR regressor does not match this model's standard regressor")
        return {"kind": "standard_embedding", "embedding": E}

    def parameters_of(self, robot=None) -> np.ndarray:
        """θ of the paper (from Table 1). A plant with another payload has other θ: see
        :func:`theta_from_masses`."""
        if robot is None:
            return THETA_PAPER.copy()
        return theta_from_robot(robot)


def theta_from_robot(robot) -> np.ndarray:
    """θ (5,) of a Pinocchio model with the RPR structure, from its inertias.

    Computed from the planar quantities that D depends on, so it is exact for any
    inertial values of the two moving links (not only uniform rods):
    θ1 = total moving mass, θ2 = first moment of link 2 (+ load) about the φ2 axis,
    θ3 = its inertia about the φ2 axis, θ4 and θ5 from link 1's first and second moments.
    """
    model = robot.model
    j_r1, j_phi2 = model.getJointId("r1"), model.getJointId("phi2")
    I1 = model.inertias[j_r1]
    I2 = model.inertias[j_phi2]
    m1, c1 = I1.mass, np.array(I1.lever)
    m2, c2 = I2.mass, np.array(I2.lever)
    Izz1 = I1.inertia[2, 2] + m1 * (c1[0] ** 2 + c1[1] ** 2)  # about the link-1 frame z axis
    Izz2 = I2.inertia[2, 2] + m2 * (c2[0] ** 2 + c2[1] ** 2)
    if abs(c1[1]) > 1e-12 or abs(c2[1]) > 1e-12:
        raise ValueError("theta_from_robot: centres of mass off the link axes are not in the paper's 5-parameter model")
    # link-1 frame is at the prismatic tip: first moment about the base axis is m1 (r1 + c1x)
    # D22 = θ1 r1² - θ4 r1 + ... gives θ4 = -2 m1 c1x, θ5 = Izz1
    return np.array([m1 + m2, m2 * c2[0], Izz2, -2.0 * m1 * c1[0], Izz1])


def paper_transform(robot, base_params, n_samples: int = 20, seed: int = 1) -> np.ndarray:
    """The matrix T (nb, 5) with Y_base T = Y_paper, hence β = T θ_paper.

    Found by least squares on sampled regressors; raises if the two
    parameterisations do not span the same space (the residual is not ~0).
    """
    from .regressor import StandardRegressor

    rng = np.random.default_rng(seed)
    Ystd = StandardRegressor(robot)
    rows_b, rows_p = [], []
    paper = RPRRegressor()
    for _ in range(n_samples):
        q = robot.random_configuration(rng)
        qd, v, a = rng.standard_normal((3, 3))
        rows_b.append(Ystd(q, qd, v, a)[:, base_params.indices])
        rows_p.append(paper.compute(q, qd, v, a))
    Yb, Yp = np.vstack(rows_b), np.vstack(rows_p)
    T, *_ = np.linalg.lstsq(Yb, Yp, rcond=None)
    resid = np.abs(Yb @ T - Yp).max()
    if resid > 1e-8 * max(1.0, np.abs(Yp).max()):
        raise ValueError(f"the base parameters do not map onto the paper's θ (residual {resid:.3g})")
    T[np.abs(T) < 1e-12] = 0.0
    return T
