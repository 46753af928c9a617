//! Traction faces and their outlet models (a given pressure, a resistance, the RCR
//! Windkessel), and their terms in the residual: −p n and backflow stabilization.

use super::*;

/// What sets the pressure p of a traction face −p n.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outlet {
    /// A given pressure (dyn/cm²).
    Pressure(f64),
    /// p = p₀ + R Q (dyn/cm², dyn s/cm⁵), Q the outward flow rate.
    Resistance {
        /// p₀.
        p0: f64,
        /// R.
        r: f64,
    },
    /// A three-element Windkessel.
    Windkessel(Rcr),
}

/// The three-element Windkessel (RCR): p = R_p Q + P_c, C dP_c/dt = Q − (P_c − P_d)/R_d.
///
/// Its state advances with the fluid's step at the level n + αf at which the traction acts:
/// with x = P_c^{n+1} − P_c^n, x = Δt/C (Q_{n+αf} − (P_c^n + αf x − P_d)/R_d), i.e.
/// x = Δt/C (Q − (P_c^n − P_d)/R_d)/(1 + αf Δt/(R_d C)), and p_{n+αf} = R_p Q_{n+αf} +
/// P_c^n + αf x (the midpoint rule for αf = 1/2: second order). A steady solve takes the
/// steady state P_c = P_d + R_d Q.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rcr {
    /// Proximal resistance R_p (dyn s/cm⁵).
    pub rp: f64,
    /// Compliance C (cm⁵/dyn).
    pub c: f64,
    /// Distal resistance R_d (dyn s/cm⁵).
    pub rd: f64,
    /// Distal pressure P_d (dyn/cm²).
    pub pd: f64,
    /// Capacitor pressure P_c at level n (dyn/cm²): the state.
    pub pc: f64,
}

impl Rcr {
    /// (p, dp/dQ) at the level n + αf for the flow rate `q` there (`dt` None: steady).
    pub fn pressure(&self, q: f64, dt: Option<f64>, af: f64) -> (f64, f64) {
        match dt {
            None => (self.pd + (self.rp + self.rd) * q, self.rp + self.rd),
            Some(dt) => {
                let den = 1.0 + af * dt / (self.rd * self.c);
                let x = dt / self.c * (q - (self.pc - self.pd) / self.rd) / den;
                (
                    self.rp * q + self.pc + af * x,
                    self.rp + af * dt / self.c / den,
                )
            }
        }
    }

    /// Advances P_c over a step whose flow rate at n + αf was `q`.
    pub fn advance(&mut self, q: f64, dt: f64, af: f64) {
        let den = 1.0 + af * dt / (self.rd * self.c);
        self.pc += dt / self.c * (q - (self.pc - self.pd) / self.rd) / den;
    }
}

impl Outlet {
    /// (p, dp/dQ) for the flow rate `q` at the level being solved.
    fn pressure(&self, q: f64, dt: Option<f64>, af: f64) -> (f64, f64) {
        match *self {
            Outlet::Pressure(p) => (p, 0.0),
            Outlet::Resistance { p0, r } => (p0 + r * q, r),
            Outlet::Windkessel(w) => w.pressure(q, dt, af),
        }
    }
}

impl FluidSolver {
    /// Adds a traction face −p n with pressure `pressure` (dyn/cm²) and backflow coefficient
    /// `backflow` (γ; 0 switches it off); returns its index.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary or γ outside [0, 1].
    pub fn add_traction(
        &mut self,
        name: &str,
        pressure: f64,
        backflow: f64,
    ) -> Result<usize, FluidError> {
        let faces = self
            .mesh
            .boundary(name)
            .map_err(|_| self.unknown_boundary(name))?
            .to_vec();
        if !(0.0..=1.0).contains(&backflow) {
            return Err(FluidError::parameter(
                "backflow",
                format!("γ must lie in [0, 1], got {backflow}"),
            ));
        }
        self.tractions.push(TractionFace {
            name: name.to_string(),
            faces: face_elements(&self.mesh, &faces),
            outlet: Outlet::Pressure(pressure),
            backflow,
        });
        Ok(self.tractions.len() - 1)
    }

    /// Sets the pressure of traction face `k` (dyn/cm²).
    pub fn set_pressure(&mut self, k: usize, pressure: f64) {
        self.tractions[k].outlet = Outlet::Pressure(pressure);
    }

    /// Makes traction face `k` a resistance outlet p = p₀ + R Q (dyn/cm², dyn s/cm⁵).
    pub fn set_resistance(&mut self, k: usize, p0: f64, r: f64) {
        self.tractions[k].outlet = Outlet::Resistance { p0, r };
    }

    /// Sets the model of traction face `k`.
    pub fn set_outlet(&mut self, k: usize, outlet: Outlet) {
        self.tractions[k].outlet = outlet;
    }

    /// The model of traction face `k` (a Windkessel with its current state).
    pub fn outlet(&self, k: usize) -> Outlet {
        self.tractions[k].outlet
    }

    /// The pressure on traction face `k` at the current state (a Windkessel: its capacitor
    /// state plus R_p Q).
    pub fn applied_pressure(&self, k: usize) -> f64 {
        let t = &self.tractions[k];
        let q = self.flow_rate_faces(&t.faces, &self.up);
        match t.outlet {
            Outlet::Windkessel(w) => w.pc + w.rp * q,
            o => o.pressure(q, None, 1.0).0,
        }
    }

    /// The traction faces' terms: −p n with the outlet's pressure p (given, or a function of
    /// the face's flow rate), and backflow stabilization −γ ρ u ((u − û)·n)₋ where the flow
    /// enters. A flow-dependent pressure adds its tangent as a rank-one term.
    pub(super) fn add_traction_terms(
        &self,
        lv: &Levels,
        mut matrix: Option<&mut SparseMatrix>,
        r: &mut [f64],
        rank_one: &mut Vec<(f64, Vec<f64>)>,
    ) -> Result<(), FluidError> {
        let rho = self.fluid.density;
        for t in &self.tractions {
            let q = self.flow_rate_faces(&t.faces, &lv.up);
            let (p, dpdq) = t.outlet.pressure(q, lv.dt, lv.af);
            let coupled = dpdq != 0.0 && matrix.is_some();
            let mut cvec = if coupled {
                vec![0.0; r.len()]
            } else {
                Vec::new()
            };
            let mut fc = Vec::new();
            let mut evs: Vec<Option<ElementEval>> = vec![None; self.mesh.patches().len()];
            let mut ke = Vec::new();
            let mut fe = Vec::new();
            for (pf, el) in &t.faces {
                let ev = evs[pf.patch].get_or_insert_with(|| gauss_eval(&self.mesh, pf.patch));
                ev.compute_face(&self.mesh, el, pf.face)?;
                let n = ev.num_local();
                let nd = 4 * n;
                fe.clear();
                fe.resize(nd, 0.0);
                ke.clear();
                ke.resize(nd * nd, 0.0);
                fc.clear();
                fc.resize(nd, 0.0);
                for q in 0..ev.num_points() {
                    let dx = ev.dx(q);
                    let nv = ev.values(q);
                    let nrm = ev.normal(q);
                    let u: [f64; 3] = std::array::from_fn(|c| ev.interpolate(q, &lv.up, 4, c));
                    let w: [f64; 3] = match &self.mesh_velocity {
                        Some(mv) => std::array::from_fn(|c| ev.interpolate(q, mv, 3, c)),
                        None => [0.0; 3],
                    };
                    let cn =
                        (u[0] - w[0]) * nrm[0] + (u[1] - w[1]) * nrm[1] + (u[2] - w[2]) * nrm[2];
                    let inflow = cn < 0.0;
                    let gm = t.backflow * rho;
                    for a in 0..n {
                        for i in 0..3 {
                            fc[4 * a + i] += dx * nv[a] * nrm[i];
                            let mut v = nv[a] * p * nrm[i];
                            if inflow {
                                v -= gm * nv[a] * u[i] * cn;
                            }
                            fe[4 * a + i] += dx * v;
                        }
                    }
                    if inflow && gm > 0.0 && matrix.is_some() {
                        for a in 0..n {
                            for b in 0..n {
                                let nn = nv[a] * nv[b] * lv.c_u * gm * dx;
                                for i in 0..3 {
                                    let row = (4 * a + i) * nd + 4 * b;
                                    ke[row + i] -= nn * cn;
                                    for k in 0..3 {
                                        ke[row + k] -= nn * u[i] * nrm[k];
                                    }
                                }
                            }
                        }
                    }
                }
                self.asm
                    .add_local(matrix.as_deref_mut(), Some(r), ev.nodes(), &ke, &fe);
                if coupled {
                    self.asm
                        .add_local(None, Some(&mut cvec), ev.nodes(), &[], &fc);
                }
            }
            if coupled {
                rank_one.push((dpdq * lv.c_u, cvec));
            }
        }
        Ok(())
    }
}
