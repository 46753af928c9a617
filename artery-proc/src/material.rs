//! The compressible neo-Hookean material with dilatational penalty (paper eq. 4–5).
//!
//! ```text
//! ψ(C) = μ/2 (J^{-2/3} I₁ − 3) + κ/2 (½(J² − 1) − ln J),   J = det F, I₁ = tr C
//! S    = 2 ∂ψ/∂C = μ J^{-2/3} (I − I₁/3 C⁻¹) + κ/2 (J² − 1) C⁻¹
//! ℂ    = 2 ∂S/∂C = μ J^{-2/3} [ −2/3 (I ⊗ C⁻¹ + C⁻¹ ⊗ I) + 2/9 I₁ C⁻¹ ⊗ C⁻¹ + 2/3 I₁ 𝕀 ]
//!                 + κ J² C⁻¹ ⊗ C⁻¹ − κ (J² − 1) 𝕀,      𝕀_IJKL = ½ (C⁻¹_IK C⁻¹_JL + C⁻¹_IL C⁻¹_JK)
//! ```
//! At C = I, ℂ = λ I ⊗ I + 2μ 𝕀 with λ = κ − 2μ/3: the small-strain tangent of Young's modulus
//! E and Poisson's ratio ν when μ = E/(2(1 + ν)) and κ = E/(3(1 − 2ν)).
//!
//! Voigt order of symmetric tensors: 11, 22, 33, 12, 23, 13 (strains with doubled shears).

use crate::ArteryError;

/// Index pairs of the Voigt order.
pub const VOIGT: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)];

/// A symmetric 3 × 3 tensor in Voigt order (11, 22, 33, 12, 23, 13).
pub type Sym = [f64; 6];

/// The full matrix of a symmetric tensor in Voigt order.
pub fn sym_to_mat(s: &Sym) -> [[f64; 3]; 3] {
    [[s[0], s[3], s[5]], [s[3], s[1], s[4]], [s[5], s[4], s[2]]]
}

/// Compressible neo-Hookean with dilatational penalty: shear modulus μ, bulk modulus κ
/// (dyn/cm²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeoHookean {
    /// Shear modulus μ.
    pub mu: f64,
    /// Bulk modulus κ.
    pub kappa: f64,
}

impl NeoHookean {
    /// μ = E/(2(1 + ν)), κ = E/(3(1 − 2ν)).
    ///
    /// # Errors
    /// [`ArteryError::Parameter`] unless E > 0 and −1 < ν < 0.5 (both finite).
    pub fn from_young_poisson(e: f64, nu: f64) -> Result<Self, ArteryError> {
        if !(e.is_finite() && e > 0.0) {
            return Err(ArteryError::Parameter {
                field: "youngs_modulus".into(),
                detail: format!("must be a positive number of dyn/cm², got {e}"),
            });
        }
        if !(nu.is_finite() && nu > -1.0 && nu < 0.5) {
            return Err(ArteryError::Parameter {
                field: "poisson_ratio".into(),
                detail: format!(
                    "must lie in (-1, 0.5) (the penalty model is compressible), got {nu}"
                ),
            });
        }
        Ok(Self {
            mu: e / (2.0 * (1.0 + nu)),
            kappa: e / (3.0 * (1.0 - 2.0 * nu)),
        })
    }

    /// Strain energy density ψ(C).
    pub fn energy(&self, c: &[[f64; 3]; 3]) -> f64 {
        let (det, _) = iga::assembly::det_inv(c);
        let j = det.sqrt();
        let i1 = c[0][0] + c[1][1] + c[2][2];
        0.5 * self.mu * (j.powf(-2.0 / 3.0) * i1 - 3.0)
            + 0.5 * self.kappa * (0.5 * (j * j - 1.0) - j.ln())
    }

    /// S(C) in Voigt order; with `tangent`, also ℂ (6 × 6, row p = IJ, column q = KL).
    pub fn stress(&self, c: &[[f64; 3]; 3], tangent: Option<&mut [[f64; 6]; 6]>) -> Sym {
        let (det, ci) = iga::assembly::det_inv(c);
        let j2 = det;
        let i1 = c[0][0] + c[1][1] + c[2][2];
        let jm23 = j2.powf(-1.0 / 3.0);
        let a = self.mu * jm23;
        let vol = 0.5 * self.kappa * (j2 - 1.0);
        let mut s = [0.0; 6];
        for (p, &(i, jj)) in VOIGT.iter().enumerate() {
            let d = if i == jj { 1.0 } else { 0.0 };
            s[p] = a * (d - i1 / 3.0 * ci[i][jj]) + vol * ci[i][jj];
        }
        if let Some(t) = tangent {
            for (p, &(i, jj)) in VOIGT.iter().enumerate() {
                let dij = if i == jj { 1.0 } else { 0.0 };
                for (q, &(k, l)) in VOIGT.iter().enumerate() {
                    let dkl = if k == l { 1.0 } else { 0.0 };
                    let cc = ci[i][jj] * ci[k][l];
                    let ii = 0.5 * (ci[i][k] * ci[jj][l] + ci[i][l] * ci[jj][k]);
                    t[p][q] = a
                        * (-2.0 / 3.0 * (dij * ci[k][l] + ci[i][jj] * dkl)
                            + 2.0 / 9.0 * i1 * cc
                            + 2.0 / 3.0 * i1 * ii)
                        + self.kappa * j2 * cc
                        - self.kappa * (j2 - 1.0) * ii;
                }
            }
        }
        s
    }

    /// Cauchy stress σ = J⁻¹ F S Fᵀ for a deformation gradient F (with an added prestress S₀).
    pub fn cauchy(&self, f: &[[f64; 3]; 3], s0: &Sym) -> [[f64; 3]; 3] {
        let c = right_cauchy_green(f);
        let mut s = self.stress(&c, None);
        for p in 0..6 {
            s[p] += s0[p];
        }
        let sm = sym_to_mat(&s);
        let (j, _) = iga::assembly::det_inv(f);
        let mut out = [[0.0; 3]; 3];
        for i in 0..3 {
            for k in 0..3 {
                let mut v = 0.0;
                for a in 0..3 {
                    for b in 0..3 {
                        v += f[i][a] * sm[a][b] * f[k][b];
                    }
                }
                out[i][k] = v / j;
            }
        }
        out
    }
}

/// C = Fᵀ F.
pub fn right_cauchy_green(f: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| f[k][i] * f[k][j]).sum();
        }
    }
    c
}

/// Von Mises stress of a Cauchy stress.
pub fn von_mises(s: &[[f64; 3]; 3]) -> f64 {
    let d = |a: f64, b: f64| (a - b) * (a - b);
    (0.5 * (d(s[0][0], s[1][1]) + d(s[1][1], s[2][2]) + d(s[2][2], s[0][0]))
        + 3.0 * (s[0][1] * s[0][1] + s[1][2] * s[1][2] + s[0][2] * s[0][2]))
        .sqrt()
}

/// Principal values of a symmetric 3 × 3 tensor, descending.
pub fn principal(s: &[[f64; 3]; 3]) -> [f64; 3] {
    let m = nalgebra::Matrix3::from_fn(|i, j| s[i][j]);
    let e = m.symmetric_eigenvalues();
    let mut v = [e[0], e[1], e[2]];
    v.sort_by(|a, b| b.total_cmp(a));
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_c() -> [[f64; 3]; 3] {
        let f = [[1.1, 0.05, -0.02], [0.03, 0.95, 0.04], [-0.01, 0.02, 1.07]];
        right_cauchy_green(&f)
    }

    #[test]
    fn stress_is_twice_the_energy_derivative() {
        let m = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
        let c = sample_c();
        let s = m.stress(&c, None);
        let h = 1e-6;
        for (p, &(i, j)) in VOIGT.iter().enumerate() {
            let mut cp = c;
            let mut cm = c;
            // Symmetric perturbation (h/2 on both entries for I ≠ J): ψ changes by S_IJ h / 2.
            let e = if i == j { h } else { 0.5 * h };
            cp[i][j] += e;
            cp[j][i] += if i == j { 0.0 } else { e };
            cm[i][j] -= e;
            cm[j][i] -= if i == j { 0.0 } else { e };
            let fd = (m.energy(&cp) - m.energy(&cm)) / (2.0 * h);
            let expect = 0.5 * s[p];
            assert!(
                (fd - expect).abs() <= 1e-6 * m.mu,
                "S[{p}]: {expect} vs {fd}"
            );
        }
    }

    #[test]
    fn tangent_is_twice_the_stress_derivative() {
        let m = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
        let c = sample_c();
        let mut t = [[0.0; 6]; 6];
        m.stress(&c, Some(&mut t));
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for (q, &(k, l)) in VOIGT.iter().enumerate() {
            let mut cp = c;
            let mut cm = c;
            // Δ = sym(e_k ⊗ e_l): ℂ : Δ = ℂ_··KL, so ℂ_··KL = 2 dS/dε.
            let e = if k == l { h } else { 0.5 * h };
            cp[k][l] += e;
            cm[k][l] -= e;
            if k != l {
                cp[l][k] += e;
                cm[l][k] -= e;
            }
            let (sp, sm) = (m.stress(&cp, None), m.stress(&cm, None));
            for p in 0..6 {
                let fd = 2.0 * (sp[p] - sm[p]) / (2.0 * h);
                worst = worst.max((fd - t[p][q]).abs() / m.kappa);
            }
        }
        assert!(worst < 1e-6, "relative tangent error {worst}");
    }

    #[test]
    fn small_strain_limit_is_isotropic_elasticity() {
        let (e, nu) = (3e6, 0.3);
        let m = NeoHookean::from_young_poisson(e, nu).unwrap();
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut t = [[0.0; 6]; 6];
        let s = m.stress(&id, Some(&mut t));
        assert!(
            s.iter().all(|v| v.abs() < 1e-9 * e),
            "stress-free reference"
        );
        let lambda = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu));
        let mu = e / (2.0 * (1.0 + nu));
        for p in 0..6 {
            for q in 0..6 {
                let expect = if p < 3 && q < 3 {
                    lambda + if p == q { 2.0 * mu } else { 0.0 }
                } else if p == q {
                    mu
                } else {
                    0.0
                };
                assert!(
                    (t[p][q] - expect).abs() < 1e-9 * e,
                    "ℂ[{p}][{q}] {}",
                    t[p][q]
                );
            }
        }
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let e = NeoHookean::from_young_poisson(1e7, 0.5)
            .unwrap_err()
            .to_string();
        assert!(e.contains("poisson_ratio"), "{e}");
        let e = NeoHookean::from_young_poisson(-1.0, 0.3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("youngs_modulus"), "{e}");
    }
}
