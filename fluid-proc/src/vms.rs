//! The residual-based variational multiscale (VMS) weak form of the incompressible
//! Navier–Stokes equations in ALE form (paper eq. 16; Bazilevs et al. 2007, 2008), element by
//! element, with its tangent.
//!
//! ## Strong form
//! With c = u − û the velocity relative to the mesh (û the mesh velocity), u̇ the time derivative
//! holding the mesh points fixed, σ = −p I + 2μ ε(u):
//!
//! r_M = ρ (u̇ + (c·∇) u) + ∇p − μ (Δu + ∇(∇·u)) − f,  r_C = ∇·u,
//!
//! f a body force per volume. The fine scales are u′ = −τ_M r_M / ρ and p′ = −ρ τ_C r_C.
//!
//! ## Weak form
//! Find (u, p) such that for every (w, q), with (·,·) the L² product over the elements:
//!
//! ```text
//! (w, ρ(u̇ + (c·∇)u)) + (ε(w), 2μ ε(u)) − (∇·w, p) − (w, f) − (w, h)_Γh     Galerkin
//! − (ρ (c·∇) w, u′)                                                        SUPG
//! − (∇·w, p′)                                                              LSIC
//! + (w, ρ (u′·∇) u)                                                        cross term
//! − (∇w, ρ u′ ⊗ u′)                                                        Reynolds stress
//! + (q, ∇·u) − (∇q, u′) = 0                                                continuity with PSPG
//! ```
//!
//! written out per control point A and component i as the residual
//! ```text
//! R_Ai = ∫ N_A ρ(u̇_i + c·∇u_i) + μ ∂ⱼN_A(∂ⱼu_i + ∂_iuⱼ) − ∂_iN_A p − N_A f_i
//!        + (c·∇N_A) τ_M r_M,i + ∂_iN_A ρ τ_C r_C + ρ N_A u′·∇u_i − ρ (u′·∇N_A) u′_i,
//! R_Ap = ∫ N_A r_C + τ_M/ρ ∇N_A·r_M.
//! ```
//! The boundary terms (tractions, resistance, backflow) are the solver's ([`crate::solver`]).
//!
//! ## Stabilization parameters
//! From the element metric G_ij = Σ_k ∂ξ̂_k/∂x_i ∂ξ̂_k/∂x_j and g_i = Σ_k ∂ξ̂_k/∂x_i, ξ̂ ∈ [−1, 1]³
//! the element's reference coordinates (the knot span mapped to [−1, 1]):
//! τ_M = (C_t/Δt² + c·G c + C_I ν² G:G)^(−1/2), τ_C = 1/(τ_M g·g), ν = μ/ρ
//! (Bazilevs et al. 2007 eq. 63–65; C_t = 4; C_I = 36 by default; a steady solve drops the Δt term).
//!
//! ## Implementation
//! At each quadrature point the residual is R = Bᵀσ with σ ∈ ℝ¹⁶ the coefficients of
//! (w_i, ∂ⱼw_i, q, ∂ⱼq) above, a function of the 19 trial quantities s = (u, ∇u, p, ∇p,
//! Δu + ∇(∇·u)) (and u̇). ∂σ/∂s comes out of one evaluation of σ in forward-mode dual
//! numbers, so the tangent K = Σ_q dx_q Bᵀ (∂σ/∂s) B_s is exact; the sum over the points is one
//! GEMM per test component (faer), whose right factor (∂σ/∂s) B_s is built row by row, each row
//! a few runs over the element's basis functions (stored by component). The kernel is compiled
//! for the baseline and for AVX2 with FMA and chosen at run time; both do the same operations in
//! the same order, so their results are the same to the bit (tested).
//!
//! ## Tangent
//! The unknowns X are the velocity and pressure coefficients at the new level; the kernel is told
//! c_a = ∂u̇/∂X and c_u = ∂u/∂X at the levels it is evaluated at (steady: 0 and 1; generalized-α
//! with unknown u_{n+1}: αm/(γΔt) and αf). The tangent is the exact derivative of the element
//! residual, including the dependence of τ_M, τ_C and of the SUPG test function on the velocity
//! (checked against finite differences in the tests).

use iga::assembly::{ElementEval, Kernel, det_inv};
use serde::{Deserialize, Serialize};

/// Density and dynamic viscosity of a Newtonian fluid (g/cm³, g/(cm s) = poise).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fluid {
    /// ρ, g/cm³.
    pub density: f64,
    /// μ, g/(cm s).
    pub viscosity: f64,
}

impl Fluid {
    /// Blood as in the paper (§3.3): ρ 1.0 g/cm³, μ 0.03 g/(cm s).
    pub const BLOOD: Self = Self {
        density: 1.0,
        viscosity: 0.03,
    };
}

/// Constants of the stabilization parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stabilization {
    /// C_I of the viscous part of τ_M (default 36).
    pub c_i: f64,
    /// C_t of the time part of τ_M (default 4).
    pub c_t: f64,
    /// Factor on τ_M in the elements an immersed surface cuts (default 0.1). The pressure
    /// jumps across the surface but the continuous pressure spreads the jump over the cut
    /// elements, where ∇p, and with it the fine-scale velocity u′ = −τ_M r_M/ρ, become large:
    /// through the PSPG term that fine scale carries mass across the surface, and through the
    /// cross and Reynolds terms it destabilizes Newton. Scaling τ_M down there limits both;
    /// this is our form of the mass-conservation modifications of the stabilization near the
    /// immersed surface that the immersogeometric papers make (Kamensky et al. 2015).
    pub s_shell: f64,
    /// Distance d from the immersed surface, cm, within which τ_M is scaled too, by `s_band`
    /// (default 0: the cut elements only). The continuous pressure spreads the jump across
    /// the surface over the support of its basis functions, beyond the cut elements, and in
    /// their neighbours the fine scale still carries mass across; the band takes in the
    /// elements holding the points x ± (d/2) n and x ± d n of every immersed point.
    pub shell_band: f64,
    /// Factor on τ_M in the band's elements that the surface does not cut (default 0.1).
    /// Smaller factors over a band weaken the pressure stabilization there so much that the
    /// node-block ILU(0) no longer preconditions GMRES (0.01 over 0.3 cm on the valve: the
    /// fluid fell back to sparse LU and took minutes per Newton iteration).
    pub s_band: f64,
}

impl Default for Stabilization {
    fn default() -> Self {
        Self {
            c_i: 36.0,
            c_t: 4.0,
            s_shell: 0.1,
            shell_band: 0.0,
            s_band: 0.1,
        }
    }
}

/// The VMS kernel at one state: fields at the levels the residual is evaluated at.
#[derive(Clone, Copy, Debug)]
pub struct VmsKernel<'a> {
    /// The fluid.
    pub fluid: Fluid,
    /// Stabilization constants.
    pub stab: Stabilization,
    /// Velocity (at n + αf) and pressure (at n + 1), 4 per control point.
    pub up: &'a [f64],
    /// ∂u/∂t at n + αm, 4 per control point (the fourth unused); `None`: steady.
    pub acc: Option<&'a [f64]>,
    /// Mesh velocity û, 3 per control point; `None`: fixed mesh.
    pub mesh_velocity: Option<&'a [f64]>,
    /// Time step (None: steady, no time term in τ_M).
    pub dt: Option<f64>,
    /// ∂u̇/∂X.
    pub c_a: f64,
    /// ∂u/∂X.
    pub c_u: f64,
    /// Body force per volume f, dyn/cm³.
    pub body_force: [f64; 3],
    /// Elements (patch, knot spans) that an immersed surface cuts, where τ_M is scaled by
    /// [`Stabilization::s_shell`].
    pub cut: Option<&'a std::collections::HashSet<(usize, [usize; 3])>>,
    /// Elements of the band around the surface (not cut), where τ_M is scaled by s_band.
    pub band: Option<&'a std::collections::HashSet<(usize, [usize; 3])>>,
}

/// Number of trial quantities at a point: u (3), ∇u (9), p, ∇p (3), Δu + ∇(∇·u) (3).
const NS: usize = 19;
/// Index of ∂ⱼu_i among the trial quantities.
const fn igu(i: usize, j: usize) -> usize {
    3 + 3 * i + j
}
const IP: usize = 12;
const IGP: usize = 13;
const IVISC: usize = 16;

/// A forward-mode dual number over the trial quantities: value and the derivatives along the
/// NS directions (the exact point tangent ∂σ/∂s comes out of one evaluation).
#[derive(Clone, Copy, Debug)]
struct Dual {
    v: f64,
    d: [f64; NS],
}

impl Dual {
    #[inline(always)]
    fn constant(v: f64) -> Self {
        Self { v, d: [0.0; NS] }
    }
    #[inline(always)]
    fn seeded(v: f64, k: usize, s: f64) -> Self {
        let mut d = [0.0; NS];
        d[k] = s;
        Self { v, d }
    }
    #[inline(always)]
    fn scale(self, s: f64) -> Self {
        Self {
            v: self.v * s,
            d: self.d.map(|x| x * s),
        }
    }
    /// x^(−1/2).
    #[inline(always)]
    fn rsqrt(self) -> Self {
        let r = 1.0 / self.v.sqrt();
        let dr = -0.5 * r / self.v;
        Self {
            v: r,
            d: self.d.map(|x| x * dr),
        }
    }
    #[inline(always)]
    fn recip(self) -> Self {
        let r = 1.0 / self.v;
        let dr = -r * r;
        Self {
            v: r,
            d: self.d.map(|x| x * dr),
        }
    }
}

impl std::ops::Add for Dual {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: Self) -> Self {
        self.v += o.v;
        for k in 0..NS {
            self.d[k] += o.d[k];
        }
        self
    }
}

impl std::ops::Sub for Dual {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, o: Self) -> Self {
        self.v -= o.v;
        for k in 0..NS {
            self.d[k] -= o.d[k];
        }
        self
    }
}

impl std::ops::Mul for Dual {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut d = [0.0; NS];
        for k in 0..NS {
            d[k] = self.d[k] * o.v + self.v * o.d[k];
        }
        Self { v: self.v * o.v, d }
    }
}

/// What the point stress σ needs besides the trial quantities.
struct PointData {
    /// Mesh velocity.
    w: [f64; 3],
    /// Element metric G and g·g.
    g: [[f64; 3]; 3],
    gg: f64,
    /// C_t/Δt² + C_I ν² G:G.
    tau_const: f64,
    /// Factor on τ_M (s_shell in cut elements, else 1).
    tau_scale: f64,
}

/// The element metric G (reference coordinates in [−1, 1]) at q: (G, g·g, G:G).
#[inline(always)]
fn metric(ev: &ElementEval, q: usize) -> ([[f64; 3]; 3], f64, f64) {
    let el = ev.element().expect("an evaluated element");
    let (_, inv) = det_inv(ev.jacobian(q));
    let mut d = [[0.0; 3]; 3];
    for k in 0..3 {
        let s = 2.0 / (el.hi[k] - el.lo[k]);
        for i in 0..3 {
            d[k][i] = s * inv[k][i];
        }
    }
    let mut g = [[0.0; 3]; 3];
    let mut gv = [0.0; 3];
    let mut gdg = 0.0;
    for i in 0..3 {
        gv[i] = d[0][i] + d[1][i] + d[2][i];
        for j in 0..3 {
            g[i][j] = d[0][i] * d[0][j] + d[1][i] * d[1][j] + d[2][i] * d[2][j];
        }
    }
    for i in 0..3 {
        for j in 0..3 {
            gdg += g[i][j] * g[i][j];
        }
    }
    (g, gv[0] * gv[0] + gv[1] * gv[1] + gv[2] * gv[2], gdg)
}

impl VmsKernel<'_> {
    /// The factor on τ_M in the evaluated element: s_shell where an immersed surface cuts it.
    fn tau_scale(&self, ev: &ElementEval) -> f64 {
        match (self.cut, ev.element()) {
            (Some(cut), Some(el)) if cut.contains(&(el.patch, el.span)) => self.stab.s_shell,
            _ => match (self.band, ev.element()) {
                (Some(b), Some(el)) if b.contains(&(el.patch, el.span)) => self.stab.s_band,
                _ => 1.0,
            },
        }
    }

    /// The trial quantities, u̇ and the point data at point q of the evaluated element.
    #[inline(always)]
    fn point(
        &self,
        ev: &ElementEval,
        q: usize,
        tau_scale: f64,
    ) -> ([f64; NS], [f64; 3], PointData) {
        let nodes = ev.nodes();
        let nv = ev.values(q);
        let gr = ev.gradients(q);
        let he = ev.hessians(q);
        let nu = self.fluid.viscosity / self.fluid.density;
        let time = self.dt.map_or(0.0, |dt| self.stab.c_t / (dt * dt));
        // Trial quantities and the other point data.
        let mut sv = [0.0; NS];
        let mut av = [0.0; 3];
        let mut w = [0.0; 3];
        for (k, &g) in nodes.iter().enumerate() {
            let c = &self.up[4 * g..4 * g + 4];
            let (nk, dk) = (nv[k], gr[k]);
            let (hm, lapk) = hessian_matrix(&he[k]);
            for i in 0..3 {
                sv[i] += nk * c[i];
                for j in 0..3 {
                    sv[igu(i, j)] += dk[j] * c[i];
                    sv[IVISC + i] += hm[i][j] * c[j];
                }
                sv[IGP + i] += dk[i] * c[3];
                sv[IVISC + i] += lapk * c[i];
            }
            sv[IP] += nk * c[3];
            if let Some(acc) = self.acc {
                for i in 0..3 {
                    av[i] += nk * acc[4 * g + i];
                }
            }
            if let Some(mv) = self.mesh_velocity {
                for i in 0..3 {
                    w[i] += nk * mv[3 * g + i];
                }
            }
        }
        let (g, gg, gdg) = metric(ev, q);
        let pd = PointData {
            w,
            g,
            gg,
            tau_const: time + self.stab.c_i * nu * nu * gdg,
            tau_scale,
        };
        (sv, av, pd)
    }

    /// The power of the stabilization terms over the evaluated element (erg/s): the VMS
    /// residual tested with the solution itself, (w, q) = (u, p), less its Galerkin part,
    /// ∫ ρ(u′·∇u)·u + (τ_M r_M ⊗ c − ρ u′ ⊗ u′ + ρ τ_C (∇·u) I) : ∇u + (τ_M/ρ) r_M·∇p dΩ with
    /// u′ = −τ_M r_M/ρ: what the fine scales take out of the resolved flow (plus, on a coarse
    /// mesh, what they carry across an immersed surface).
    pub fn stabilization_power(&self, ev: &ElementEval) -> f64 {
        let tau_scale = self.tau_scale(ev);
        let rho = self.fluid.density;
        let mut power = 0.0;
        for q in 0..ev.num_points() {
            let (sv, av, pd) = self.point(ev, q, tau_scale);
            let s: [Dual; NS] = std::array::from_fn(|k| Dual::constant(sv[k]));
            let a: [Dual; 3] = std::array::from_fn(|i| Dual::constant(av[i]));
            let sig = self.sigma(&s, &a, &pd);
            // The Galerkin part of σ, tested with the solution: the inertia (out[i]'s first
            // term), 2μ ε : ∇u, −p ∇·u and p ∇·u.
            let mut full = 0.0;
            for i in 0..3 {
                full += sig[i].v * sv[i];
                for j in 0..3 {
                    full += sig[igu(i, j)].v * sv[igu(i, j)];
                }
            }
            full += sig[IP].v * sv[IP];
            for j in 0..3 {
                full += sig[IGP + j].v * sv[IGP + j];
            }
            let c: [f64; 3] = std::array::from_fn(|i| sv[i] - pd.w[i]);
            let mut galerkin = 0.0;
            for i in 0..3 {
                let conv = c[0] * sv[igu(i, 0)] + c[1] * sv[igu(i, 1)] + c[2] * sv[igu(i, 2)];
                galerkin += (rho * (av[i] + conv) - self.body_force[i]) * sv[i];
                for j in 0..3 {
                    galerkin +=
                        self.fluid.viscosity * (sv[igu(i, j)] + sv[igu(j, i)]) * sv[igu(i, j)];
                }
            }
            power += (full - galerkin) * ev.dx(q);
        }
        power
    }

    /// The point stress σ (16: the coefficients of w_i, ∂ⱼw_i, q, ∂ⱼq in the residual) from the
    /// trial quantities `s` (velocity-valued ones seeded with c_u, `a` with c_a along the
    /// velocity directions).
    #[inline(always)]
    fn sigma(&self, s: &[Dual; NS], a: &[Dual; 3], pd: &PointData) -> [Dual; 16] {
        let rho = self.fluid.density;
        let mu = self.fluid.viscosity;
        let u = [s[0], s[1], s[2]];
        let gu = |i: usize, j: usize| s[igu(i, j)];
        let c: [Dual; 3] = std::array::from_fn(|i| u[i] - Dual::constant(pd.w[i]));
        let mut cgc = Dual::constant(pd.tau_const);
        for i in 0..3 {
            for j in 0..3 {
                cgc = cgc + (c[i] * c[j]).scale(pd.g[i][j]);
            }
        }
        let tau_m = cgc.rsqrt().scale(pd.tau_scale);
        let tau_c = tau_m.scale(pd.gg).recip();
        let mut inertia = [Dual::constant(0.0); 3];
        let mut rm = [Dual::constant(0.0); 3];
        for i in 0..3 {
            let conv = c[0] * gu(i, 0) + c[1] * gu(i, 1) + c[2] * gu(i, 2);
            inertia[i] = (a[i] + conv).scale(rho) - Dual::constant(self.body_force[i]);
            rm[i] = inertia[i] + s[IGP + i] - s[IVISC + i].scale(mu);
        }
        let rc = gu(0, 0) + gu(1, 1) + gu(2, 2);
        let us: [Dual; 3] = std::array::from_fn(|i| (tau_m * rm[i]).scale(-1.0 / rho));
        let mut out = [Dual::constant(0.0); 16];
        let lsic = (tau_c * rc).scale(rho);
        for i in 0..3 {
            out[i] =
                inertia[i] + (us[0] * gu(i, 0) + us[1] * gu(i, 1) + us[2] * gu(i, 2)).scale(rho);
            let supg = tau_m * rm[i];
            for j in 0..3 {
                let mut v =
                    (gu(i, j) + gu(j, i)).scale(mu) + c[j] * supg - (us[j] * us[i]).scale(rho);
                if i == j {
                    v = v - s[IP] + lsic;
                }
                out[igu(i, j)] = v;
            }
        }
        out[IP] = rc;
        for j in 0..3 {
            out[IGP + j] = (tau_m * rm[j]).scale(1.0 / rho);
        }
        out
    }
}

/// A Hessian stored as (xx, yy, zz, xy, xz, yz) as a symmetric matrix, and its trace.
#[inline(always)]
fn hessian_matrix(h: &[f64; 6]) -> ([[f64; 3]; 3], f64) {
    (
        [[h[0], h[3], h[4]], [h[3], h[1], h[5]], [h[4], h[5], h[2]]],
        h[0] + h[1] + h[2],
    )
}

/// out += w x.
#[inline(always)]
fn axpy(out: &mut [f64], w: f64, x: &[f64]) {
    for (o, &v) in out.iter_mut().zip(x) {
        *o += w * v;
    }
}

/// Per-thread scratch of the element kernel.
#[derive(Default)]
struct Scratch {
    /// Test features, column-major 4 n_q × n: rows (N, ∂₀N, ∂₁N, ∂₂N) per point.
    gmat: Vec<f64>,
    /// Per test component c, dx_q ∂σ_(c, f)/∂X: row-major 4 n_q × 4n, rows (q, f), columns
    /// the trial dofs ordered (k, B).
    mmat: [Vec<f64>; 4],
    /// The Hessians of the basis functions at one point by entry (xx, yy, zz, xy, xz, yz),
    /// and the diagonal entries plus the trace (the viscous term's dependence on u_k).
    hess: [Vec<f64>; 6],
    hdiag: [Vec<f64>; 3],
    /// One product, column-major n × 4n.
    kc: Vec<f64>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// The σ indices of the test features (N, ∂₀N, ∂₁N, ∂₂N) of test component c (3: pressure).
const fn sigma_index(c: usize, f: usize) -> usize {
    if c < 3 {
        if f == 0 { c } else { igu(c, f - 1) }
    } else {
        IP + f
    }
}

impl Kernel for VmsKernel<'_> {
    fn components(&self) -> usize {
        4
    }

    fn hessians(&self) -> bool {
        true
    }

    /// The residual R = Σ_q dx_q Bᵀσ_q and its tangent K = Σ_q dx_q Bᵀ (∂σ/∂s) B_s: the point
    /// tangent ∂σ/∂s from dual numbers, then per test component one GEMM over all points.
    /// Compiled twice, for the baseline and for AVX2 with FMA, chosen at run time (the same
    /// operations in the same order: the results are the same to the bit).
    fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
        SCRATCH.with_borrow_mut(|sc| {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU has the features `element_v3` is compiled for.
                unsafe { self.element_v3(sc, ev, ke, fe) };
                return;
            }
            self.element_impl(sc, ev, ke, fe);
        });
    }
}

impl VmsKernel<'_> {
    /// [`Kernel::element`] compiled with AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn element_v3(
        &self,
        sc: &mut Scratch,
        ev: &ElementEval,
        ke: Option<&mut [f64]>,
        fe: Option<&mut [f64]>,
    ) {
        self.element_impl(sc, ev, ke, fe);
    }

    /// [`Kernel::element`]'s body.
    #[inline(always)]
    fn element_impl(
        &self,
        sc: &mut Scratch,
        ev: &ElementEval,
        ke: Option<&mut [f64]>,
        mut fe: Option<&mut [f64]>,
    ) {
        let n = ev.num_local();
        let nd = 4 * n;
        let nq = ev.num_points();
        let (ca, cu) = (self.c_a, self.c_u);
        let tau_scale = self.tau_scale(ev);
        let want_k = ke.is_some();
        if want_k {
            sc.gmat.resize(4 * nq * n, 0.0);
            for m in &mut sc.mmat {
                m.resize(4 * nq * nd, 0.0);
            }
            sc.kc.resize(n * nd, 0.0);
        }
        for q in 0..nq {
            let dx = ev.dx(q);
            let nv = ev.values(q);
            let gr = ev.gradients(q);
            let he = ev.hessians(q);
            let (sv, av, pd) = self.point(ev, q, tau_scale);
            // Seeds: velocity-valued quantities move with c_u, pressure ones with 1, and
            // u̇ with c_a along the directions of u.
            let s: [Dual; NS] = std::array::from_fn(|k| {
                let seed = if k == IP || (IGP..IGP + 3).contains(&k) {
                    1.0
                } else {
                    cu
                };
                Dual::seeded(sv[k], k, if want_k { seed } else { 0.0 })
            });
            let a: [Dual; 3] =
                std::array::from_fn(|i| Dual::seeded(av[i], i, if want_k { ca } else { 0.0 }));
            let sig = self.sigma(&s, &a, &pd);
            if let Some(fe) = fe.as_deref_mut() {
                for aa in 0..n {
                    let (na, da) = (nv[aa], gr[aa]);
                    for c in 0..4 {
                        let mut r = na * sig[sigma_index(c, 0)].v;
                        for j in 0..3 {
                            r += da[j] * sig[sigma_index(c, j + 1)].v;
                        }
                        fe[4 * aa + c] += dx * r;
                    }
                }
            }
            if !want_k {
                continue;
            }
            for aa in 0..n {
                let col = &mut sc.gmat[aa * 4 * nq + 4 * q..aa * 4 * nq + 4 * q + 4];
                col[0] = nv[aa];
                col[1] = gr[aa][0];
                col[2] = gr[aa][1];
                col[3] = gr[aa][2];
            }
            // Row (q, f) of test component c's matrix, over the trial dofs ordered (k, B):
            // dx ∂σ_(c, f)/∂X_(B, k) = Σ_t dx ∂σ_(c, f)/∂s_t (B_s)_(t, (B, k)), each term one
            // run over the basis functions B of the point's features (N_B, ∂ⱼN_B, the
            // Hessian's entries and trace), all stored by component.
            let gc = ev.gradients_by_component(q);
            for (l, row) in sc.hess.iter_mut().enumerate() {
                row.clear();
                row.extend(he.iter().map(|h| h[l]));
            }
            // ∂ₖ(Δu + ∇(∇·u))ₖ/∂u_(B, k): the diagonal Hessian entries plus the trace.
            for (k, row) in sc.hdiag.iter_mut().enumerate() {
                row.clear();
                row.extend(he.iter().map(|h| h[k] + (h[0] + h[1] + h[2])));
            }
            // The Hessian entry (j, k) as an index of (xx, yy, zz, xy, xz, yz).
            const HIDX: [[usize; 3]; 3] = [[0, 3, 4], [3, 1, 5], [4, 5, 2]];
            for c in 0..4 {
                let m = &mut sc.mmat[c];
                for f in 0..4 {
                    let d = &sig[sigma_index(c, f)].d;
                    let at = (4 * q + f) * nd;
                    let row = &mut m[at..at + nd];
                    for k in 0..4 {
                        let out = &mut row[k * n..(k + 1) * n];
                        if k < 3 {
                            let w = dx * d[k];
                            for (o, &v) in out.iter_mut().zip(nv) {
                                *o = w * v;
                            }
                            for j in 0..3 {
                                axpy(out, dx * d[igu(k, j)], gc[j]);
                                let h = if j == k {
                                    &sc.hdiag[k]
                                } else {
                                    &sc.hess[HIDX[j][k]]
                                };
                                axpy(out, dx * d[IVISC + j], h);
                            }
                        } else {
                            let w = dx * d[IP];
                            for (o, &v) in out.iter_mut().zip(nv) {
                                *o = w * v;
                            }
                            for j in 0..3 {
                                axpy(out, dx * d[IGP + j], gc[j]);
                            }
                        }
                    }
                }
            }
        }
        let Some(ke) = ke else {
            return;
        };
        let rows = 4 * nq;
        for c in 0..4 {
            faer::linalg::matmul::matmul(
                faer::MatMut::from_column_major_slice_mut(&mut sc.kc, n, nd),
                faer::Accum::Replace,
                faer::MatRef::from_column_major_slice(&sc.gmat, rows, n).transpose(),
                faer::MatRef::from_row_major_slice(&sc.mmat[c], rows, nd),
                1.0,
                faer::Par::Seq,
            );
            iga::clear_upper_simd_state();
            // kc's columns are the trial dofs ordered (k, B); ke's (B, k).
            for aa in 0..n {
                let row = &mut ke[(4 * aa + c) * nd..(4 * aa + c + 1) * nd];
                for k in 0..4 {
                    for bb in 0..n {
                        row[4 * bb + k] += sc.kc[(k * n + bb) * n + aa];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iga::assembly::{Assembler, Mode};
    use iga::multipatch::block;

    /// A deterministic pseudo-random sequence in [−1, 1].
    fn noise(k: usize) -> f64 {
        let x = ((k as f64 + 1.0) * 12.9898).sin() * 43758.5453;
        2.0 * (x - x.floor()) - 1.0
    }

    /// The AVX2 build of the element kernel and the baseline one give the same element
    /// matrix and residual to the bit (the same operations in the same order), on a rough
    /// state with every term active.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_kernel_is_the_baseline_kernel_to_the_bit() {
        if !(std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma"))
        {
            eprintln!("this CPU has no AVX2 with FMA: nothing to compare (reported, not a pass)");
            return;
        }
        let mp = block([0.0; 3], [1.0, 0.8, 1.2]).refined(2, 2).unwrap();
        let (x0, _) = mp.global_points();
        let x: Vec<[f64; 3]> = x0
            .iter()
            .map(|p| [p[0] + 0.2 * p[1] * p[2], p[1] + 0.1 * p[0] * p[0], p[2]])
            .collect();
        let mp = mp.deformed(&x);
        let n = 4 * mp.num_global();
        let up: Vec<f64> = (0..n).map(|k| 20.0 * noise(k)).collect();
        let acc: Vec<f64> = (0..n).map(|k| 300.0 * noise(k + 7 * n)).collect();
        let mv: Vec<f64> = (0..3 * mp.num_global())
            .map(|k| 5.0 * noise(k + 3 * n))
            .collect();
        let k = VmsKernel {
            fluid: Fluid::BLOOD,
            stab: Stabilization::default(),
            up: &up,
            acc: Some(&acc),
            mesh_velocity: Some(&mv),
            dt: Some(1e-3),
            c_a: 2000.0,
            c_u: 0.8,
            body_force: [1.0, -2.0, 3.0],
            cut: None,
            band: None,
        };
        let el = iga::assembly::elements(&mp)[3];
        let mut ev = ElementEval::with_hessians(&mp, el.patch, [3, 3, 3]);
        ev.compute(&mp, &el).unwrap();
        let nd = 4 * ev.num_local();
        let run = |v3: bool| {
            let (mut ke, mut fe) = (vec![0.0; nd * nd], vec![0.0; nd]);
            SCRATCH.with_borrow_mut(|sc| {
                if v3 {
                    // SAFETY: the features were detected above.
                    unsafe { k.element_v3(sc, &ev, Some(&mut ke), Some(&mut fe)) }
                } else {
                    k.element_impl(sc, &ev, Some(&mut ke), Some(&mut fe));
                }
            });
            (ke, fe)
        };
        let (base, fast) = (run(false), run(true));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(base.0.iter().any(|&v| v != 0.0));
        assert_eq!(bits(&base.0), bits(&fast.0), "element matrices differ");
        assert_eq!(bits(&base.1), bits(&fast.1), "element residuals differ");
    }

    #[test]
    fn tangent_matches_finite_differences_of_the_residual() {
        // A sheared, refined box; a rough state with mesh motion, time term and body force, so
        // that every term (SUPG, PSPG, LSIC, cross, Reynolds, τ's dependence on c) is active.
        let mp = block([0.0; 3], [1.0, 0.8, 1.2]).refined(2, 2).unwrap();
        let (x0, _) = mp.global_points();
        let x: Vec<[f64; 3]> = x0
            .iter()
            .map(|p| {
                [
                    p[0] + 0.2 * p[1] * p[2],
                    p[1] + 0.1 * p[0] * p[0],
                    p[2] - 0.15 * p[0] * p[1],
                ]
            })
            .collect();
        let mp = mp.deformed(&x);
        let asm = Assembler::new(&mp, 4);
        let n = asm.num_dofs();
        let up: Vec<f64> = (0..n)
            .map(|k| {
                if k % 4 == 3 {
                    50.0 * noise(k)
                } else {
                    20.0 * noise(k)
                }
            })
            .collect();
        let acc: Vec<f64> = (0..n).map(|k| 300.0 * noise(k + 7 * n)).collect();
        let mv: Vec<f64> = (0..mp.num_global() * 3)
            .map(|k| 5.0 * noise(k + 3 * n))
            .collect();
        let (ca, cu) = (1.5 / (0.75 * 1e-3), 0.8);
        let fluid = Fluid {
            density: 1.0,
            viscosity: 0.04,
        };
        fn make<'a>(
            up: &'a [f64],
            acc: &'a [f64],
            mv: &'a [f64],
            fluid: Fluid,
            ca: f64,
            cu: f64,
        ) -> VmsKernel<'a> {
            VmsKernel {
                fluid,
                stab: Stabilization::default(),
                up,
                acc: Some(acc),
                mesh_velocity: Some(mv),
                dt: Some(1e-3),
                c_a: ca,
                c_u: cu,
                body_force: [1.0, -2.0, 3.0],
                cut: None,
                band: None,
            }
        }
        let kernel = |up: &[f64], acc: &[f64]| -> Vec<f64> {
            let mut r = vec![0.0; n];
            asm.assemble(
                &mp,
                &make(up, acc, &mv, fluid, ca, cu),
                None,
                Some(&mut r),
                Mode::Serial,
            )
            .unwrap();
            r
        };
        let k = make(&up, &acc, &mv, fluid, ca, cu);
        let mut a = asm.matrix();
        asm.assemble(&mp, &k, Some(&mut a), None, Mode::Serial)
            .unwrap();
        let mut worst = 0.0f64;
        for j in (0..n).step_by(7) {
            let h = 1e-6 * if j % 4 == 3 { 50.0 } else { 20.0 };
            let shift = |s: f64| -> Vec<f64> {
                let (mut u2, mut a2) = (up.clone(), acc.clone());
                if j % 4 == 3 {
                    u2[j] += s * h;
                } else {
                    u2[j] += s * h * cu;
                    a2[j] += s * h * ca;
                }
                kernel(&u2, &a2)
            };
            let (rp, rm) = (shift(1.0), shift(-1.0));
            let col: Vec<f64> = (0..n).map(|i| (rp[i] - rm[i]) / (2.0 * h)).collect();
            let scale = col.iter().map(|v| v.abs()).fold(1e-30, f64::max);
            for i in 0..n {
                worst = worst.max((a.get(i, j) - col[i]).abs() / scale);
            }
        }
        assert!(worst < 1e-6, "tangent vs finite differences: {worst:e}");
    }
}
