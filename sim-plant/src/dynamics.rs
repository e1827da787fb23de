//! Rigid-body dynamics of swing and arm, M(Θ)Θ̈ + V(Θ, Θ̇) + G(Θ) = τ (Appendix B, Eq. B.1–B.12),
//! built with the Lagrange method from the link frames (the printed M and V terms are garbled,
//! SPEC §8) and checked against the gravity terms Eq. B.43–B.46, energy conservation and the
//! symmetry/positive definiteness of M (tests below).
//!
//! Model: the swing casting rotates about the vertical swing axis with inertia I1; boom, stick
//! and bucket (i = 2, 3, 4) are planar links in the vertical arm plane at radius a1 from the
//! axis, each with mass m_i, centroid (l_i, γ_i) in its link frame and centroidal inertia I_i
//! about the joint axis. For rotation about the vertical axis a link is treated as slender
//! along its own line, so its centroidal inertia about the vertical is I_i cos²ψ_i (ψ_i = the
//! link's absolute angle θ2…θ2+θ3+θ4) — the machine file gives only the joint-axis inertia.
//!
//! With ψ = T q (q = (θ2, θ3, θ4), T lower-triangular ones), centroid i in the arm plane is
//! p_i = (a1 + Σ_k L_ik cos(ψ_k + γ_ik), Σ_k L_ik sin(ψ_k + γ_ik)) with L_ik = a_k (k < i),
//! l_i (k = i). Then, with ρ_i the radius and h_i the height of centroid i:
//! - M11 = I1 + Σ_i (m_i ρ_i² + I_i cos²ψ_i); M1q = 0 (the swing is decoupled in M);
//! - M_qq = Tᵀ M_ψ T, M_ψ[k][j] = Σ_i m_i L_ik L_ij cos(φ_ik − φ_ij) + I_k δ_kj;
//! - V1 = 2 θ̇1 Σ_i (m_i ρ_i ρ̇_i − I_i cosψ_i sinψ_i ψ̇_i);
//! - V_ψk = −Σ_i m_i Σ_j L_ik L_ij sin(φ_ij − φ_ik) ψ̇_j² − θ̇1² Σ_i m_i ρ_i ∂ρ_i/∂ψ_k
//!   + θ̇1² I_k cosψ_k sinψ_k, and V_q = Tᵀ V_ψ;
//! - G_q = Tᵀ G_ψ, G_ψk = g Σ_i m_i ∂h_i/∂ψ_k (= Eq. B.43–B.46), G1 = 0.

/// Link lengths and mass properties the dynamics needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmParams {
    /// a1…a4 (m), Table 3.1 (a4 is not used by the dynamics: the bucket centroid is l4, γ4).
    pub a_m: [f64; 4],
    /// Masses m2…m4 (index 0 unused) (kg).
    pub mass_kg: [f64; 4],
    /// Centroid distance l_i (m) and angle γ_i (rad), index 1…3.
    pub centroid_l_m: [f64; 4],
    pub centroid_gamma_rad: [f64; 4],
    /// Index 0: swing casting about the swing axis; 1…3: centroidal inertia about the joint
    /// axis (kg·m²).
    pub inertia_kgm2: [f64; 4],
    pub gravity_m_s2: f64,
    /// cos γ_i and sin γ_i (filled by [`ArmParams::new`]).
    pub cos_gamma: [f64; 4],
    pub sin_gamma: [f64; 4],
}

/// M, V and G at one state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DynamicsTerms {
    /// Swing inertia M11.
    pub m11: f64,
    /// Arm block M_qq over (θ2, θ3, θ4).
    pub m_arm: [[f64; 3]; 3],
    /// Coriolis/centrifugal V(Θ, Θ̇) (N·m).
    pub v: [f64; 4],
    /// Gravity G(Θ) (N·m).
    pub g: [f64; 4],
}

impl DynamicsTerms {
    /// The full 4×4 M (block diagonal).
    pub fn mass_matrix(&self) -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        m[0][0] = self.m11;
        for i in 0..3 {
            for j in 0..3 {
                m[i + 1][j + 1] = self.m_arm[i][j];
            }
        }
        m
    }
}

/// Per-centroid geometry shared by the terms.
struct Geometry {
    /// φ_ik = ψ_k + γ_ik for centroid i (rows: link 2,3,4) and absolute link k (cols).
    cos: [[f64; 3]; 3],
    sin: [[f64; 3]; 3],
    /// L_ik (0 for k > i).
    l: [[f64; 3]; 3],
    /// centroid radius ρ_i and height h_i
    rho: [f64; 3],
    h: [f64; 3],
    /// cos ψ_k, sin ψ_k of the link lines
    cpsi: [f64; 3],
    spsi: [f64; 3],
}

impl ArmParams {
    pub fn new(
        a_m: [f64; 4],
        mass_kg: [f64; 4],
        centroid_l_m: [f64; 4],
        centroid_gamma_rad: [f64; 4],
        inertia_kgm2: [f64; 4],
        gravity_m_s2: f64,
    ) -> Self {
        Self {
            a_m,
            mass_kg,
            centroid_l_m,
            centroid_gamma_rad,
            inertia_kgm2,
            gravity_m_s2,
            cos_gamma: centroid_gamma_rad.map(f64::cos),
            sin_gamma: centroid_gamma_rad.map(f64::sin),
        }
    }

    fn geometry(&self, q: &[f64; 4]) -> Geometry {
        let psi = [q[1], q[1] + q[2], q[1] + q[2] + q[3]];
        let mut g = Geometry {
            cos: [[0.0; 3]; 3],
            sin: [[0.0; 3]; 3],
            l: [[0.0; 3]; 3],
            rho: [0.0; 3],
            h: [0.0; 3],
            cpsi: [0.0; 3],
            spsi: [0.0; 3],
        };
        for k in 0..3 {
            let (s, c) = psi[k].sin_cos();
            g.cpsi[k] = c;
            g.spsi[k] = s;
        }
        for i in 0..3 {
            // link i+2: joints k < i use the link lines a_{k+2}, k == i the centroid
            let (sg, cg) = (psi[i] + self.centroid_gamma_rad[i + 1]).sin_cos();
            let mut rho = self.a_m[0];
            let mut h = 0.0;
            for k in 0..=i {
                let (lk, c, s) =
                    if k < i { (self.a_m[k + 1], g.cpsi[k], g.spsi[k]) } else { (self.centroid_l_m[i + 1], cg, sg) };
                g.l[i][k] = lk;
                g.cos[i][k] = c;
                g.sin[i][k] = s;
                rho += lk * c;
                h += lk * s;
            }
            g.rho[i] = rho;
            g.h[i] = h;
        }
        g
    }

    /// M, V and G at joints `q` and rates `qd`.
    pub fn terms(&self, q: &[f64; 4], qd: &[f64; 4]) -> DynamicsTerms {
        let g = self.geometry(q);
        let m = [self.mass_kg[1], self.mass_kg[2], self.mass_kg[3]];
        let inert = [self.inertia_kgm2[1], self.inertia_kgm2[2], self.inertia_kgm2[3]];
        let psid = [qd[1], qd[1] + qd[2], qd[1] + qd[2] + qd[3]];
        let w1 = qd[0];

        // M_ψ, V_ψ, G_ψ
        let mut mpsi = [[0.0; 3]; 3];
        let mut vpsi = [0.0; 3];
        let mut gpsi = [0.0; 3];
        let mut m11 = self.inertia_kgm2[0];
        let mut v1 = 0.0;
        for i in 0..3 {
            // ∂ρ_i/∂ψ_k = −L s, ∂h_i/∂ψ_k = L c
            let mut rho_dot = 0.0;
            for k in 0..=i {
                rho_dot -= g.l[i][k] * g.sin[i][k] * psid[k];
            }
            m11 += m[i] * g.rho[i] * g.rho[i] + inert[i] * g.cpsi[i] * g.cpsi[i];
            v1 += 2.0 * w1 * (m[i] * g.rho[i] * rho_dot - inert[i] * g.cpsi[i] * g.spsi[i] * psid[i]);
            for k in 0..=i {
                let (lk, ck, sk) = (g.l[i][k], g.cos[i][k], g.sin[i][k]);
                for j in 0..=i {
                    let (lj, cj, sj) = (g.l[i][j], g.cos[i][j], g.sin[i][j]);
                    // cos(φ_k − φ_j), sin(φ_j − φ_k)
                    mpsi[k][j] += m[i] * lk * lj * (ck * cj + sk * sj);
                    vpsi[k] -= m[i] * lk * lj * (sj * ck - cj * sk) * psid[j] * psid[j];
                }
                // centrifugal of the swing: −m ρ ∂ρ/∂ψ_k θ̇1²
                vpsi[k] -= w1 * w1 * m[i] * g.rho[i] * (-lk * sk);
                gpsi[k] += self.gravity_m_s2 * m[i] * lk * ck;
            }
        }
        for k in 0..3 {
            mpsi[k][k] += inert[k];
            vpsi[k] += w1 * w1 * inert[k] * g.cpsi[k] * g.spsi[k];
        }
        // q-space: ψ = T q, T[k][j] = 1 for j ≤ k  ⇒ (Tᵀ x)_j = Σ_{k ≥ j} x_k
        let tt = |x: &[f64; 3]| [x[0] + x[1] + x[2], x[1] + x[2], x[2]];
        let mut m_arm = [[0.0; 3]; 3];
        // Tᵀ M_ψ T: first A = M_ψ T (columns summed from the right), then Tᵀ A
        let mut a = [[0.0; 3]; 3];
        for r in 0..3 {
            a[r][2] = mpsi[r][2];
            a[r][1] = mpsi[r][1] + mpsi[r][2];
            a[r][0] = mpsi[r][0] + mpsi[r][1] + mpsi[r][2];
        }
        for c in 0..3 {
            let col = tt(&[a[0][c], a[1][c], a[2][c]]);
            for r in 0..3 {
                m_arm[r][c] = col[r];
            }
        }
        let vq = tt(&vpsi);
        let gq = tt(&gpsi);
        DynamicsTerms { m11, m_arm, v: [v1, vq[0], vq[1], vq[2]], g: [0.0, gq[0], gq[1], gq[2]] }
    }

    /// Gravity G(Θ) alone (Eq. B.43–B.46), cheaper than [`ArmParams::terms`].
    #[inline]
    pub fn gravity(&self, q: &[f64; 4]) -> [f64; 4] {
        let g = self.gravity_m_s2;
        let m = &self.mass_kg;
        let l = &self.centroid_l_m;
        let t23 = q[1] + q[2];
        let t24 = t23 + q[3];
        let (s2, c2) = q[1].sin_cos();
        let (s23, c23) = t23.sin_cos();
        let (s24, c24) = t24.sin_cos();
        let (cg, sg) = (&self.cos_gamma, &self.sin_gamma);
        // cos(ψ + γ) = cos ψ cos γ − sin ψ sin γ
        let c2g2 = c2 * cg[1] - s2 * sg[1];
        let c2g3 = c23 * cg[2] - s23 * sg[2];
        let c2g4 = c24 * cg[3] - s24 * sg[3];
        let ac2 = self.a_m[1] * c2;
        let ac3 = self.a_m[2] * c23;
        let g4 = m[3] * g * l[3] * c2g4;
        let g3 = m[2] * g * l[2] * c2g3 + m[3] * g * (ac3 + l[3] * c2g4);
        let g2 = m[1] * g * l[1] * c2g2 + m[2] * g * (ac2 + l[2] * c2g3) + m[3] * g * (ac2 + ac3 + l[3] * c2g4);
        [0.0, g2, g3, g4]
    }

    /// Kinetic energy ½ Θ̇ᵀ M Θ̇ (J).
    pub fn kinetic_energy(&self, q: &[f64; 4], qd: &[f64; 4]) -> f64 {
        let t = self.terms(q, &[0.0; 4]);
        let w = [qd[1], qd[2], qd[3]];
        let mut e = 0.5 * t.m11 * qd[0] * qd[0];
        for i in 0..3 {
            for j in 0..3 {
                e += 0.5 * w[i] * t.m_arm[i][j] * w[j];
            }
        }
        e
    }

    /// Potential energy PE (Eq. B.5) (J), zero at the height of the boom pin.
    pub fn potential_energy(&self, q: &[f64; 4]) -> f64 {
        let g = self.geometry(q);
        (0..3).map(|i| self.mass_kg[i + 1] * self.gravity_m_s2 * g.h[i]).sum()
    }

    /// Height of every centroid (m), for tests.
    pub fn centroid_heights(&self, q: &[f64; 4]) -> [f64; 3] {
        self.geometry(q).h
    }
}

/// Solves the 3×3 symmetric positive-definite system `a x = b` by Cholesky. Returns `None` if
/// `a` is not positive definite (never for a physical M).
#[inline]
pub fn solve_spd3(a: &[[f64; 3]; 3], b: &[f64; 3]) -> Option<[f64; 3]> {
    let l00 = a[0][0].sqrt();
    if !(l00 > 0.0) {
        return None;
    }
    let l10 = a[1][0] / l00;
    let l20 = a[2][0] / l00;
    let d11 = a[1][1] - l10 * l10;
    if !(d11 > 0.0) {
        return None;
    }
    let l11 = d11.sqrt();
    let l21 = (a[2][1] - l20 * l10) / l11;
    let d22 = a[2][2] - l20 * l20 - l21 * l21;
    if !(d22 > 0.0) {
        return None;
    }
    let l22 = d22.sqrt();
    let y0 = b[0] / l00;
    let y1 = (b[1] - l10 * y0) / l11;
    let y2 = (b[2] - l20 * y0 - l21 * y1) / l22;
    let x2 = y2 / l22;
    let x1 = (y1 - l21 * x2) / l11;
    let x0 = (y0 - l10 * x1 - l20 * x2) / l00;
    Some([x0, x1, x2])
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Values of the jd47 machine file (deploy/machines/jd47.toml).
    pub(crate) fn arm() -> ArmParams {
        ArmParams::new(
            [0.2159, 1.2192, 0.98298, 0.4699],
            [60.0, 75.0, 45.0, 28.0],
            [0.0, 0.3506, 0.3993, 0.2251],
            [0.0, 8.58f64.to_radians(), 10.04f64.to_radians(), 23.27f64.to_radians()],
            [3.0, 10.0, 4.0, 0.8],
            9.80665,
        )
    }

    fn poses() -> Vec<[f64; 4]> {
        let mut v = Vec::new();
        for &t1 in &[0.0, 0.7] {
            for &t2 in &[-1.0, 0.2, 0.9] {
                for &t3 in &[-2.4, -1.3, -0.5] {
                    for &t4 in &[-2.5, -1.0, 0.1] {
                        v.push([t1, t2, t3, t4]);
                    }
                }
            }
        }
        v
    }

    /// Eq. B.43–B.46 written out directly.
    fn gravity_b43(p: &ArmParams, q: &[f64; 4]) -> [f64; 4] {
        let g = p.gravity_m_s2;
        let (m2, m3, m4) = (p.mass_kg[1], p.mass_kg[2], p.mass_kg[3]);
        let (l2, l3, l4) = (p.centroid_l_m[1], p.centroid_l_m[2], p.centroid_l_m[3]);
        let c2g2 = (q[1] + p.centroid_gamma_rad[1]).cos();
        let c2g3 = (q[1] + q[2] + p.centroid_gamma_rad[2]).cos();
        let c2g4 = (q[1] + q[2] + q[3] + p.centroid_gamma_rad[3]).cos();
        let ac2 = p.a_m[1] * q[1].cos();
        let ac3 = p.a_m[2] * (q[1] + q[2]).cos();
        [
            0.0,
            m2 * g * l2 * c2g2 + m3 * g * (ac2 + l3 * c2g3) + m4 * g * (ac2 + ac3 + l4 * c2g4),
            m3 * g * l3 * c2g3 + m4 * g * (ac3 + l4 * c2g4),
            m4 * g * l4 * c2g4,
        ]
    }

    #[test]
    fn gravity_matches_b43_to_b46_and_pe_gradient() {
        let p = arm();
        for q in poses() {
            let t = p.terms(&q, &[0.0; 4]);
            let b = gravity_b43(&p, &q);
            let fast = p.gravity(&q);
            for i in 0..4 {
                assert!((t.g[i] - b[i]).abs() < 1e-9 * (1.0 + b[i].abs()), "G{i} at {q:?}: {} vs {}", t.g[i], b[i]);
                assert!((fast[i] - b[i]).abs() < 1e-9 * (1.0 + b[i].abs()));
                let h = 1e-6;
                let (mut qp, mut qm) = (q, q);
                qp[i] += h;
                qm[i] -= h;
                let fd = (p.potential_energy(&qp) - p.potential_energy(&qm)) / (2.0 * h);
                assert!((fd - t.g[i]).abs() < 1e-5 * (1.0 + fd.abs()), "dPE/dθ{i}");
            }
        }
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite_and_matches_kinetic_energy() {
        let p = arm();
        for q in poses() {
            let t = p.terms(&q, &[0.0; 4]);
            let m = t.mass_matrix();
            for i in 0..4 {
                for j in 0..4 {
                    assert!((m[i][j] - m[j][i]).abs() < 1e-12 * (1.0 + m[i][j].abs()));
                }
            }
            // positive definite: Cholesky succeeds and eigen-check via nalgebra
            let mm = nalgebra::Matrix4::from_fn(|i, j| m[i][j]);
            let eig = mm.symmetric_eigen();
            assert!(eig.eigenvalues.iter().all(|&e| e > 1e-6), "{:?}", eig.eigenvalues);
            assert!(solve_spd3(&t.m_arm, &[1.0, 2.0, 3.0]).is_some());
            // KE from a direct centroid-velocity computation (finite differences of positions)
            let qd = [0.3, -0.4, 0.7, 1.1];
            let ke = p.kinetic_energy(&q, &qd);
            let dt = 1e-7;
            let mut ke_fd = 0.5 * p.inertia_kgm2[0] * qd[0] * qd[0];
            let q2: [f64; 4] = std::array::from_fn(|i| q[i] + qd[i] * dt);
            let (g1, g2) = (p.geometry(&q), p.geometry(&q2));
            for i in 0..3 {
                let rho_d = (g2.rho[i] - g1.rho[i]) / dt;
                let h_d = (g2.h[i] - g1.h[i]) / dt;
                let v2 = rho_d * rho_d + h_d * h_d + (g1.rho[i] * qd[0]).powi(2);
                let psid: f64 = qd[1..=i + 1].iter().sum();
                let c = g1.cpsi[i];
                ke_fd +=
                    0.5 * p.mass_kg[i + 1] * v2 + 0.5 * p.inertia_kgm2[i + 1] * (psid * psid + c * c * qd[0] * qd[0]);
            }
            assert!((ke - ke_fd).abs() < 1e-5 * (1.0 + ke), "{ke} vs {ke_fd}");
        }
    }

    #[test]
    fn coriolis_matches_christoffel_symbols_of_m() {
        // V_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k, by central differences of M.
        let p = arm();
        let qd = [0.5, -0.8, 1.2, -0.6];
        for q in poses().into_iter().step_by(5) {
            let h = 1e-6;
            let mut dm = [[[0.0; 4]; 4]; 4]; // dm[k][i][j] = ∂M_ij/∂q_k
            for k in 0..4 {
                let (mut qp, mut qm) = (q, q);
                qp[k] += h;
                qm[k] -= h;
                let (mp, mn) = (p.terms(&qp, &[0.0; 4]).mass_matrix(), p.terms(&qm, &[0.0; 4]).mass_matrix());
                for i in 0..4 {
                    for j in 0..4 {
                        dm[k][i][j] = (mp[i][j] - mn[i][j]) / (2.0 * h);
                    }
                }
            }
            let v = p.terms(&q, &qd).v;
            for i in 0..4 {
                let mut want = 0.0;
                for j in 0..4 {
                    for k in 0..4 {
                        want += (dm[k][i][j] - 0.5 * dm[i][j][k]) * qd[j] * qd[k];
                    }
                }
                assert!((v[i] - want).abs() < 1e-5 * (1.0 + want.abs()), "V{i} at {q:?}: {} vs {want}", v[i]);
            }
        }
    }

    /// Free motion under gravity (τ = 0): energy is conserved to the integrator's accuracy.
    #[test]
    fn free_motion_conserves_energy() {
        let p = arm();
        let accel = |q: &[f64; 4], qd: &[f64; 4]| -> [f64; 4] {
            let t = p.terms(q, qd);
            let a1 = -(t.v[0] + t.g[0]) / t.m11;
            let rhs = [-(t.v[1] + t.g[1]), -(t.v[2] + t.g[2]), -(t.v[3] + t.g[3])];
            let a = solve_spd3(&t.m_arm, &rhs).unwrap();
            [a1, a[0], a[1], a[2]]
        };
        let mut q = [0.0, 0.3, -1.4, -1.2];
        let mut qd = [1.5, 0.0, 0.5, 0.0];
        let e0 = p.kinetic_energy(&q, &qd) + p.potential_energy(&q);
        let dt = 1e-4;
        let mut max_err: f64 = 0.0;
        for _ in 0..20_000 {
            // RK4
            let add = |a: &[f64; 4], b: &[f64; 4], s: f64| -> [f64; 4] { std::array::from_fn(|i| a[i] + s * b[i]) };
            let k1v = accel(&q, &qd);
            let k1x = qd;
            let k2x = add(&qd, &k1v, 0.5 * dt);
            let k2v = accel(&add(&q, &k1x, 0.5 * dt), &k2x);
            let k3x = add(&qd, &k2v, 0.5 * dt);
            let k3v = accel(&add(&q, &k2x, 0.5 * dt), &k3x);
            let k4x = add(&qd, &k3v, dt);
            let k4v = accel(&add(&q, &k3x, dt), &k4x);
            q = std::array::from_fn(|i| q[i] + dt / 6.0 * (k1x[i] + 2.0 * k2x[i] + 2.0 * k3x[i] + k4x[i]));
            qd = std::array::from_fn(|i| qd[i] + dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]));
            let e = p.kinetic_energy(&q, &qd) + p.potential_energy(&q);
            max_err = max_err.max((e - e0).abs());
        }
        // the arm swings through large angles (hundreds of J exchanged) — energy holds to 1e-6 J
        assert!(max_err < 1e-6, "energy drift {max_err} J");
        assert!(qd.iter().any(|v| v.abs() > 0.5), "the arm moved");
    }
}
