//! The 1-D elastic tube (preCICE tutorial elastic-tube-1d): quasi-1-D incompressible flow in a
//! flexible tube, fluid and structure in separate participants. This is the added-mass
//! benchmark of the coupling: with ρ_f ≈ ρ_s a plain Dirichlet–Neumann iteration diverges.
//!
//! **Fluid** (`tube1d-fluid`): unknowns vᵢ, pᵢ at N+1 nodes xᵢ = i Δx, kinematic pressure
//! (ρ = 1), implicit Euler with step τ. With face values A_{i+½} = (aᵢ + aᵢ₊₁)/2 and
//! Q_{i+½} = A_{i+½} (vᵢ + vᵢ₊₁)/2 at the new level,
//! - momentum, 0 < i < N: (v⁰ᵢ a⁰ᵢ − vᵢ aᵢ) Δx/τ − Q_{i+½} vᵢ + Q_{i−½} vᵢ₋₁
//!   + ½ A_{i−½} (pᵢ₋₁ − pᵢ) + ½ A_{i+½} (pᵢ − pᵢ₊₁) = 0;
//! - continuity, 0 < i < N: (a⁰ᵢ − aᵢ) Δx/τ + Q_{i−½} − Q_{i+½} = 0;
//! - inlet: v₀ = v_in(tₙ₊₁) = v̄ + v̂ sin(2π f tₙ₊₁), p₀ = 2p₁ − p₂ (linear extrapolation);
//! - outlet: v_N = 2v_{N−1} − v_{N−2}; non-reflecting p_N = 2 (c² − s²),
//!   s = √(c² − p⁰_N/2) − (v_N − v⁰_N)/4,
//!
//! with c² = E/(2 r₀) the Moens–Korteweg speed squared; superscript 0 is the last accepted
//! step. Newton with the exact Jacobian (checked against finite differences in the tests),
//! sparse LU with the symbolic analysis reused, from the old state in every coupling iteration,
//! until ‖R‖/‖(v, p)‖ < tol after at least one update.
//!
//! **Structure** (`tube1d-solid`): the algebraic tube law aᵢ = a₀ (1 − pᵢ/(2c²))⁻², a₀ = π r₀².

use faer::Mat;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMat, Triplet};
use protocol::message::{Configure, FieldDecl, Quantity, StepInfo};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};
use serde::{Deserialize, Serialize};

use crate::{one_input_one_output, parse};

/// Parameters shared by both sides of the tube.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TubeParams {
    /// Number of cells N (N+1 nodes).
    #[serde(default = "default_cells")]
    pub cells: usize,
    /// Tube length L.
    #[serde(default = "default_length")]
    pub length: f64,
    /// Young's modulus E.
    #[serde(default = "default_e")]
    pub young: f64,
    /// Reference radius r₀ (default 1/√π, so a₀ = 1).
    #[serde(default = "default_r0")]
    pub radius: f64,
    /// Mean inflow velocity v̄.
    #[serde(default = "default_vmean")]
    pub inflow_mean: f64,
    /// Amplitude v̂ of the inflow oscillation.
    #[serde(default = "default_vamp")]
    pub inflow_amplitude: f64,
    /// Frequency f of the inflow oscillation, in Hz.
    #[serde(default = "default_freq")]
    pub inflow_frequency: f64,
    /// Newton tolerance on ‖R‖/‖(v, p)‖.
    #[serde(default = "default_tol")]
    pub newton_tolerance: f64,
    /// Newton iteration limit.
    #[serde(default = "default_newton_max")]
    pub newton_max: usize,
    /// Independent identical tubes side by side (their nodes concatenated in the interface
    /// fields): the same coupled problem at `copies` × (N+1) interface values, for measuring
    /// what the coupler costs at large interfaces.
    #[serde(default = "default_copies")]
    pub copies: usize,
}

fn default_copies() -> usize {
    1
}

fn default_cells() -> usize {
    100
}
fn default_length() -> f64 {
    10.0
}
fn default_e() -> f64 {
    10_000.0
}
fn default_r0() -> f64 {
    1.0 / std::f64::consts::PI.sqrt()
}
fn default_vmean() -> f64 {
    10.0
}
fn default_vamp() -> f64 {
    3.0
}
fn default_freq() -> f64 {
    5.0
}
fn default_tol() -> f64 {
    1e-10
}
fn default_newton_max() -> usize {
    1000
}

impl TubeParams {
    /// Validates the values.
    ///
    /// # Errors
    /// A message naming the parameter.
    pub fn check(&self) -> Result<(), String> {
        if self.cells < 3 {
            return Err(format!("cells = {}: need at least 3", self.cells));
        }
        if self.copies == 0 {
            return Err("copies = 0: need at least 1".into());
        }
        for (name, v) in [
            ("length", self.length),
            ("young", self.young),
            ("radius", self.radius),
            ("newton_tolerance", self.newton_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v}: must be positive"));
            }
        }
        Ok(())
    }
    /// c² = E/(2 r₀).
    pub fn c2(&self) -> f64 {
        self.young / (2.0 * self.radius)
    }
    /// a₀ = π r₀².
    pub fn a0(&self) -> f64 {
        std::f64::consts::PI * self.radius * self.radius
    }
    fn inflow(&self, t: f64) -> f64 {
        self.inflow_mean
            + self.inflow_amplitude * (2.0 * std::f64::consts::PI * self.inflow_frequency * t).sin()
    }
}

/// The tube law participant.
pub struct TubeSolid {
    p: TubeParams,
}

impl TubeSolid {
    /// From the participant's parameters.
    ///
    /// # Errors
    /// Bad parameters.
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let p: TubeParams = parse(&cfg.params_toml)?;
        p.check()?;
        Ok(Self { p })
    }
}

impl Subsolver for TubeSolid {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        one_input_one_output(
            cfg,
            self.p.copies * (self.p.cells + 1),
            self.p.copies * (self.p.cells + 1),
        )
    }
    fn initial_outputs(&mut self, out: &mut Outputs<'_, '_>) -> SolverResult<()> {
        out.at(0).fill(self.p.a0());
        Ok(())
    }
    fn solve(
        &mut self,
        _: &StepInfo,
        _: u32,
        i: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let (a0, two_c2) = (self.p.a0(), 2.0 * self.p.c2());
        let p = i.at(0);
        for (a, &p) in o.at(0).iter_mut().zip(p) {
            let s = 1.0 - p / two_c2;
            *a = a0 / (s * s);
        }
        if let Some(k) = o.at(0).iter().position(|a| !a.is_finite()) {
            return Err(format!(
                "tube law gives a non-finite area at node {k} (p = {})",
                p[k]
            )
            .into());
        }
        Ok(())
    }
    fn accept(&mut self, _: &StepInfo) -> SolverResult<Vec<Quantity>> {
        Ok(Vec::new())
    }
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        Ok(Vec::new())
    }
    fn read_checkpoint(&mut self, _: &[u8]) -> SolverResult<()> {
        Ok(())
    }
}

/// The quasi-1-D flow participant.
pub struct TubeFluid {
    p: TubeParams,
    /// Accepted state: v, p, a at tₙ.
    v0: Vec<f64>,
    p0: Vec<f64>,
    a0: Vec<f64>,
    /// Last iterate.
    v: Vec<f64>,
    pr: Vec<f64>,
    a: Vec<f64>,
    symbolic: Option<SymbolicLu<usize>>,
    triplets: Vec<Triplet<usize, usize, f64>>,
    newton_total: usize,
}

impl TubeFluid {
    /// From the participant's parameters; the tube at rest with v = v_in(0), p = 0, a = a₀.
    ///
    /// # Errors
    /// Bad parameters.
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let p: TubeParams = parse(&cfg.params_toml)?;
        p.check()?;
        Ok(Self::from_params(p))
    }

    /// The same from parsed parameters.
    pub fn from_params(p: TubeParams) -> Self {
        let n = p.copies * (p.cells + 1);
        let v = vec![p.inflow(0.0); n];
        let a = vec![p.a0(); n];
        Self {
            v0: v.clone(),
            p0: vec![0.0; n],
            a0: a.clone(),
            v,
            pr: vec![0.0; n],
            a,
            p,
            symbolic: None,
            triplets: Vec::new(),
            newton_total: 0,
        }
    }

    /// Residual R(v, p) of tube `copy` for its area `a`, time step `tau`, inflow `vin`, into `r`
    /// (length 2N+2, velocities first); `v`, `p`, `a` are that tube's N+1 values.
    #[allow(clippy::too_many_arguments)]
    pub fn residual(
        &self,
        copy: usize,
        v: &[f64],
        p: &[f64],
        a: &[f64],
        tau: f64,
        vin: f64,
        r: &mut [f64],
    ) {
        let n = self.p.cells;
        let dx = self.p.length / n as f64;
        let c2 = self.p.c2();
        let off = copy * (n + 1);
        let (v0, a0, p0) = (
            &self.v0[off..off + n + 1],
            &self.a0[off..off + n + 1],
            &self.p0[off..off + n + 1],
        );
        let face_a = |i: usize| 0.5 * (a[i] + a[i + 1]);
        let face_q = |i: usize| face_a(i) * 0.5 * (v[i] + v[i + 1]);
        for i in 1..n {
            r[i] = (v0[i] * a0[i] - v[i] * a[i]) * dx / tau - face_q(i) * v[i]
                + face_q(i - 1) * v[i - 1]
                + 0.5 * face_a(i - 1) * (p[i - 1] - p[i])
                + 0.5 * face_a(i) * (p[i] - p[i + 1]);
            r[n + 1 + i] = (a0[i] - a[i]) * dx / tau + face_q(i - 1) - face_q(i);
        }
        r[0] = vin - v[0];
        r[n] = -v[n] + 2.0 * v[n - 1] - v[n - 2];
        r[n + 1] = -p[0] + 2.0 * p[1] - p[2];
        let s = (c2 - p0[n] / 2.0).sqrt() - (v[n] - v0[n]) / 4.0;
        r[2 * n + 1] = -p[n] + 2.0 * (c2 - s * s);
    }

    /// The Jacobian dR/d(v, p) of every tube as triplets: tube j occupies rows and columns
    /// j (2N+2) … (j+1)(2N+2), in the layout of [`residual`](Self::residual).
    pub fn jacobian(&mut self, a_all: &[f64], tau: f64) {
        self.triplets.clear();
        for copy in 0..self.p.copies {
            self.jacobian_of(copy, a_all, tau);
        }
    }

    fn jacobian_of(&mut self, copy: usize, a_all: &[f64], tau: f64) {
        let n = self.p.cells;
        let dx = self.p.length / n as f64;
        let c2 = self.p.c2();
        let off = copy * (n + 1);
        let base = copy * (2 * n + 2);
        let a = &a_all[off..off + n + 1];
        let (v, t) = (&self.v[off..off + n + 1], &mut self.triplets);
        let (v0n, p0n) = (self.v0[off + n], self.p0[off + n]);
        let face_a = |i: usize| 0.5 * (a[i] + a[i + 1]);
        let face_q = |i: usize| face_a(i) * 0.5 * (v[i] + v[i + 1]);
        let mut put = |r: usize, c: usize, x: f64| t.push(Triplet::new(base + r, base + c, x));
        for i in 1..n {
            let (al, ar) = (face_a(i - 1), face_a(i));
            // Momentum row i.
            put(i, i - 1, 0.5 * al * v[i - 1] + face_q(i - 1));
            put(
                i,
                i,
                -a[i] * dx / tau - 0.5 * ar * v[i] - face_q(i) + 0.5 * al * v[i - 1],
            );
            put(i, i + 1, -0.5 * ar * v[i]);
            let pc = n + 1;
            put(i, pc + i - 1, 0.5 * al);
            put(i, pc + i, 0.5 * (ar - al));
            put(i, pc + i + 1, -0.5 * ar);
            // Continuity row N+1+i.
            let row = n + 1 + i;
            put(row, i - 1, 0.5 * al);
            put(row, i, 0.5 * (al - ar));
            put(row, i + 1, -0.5 * ar);
        }
        put(0, 0, -1.0);
        put(n, n, -1.0);
        put(n, n - 1, 2.0);
        put(n, n - 2, -1.0);
        put(n + 1, n + 1, -1.0);
        put(n + 1, n + 2, 2.0);
        put(n + 1, n + 3, -1.0);
        let s = (c2 - p0n / 2.0).sqrt() - (v[n] - v0n) / 4.0;
        put(2 * n + 1, 2 * n + 1, -1.0);
        put(2 * n + 1, n, s);
    }

    fn newton(&mut self, a: &[f64], tau: f64, vin: f64) -> SolverResult<usize> {
        let n = self.p.cells;
        let block = 2 * n + 2;
        let size = self.p.copies * block;
        self.v.copy_from_slice(&self.v0);
        self.pr.copy_from_slice(&self.p0);
        let mut r = vec![0.0; size];
        for k in 1..=self.p.newton_max {
            let (v, p) = (self.v.clone(), self.pr.clone());
            for j in 0..self.p.copies {
                let nodes = j * (n + 1)..(j + 1) * (n + 1);
                let (vj, pj, aj) = (&v[nodes.clone()], &p[nodes.clone()], &a[nodes]);
                self.residual(j, vj, pj, aj, tau, vin, &mut r[j * block..(j + 1) * block]);
            }
            let scale = (v.iter().chain(&p).map(|x| x * x).sum::<f64>()).sqrt();
            let norm = r.iter().map(|x| x * x).sum::<f64>().sqrt() / scale;
            if !norm.is_finite() {
                return Err(
                    format!("tube fluid: Newton residual is {norm} at iteration {k}").into(),
                );
            }
            if k > 1 && norm < self.p.newton_tolerance {
                return Ok(k - 1);
            }
            self.jacobian(a, tau);
            let jac = SparseColMat::<usize, f64>::try_new_from_triplets(size, size, &self.triplets)
                .map_err(|e| format!("tube fluid Jacobian: {e:?}"))?;
            if self.symbolic.is_none() {
                self.symbolic = Some(
                    SymbolicLu::try_new(jac.symbolic())
                        .map_err(|e| format!("tube fluid symbolic LU: {e:?}"))?,
                );
            }
            let lu = Lu::try_new_with_symbolic(self.symbolic.clone().unwrap(), jac.as_ref())
                .map_err(|e| format!("tube fluid LU: {e:?}"))?;
            let mut rhs = Mat::<f64>::from_fn(size, 1, |i, _| -r[i]);
            lu.solve_in_place(rhs.as_mut());
            for j in 0..self.p.copies {
                for i in 0..=n {
                    self.v[j * (n + 1) + i] += rhs[(j * block + i, 0)];
                    self.pr[j * (n + 1) + i] += rhs[(j * block + n + 1 + i, 0)];
                }
            }
        }
        Err(format!(
            "tube fluid: Newton did not converge in {} iterations",
            self.p.newton_max
        )
        .into())
    }
}

impl Subsolver for TubeFluid {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        one_input_one_output(
            cfg,
            self.p.copies * (self.p.cells + 1),
            self.p.copies * (self.p.cells + 1),
        )
    }
    fn initial_outputs(&mut self, out: &mut Outputs<'_, '_>) -> SolverResult<()> {
        out.at(0).copy_from_slice(&self.p0);
        Ok(())
    }
    fn solve(
        &mut self,
        s: &StepInfo,
        _: u32,
        i: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let a = i.at(0);
        if let Some(k) = a.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(format!("tube fluid: area {} at node {k} is not positive", a[k]).into());
        }
        self.a.copy_from_slice(a);
        let a = self.a.clone();
        let its = self.newton(&a, s.dt, self.p.inflow(s.t_end()))?;
        self.newton_total += its;
        o.at(0).copy_from_slice(&self.pr);
        Ok(())
    }
    fn accept(&mut self, _: &StepInfo) -> SolverResult<Vec<Quantity>> {
        self.v0.copy_from_slice(&self.v);
        self.p0.copy_from_slice(&self.pr);
        self.a0.copy_from_slice(&self.a);
        let mid = self.p.cells / 2;
        Ok(vec![
            Quantity {
                name: "pressure_mid".into(),
                value: self.p0[mid],
            },
            Quantity {
                name: "velocity_mid".into(),
                value: self.v0[mid],
            },
            Quantity {
                name: "area_mid".into(),
                value: self.a0[mid],
            },
            Quantity {
                name: "newton_iterations".into(),
                value: self.newton_total as f64,
            },
        ])
    }
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        Ok(crate::flat_bytes(&[&self.v0, &self.p0, &self.a0]))
    }
    fn read_checkpoint(&mut self, bytes: &[u8]) -> SolverResult<()> {
        let parts = crate::flat_parts(bytes, 3, self.p.copies * (self.p.cells + 1))?;
        self.v0.copy_from_slice(&parts[0]);
        self.p0.copy_from_slice(&parts[1]);
        self.a0.copy_from_slice(&parts[2]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> TubeParams {
        crate::parse::<TubeParams>("").unwrap()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let mut f = TubeFluid::from_params(params());
        let n = f.p.cells;
        // A non-trivial state.
        for i in 0..=n {
            f.v[i] = 10.0 + (i as f64 * 0.3).sin();
            f.pr[i] = 50.0 * (i as f64 * 0.1).cos();
            f.p0[i] = 3.0;
            f.v0[n] = 9.5;
        }
        let a: Vec<f64> = (0..=n).map(|i| 1.0 + 0.01 * (i as f64).sin()).collect();
        let (tau, vin) = (0.01, 11.0);
        f.jacobian(&a, tau);
        let size = 2 * n + 2;
        let mut dense = vec![0.0; size * size];
        for t in &f.triplets {
            dense[t.row * size + t.col] += t.val;
        }
        let (v, p) = (f.v.clone(), f.pr.clone());
        let mut r0 = vec![0.0; size];
        let mut r1 = vec![0.0; size];
        f.residual(0, &v, &p, &a, tau, vin, &mut r0);
        let mut worst: f64 = 0.0;
        for col in 0..size {
            let (mut v2, mut p2) = (v.clone(), p.clone());
            let h = 1e-6;
            if col <= n {
                v2[col] += h;
            } else {
                p2[col - n - 1] += h;
            }
            f.residual(0, &v2, &p2, &a, tau, vin, &mut r1);
            for row in 0..size {
                let fd = (r1[row] - r0[row]) / h;
                let an = dense[row * size + col];
                worst = worst.max((fd - an).abs() / (1.0 + an.abs()));
            }
        }
        assert!(worst < 1e-5, "worst relative difference {worst}");
    }

    #[test]
    fn rigid_tube_steady_inflow_keeps_velocity() {
        // With a = a₀ everywhere, v_in constant and p = 0, the rest state is a solution:
        // v stays v_in, p stays 0 (continuity holds, no pressure gradient needed).
        let mut p = params();
        p.inflow_amplitude = 0.0;
        let mut f = TubeFluid::from_params(p);
        let a = vec![1.0; f.p.cells + 1];
        f.newton(&a, 0.01, 10.0).unwrap();
        for i in 0..=f.p.cells {
            assert!(
                (f.v[i] - 10.0).abs() < 1e-9 && f.pr[i].abs() < 1e-7,
                "node {i}"
            );
        }
    }
}
