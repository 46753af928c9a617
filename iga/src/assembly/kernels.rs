//! Ready-made kernels (used by the verification tests and benchmarks, and as examples).

use super::{ElementEval, Kernel};

/// The L² projection of a function f: ∫ Rₐ R_b dx (mass) and ∫ Rₐ f dx.
pub struct Mass<F> {
    /// The function projected.
    pub f: F,
}

impl<F: Fn([f64; 3]) -> f64 + Sync> Kernel for Mass<F> {
    fn element(&self, ev: &ElementEval, mut ke: Option<&mut [f64]>, mut fe: Option<&mut [f64]>) {
        let n = ev.num_local();
        for q in 0..ev.num_points() {
            let (dx, r) = (ev.dx(q), ev.values(q));
            if let Some(ke) = ke.as_deref_mut() {
                for a in 0..n {
                    let ra = r[a] * dx;
                    for b in 0..n {
                        ke[a * n + b] += ra * r[b];
                    }
                }
            }
            if let Some(fe) = fe.as_deref_mut() {
                let f = (self.f)(ev.x(q)) * dx;
                for a in 0..n {
                    fe[a] += r[a] * f;
                }
            }
        }
    }
}

/// Poisson's problem −Δu = f: a(u, v) = ∫ ∇u·∇v dx, ℓ(v) = ∫ f v dx.
///
/// The stiffness is formed as one dense product Kₑ = Gᵀ G with G the (3 n_q × n) matrix of
/// rows √dx_q ∂_c R_a(x_q): the quadrature sum Σ_q dx_q ∇Rₐ·∇R_b as a GEMM (faer), which
/// runs near dense-matrix speed instead of a scalar triple loop.
pub struct Laplace<F> {
    /// The source f.
    pub f: F,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl<F: Fn([f64; 3]) -> f64 + Sync> Kernel for Laplace<F> {
    fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
        let (n, nq) = (ev.num_local(), ev.num_points());
        if let Some(ke) = ke {
            SCRATCH.with_borrow_mut(|g| {
                // Column-major (3 nq) × n.
                let rows = 3 * nq;
                g.clear();
                g.resize(rows * n, 0.0);
                for q in 0..nq {
                    let s = ev.dx(q).sqrt();
                    let comps = ev.gradients_by_component(q);
                    for (c, gc) in comps.iter().enumerate() {
                        for a in 0..n {
                            g[a * rows + 3 * q + c] = s * gc[a];
                        }
                    }
                }
                let gm = faer::MatRef::from_column_major_slice(&g[..], rows, n);
                let k = faer::MatMut::from_column_major_slice_mut(ke, n, n);
                faer::linalg::matmul::matmul(
                    k,
                    faer::Accum::Add,
                    gm.transpose(),
                    gm,
                    1.0,
                    faer::Par::Seq,
                );
                crate::clear_upper_simd_state();
            });
        }
        if let Some(fe) = fe {
            for q in 0..nq {
                let f = (self.f)(ev.x(q)) * ev.dx(q);
                for (fa, r) in fe.iter_mut().zip(ev.values(q)) {
                    *fa += r * f;
                }
            }
        }
    }
}

/// Steady convection–diffusion with SUPG stabilization (a nonsymmetric model of the
/// fluid's systems):
/// a(u, v) = ∫ κ ∇u·∇v + (b·∇u) v + τ (b·∇u)(b·∇v) dx, ℓ(v) = ∫ f (v + τ b·∇v) dx,
/// τ = (bᵀ G b + C_I κ² G:G)^{−1/2}, G = (∂ξ̂/∂x)ᵀ ∂ξ̂/∂x the element metric (ξ̂ ∈ [−1, 1]³),
/// C_I = 36. The diffusive part of the strong residual is dropped from the SUPG term.
pub struct ConvectionDiffusion<B, F> {
    /// Diffusivity κ.
    pub kappa: f64,
    /// Convective velocity b(x).
    pub velocity: B,
    /// Source f(x).
    pub f: F,
}

impl<B, F> Kernel for ConvectionDiffusion<B, F>
where
    B: Fn([f64; 3]) -> [f64; 3] + Sync,
    F: Fn([f64; 3]) -> f64 + Sync,
{
    fn element(&self, ev: &ElementEval, mut ke: Option<&mut [f64]>, mut fe: Option<&mut [f64]>) {
        let n = ev.num_local();
        let el = ev.element().expect("evaluated");
        let mut bg = vec![0.0; n];
        for q in 0..ev.num_points() {
            let (dx, r, g) = (ev.dx(q), ev.values(q), ev.gradients(q));
            let b = (self.velocity)(ev.x(q));
            let (_, inv) = super::det_inv(ev.jacobian(q));
            let mut gm = [[0.0; 3]; 3];
            for k in 0..3 {
                let s = 2.0 / (el.hi[k] - el.lo[k]);
                for c in 0..3 {
                    for d in 0..3 {
                        gm[c][d] += s * s * inv[k][c] * inv[k][d];
                    }
                }
            }
            let mut bgb = 0.0;
            let mut gg = 0.0;
            for c in 0..3 {
                for d in 0..3 {
                    bgb += b[c] * gm[c][d] * b[d];
                    gg += gm[c][d] * gm[c][d];
                }
            }
            let tau = 1.0 / (bgb + 36.0 * self.kappa * self.kappa * gg).sqrt();
            for a in 0..n {
                bg[a] = b[0] * g[a][0] + b[1] * g[a][1] + b[2] * g[a][2];
            }
            if let Some(ke) = ke.as_deref_mut() {
                for a in 0..n {
                    let (wa, sa) = (r[a] + tau * bg[a], g[a]);
                    for c in 0..n {
                        let diff = sa[0] * g[c][0] + sa[1] * g[c][1] + sa[2] * g[c][2];
                        ke[a * n + c] += (self.kappa * diff + wa * bg[c]) * dx;
                    }
                }
            }
            if let Some(fe) = fe.as_deref_mut() {
                let f = (self.f)(ev.x(q)) * dx;
                for a in 0..n {
                    fe[a] += (r[a] + tau * bg[a]) * f;
                }
            }
        }
    }
}

/// Linear elastodynamics' operator for a 3-vector u: ρ/Δt² mass plus isotropic stiffness,
/// a(u, v) = ∫ (m u·v + λ (∇·u)(∇·v) + 2μ ε(u):ε(v)) dx.
///
/// For u = R_b e_j, v = Rₐ eᵢ the integrand is m Rₐ R_b δᵢⱼ + λ ∂ᵢRₐ ∂ⱼR_b +
/// μ (∂ⱼRₐ ∂ᵢR_b + δᵢⱼ ∇Rₐ·∇R_b). With G = [G₀ G₁ G₂] (n_q × 3n), G_c[q, a] = √dx_q ∂_cRₐ,
/// all nine products P_ij = G_iᵀ G_j come from one GEMM P = Gᵀ G, the mass from
/// M = R̃ᵀ R̃ (R̃[q, a] = √dx_q Rₐ), and the element matrix is
/// K[3a+i, 3b+j] = λ P_ij[a, b] + μ P_ji[a, b] + δᵢⱼ (μ Σ_c P_cc[a, b] + m M[a, b]).
pub struct MassElasticity {
    /// Mass coefficient m (ρ/Δt²).
    pub mass: f64,
    /// Lamé λ.
    pub lambda: f64,
    /// Lamé μ.
    pub mu: f64,
}

/// Per-thread buffers of the elasticity kernel: G, R̃, P, M.
type Buffers = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

thread_local! {
    static ELASTIC: std::cell::RefCell<Buffers> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new(), Vec::new(), Vec::new())) };
}

impl Kernel for MassElasticity {
    fn components(&self) -> usize {
        3
    }

    fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, _fe: Option<&mut [f64]>) {
        let Some(ke) = ke else { return };
        let (n, nq) = (ev.num_local(), ev.num_points());
        let nd = 3 * n;
        ELASTIC.with_borrow_mut(|(g, r, p, m)| {
            g.clear();
            g.resize(nq * nd, 0.0);
            r.clear();
            r.resize(nq * n, 0.0);
            // Column-major: G (nq × 3n), R̃ (nq × n).
            for q in 0..nq {
                let s = ev.dx(q).sqrt();
                for (c, gc) in ev.gradients_by_component(q).iter().enumerate() {
                    for a in 0..n {
                        g[(c * n + a) * nq + q] = s * gc[a];
                    }
                }
                for (a, v) in ev.values(q).iter().enumerate() {
                    r[a * nq + q] = s * v;
                }
            }
            p.clear();
            p.resize(nd * nd, 0.0);
            m.clear();
            m.resize(n * n, 0.0);
            let gm = faer::MatRef::from_column_major_slice(&g[..], nq, nd);
            let rm = faer::MatRef::from_column_major_slice(&r[..], nq, n);
            faer::linalg::matmul::matmul(
                faer::MatMut::from_column_major_slice_mut(&mut p[..], nd, nd),
                faer::Accum::Replace,
                gm.transpose(),
                gm,
                1.0,
                faer::Par::Seq,
            );
            faer::linalg::matmul::matmul(
                faer::MatMut::from_column_major_slice_mut(&mut m[..], n, n),
                faer::Accum::Replace,
                rm.transpose(),
                rm,
                1.0,
                faer::Par::Seq,
            );
            crate::clear_upper_simd_state();
            // P is symmetric: P[(i n + a), (j n + b)] = P_ij[a, b] = P_ji[b, a].
            let at = |i: usize, a: usize, j: usize, b: usize| p[(j * n + b) * nd + i * n + a];
            for a in 0..n {
                for b in 0..n {
                    let lap = at(0, a, 0, b) + at(1, a, 1, b) + at(2, a, 2, b);
                    let diag = self.mu * lap + self.mass * m[b * n + a];
                    for i in 0..3 {
                        let row = (3 * a + i) * nd + 3 * b;
                        for j in 0..3 {
                            let mut v = self.lambda * at(i, a, j, b) + self.mu * at(j, a, i, b);
                            if i == j {
                                v += diag;
                            }
                            ke[row + j] += v;
                        }
                    }
                }
            }
        });
    }
}
