//! Kirchhoff–Love kinematics at one midsurface point, and the energy density's gradient and
//! Hessian with respect to the point's geometric quantities.
//!
//! The point's state is q = (a₁, a₂, a₁₁, a₂₂, a₁₂) ∈ ℝ¹⁵: the covariant tangents and second
//! derivatives of the current midsurface x = Σ R_A x_A, each linear in the control points
//! (a₁ = Σ R_A,u x_A, …, a₁₂ = Σ R_A,uv x_A). With the unit normal n = ã/|ã|, ã = a₁ × a₂,
//! ```text
//! ε_αβ = ½ (a_α·a_β − A_α·A_β)          (membrane strain)
//! κ_αβ = B_αβ − a_αβ·n                  (curvature change; B_αβ = A_αβ·N in the reference)
//! E_αβ(ξ₃) = ε_αβ + ξ₃ κ_αβ,  ξ₃ ∈ [−t/2, t/2]
//! ```
//! (Kiendl et al. 2009; the reference metric is taken as the midsurface's through the
//! thickness, as for thin shells in Kiendl et al. 2015). The energy per unit reference area is
//! W = ∫ ψ(E(ξ₃)) dξ₃, integrated exactly for St. Venant–Kirchhoff (n = t ℂ ε, m = t³/12 ℂ κ)
//! and by Gauss points through the thickness for the incompressible models. With the strain
//! vector s = (ε₁₁, ε₂₂, 2ε₁₂, κ₁₁, κ₂₂, 2κ₁₂), its conjugate σ = ∂W/∂s = (n, m) (stress and
//! moment resultants) and D = ∂²W/∂s², the chain rule gives
//! ```text
//! ∂W/∂q = Jᵀσ,   ∂²W/∂q² = Jᵀ D J + Σ_k σ_k ∂²s_k/∂q²,   J = ∂s/∂q,
//! ```
//! where the second-order terms are the membrane ones (n¹¹ I on (a₁, a₁), …) and minus the
//! Hessian of φ = v·n(a₁, a₂) + Σ c_αβ a_αβ·n with v = m¹¹a₁₁ + m²²a₂₂ + 2m¹²a₁₂:
//! ```text
//! ∂n/∂ã = P/|ã|,  P = I − n⊗n,   ∂²(v·n)/∂ã² = −(Pv⊗n + n⊗Pv + (v·n) P)/|ã|²,
//! ∂ã/∂a₁ = −[a₂]×,  ∂ã/∂a₂ = [a₁]×,  ∂²(g·ã)/∂a₁∂a₂ = −[g]×.
//! ```
//! The element residual and tangent follow by the linear map from control points to q.

use crate::ShellError;
use crate::material::{Material, Sym2, inverse};

/// A 3-vector.
pub type V3 = [f64; 3];

#[inline]
pub(crate) fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(crate) fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// [a]×: the matrix of x ↦ a × x.
#[inline]
fn skew(a: &V3) -> [[f64; 3]; 3] {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}

fn matmul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// The reference state of a midsurface point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// A_αβ = A_α·A_β (11, 22, 12).
    pub metric: Sym2,
    /// Its inverse A^αβ.
    pub metric_inv: Sym2,
    /// B_αβ = A_αβ·N.
    pub curvature: Sym2,
    /// |A₁ × A₂|.
    pub area: f64,
}

impl Reference {
    /// From the reference q.
    ///
    /// # Errors
    /// [`ShellError::Degenerate`] if A₁ × A₂ vanishes.
    pub fn new(q: &[V3; 5]) -> Result<Self, ShellError> {
        let metric = [dot(&q[0], &q[0]), dot(&q[1], &q[1]), dot(&q[0], &q[1])];
        let at = cross(&q[0], &q[1]);
        let area = dot(&at, &at).sqrt();
        if area.is_nan() || area <= 1e-14 * (metric[0] + metric[1]) {
            return Err(ShellError::Degenerate {
                detail: format!("degenerate reference tangents {:?}, {:?}", q[0], q[1]),
            });
        }
        let n = at.map(|x| x / area);
        let (metric_inv, _) = inverse(&metric);
        Ok(Self {
            metric,
            metric_inv,
            curvature: [dot(&q[2], &n), dot(&q[3], &n), dot(&q[4], &n)],
            area,
        })
    }
}

/// W, σ = ∂W/∂s and D = ∂²W/∂s² of a section at one point.
pub type SectionResponse = (f64, [f64; 6], [[f64; 6]; 6]);

/// The through-thickness integration of a section.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// The material.
    pub material: Material,
    /// Thickness t, cm.
    pub thickness: f64,
    /// Gauss points through the thickness (incompressible models).
    pub points: Vec<(f64, f64)>,
}

impl Section {
    /// A section with `n` Gauss points through the thickness (used by the incompressible
    /// models; St. Venant–Kirchhoff is integrated exactly).
    pub fn new(material: Material, thickness: f64, n: usize) -> Self {
        let rule = iga::quadrature::GaussLegendre::new(n.max(1));
        let points = rule
            .nodes
            .iter()
            .zip(&rule.weights)
            .map(|(&x, &w)| (0.5 * thickness * x, 0.5 * thickness * w))
            .collect();
        Self {
            material,
            thickness,
            points,
        }
    }

    /// W, σ = ∂W/∂s and D = ∂²W/∂s² for strains s = (ε, κ) (engineering shear).
    ///
    /// # Errors
    /// A degenerate current metric.
    pub fn resultants(&self, r: &Reference, s: &[f64; 6]) -> Result<SectionResponse, ShellError> {
        let mut sig = [0.0; 6];
        let mut d = [[0.0; 6]; 6];
        let mut w = 0.0;
        let t = self.thickness;
        match self.material {
            Material::StVenantKirchhoff { .. } => {
                let eps = [s[0], s[1], s[2]];
                let kap = [s[3], s[4], s[5]];
                let (_, _, c) = self.material.evaluate(&r.metric, &r.metric_inv, &eps)?;
                let b = t * t * t / 12.0;
                for i in 0..3 {
                    for j in 0..3 {
                        d[i][j] = t * c[i][j];
                        d[3 + i][3 + j] = b * c[i][j];
                        sig[i] += t * c[i][j] * eps[j];
                        sig[3 + i] += b * c[i][j] * kap[j];
                    }
                }
                w = 0.5 * (0..6).map(|i| sig[i] * s[i]).sum::<f64>();
            }
            _ => {
                for &(z, wz) in &self.points {
                    let e = [s[0] + z * s[3], s[1] + z * s[4], s[2] + z * s[5]];
                    let (psi, st, c) = self.material.evaluate(&r.metric, &r.metric_inv, &e)?;
                    w += wz * psi;
                    for i in 0..3 {
                        sig[i] += wz * st[i];
                        sig[3 + i] += wz * z * st[i];
                        for j in 0..3 {
                            d[i][j] += wz * c[i][j];
                            d[i][3 + j] += wz * z * c[i][j];
                            d[3 + i][j] += wz * z * c[i][j];
                            d[3 + i][3 + j] += wz * z * z * c[i][j];
                        }
                    }
                }
            }
        }
        Ok((w, sig, d))
    }
}

/// The strains s of the current q against the reference, with the unit normal and |ã|.
pub fn strains(r: &Reference, q: &[V3; 5]) -> ([f64; 6], V3, f64) {
    let at = cross(&q[0], &q[1]);
    let len = dot(&at, &at).sqrt();
    let n = at.map(|x| x / len);
    let s = [
        0.5 * (dot(&q[0], &q[0]) - r.metric[0]),
        0.5 * (dot(&q[1], &q[1]) - r.metric[1]),
        dot(&q[0], &q[1]) - r.metric[2],
        r.curvature[0] - dot(&q[2], &n),
        r.curvature[1] - dot(&q[3], &n),
        2.0 * (r.curvature[2] - dot(&q[4], &n)),
    ];
    (s, n, len)
}

/// W (per unit reference area), ∂W/∂q (15) and, if asked, ∂²W/∂q² (15 × 15, row-major) at
/// one point. q is stored as 5 blocks of 3: a₁, a₂, a₁₁, a₂₂, a₁₂.
///
/// # Errors
/// A degenerate current surface (|ã| = 0, or a metric that is not positive definite).
pub fn energy_derivatives(
    section: &Section,
    r: &Reference,
    q: &[V3; 5],
    hessian: Option<&mut [f64; 225]>,
) -> Result<(f64, [f64; 15]), ShellError> {
    let (s, n, len) = strains(r, q);
    if !len.is_finite() || len <= 1e-14 * (r.metric[0] + r.metric[1]).sqrt() * r.area.sqrt() {
        return Err(ShellError::Degenerate {
            detail: format!("the current tangents {:?}, {:?} are parallel", q[0], q[1]),
        });
    }
    let (w, sig, d) = section.resultants(r, &s)?;
    // ∂n/∂a₁ = P/|ã| (−[a₂]×), ∂n/∂a₂ = P/|ã| [a₁]×.
    let p: [[f64; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| (f64::from(u8::from(i == j)) - n[i] * n[j]) / len)
    });
    let dn1 = matmul3(&p, &skew(&q[1]).map(|r| r.map(|x| -x)));
    let dn2 = matmul3(&p, &skew(&q[0]));
    // J: 6 × 15.
    let mut j = [[0.0; 15]; 6];
    for c in 0..3 {
        j[0][c] = q[0][c];
        j[1][3 + c] = q[1][c];
        j[2][c] = q[1][c];
        j[2][3 + c] = q[0][c];
        j[3][6 + c] = -n[c];
        j[4][9 + c] = -n[c];
        j[5][12 + c] = -2.0 * n[c];
    }
    for (row, (ab, f)) in [(3, (2, 1.0)), (4, (3, 1.0)), (5, (4, 2.0))] {
        // −f (∂n/∂a_γ)ᵀ a_αβ.
        for c in 0..3 {
            j[row][c] = -f * (0..3).map(|k| dn1[k][c] * q[ab][k]).sum::<f64>();
            j[row][3 + c] = -f * (0..3).map(|k| dn2[k][c] * q[ab][k]).sum::<f64>();
        }
    }
    let mut g = [0.0; 15];
    for k in 0..6 {
        for c in 0..15 {
            g[c] += j[k][c] * sig[k];
        }
    }
    if let Some(h) = hessian {
        // Jᵀ D J.
        let mut dj = [[0.0; 15]; 6];
        for a in 0..6 {
            for b in 0..6 {
                let dab = d[a][b];
                if dab != 0.0 {
                    for c in 0..15 {
                        dj[a][c] += dab * j[b][c];
                    }
                }
            }
        }
        for x in 0..15 {
            for y in 0..15 {
                h[15 * x + y] = (0..6).map(|k| j[k][x] * dj[k][y]).sum();
            }
        }
        // Membrane second-order terms.
        for c in 0..3 {
            h[15 * c + c] += sig[0];
            h[15 * (3 + c) + 3 + c] += sig[1];
            h[15 * c + 3 + c] += sig[2];
            h[15 * (3 + c) + c] += sig[2];
        }
        // −Hess φ, φ = Σ f_k σ_k a_αβ·n.
        let coef = [(2, sig[3]), (3, sig[4]), (4, 2.0 * sig[5])];
        let mut v = [0.0; 3];
        for &(ab, c) in &coef {
            for k in 0..3 {
                v[k] += c * q[ab][k];
            }
        }
        let vn = dot(&v, &n);
        let pv: V3 = std::array::from_fn(|i| (0..3).map(|k| p[i][k] * v[k]).sum::<f64>());
        // pv here is P v / |ã| (P carries 1/|ã|); H_f = −(Pv⊗n + n⊗Pv + (v·n)P)/|ã|² with P
        // the plain projector: in terms of the scaled p, −(pv⊗n + n⊗pv)/|ã| − vn p/|ã|.
        let hf: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|k| -(pv[i] * n[k] + n[i] * pv[k]) / len - vn * p[i][k] / len)
        });
        let ja = [skew(&q[1]).map(|r| r.map(|x| -x)), skew(&q[0])];
        // Blocks (a₁, a₂) × (a₁, a₂): Jãᵀ H_f Jã.
        for (bx, jx) in ja.iter().enumerate() {
            for (by, jy) in ja.iter().enumerate() {
                let t = matmul3(&hf, jy);
                for x in 0..3 {
                    for y in 0..3 {
                        let val: f64 = (0..3).map(|k| jx[k][x] * t[k][y]).sum();
                        h[15 * (3 * bx + x) + 3 * by + y] -= val;
                    }
                }
            }
        }
        // ã's own second derivative: g·(δa₁ × Δa₂ + Δa₁ × δa₂), g = Pv/|ã| = pv.
        let sg = skew(&pv);
        for x in 0..3 {
            for y in 0..3 {
                h[15 * x + 3 + y] -= -sg[x][y];
                h[15 * (3 + x) + y] -= sg[x][y];
            }
        }
        // Cross terms a_αβ × a_γ: c ∂n/∂a_γ.
        for &(ab, c) in &coef {
            for (bg, dn) in [(0, &dn1), (1, &dn2)] {
                for x in 0..3 {
                    for y in 0..3 {
                        let val = c * dn[x][y];
                        h[15 * (3 * ab + x) + 3 * bg + y] -= val;
                        h[15 * (3 * bg + y) + 3 * ab + x] -= val;
                    }
                }
            }
        }
    }
    Ok((w, g))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference_q() -> [V3; 5] {
        [
            [1.1, 0.2, 0.1],
            [0.3, 0.9, -0.2],
            [0.05, -0.1, 0.4],
            [0.1, 0.2, -0.3],
            [-0.07, 0.05, 0.15],
        ]
    }

    fn current_q() -> [V3; 5] {
        let mut q = reference_q();
        let d = [
            [0.08, -0.03, 0.05],
            [0.02, 0.06, 0.04],
            [0.1, 0.02, -0.2],
            [-0.05, 0.1, 0.15],
            [0.03, -0.04, 0.1],
        ];
        for (a, b) in q.iter_mut().zip(&d) {
            for k in 0..3 {
                a[k] += b[k];
            }
        }
        q
    }

    fn sections() -> Vec<Section> {
        vec![
            Section::new(Material::st_venant_kirchhoff(1e6, 0.3).unwrap(), 0.1, 1),
            Section::new(Material::neo_hookean(4e5).unwrap(), 0.1, 3),
            Section::new(Material::fung(2.0e6, 2.0e5, 100.0).unwrap(), 0.0386, 3),
        ]
    }

    fn flat(q: &[V3; 5]) -> [f64; 15] {
        std::array::from_fn(|i| q[i / 3][i % 3])
    }

    fn unflat(x: &[f64; 15]) -> [V3; 5] {
        std::array::from_fn(|b| [x[3 * b], x[3 * b + 1], x[3 * b + 2]])
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        let r = Reference::new(&reference_q()).unwrap();
        for sec in sections() {
            let q = current_q();
            let mut h = [0.0; 225];
            let (_, g) = energy_derivatives(&sec, &r, &q, Some(&mut h)).unwrap();
            let x = flat(&q);
            let step = 1e-6;
            let gs = g.iter().map(|v| v.abs()).fold(0.0, f64::max);
            let hs = h.iter().map(|v| v.abs()).fold(0.0, f64::max);
            for c in 0..15 {
                let mut xp = x;
                let mut xm = x;
                xp[c] += step;
                xm[c] -= step;
                let (wp, gp) = energy_derivatives(&sec, &r, &unflat(&xp), None).unwrap();
                let (wm, gm) = energy_derivatives(&sec, &r, &unflat(&xm), None).unwrap();
                let fd = (wp - wm) / (2.0 * step);
                assert!(
                    (fd - g[c]).abs() <= 1e-6 * gs,
                    "{:?}: g[{c}] = {} vs FD {fd}",
                    sec.material,
                    g[c]
                );
                for k in 0..15 {
                    let fdh = (gp[k] - gm[k]) / (2.0 * step);
                    assert!(
                        (fdh - h[15 * k + c]).abs() <= 1e-6 * hs,
                        "{:?}: H[{k}][{c}] = {} vs FD {fdh}",
                        sec.material,
                        h[15 * k + c]
                    );
                }
            }
            // Symmetric.
            for a in 0..15 {
                for b in 0..15 {
                    assert!((h[15 * a + b] - h[15 * b + a]).abs() <= 1e-12 * hs);
                }
            }
        }
    }

    #[test]
    fn rigid_motion_is_strain_free() {
        let r = Reference::new(&reference_q()).unwrap();
        // Rotate the reference q by a finite rotation: every strain vanishes.
        let (c, s) = (0.6f64.cos(), 0.6f64.sin());
        let rot = |v: &V3| [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]];
        let q = reference_q().map(|v| rot(&v));
        let (st, _, _) = strains(&r, &q);
        assert!(st.iter().all(|x| x.abs() < 1e-14), "{st:?}");
    }
}
