//! The shell's side of the immersed coupling's penalty, taken implicitly in its own velocity.
//!
//! The force the fluid exerts on the shell at a quadrature point (paper eqs. 13–16, the
//! augmented Lagrangian with the tangential multiplier eliminated) is affine in the shell's
//! velocity u_s:
//!
//! F(u_s) = w [β_NOR ((u_f − u_s)·n) n + β_TAN (u_f − u_s)_t + λ n] = G − w C u_s,
//! C = β_TAN I + (β_NOR − β_TAN) n nᵀ,
//!
//! the reaction of the immersed terms of the fluid's residual. The fluid writes its part
//! G = w (C u_f + λ n) (`qp_force`); the shell subtracts w C u_s with its own current velocity
//! at n + αf, normal and weight. Taken as a dead load at the velocity the fluid last saw, the
//! force would make the block iteration an explicit penalty in u_s, which diverges once β Δt
//! exceeds the shell's mass per area (ρh ≈ 0.04 g/cm² against β Δt = 0.4 at β 4000,
//! Δt 1e-4 s); implicit, it puts αf γ/(β Δt) w C N_a N_b on the shell's diagonal blocks
//! (CouDALFISh's β·αf·γ/(β_N Δt)·w), and the shell's output depends on its inputs only, as an
//! accelerated block iteration needs. The tangent leaves out the derivatives of n and w.

use super::*;

/// The penalties of [`Shell::add_immersed_penalty`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImmersedPenalty {
    /// β_NOR, g/(cm² s).
    pub beta_nor: f64,
    /// β_TAN, g/(cm² s).
    pub beta_tan: f64,
}

impl Shell {
    /// Adds Σ_q N_a w C v_q to `r` (unknown space) for the displacement `u` and velocity `v`
    /// (node space, at n + αf) and, with `dv` = ∂v_{n+αf}/∂u_{n+1}, dv w C N_a N_b to `self.k`.
    pub(super) fn add_immersed_penalty(
        &mut self,
        p: &ImmersedPenalty,
        u: &[f64],
        v: &[f64],
        dv: Option<f64>,
        r: &mut [f64],
    ) {
        let (normals, weights) = self.quadrature_normals(u);
        let (bn, bt) = (p.beta_nor, p.beta_tan);
        for el in &self.elements {
            let nb = el.nodes.len();
            let n = 3 * nb;
            let mut ke = dv.map(|_| vec![0.0; n * n]);
            for q in el.qps.clone() {
                let basis = &self.qps[q].basis[0];
                let mut vq = [0.0; 3];
                for (a, &g) in el.nodes.iter().enumerate() {
                    for c in 0..3 {
                        vq[c] += basis[a] * v[3 * g + c];
                    }
                }
                let nrm = normals[q];
                let w = weights[q];
                let cmat: [[f64; 3]; 3] = std::array::from_fn(|i| {
                    std::array::from_fn(|j| {
                        w * ((bn - bt) * nrm[i] * nrm[j] + if i == j { bt } else { 0.0 })
                    })
                });
                let f: V3 = std::array::from_fn(|i| (0..3).map(|j| cmat[i][j] * vq[j]).sum());
                for a in 0..nb {
                    for c in 0..3 {
                        r[el.dofs[3 * a + c]] += basis[a] * f[c];
                    }
                }
                if let (Some(ke), Some(dv)) = (ke.as_mut(), dv) {
                    for a in 0..nb {
                        for b in 0..nb {
                            let s = dv * basis[a] * basis[b];
                            for i in 0..3 {
                                for j in 0..3 {
                                    ke[(3 * a + i) * n + 3 * b + j] += s * cmat[i][j];
                                }
                            }
                        }
                    }
                }
            }
            if let Some(ke) = ke {
                let vals = self.k.values_mut();
                for (k, &pos) in el.map.iter().enumerate() {
                    vals[pos] += ke[k];
                }
            }
        }
    }
}
