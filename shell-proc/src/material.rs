//! Shell materials in curvilinear coordinates (Kiendl et al. 2015).
//!
//! At a point of the shell (midsurface point and thickness coordinate ξ₃) the state is the
//! in-plane metric: the reference metric G_αβ and the current C_αβ = G_αβ + 2E_αβ, with
//! E_αβ = ε_αβ + ξ₃ κ_αβ (Kirchhoff–Love). The material returns the contravariant second
//! Piola–Kirchhoff stress S^αβ and its tangent ℂ^αβγδ = ∂S^αβ/∂E_γδ, in Voigt form:
//! ```text
//! E = (E₁₁, E₂₂, 2E₁₂),  S = (S¹¹, S²², S¹²),  dS = ℂ dE,  S·dE = dψ.
//! ```
//! - St. Venant–Kirchhoff (plane stress): S^αβ = ℂ^αβγδ E_γδ with
//!   ℂ^αβγδ = λ̄ G^αβ G^γδ + μ (G^αγ G^βδ + G^αδ G^βγ), λ̄ = 2λμ/(λ + 2μ).
//! - Incompressible, ψ = ψ(I₁): neo-Hookean ψ = μ/2 (I₁ − 3) and the isotropic Fung-type model
//!   of paper eq. 10, ψ = c₀/2 (I₁ − 3) + c₁/2 (exp(c₂ (I₁ − 3)²) − 1). Incompressibility fixes
//!   C₃₃ = det G / det C and the plane-stress condition S³³ = 0 eliminates the pressure p of
//!   eq. 9 analytically (Kiendl et al. 2015 §5.1), leaving, with I₁ = G^αβ C_αβ + C₃₃:
//!   ```text
//!   S^αβ = 2ψ′ (G^αβ − C₃₃ C^αβ),
//!   ℂ^αβγδ = 4ψ″ a^αβ a^γδ + 4ψ′ C₃₃ (C^αβ C^γδ + ½ (C^αγ C^βδ + C^αδ C^βγ)),
//!   a^αβ = G^αβ − C₃₃ C^αβ,
//!   ```
//!   where C^αβ is the inverse of C_αβ (∂C₃₃/∂C_γδ = −C₃₃ C^γδ).

use crate::ShellError;

/// A symmetric 2 × 2 tensor in Voigt order (11, 22, 12) — not engineering: the third entry is
/// the 12 component itself.
pub type Sym2 = [f64; 3];

/// The inverse and determinant of a symmetric 2 × 2 tensor.
pub fn inverse(m: &Sym2) -> (Sym2, f64) {
    let det = m[0] * m[1] - m[2] * m[2];
    ([m[1] / det, m[0] / det, -m[2] / det], det)
}

fn t(m: &Sym2, a: usize, b: usize) -> f64 {
    match (a, b) {
        (0, 0) => m[0],
        (1, 1) => m[1],
        _ => m[2],
    }
}

const IDX: [(usize, usize); 3] = [(0, 0), (1, 1), (0, 1)];

/// The symmetric fourth-order product ½(Aᵃᶜ Bᵇᵈ + Aᵃᵈ Bᵇᶜ) in Voigt form.
fn sym_product(a: &Sym2, b: &Sym2) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for (i, &(al, be)) in IDX.iter().enumerate() {
        for (j, &(ga, de)) in IDX.iter().enumerate() {
            c[i][j] = 0.5 * (t(a, al, ga) * t(b, be, de) + t(a, al, de) * t(b, be, ga));
        }
    }
    c
}

/// ψ, S and ℂ at one point: energy density (per unit reference volume), stress (Voigt) and
/// tangent (Voigt, dS = ℂ dE with engineering shear).
pub type Response = (f64, [f64; 3], [[f64; 3]; 3]);

/// A shell material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// St. Venant–Kirchhoff with Young's modulus E and Poisson's ratio ν (plane stress).
    StVenantKirchhoff {
        /// λ̄ = Eν/(1 − ν²).
        lambda: f64,
        /// μ = E/(2(1 + ν)).
        mu: f64,
    },
    /// Incompressible neo-Hookean, ψ = μ/2 (I₁ − 3).
    NeoHookean {
        /// Shear modulus, dyn/cm².
        mu: f64,
    },
    /// Incompressible isotropic Fung-type (paper eq. 10).
    Fung {
        /// c₀, dyn/cm².
        c0: f64,
        /// c₁, dyn/cm².
        c1: f64,
        /// c₂, dimensionless.
        c2: f64,
    },
}

impl Material {
    /// St. Venant–Kirchhoff from E and ν.
    ///
    /// # Errors
    /// E ≤ 0 or ν outside (−1, 0.5].
    pub fn st_venant_kirchhoff(e: f64, nu: f64) -> Result<Self, ShellError> {
        if !(e > 0.0 && e.is_finite()) {
            return Err(ShellError::param(
                "youngs_modulus",
                format!("must be positive, got {e}"),
            ));
        }
        if !(nu > -1.0 && nu <= 0.5) {
            return Err(ShellError::param(
                "poisson_ratio",
                format!("must lie in (-1, 0.5], got {nu}"),
            ));
        }
        Ok(Self::StVenantKirchhoff {
            lambda: e * nu / (1.0 - nu * nu),
            mu: e / (2.0 * (1.0 + nu)),
        })
    }

    /// Incompressible neo-Hookean.
    ///
    /// # Errors
    /// μ ≤ 0.
    pub fn neo_hookean(mu: f64) -> Result<Self, ShellError> {
        if !(mu > 0.0 && mu.is_finite()) {
            return Err(ShellError::param(
                "shear_modulus",
                format!("must be positive, got {mu}"),
            ));
        }
        Ok(Self::NeoHookean { mu })
    }

    /// The Fung-type model.
    ///
    /// # Errors
    /// c₀ ≤ 0, c₁ < 0 or c₂ < 0.
    pub fn fung(c0: f64, c1: f64, c2: f64) -> Result<Self, ShellError> {
        for (name, v, ok) in [
            ("c0", c0, c0 > 0.0),
            ("c1", c1, c1 >= 0.0),
            ("c2", c2, c2 >= 0.0),
        ] {
            if !(ok && v.is_finite()) {
                return Err(ShellError::param(
                    name,
                    format!(
                        "must be {} , got {v}",
                        if name == "c0" {
                            "positive"
                        } else {
                            "non-negative"
                        }
                    ),
                ));
            }
        }
        Ok(Self::Fung { c0, c1, c2 })
    }

    /// Whether the material is incompressible (integrated through the thickness numerically).
    pub fn is_incompressible(&self) -> bool {
        !matches!(self, Self::StVenantKirchhoff { .. })
    }

    /// ψ(I₁), ψ′, ψ″ for the incompressible models.
    fn psi(&self, i1: f64) -> (f64, f64, f64) {
        match *self {
            Self::NeoHookean { mu } => (0.5 * mu * (i1 - 3.0), 0.5 * mu, 0.0),
            Self::Fung { c0, c1, c2 } => {
                let x = i1 - 3.0;
                let e = (c2 * x * x).exp();
                (
                    0.5 * c0 * x + 0.5 * c1 * (e - 1.0),
                    0.5 * c0 + c1 * c2 * x * e,
                    c1 * c2 * e * (1.0 + 2.0 * c2 * x * x),
                )
            }
            Self::StVenantKirchhoff { .. } => unreachable!("compressible"),
        }
    }

    /// The energy density ψ (per unit reference volume), S and ℂ for reference metric `g_ref`
    /// (its inverse `g_inv`) and Green–Lagrange strain `e` (Voigt, engineering shear
    /// `e[2]` = 2E₁₂).
    ///
    /// # Errors
    /// [`ShellError::Degenerate`] if the current metric is not positive definite.
    pub fn evaluate(
        &self,
        g_ref: &Sym2,
        g_inv: &Sym2,
        e: &[f64; 3],
    ) -> Result<Response, ShellError> {
        match *self {
            Self::StVenantKirchhoff { lambda, mu } => {
                let sp = sym_product(g_inv, g_inv);
                let mut c = [[0.0; 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        c[i][j] = lambda * g_inv[i] * g_inv[j] + 2.0 * mu * sp[i][j];
                    }
                }
                let s: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| c[i][j] * e[j]).sum());
                let psi = 0.5 * (0..3).map(|i| s[i] * e[i]).sum::<f64>();
                Ok((psi, s, c))
            }
            _ => {
                // C_αβ = G_αβ + 2E_αβ (e[2] is 2E₁₂).
                let cc = [
                    g_ref[0] + 2.0 * e[0],
                    g_ref[1] + 2.0 * e[1],
                    g_ref[2] + e[2],
                ];
                let (ci, det_c) = inverse(&cc);
                let det_g = g_ref[0] * g_ref[1] - g_ref[2] * g_ref[2];
                if !(det_c > 0.0 && cc[0] > 0.0 && det_c.is_finite()) {
                    return Err(ShellError::Degenerate {
                        detail: format!(
                            "current in-plane metric {cc:?} is not positive definite (det {det_c:e})"
                        ),
                    });
                }
                let c33 = det_g / det_c;
                let i1 = g_inv[0] * cc[0] + g_inv[1] * cc[1] + 2.0 * g_inv[2] * cc[2] + c33;
                let (psi, d1, d2) = self.psi(i1);
                let a: [f64; 3] = std::array::from_fn(|i| g_inv[i] - c33 * ci[i]);
                let s = a.map(|x| 2.0 * d1 * x);
                let sp = sym_product(&ci, &ci);
                let mut c = [[0.0; 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        c[i][j] =
                            4.0 * d2 * a[i] * a[j] + 4.0 * d1 * c33 * (ci[i] * ci[j] + sp[i][j]);
                    }
                }
                Ok((psi, s, c))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn materials() -> Vec<Material> {
        vec![
            Material::st_venant_kirchhoff(4.32e8, 0.3).unwrap(),
            Material::neo_hookean(4.225e5).unwrap(),
            Material::fung(2.0e6, 2.0e5, 100.0).unwrap(),
        ]
    }

    /// A skew reference metric (curvilinear coordinates) and a finite strain.
    fn state() -> (Sym2, Sym2, [f64; 3]) {
        let g = [1.3, 0.8, 0.25];
        let (gi, _) = inverse(&g);
        (g, gi, [0.06, -0.03, 0.05])
    }

    #[test]
    fn stress_is_the_energy_gradient_and_the_tangent_its_derivative() {
        let (g, gi, e) = state();
        for m in materials() {
            let (_, s, c) = m.evaluate(&g, &gi, &e).unwrap();
            let h = 1e-6;
            for j in 0..3 {
                let mut ep = e;
                let mut em = e;
                ep[j] += h;
                em[j] -= h;
                let (wp, sp, _) = m.evaluate(&g, &gi, &ep).unwrap();
                let (wm, sm, _) = m.evaluate(&g, &gi, &em).unwrap();
                let ds = (wp - wm) / (2.0 * h);
                assert!(
                    (ds - s[j]).abs() <= 1e-6 * s.iter().map(|x| x.abs()).fold(0.0, f64::max),
                    "{m:?}: S[{j}] {} vs dψ/dE {ds}",
                    s[j]
                );
                let scale = c.iter().flatten().map(|x| x.abs()).fold(0.0, f64::max);
                for i in 0..3 {
                    let fd = (sp[i] - sm[i]) / (2.0 * h);
                    assert!(
                        (fd - c[i][j]).abs() <= 1e-6 * scale,
                        "{m:?}: C[{i}][{j}] {} vs FD {fd}",
                        c[i][j]
                    );
                }
            }
        }
    }

    /// Uniaxial tension of an incompressible neo-Hookean sheet (μ 1.5e6, λ = 2): with the
    /// transverse stretch that makes S²² = 0 (λ^(−1/2)), the Cauchy stress is μ(λ² − 1/λ) = 5.25e6.
    #[test]
    fn uniaxial_tension_of_neo_hookean_sheet() {
        let m = Material::neo_hookean(1.5e6).unwrap();
        let g = [1.0, 1.0, 0.0];
        let lam: f64 = 2.0;
        let l2 = 1.0 / lam; // λ₂² = 1/λ
        let e = [0.5 * (lam * lam - 1.0), 0.5 * (l2 - 1.0), 0.0];
        let (_, s, _) = m.evaluate(&g, &g, &e).unwrap();
        assert!(s[1].abs() < 1e-9 * s[0], "S22 = {}", s[1]);
        let sigma = lam * lam * s[0];
        assert!((sigma - 5.25e6).abs() < 1e-9 * 5.25e6, "σ = {sigma}");
    }

    #[test]
    fn small_strain_limit_of_fung_and_neo_hookean_is_linear_isotropic() {
        // Incompressible: E = 3μ, ν = 1/2 → the plane-stress tangent at E = 0 is
        // ℂ = 2μ (G⊗G + 𝕀) (λ̄ = 2λμ/(λ + 2μ) → 2μ as λ → ∞).
        let (g, gi, _) = state();
        for (m, mu) in [
            (Material::neo_hookean(3.0e5).unwrap(), 3.0e5),
            (Material::fung(2.0e6, 2.0e5, 100.0).unwrap(), 2.0e6),
        ] {
            let (_, s, c) = m.evaluate(&g, &gi, &[0.0; 3]).unwrap();
            assert!(s.iter().all(|x| x.abs() < 1e-9 * mu), "{s:?}");
            let sp = sym_product(&gi, &gi);
            for i in 0..3 {
                for j in 0..3 {
                    let want = 2.0 * mu * (gi[i] * gi[j] + sp[i][j]);
                    assert!((c[i][j] - want).abs() < 1e-9 * mu, "{m:?} {i}{j}");
                }
            }
        }
    }
}
