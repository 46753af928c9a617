//! The fluid behind the [`Subsolver`] trait (kind `solver`).
//!
//! ```toml
//! [[participant]]
//! name = "fluid"
//! role = "fluid"
//! reads = ["inlet_pressure"]             # fields named by `input` of a pressure boundary
//! writes = ["outlet_flow_rate"]          # <face>_flow_rate, <face>_pressure, qp_fluid_velocity,
//!                                        # qp_force
//! [participant.params]
//! density = 1.0                          # g/cm³
//! viscosity = 0.03                       # g/(cm s)
//! output_every = 10                      # steps between XDMF outputs (0: none)
//! substeps = 2                           # halvings allowed to a failing step (default 0)
//! # warm_start = true                   # Newton from the last coupling iterate (default)
//! # newton_rtol = 1e-8                   # Newton's tolerance, against the window's first residual
//! [participant.params.mesh]              # an O-grid pipe along z …
//! radius = 0.5
//! length = 5.0
//! elements = [3, 15]                     # across (per patch), along
//! # box = { lo = [0, 0, 0], hi = [8, 1.61, 1], elements = [40, 8, 1], degree = 2 }
//! #                                      # … or a box (faces x0, x1, y0, y1, z0, z1) …
//! # file = "geometry.json"               # … or a volume of a geometry file (iga::io)
//! # volume = "lumen"
//! # refine = { degree = 2, parts = [1, 2, 2] }
//! [[participant.params.boundary]]
//! face = "lumen"
//! kind = "noslip"                        # noslip | velocity | pressure | resistance | windkessel
//! [[participant.params.boundary]]
//! face = "inlet"
//! kind = "pressure"
//! input = "inlet_pressure"               # or value = 1333.2 (dyn/cm²), or value_mmhg = 10,
//!                                        # or table_mmhg = [[t, p], …] (+ period; waveform)
//!                                        # or table_csv = "lv-pressure.csv" (t s, p mmHg)
//! backflow = 0.0                         # γ (default 0.5)
//! [[participant.params.boundary]]
//! face = "outlet"
//! kind = "resistance"                    # p = p0 + r Q
//! r = 200.0                              # dyn s/cm⁵
//! p0_mmhg = 80.0                         # or p0 (dyn/cm²)
//! # kind = "windkessel": rp, c, rd, pd (dyn/cm², dyn s/cm⁵, cm⁵/dyn)
//! # kind = "velocity": value = [ux, uy, uz] (cm/s); components = [2] prescribes only u_z (a
//! #   slip wall on a plane z = const); parabola = { axis = 1, lo = 0.0, hi = 1.61 } times
//! #   4 (y − lo)(hi − y)/(hi − lo)²; pulse = { mean = 1.1, amplitude = 1.0, period = 1.0,
//! #   ramp = 0.02 } times mean + amplitude sin(2π t/period), ramped from 0 over `ramp` s
//! # [participant.params.immersed]        # a shell immersed as points
//! # beta_nor = 2000.0                    # g/(cm² s)
//! # beta_tan = 200.0
//! # multiplier = "lambda"                # the coupler's λ field (optional)
//! # allow_outside = false
//! # wss = ["lumen"]                      # faces whose wall shear stress is written
//! # [[participant.params.probe]]         # a named point: <name>_pressure, <name>_velocity_x|y|z
//! # name = "sinus"                       # recorded every step
//! # x = [0.0, 0.0, 2.5]
//! # [[participant.params.plane]]         # a cutting plane: <name>_flow_rate every step,
//! # name = "mid"                         # the velocity on its grid at output steps
//! # origin = [0.0, 0.0, 2.5]
//! # normal = [0.0, 0.0, 1.0]
//! # half_width = 0.55                    # cm; the square grid must cover the section
//! # samples = 41                         # points per side
//! # [participant.params.wall]            # a wall moved by the artery (conforming)
//! # face = "lumen"                       # reads lumen_reference, lumen_displacement,
//! # stiffening = 1.0                     # lumen_velocity; may write lumen_force
//! # [participant.params.gorlin]         # EOA = Q/(50 √Δp) every step (paper eq. 19)
//! # upstream = "lvot"                    # a probe (the LV outflow tract)
//! # flow = "outlet"                      # the face whose |flow rate| is Q
//! # origin = [0.0, 0.0, 3.0]             # the fastest point beyond this plane is the jet's
//! # normal = [0.0, 0.0, 1.0]
//! # [participant.params.stabilization]  # VMS constants (crate::vms::Stabilization)
//! # c_i = 36.0
//! # c_t = 4.0
//! # s_shell = 0.1                        # τ_M factor in elements an immersed surface cuts
//! # shell_band = 0.0                     # a band this far either side of it, cm…
//! # s_band = 0.1                         # …where τ_M is scaled by this
//! ```
//! Inputs: each pressure boundary's `input` (one value, dyn/cm², at n + αf); with `immersed`,
//! `qp_position`, `qp_velocity`, `qp_normal` (3 per point), `qp_weight` (1 per point) and the
//! multiplier field. Outputs at n + αf (blended between the accepted state and the step's):
//! `<face>_flow_rate` (outward, cm³/s) and
//! `<face>_pressure` (the pressure applied there, dyn/cm²) of every traction face, and
//! `qp_fluid_velocity` and `qp_force` (3 per immersed point: the fluid's velocity, and the
//! fluid's part G = w (C u + λ n) of the force F = G − w C u_s it exerts on a shell point
//! moving at u_s, C = β_TAN I + (β_NOR − β_TAN) n nᵀ: F is the reaction of the immersed terms
//! in its own residual, and the shell takes −w C u_s implicitly; their lengths follow
//! `qp_weight`, i.e. the shell's quadrature points). Results: `fluid.h5`/`fluid.xdmf` with velocity
//! and pressure; with `wss`, `fluid_wss.h5`/`.xdmf` (the wall shear stress vector and its
//! magnitude on those faces, dyn/cm²); per plane `fluid_plane_<name>.h5`/`.xdmf` (velocity on
//! the grid points inside the lumen). Per accepted step the run's history gains the probes'
//! pressure and velocity and the planes' flow rates.
//!
//! With `wall`, the artery's lumen nodes are the fluid's wall control points: they are matched
//! once by `lumen_reference` (any order; a node without a partner within 1e-8 of the mesh size
//! is an error naming it), the wall displacement at n + αf moves the mesh through
//! [`MeshMotion`] (Jacobian-stiffened elasticity, the wall given, the rest free), the wall
//! velocity both moves it (the same linear problem) and is the fluid's no-slip datum
//! (u_{n+αf} = v on the wall), and `lumen_force` returns the consistent nodal force of the
//! fluid on those nodes at n + αf ([`FluidSolver::boundary_nodal_forces`]; zero at t = 0).
//! Per accepted step it reports `wall_flow_rate` (outward through the wall, = −dV/dt) and
//! `net_outward_flow` (through the wall and every traction face, at n + αf, cm³/s: the
//! continuity equation's constant test function holds ∫ ∇·u dΩ at zero, so this vanishes up
//! to the solver's tolerance and the face quadrature of the rational geometry).
//! Per accepted step the energy budget: `kinetic_energy` (½∫ρ|u|², erg, at n + 1),
//! `viscous_dissipation` (∫2μ ε:ε, erg/s), `stabilization_dissipation`
//! ([`FluidSolver::stabilization_dissipation_of`], erg/s), `boundary_power` (−Σ p Q over the
//! traction faces, the applied pressures' work, erg/s), `kinetic_outflow` (∫½ρ|u|² u·n over
//! them, erg/s) and with immersed points `immersed_dissipation`
//! ([`FluidSolver::immersed_dissipation_of`], erg/s), the rates at n + αf.
//! With `gorlin`, per accepted step `gorlin_eoa` (cm², Q/(50 √Δp); 0 while the pressure does
//! not drop), `gorlin_dp` (mmHg, the upstream probe's pressure less the jet's), `gorlin_q`
//! (mL/s), and the jet's `jet_speed`, `jet_pressure` and `jet_x|y|z`
//! ([`FluidSolver::fastest_point_of`]).
//! Probes and planes are located once, in the reference mesh: on a moving mesh they follow
//! the mesh's points. Without `wall` the walls are rigid.

use std::path::PathBuf;

use iga::output::{Tessellation, XdmfWriter};
use protocol::message::{Configure, FieldDecl, Quantity, StepInfo};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};

use crate::FluidError;
use crate::mesh_motion::MeshMotion;
use crate::sampling::{Plane, PlaneSampler};
use crate::solver::{
    FluidSolver, FluidState, Immersed, NewtonParams, Outlet, PointRow, Rcr, WarmStart,
};
use crate::vms::Fluid;
use crate::waveform::{PressureTable, read_csv_mmhg};

/// 1 mmHg in dyn/cm².
pub const MMHG: f64 = 1333.22;

mod gorlin;
mod params;
mod results;
mod setup;

pub use params::{
    BoundarySpec, ImmersedSpec, MeshParams, Params, PlaneSpec, ProbeSpec, StabilizationSpec,
    WallSpec,
};

/// The wall's fields: inputs (3 per wall node, the solid's order, at n + αf) and the output.
pub const WALL_INPUTS: [&str; 3] = ["lumen_reference", "lumen_displacement", "lumen_velocity"];
/// The consistent force of the fluid on the wall nodes (dyn, 3 per node, the solid's order).
pub const WALL_FORCE: &str = "lumen_force";

/// The immersed shell's fields the fluid reads (3, 3, 3 and 1 per shell quadrature point, at
/// n + αf), besides the multiplier.
pub const IMMERSED_INPUTS: [&str; 4] = ["qp_position", "qp_velocity", "qp_normal", "qp_weight"];
/// What the fluid writes at those points (3 each): its velocity, and its part G of the force it
/// exerts on the shell there (dyn; [`crate::solver::FluidSolver::immersed_force_of`]).
pub const IMMERSED_OUTPUTS: [&str; 2] = ["qp_fluid_velocity", "qp_force"];

/// The moving wall's state.
struct Wall {
    /// The fluid's face on the wall.
    face: String,
    motion: MeshMotion,
    /// The fluid's wall control points (sorted global indices).
    nodes: Vec<usize>,
    /// Reference control points of the whole mesh.
    reference: Vec<[f64; 3]>,
    /// perm[j]: the index into `nodes` of the solid's lumen node j (once matched).
    perm: Option<Vec<usize>>,
}

impl Wall {
    /// Matches the solid's reference positions to the wall nodes (within 1e-8 of the mesh
    /// size), or says which node has no partner.
    fn match_reference(&mut self, pos: &[f64]) -> Result<(), FluidError> {
        if pos.len() != 3 * self.nodes.len() {
            return Err(FluidError::parameter(
                "wall",
                format!(
                    "the solid's lumen face sends {} nodes (lumen_reference), the fluid's face `{}` has {} control points: the interface is not conforming",
                    pos.len() / 3,
                    self.face,
                    self.nodes.len()
                ),
            ));
        }
        let (lo, hi) = self.reference.iter().fold(
            ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(lo, hi), x| {
                (
                    std::array::from_fn(|d| lo[d].min(x[d])),
                    std::array::from_fn(|d| hi[d].max(x[d])),
                )
            },
        );
        let tol = 1e-8 * (0..3).map(|d| hi[d] - lo[d]).fold(0.0, f64::max);
        let mut by_x: Vec<usize> = (0..self.nodes.len()).collect();
        let xw = |k: usize| self.reference[self.nodes[k]];
        by_x.sort_by(|&a, &b| xw(a)[0].total_cmp(&xw(b)[0]));
        let mut perm = Vec::with_capacity(self.nodes.len());
        let mut used = vec![false; self.nodes.len()];
        for (j, p) in pos.chunks(3).enumerate() {
            let start = by_x.partition_point(|&k| xw(k)[0] < p[0] - tol);
            let found = by_x[start..]
                .iter()
                .take_while(|&&k| xw(k)[0] <= p[0] + tol)
                .find(|&&k| !used[k] && (0..3).all(|d| (xw(k)[d] - p[d]).abs() <= tol));
            let Some(&k) = found else {
                return Err(FluidError::parameter(
                    "wall",
                    format!(
                        "the solid's lumen node {j} at {p:?} (lumen_reference) matches no control point of the fluid's face `{}` within {tol:.1e} cm: the interface is not conforming",
                        self.face
                    ),
                ));
            };
            used[k] = true;
            perm.push(k);
        }
        self.perm = Some(perm);
        Ok(())
    }
}

/// The fluid participant.
pub struct FluidParticipant {
    params: Params,
    solver: Option<FluidSolver>,
    /// (input field, traction index).
    pressure_inputs: Vec<(String, usize)>,
    /// Pressures given as tables of time, and their traction faces.
    pressure_tables: Vec<(PressureTable, usize)>,
    /// Velocity faces whose datum changes in time.
    timed_velocities: Vec<params::TimedVelocity>,
    /// Traction faces by name.
    traction_faces: Vec<String>,
    accepted: Option<FluidState>,
    out_dir: PathBuf,
    writer: Option<(Tessellation, XdmfWriter)>,
    wss_writer: Option<(Tessellation, XdmfWriter)>,
    planes: Vec<(String, PlaneSampler, Option<XdmfWriter>)>,
    /// Probes by name and basis row.
    probes: Vec<(String, PointRow)>,
    wall: Option<Wall>,
    last_newton: usize,
    /// Newton iterations of the window so far (all its coupling iterations; reset by accept
    /// and reject).
    window_newton: usize,
    /// Seconds of the window so far in assembly, in linear solves and in the mesh motion.
    window_seconds: [f64; 4],
    /// Immersed points outside the fluid mesh at the last solve (with `allow_outside`).
    outside: usize,
    /// Sub-steps the last solve took (0: whole).
    last_substeps: usize,
    /// The deepest split of the window's iterations so far: its later iterations start
    /// there ([`NewtonParams::halvings`]), so that they all solve the same discrete step.
    window_halvings: usize,
    /// The end time of the last accepted step (a checkpoint's time).
    t_accepted: f64,
    /// The last coupling iteration's solution and its window's predictor residual, the next
    /// iteration's warm start.
    warm: Option<WarmStart>,
}

impl FluidParticipant {
    /// From the participant's configuration.
    ///
    /// # Errors
    /// Bad parameters (the field is named).
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let params: Params = toml::from_str(&cfg.params_toml)
            .map_err(|e| format!("fluid parameters: {}", e.message()))?;
        Ok(Self {
            params,
            solver: None,
            pressure_inputs: Vec::new(),
            pressure_tables: Vec::new(),
            timed_velocities: Vec::new(),
            traction_faces: Vec::new(),
            accepted: None,
            out_dir: PathBuf::from(&cfg.out_dir),
            writer: None,
            wss_writer: None,
            planes: Vec::new(),
            probes: Vec::new(),
            wall: None,
            last_newton: 0,
            window_newton: 0,
            window_seconds: [0.0; 4],
            outside: 0,
            last_substeps: 0,
            window_halvings: 0,
            t_accepted: 0.0,
            warm: None,
        })
    }

    fn solver(&mut self) -> &mut FluidSolver {
        self.solver.as_mut().expect("initialized")
    }

    /// Writes the outputs at the level n + `alpha_f` between the accepted state (n) and the
    /// solver's (n + 1); `None`: the solver's state itself (t = 0).
    fn write_outputs(
        &mut self,
        alpha_f: Option<f64>,
        outputs: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let s = self.solver.as_ref().expect("initialized");
        let accepted = self.accepted.as_ref().expect("initialized");
        let af = alpha_f.unwrap_or(1.0);
        let up: Vec<f64> = match alpha_f {
            Some(af) => accepted
                .up
                .iter()
                .zip(s.state())
                .map(|(a, b)| a + af * (b - a))
                .collect(),
            None => s.state().to_vec(),
        };
        let wants = |f: &str| (0..outputs.len()).any(|k| outputs.name(k) == f);
        let vel = if wants("qp_fluid_velocity") {
            s.immersed_velocity_of(&up)
        } else {
            Vec::new()
        };
        let force = if wants("qp_force") {
            s.immersed_force_of(&up)
        } else {
            Vec::new()
        };
        for k in 0..outputs.len() {
            let name = outputs.name(k).to_string();
            let out = outputs.at(k);
            if name == WALL_FORCE {
                let w = self.wall.as_ref().expect("declared with a wall");
                out.iter_mut().for_each(|v| *v = 0.0);
                // Zero before the first step (the wall nodes are matched then).
                if let (Some(perm), Some(_)) = (&w.perm, alpha_f) {
                    let (_, f) = s.boundary_nodal_forces(&w.face)?;
                    for (j, &k) in perm.iter().enumerate() {
                        out[3 * j..3 * j + 3].copy_from_slice(&f[k]);
                    }
                }
                continue;
            }
            if IMMERSED_OUTPUTS.contains(&name.as_str()) {
                let vals = if name == "qp_force" { &force } else { &vel };
                if vals.is_empty() {
                    // Zero before the first solve, when the fluid has not yet seen the points.
                    out.iter_mut().for_each(|v| *v = 0.0);
                } else if out.len() != 3 * vals.len() {
                    return Err(format!(
                        "fluid: output `{name}` has {} values for {} immersed points",
                        out.len(),
                        vals.len()
                    )
                    .into());
                } else {
                    // Straight into the shared-memory sample.
                    out.copy_from_slice(vals.as_flattened());
                }
                continue;
            }
            let (t, face) = self
                .traction_faces
                .iter()
                .enumerate()
                .find(|(_, f)| name == format!("{f}_flow_rate") || name == format!("{f}_pressure"))
                .ok_or_else(|| format!("fluid: unknown output `{name}`"))?;
            let q = s.flow_rate_of(face, &up)?;
            out[0] = if name.ends_with("_flow_rate") {
                q
            } else {
                match s.outlet(t) {
                    Outlet::Pressure(p) => p,
                    Outlet::Resistance { p0, r } => p0 + r * q,
                    // P_c at n + αf between the accepted and the advanced state.
                    Outlet::Windkessel(w) => {
                        let pc_n = if alpha_f.is_some() {
                            accepted.windkessel[t]
                        } else {
                            w.pc
                        };
                        w.rp * q + pc_n + af * (w.pc - pc_n)
                    }
                }
            };
        }
        Ok(())
    }
}

impl Subsolver for FluidParticipant {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        let decl = self.setup(cfg)?;
        // A resumed run's files are put back to its checkpoint by `read_checkpoint`.
        if self.params.output_every > 0 && !cfg.resume {
            std::fs::create_dir_all(&self.out_dir)?;
            self.write_results(0.0)?;
        }
        Ok(decl)
    }

    fn check(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        self.setup(cfg)
    }

    fn initial_outputs(&mut self, outputs: &mut Outputs<'_, '_>) -> SolverResult<()> {
        self.write_outputs(None, outputs)
    }

    fn solve(
        &mut self,
        step: &StepInfo,
        iteration: u32,
        inputs: &Inputs<'_>,
        outputs: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        for k in 0..inputs.len() {
            if let Some(i) = inputs.at(k).iter().position(|x| !x.is_finite()) {
                return Err(format!(
                    "fluid: input `{}` holds {} at index {i} at step {}, coupling iteration {iteration}",
                    inputs.name(k),
                    inputs.at(k)[i],
                    step.step
                )
                .into());
            }
        }
        let s = self.solver.as_mut().expect("initialized");
        // Every coupling iteration restarts from the accepted state.
        s.restore(self.accepted.as_ref().expect("initialized"))?;
        for (field, t) in &self.pressure_inputs {
            s.set_pressure(*t, inputs.get(field)?[0]);
        }
        for (tab, t) in &self.pressure_tables {
            s.set_pressure(*t, tab.at(step.t_alpha_f()));
        }
        // Velocity data belong to the new level.
        for v in &self.timed_velocities {
            v.set(s, step.t_end());
        }
        let t_motion = std::time::Instant::now();
        if let Some(w) = self.wall.as_mut() {
            if w.perm.is_none() {
                w.match_reference(inputs.get(WALL_INPUTS[0])?)?;
            }
            let perm = w.perm.as_ref().expect("matched");
            let (d_in, v_in) = (inputs.get(WALL_INPUTS[1])?, inputs.get(WALL_INPUTS[2])?);
            let (mut d, mut v) = (vec![[0.0; 3]; perm.len()], vec![[0.0; 3]; perm.len()]);
            for (j, &k) in perm.iter().enumerate() {
                d[k] = [d_in[3 * j], d_in[3 * j + 1], d_in[3 * j + 2]];
                v[k] = [v_in[3 * j], v_in[3 * j + 1], v_in[3 * j + 2]];
            }
            // The mesh at n + αf and its velocity (the motion problem is linear: the velocity
            // field is the motion of the wall velocity).
            let dm = w.motion.solve(&d)?;
            let vm = w.motion.solve(&v)?;
            let x: Vec<[f64; 3]> = w
                .reference
                .iter()
                .zip(&dm)
                .map(|(x, d)| [x[0] + d[0], x[1] + d[1], x[2] + d[2]])
                .collect();
            let vflat: Vec<f64> = vm.iter().flatten().copied().collect();
            s.set_mesh_motion(&x, &vflat).map_err(|e| {
                format!(
                    "fluid at step {}: mesh motion from the wall: {e}",
                    step.step
                )
            })?;
            // No slip on the moving wall: u_{n+αf} = v, i.e. u_{n+1} = u_n + (v − u_n)/αf.
            let af = step.alpha.alpha_f;
            let un = &self.accepted.as_ref().expect("initialized").up;
            let vals: Vec<[f64; 3]> = w
                .nodes
                .iter()
                .zip(&v)
                .map(|(&a, v)| std::array::from_fn(|c| un[4 * a + c] + (v[c] - un[4 * a + c]) / af))
                .collect();
            s.set_velocity_values(&w.nodes, &vals)?;
        }
        let motion_seconds = t_motion.elapsed().as_secs_f64();
        if let Some(spec) = &self.params.immersed {
            let w = inputs.get("qp_weight")?.to_vec();
            let np = w.len();
            let vec3 = |f: &str| -> SolverResult<Vec<[f64; 3]>> {
                let v = inputs.get(f)?;
                if v.len() != 3 * np {
                    return Err(format!(
                        "fluid at step {}: `{f}` has {} values, not 3 per point of `qp_weight` ({np})",
                        step.step,
                        v.len()
                    )
                    .into());
                }
                Ok(v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
            };
            let pts = Immersed {
                x: vec3("qp_position")?,
                u: vec3("qp_velocity")?,
                n: vec3("qp_normal")?,
                w,
                lambda: match &spec.multiplier {
                    Some(m) => inputs.get(m)?.to_vec(),
                    None => vec![0.0; np],
                },
                beta_nor: spec.beta_nor,
                beta_tan: spec.beta_tan,
            };
            // A window's later iterations keep its first iteration's cut elements.
            s.hold_cut_elements(iteration > 1);
            let t_locate = std::time::Instant::now();
            self.outside = s.set_immersed(pts, spec.allow_outside).map_err(|e| {
                format!(
                    "fluid at step {} (t = {:.6e} s), coupling iteration {iteration}: {e}",
                    step.step, step.t
                )
            })?;
            self.window_seconds[3] += t_locate.elapsed().as_secs_f64();
        }
        let a = step.alpha;
        if iteration <= 1 {
            self.window_halvings = 0;
        }
        let newton = NewtonParams {
            substeps: self.params.substeps,
            halvings: self.window_halvings,
            rtol: self.params.newton_rtol,
            ..NewtonParams::default()
        };
        // The window's first iteration has no warm start (accept and reject drop it).
        let warm_scale = match self.warm.take() {
            Some(w) => {
                let scale = w.scale;
                s.warm_start(w)?;
                Some(scale)
            }
            None => None,
        };
        let info = s.step(step.dt, a, &newton).map_err(|e| {
            format!(
                "fluid at step {} (t = {:.6e} s), coupling iteration {iteration}: {e}",
                step.step, step.t
            )
        })?;
        self.window_newton += info.iterations;
        self.window_seconds[0] += info.assembly_seconds;
        self.window_seconds[1] += info.solve_seconds;
        self.window_seconds[2] += motion_seconds;
        if self.params.warm_start {
            self.warm = Some(WarmStart {
                x: s.state().to_vec(),
                scale: warm_scale.unwrap_or(info.residuals.first().copied().unwrap_or(0.0)),
            });
        }
        self.last_newton = info.iterations;
        self.last_substeps = info.substeps;
        self.window_halvings = self.window_halvings.max(info.halvings());
        if info.substeps > 0 {
            eprintln!(
                "fluid: step {} (t = {:.6e} s, Δt {:e} s), coupling iteration {iteration}: taken in {} sub-steps",
                step.step, step.t, step.dt, info.substeps
            );
        }
        self.write_outputs(Some(a.alpha_f), outputs)
    }

    fn accept(&mut self, step: &StepInfo) -> SolverResult<Vec<Quantity>> {
        self.t_accepted = step.t_end();
        let s = self.solver.as_ref().expect("initialized");
        // With a moving wall: the outward flow through it and through every face at n + αf,
        // the level of the mesh and of the no-slip datum.
        let mut balance = Vec::new();
        let (af, am) = (step.alpha.alpha_f, step.alpha.alpha_m);
        let prev = self.accepted.as_ref().expect("initialized");
        let now = s.save();
        // Velocity at n + αf and pressure at n + 1 (the residual's levels), u̇ at n + αm.
        let up: Vec<f64> = prev
            .up
            .iter()
            .zip(&now.up)
            .enumerate()
            .map(|(i, (a, b))| if i % 4 == 3 { *b } else { a + af * (b - a) })
            .collect();
        let acc: Vec<f64> = prev
            .acc
            .iter()
            .zip(&now.acc)
            .map(|(a, b)| a + am * (b - a))
            .collect();
        // The energy budget: the kinetic energy at n + 1; at n + αf the rates of viscous and
        // stabilization dissipation, of the work of the applied pressures on the traction
        // faces (−Σ p Q, Q outward), of the kinetic energy carried out through them and of
        // what the immersed terms take out of fluid and shell.
        let (kinetic, viscous) = s.energy_of(&now.up, &up)?;
        let stabilization = s.stabilization_dissipation_of(&up, Some(&acc), Some(step.dt))?;
        let (mut power, mut carried) = (0.0, 0.0);
        for (k, face) in self.traction_faces.iter().enumerate() {
            power -= s.applied_pressure(k) * s.flow_rate_of(face, &up)?;
            carried += s.kinetic_flux_of(face, &up)?;
        }
        for (name, value) in [
            ("kinetic_energy", kinetic),
            ("viscous_dissipation", viscous),
            ("stabilization_dissipation", stabilization),
            ("boundary_power", power),
            ("kinetic_outflow", carried),
        ] {
            balance.push(Quantity {
                name: name.into(),
                value,
            });
        }
        if self.params.immersed.is_some() {
            balance.push(Quantity {
                name: "immersed_dissipation".into(),
                value: s.immersed_dissipation_of(&up),
            });
        }
        if let Some(w) = &self.wall {
            let q_wall = s.flow_rate_of(&w.face, &up)?;
            let mut q_net = q_wall;
            for face in &self.traction_faces {
                q_net += s.flow_rate_of(face, &up)?;
            }
            balance.push(Quantity {
                name: "wall_flow_rate".into(),
                value: q_wall,
            });
            balance.push(Quantity {
                name: "net_outward_flow".into(),
                value: q_net,
            });
        }
        self.accepted = Some(now);
        self.warm = None;
        let mut q: Vec<Quantity> = [
            ("fluid_newton_iterations", self.last_newton as f64),
            ("fluid_newton_per_window", self.window_newton as f64),
            ("fluid_assembly_seconds", self.window_seconds[0]),
            ("fluid_linear_seconds", self.window_seconds[1]),
            ("fluid_mesh_motion_seconds", self.window_seconds[2]),
            ("fluid_substeps", self.last_substeps as f64),
        ]
        .into_iter()
        .chain(
            self.params
                .immersed
                .is_some()
                .then_some([
                    ("fluid_locate_seconds", self.window_seconds[3]),
                    ("immersed_outside", self.outside as f64),
                ])
                .into_iter()
                .flatten(),
        )
        .map(|(name, value)| Quantity {
            name: name.into(),
            value,
        })
        .collect();
        self.window_newton = 0;
        self.window_seconds = [0.0; 4];
        q.append(&mut balance);
        for (k, face) in self.traction_faces.iter().enumerate() {
            q.push(Quantity {
                name: format!("{face}_flow_rate"),
                value: s.flow_rate(face)?,
            });
            q.push(Quantity {
                name: format!("{face}_pressure"),
                value: s.applied_pressure(k),
            });
        }
        for (name, row) in &self.probes {
            q.push(Quantity {
                name: format!("{name}_pressure"),
                value: row.interpolate(s.state(), 4, 3),
            });
            for (c, axis) in ["x", "y", "z"].iter().enumerate() {
                q.push(Quantity {
                    name: format!("{name}_velocity_{axis}"),
                    value: row.interpolate(s.state(), 4, c),
                });
            }
        }
        for (name, sampler, _) in &self.planes {
            q.push(Quantity {
                name: format!("{name}_flow_rate"),
                value: sampler.flow_rate(s.state()),
            });
        }
        if let Some(g) = &self.params.gorlin {
            q.extend(gorlin::quantities(s, &self.probes, g)?);
        }
        if self.params.output_every > 0 && (step.step + 1).is_multiple_of(self.params.output_every)
        {
            self.write_results(step.t_end())?;
        }
        Ok(q)
    }

    fn reject(&mut self, _step: &StepInfo) -> SolverResult<()> {
        self.warm = None;
        self.window_newton = 0;
        self.window_seconds = [0.0; 4];
        let st = self.accepted.as_ref().expect("initialized");
        self.solver.as_mut().expect("initialized").restore(st)?;
        Ok(())
    }

    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        // The kept ILU factors and the point location hints change the iterates in the last
        // bits: dropped at every checkpoint, resumed or not.
        self.solver().drop_caches();
        let st = self.accepted.as_ref().expect("initialized");
        Ok(bincode::serde::encode_to_vec(
            (st, self.t_accepted),
            bincode::config::standard(),
        )?)
    }

    fn read_checkpoint(&mut self, bytes: &[u8]) -> SolverResult<()> {
        let ((st, t), _): ((FluidState, f64), usize) =
            bincode::serde::decode_from_slice(bytes, bincode::config::standard())
                .map_err(|e| format!("fluid checkpoint: {e}"))?;
        self.solver().restore(&st)?;
        self.solver().drop_caches();
        self.accepted = Some(st);
        self.warm = None;
        self.t_accepted = t;
        if self.params.output_every > 0 {
            self.reopen_results(t)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Newton tolerance outside (0, 1) is refused at the check, naming the parameter.
    #[test]
    fn a_newton_tolerance_outside_the_unit_interval_is_refused() {
        for (rtol, ok) in [
            ("1e-6", true),
            ("0.0", false),
            ("1.0", false),
            ("nan", false),
        ] {
            let cfg = Configure {
                participant: "fluid".into(),
                kind: "solver".into(),
                params_toml: format!(
                    "newton_rtol = {rtol}\noutput_every = 0\n\
                     mesh = {{ box = {{ lo = [0, 0, 0], hi = [1, 1, 1], elements = [1, 1, 1], degree = 2 }} }}"
                ),
                case_dir: ".".into(),
                out_dir: std::env::temp_dir().to_string_lossy().into_owned(),
                inputs: vec![],
                outputs: vec![],
                dt: 1e-3,
                steps: 1,
                alpha: protocol::message::GenAlpha::from_rho_inf(0.5),
                multiplier: None,
                resume: false,
            };
            let r = FluidParticipant::new(&cfg).unwrap().check(&cfg);
            match (r, ok) {
                (Ok(_), true) => {}
                (Err(e), false) => {
                    let e = e.to_string();
                    assert!(e.contains("newton_rtol") && e.contains("(0, 1)"), "{e}");
                }
                (r, _) => panic!(
                    "newton_rtol = {rtol}: {:?}",
                    r.map(|_| ()).map_err(|e| e.to_string())
                ),
            }
        }
    }
}
