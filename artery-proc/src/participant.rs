//! The artery behind the [`Subsolver`] trait (kind `solver`).
//!
//! ```toml
//! [[participant]]
//! name = "artery"
//! role = "artery"
//! reads = ["pressure"]                 # and/or "lumen_force"
//! writes = ["lumen_displacement"]      # and/or "lumen_velocity", "lumen_stretch"
//! [participant.params]
//! youngs_modulus = 1e7                 # dyn/cm²
//! poisson_ratio = 0.45
//! density = 1.0                        # g/cm³
//! damping = 1e4                        # C_damp, 1/s
//! lumen = "inner"                      # the face the fluid loads
//! output_every = 10                    # steps between XDMF outputs (0: none)
//! # prestress = "prestress.h5"         # S₀ from `valsalva prestress CASE --pressure 100 --out …`
//! # attachment = [[x, y, z], …]        # leaflet attachment points inside the wall, cm (or
//! #                                      # the input attachment_reference, within
//! # attachment_reach = 0.05             # this distance of the wall, cm)
//! # [[participant.params.probe]]       # a named point of the wall, recorded every step:
//! # name = "mid"                        # <name>_displacement_x|y|z and <name>_radial
//! # x = [0.0, 0.5, 2.5]                 # (the displacement along (x, y)/|(x, y)|), cm
//! # rigid = false                      # true: held at the reference, no solve (a rigid wall)
//! # warm_start = true                  # Newton from the last coupling iterate (default)
//! [participant.params.mesh]            # a ring tube …
//! inner_radius = 1.0
//! outer_radius = 1.25
//! length = 5.0
//! elements = [2, 4, 10]                # radial, around per quarter, axial
//! # file = "geometry.json"             # … or a volume of a geometry file (iga::io)
//! # volume = "wall"
//! # refine = { degree = 2, parts = [1, 2, 2] }
//! [[participant.params.constraint]]
//! kind = "sliding"                     # clamped | sliding | pinned | symmetry | displacement
//! face = "inlet"
//! ```
//! Inputs: `pressure` (one value, a uniform follower pressure on the lumen face, dyn/cm²),
//! `lumen_force` (consistent nodal forces on the lumen nodes, 3 per node, dyn) and, with
//! `attachment = [[x, y, z], …]` points inside the wall, `attachment_force` (penalty reactions
//! of the leaflets there, 3 per point, dyn). Outputs also `attachment_displacement`. Instead of
//! typed points it may read `attachment_reference` (the shell's: the points' reference
//! positions, 3 each): the points are then the shell's, located in the wall on the first input
//! (a point outside the wall within `attachment_reach`, 0.05 cm by default, of one inside is
//! held to that one's material point and counted as `attachment_outside` per step; farther is
//! an error naming it), and `attachment_displacement` and
//! `attachment_force` take their length from it, so a case built from a `[design]` names no
//! point. Before that first input `attachment_displacement` is zero (the wall's state at t = 0).
//! Outputs at
//! n+αf: `lumen_displacement`, `lumen_velocity` (3 per lumen node), `lumen_reference` (the
//! lumen nodes' reference positions, constant: how a conforming fluid matches its wall
//! nodes to these), `lumen_stretch` (mean
//! of |x|/|X| over the lumen control points, distances from the z axis: the circumferential
//! stretch of a tube, exact for an axisymmetric state). Results: `artery.h5`/`artery.xdmf` with
//! displacement, velocity, von Mises and principal Cauchy stresses (quadrature-point values
//! lumped onto the control points, then sampled).
//!
//! `valsalva check` runs `artery-proc check` (see [`protocol::process`]): the mesh, the named
//! faces of the constraints and the lumen, E and ν, the prestress file and the attachment
//! points are checked, and a bad one is refused with its field named (`constraint[1].face`,
//! `attachment[3]`, `mesh.volume`, …) before any run starts.

use std::path::PathBuf;

use iga::multipatch::Multipatch;
use iga::output::{Tessellation, XdmfWriter};
use protocol::message::{Configure, FieldDecl, Quantity, StepInfo};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};
use serde::Deserialize;

use crate::ArteryError;
use crate::material::{NeoHookean, principal, von_mises};
use crate::prestress::read_prestress;
use crate::wall::{Attachment, Constraint, Loads, NewtonParams, State, Wall, predict};
use iga::multipatch::ring_tube_mesh as tube;

/// The participant's parameters.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// E, dyn/cm².
    pub youngs_modulus: f64,
    /// ν.
    pub poisson_ratio: f64,
    /// ρ_s, g/cm³.
    #[serde(default = "one")]
    pub density: f64,
    /// C_damp, 1/s.
    #[serde(default = "default_damping")]
    pub damping: f64,
    /// The face the fluid loads.
    #[serde(default = "default_lumen")]
    pub lumen: String,
    /// Steps between outputs.
    #[serde(default = "ten")]
    pub output_every: u64,
    /// S₀ file (relative to the case directory).
    pub prestress: Option<PathBuf>,
    /// The mesh.
    pub mesh: MeshParams,
    /// Constraints.
    #[serde(default)]
    pub constraint: Vec<ConstraintSpec>,
    /// Leaflet attachment points inside the wall (reference coordinates, cm).
    #[serde(default)]
    pub attachment: Vec<[f64; 3]>,
    /// How far (cm) a point of the shell's `attachment_reference` may lie outside the wall: it
    /// is then held to the nearest point inside (where the wall is thinner than the leaflets'
    /// extension); farther is an error.
    #[serde(default = "default_reach")]
    pub attachment_reach: f64,
    /// Named points of the wall whose displacement is recorded every accepted step.
    #[serde(default)]
    pub probe: Vec<ProbeSpec>,
    /// Hold the wall in its reference configuration: no solve, zero displacement and
    /// velocity written (the rigid-wall flow of `valsalva prestress --from-fluid`).
    #[serde(default)]
    pub rigid: bool,
    /// Start each coupling iteration's Newton solve after a window's first from the previous
    /// iteration's displacement instead of the predictor (the step still starts from the
    /// accepted state; at least one correction is made). Default true.
    #[serde(default = "yes")]
    pub warm_start: bool,
}

/// A named point of the wall (reference coordinates).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// The name (quantities `<name>_displacement_x|y|z`, `<name>_radial`).
    pub name: String,
    /// Reference position, cm.
    pub x: [f64; 3],
}

fn one() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}
fn default_damping() -> f64 {
    1e4
}
fn default_reach() -> f64 {
    0.05
}

fn default_lumen() -> String {
    "inner".into()
}
fn ten() -> u64 {
    10
}

/// The wall mesh: a ring tube built here, or a named volume of a geometry file
/// ([`iga::io`]), optionally refined.
///
/// ```toml
/// [participant.params.mesh]            # a ring tube
/// inner_radius = 1.0
/// outer_radius = 1.25
/// length = 0.5
/// elements = [2, 3, 1]                 # radial, around (per quarter), axial
///
/// [participant.params.mesh]            # or: a geometry file (e.g. from `valsalva design`)
/// file = "design/geometry.json"
/// volume = "wall"
/// refine = { degree = 2, parts = [1, 2, 2] }
/// ```
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshParams {
    /// a, cm.
    pub inner_radius: Option<f64>,
    /// b, cm.
    pub outer_radius: Option<f64>,
    /// Length, cm.
    pub length: Option<f64>,
    /// Elements radial, around (per quarter), axial.
    pub elements: Option<[usize; 3]>,
    /// Geometry file (relative to the case directory).
    pub file: Option<PathBuf>,
    /// The volume of the file (default `wall`).
    pub volume: Option<String>,
    /// Refinement of every patch of the file's volume.
    pub refine: Option<iga::io::Refine>,
}

impl MeshParams {
    /// The mesh (files relative to `case_dir`).
    ///
    /// # Errors
    /// Missing or contradictory fields, a bad file, naming the field.
    pub fn build(&self, case_dir: &std::path::Path) -> Result<Multipatch, ArteryError> {
        if let Some(file) = &self.file {
            if self.inner_radius.is_some()
                || self.outer_radius.is_some()
                || self.length.is_some()
                || self.elements.is_some()
            {
                return Err(ArteryError::param(
                    "mesh",
                    "give either `file` or the tube's inner_radius, outer_radius, length, elements"
                        .into(),
                ));
            }
            let name = self.volume.as_deref().unwrap_or("wall");
            let mp = iga::io::read_volume(&case_dir.join(file), name, self.refine)
                .map_err(|(f, e)| ArteryError::param(&format!("mesh.{f}"), e))?;
            return Ok(mp);
        }
        if self.volume.is_some() || self.refine.is_some() {
            return Err(ArteryError::param(
                "mesh",
                "`volume` and `refine` need `file`".into(),
            ));
        }
        let need = |v: Option<f64>, f: &str| {
            v.ok_or_else(|| {
                ArteryError::param(&format!("mesh.{f}"), "missing (or give `file`)".into())
            })
        };
        let (a, b, l) = (
            need(self.inner_radius, "inner_radius")?,
            need(self.outer_radius, "outer_radius")?,
            need(self.length, "length")?,
        );
        let e = self.elements.ok_or_else(|| {
            ArteryError::param("mesh.elements", "missing (or give `file`)".into())
        })?;
        if !(a > 0.0 && b > a && l > 0.0) {
            return Err(ArteryError::param(
                "mesh",
                format!("need 0 < inner_radius < outer_radius and length > 0, got {a}, {b}, {l}"),
            ));
        }
        if e.contains(&0) {
            return Err(ArteryError::param(
                "mesh.elements",
                "every count must be ≥ 1".into(),
            ));
        }
        Ok(tube(a, b, l, e[0], e[1], e[2]))
    }
}

/// One constraint of the case.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// clamped | sliding | pinned | symmetry | displacement.
    pub kind: String,
    /// Face (all but symmetry).
    pub face: Option<String>,
    /// Axis (symmetry).
    pub axis: Option<usize>,
    /// Plane position (symmetry).
    #[serde(default)]
    pub at: f64,
    /// Displacement (displacement).
    pub value: Option<[f64; 3]>,
}

impl ConstraintSpec {
    fn to_constraint(&self, k: usize) -> Result<Constraint, ArteryError> {
        let field = format!("constraint[{k}]");
        let face = || {
            self.face.clone().ok_or_else(|| {
                ArteryError::param(
                    &format!("{field}.face"),
                    format!("needed for kind `{}`", self.kind),
                )
            })
        };
        Ok(match self.kind.as_str() {
            "clamped" => Constraint::Clamped(face()?),
            "sliding" => Constraint::Sliding(face()?),
            "pinned" => Constraint::Pinned(face()?),
            "displacement" => Constraint::Displacement(
                face()?,
                self.value.ok_or_else(|| {
                    ArteryError::param(
                        &format!("{field}.value"),
                        "needed for kind `displacement`".into(),
                    )
                })?,
            ),
            "symmetry" => Constraint::Symmetry {
                axis: self.axis.ok_or_else(|| {
                    ArteryError::param(
                        &format!("{field}.axis"),
                        "needed for kind `symmetry`".into(),
                    )
                })?,
                at: self.at,
            },
            other => {
                return Err(ArteryError::param(
                    &format!("{field}.kind"),
                    format!(
                        "`{other}`: expected clamped, sliding, pinned, symmetry or displacement"
                    ),
                ));
            }
        })
    }
}

/// Builds the wall of `params` (relative files against `case_dir`).
///
/// # Errors
/// Bad parameters, naming the field.
pub fn build_wall(params: &Params, case_dir: &std::path::Path) -> Result<Wall, ArteryError> {
    let mesh = params.mesh.build(case_dir)?;
    let material = NeoHookean::from_young_poisson(params.youngs_modulus, params.poisson_ratio)?;
    let constraints = params
        .constraint
        .iter()
        .enumerate()
        .map(|(k, c)| c.to_constraint(k))
        .collect::<Result<Vec<_>, _>>()?;
    for (k, c) in params.constraint.iter().enumerate() {
        if let Some(face) = &c.face {
            mesh.boundary(face)
                .map_err(|e| ArteryError::param(&format!("constraint[{k}].face"), e.to_string()))?;
        }
    }
    let mut wall = Wall::new(mesh, material, params.density, params.damping, &constraints)?;
    wall.mesh()
        .boundary(&params.lumen)
        .map_err(|e| ArteryError::param("lumen", e.to_string()))?;
    if let Some(p) = &params.prestress {
        let path = case_dir.join(p);
        let s0 = read_prestress(&path, wall.num_points(), wall.num_elements())?;
        wall.set_prestress(s0)?;
    }
    Ok(wall)
}

/// The artery participant.
pub struct ArteryParticipant {
    params: Params,
    wall: Option<Wall>,
    lumen_nodes: Vec<usize>,
    state: State,
    next: State,
    out_dir: PathBuf,
    writer: Option<(Tessellation, XdmfWriter)>,
    last_info: usize,
    /// Whether `next` holds an iterate of the current window (the next iteration's warm
    /// start); dropped by accept and reject.
    iterate: bool,
    /// The end time of the last accepted step (a checkpoint's time).
    t_accepted: f64,
    attachment: Option<Attachment>,
    /// Points of `attachment_reference` outside the wall, held to their nearest inside.
    attachment_outside: usize,
    /// The probes, located once.
    probes: Option<Attachment>,
}

impl ArteryParticipant {
    /// From the participant's configuration.
    ///
    /// # Errors
    /// Bad parameters (the field is named).
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let params: Params = toml::from_str(&cfg.params_toml)
            .map_err(|e| format!("artery parameters: {}", e.message()))?;
        Ok(Self {
            params,
            wall: None,
            lumen_nodes: Vec::new(),
            state: State::zeros(0),
            next: State::zeros(0),
            out_dir: PathBuf::from(&cfg.out_dir),
            writer: None,
            last_info: 0,
            iterate: false,
            t_accepted: 0.0,
            attachment: None,
            attachment_outside: 0,
            probes: None,
        })
    }

    fn wall(&mut self) -> &mut Wall {
        self.wall.as_mut().expect("initialized")
    }

    fn write_outputs(
        &self,
        st: &State,
        prev: Option<&State>,
        alpha_f: f64,
        outputs: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let lerp = |a: &[f64], b: Option<&[f64]>, i: usize| match b {
            Some(p) => p[i] + alpha_f * (a[i] - p[i]),
            None => a[i],
        };
        let wall = self.wall.as_ref().expect("initialized");
        let (pts, _) = wall.mesh().global_points();
        for k in 0..outputs.len() {
            let name = outputs.name(k).to_string();
            let out = outputs.at(k);
            match name.as_str() {
                "lumen_displacement" | "lumen_velocity" => {
                    let f: &[f64] = if name == "lumen_displacement" {
                        &st.u
                    } else {
                        &st.v
                    };
                    let pf = prev.map(|p| {
                        if name == "lumen_displacement" {
                            &p.u[..]
                        } else {
                            &p.v[..]
                        }
                    });
                    for (j, &g) in self.lumen_nodes.iter().enumerate() {
                        for c in 0..3 {
                            out[3 * j + c] = lerp(f, pf, 3 * g + c);
                        }
                    }
                }
                "lumen_reference" => {
                    for (j, &g) in self.lumen_nodes.iter().enumerate() {
                        out[3 * j..3 * j + 3].copy_from_slice(&pts[g]);
                    }
                }
                "lumen_stretch" => {
                    let mut s = 0.0;
                    for &g in &self.lumen_nodes {
                        let x = pts[g][0] + lerp(&st.u, prev.map(|p| &p.u[..]), 3 * g);
                        let y = pts[g][1] + lerp(&st.u, prev.map(|p| &p.u[..]), 3 * g + 1);
                        s += x.hypot(y) / pts[g][0].hypot(pts[g][1]);
                    }
                    out[0] = s / self.lumen_nodes.len() as f64;
                }
                "attachment_displacement" => {
                    let Some(att) = self.attachment.as_ref() else {
                        // The shell's points not yet received: the state at t = 0.
                        if st.u.iter().any(|&x| x != 0.0) {
                            return Err("artery: `attachment_displacement` asked of a displaced wall before `attachment_reference` arrived".into());
                        }
                        out.fill(0.0);
                        continue;
                    };
                    let mut cur = vec![0.0; out.len()];
                    att.displacement(&st.u, &mut cur);
                    match prev {
                        Some(p) => {
                            let mut old = vec![0.0; out.len()];
                            att.displacement(&p.u, &mut old);
                            for i in 0..out.len() {
                                out[i] = old[i] + alpha_f * (cur[i] - old[i]);
                            }
                        }
                        None => out.copy_from_slice(&cur),
                    }
                }
                other => return Err(format!("artery: unknown output `{other}`").into()),
            }
        }
        Ok(())
    }

    fn write_results(&mut self, t: f64) -> Result<(), ArteryError> {
        let wall = self.wall.as_ref().expect("initialized");
        if self.writer.is_none() {
            let (tess, geom) = tessellation(wall);
            let w = XdmfWriter::create(&self.out_dir, "artery", &tess, &geom)?;
            self.writer = Some((tess, w));
        }
        let (pts, _) = wall.mesh().global_points();
        let moved: Vec<f64> = pts
            .iter()
            .flatten()
            .zip(&self.state.u)
            .map(|(x, d)| x + d)
            .collect();
        let (vm, pr) = lumped_stresses(wall, &self.state.u)?;
        let (tess, w) = self.writer.as_mut().expect("created");
        let mut geom = Vec::new();
        tess.sample(&moved, 3, &mut geom);
        let (mut d, mut v, mut s1, mut s3) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        tess.sample(&self.state.u, 3, &mut d);
        tess.sample(&self.state.v, 3, &mut v);
        tess.sample(&vm, 1, &mut s1);
        tess.sample(&pr, 3, &mut s3);
        w.write_step(
            t,
            Some(&geom),
            &[
                ("displacement", 3, &d),
                ("velocity", 3, &v),
                ("von_mises", 1, &s1),
                ("principal_stress", 3, &s3),
            ],
        )?;
        Ok(())
    }
}

/// Von Mises and principal Cauchy stresses at the quadrature points, lumped onto the control
/// points: c_a = Σ_q Rₐ w_q σ_q / Σ_q Rₐ w_q.
///
/// # Errors
/// An inverted element.
pub fn lumped_stresses(wall: &Wall, u: &[f64]) -> Result<(Vec<f64>, Vec<f64>), ArteryError> {
    let n = wall.mesh().num_global();
    let (mut vm, mut pr, mut wsum) = (vec![0.0; n], vec![0.0; 3 * n], vec![0.0; n]);
    let mat = wall.material();
    let s0 = wall.prestress();
    wall.for_each_point(u, |node_vals, nodes, w, f, q| {
        let sigma = mat.cauchy(f, &s0[q]);
        let v = von_mises(&sigma);
        let p = principal(&sigma);
        for (r, &g) in node_vals.iter().zip(nodes) {
            wsum[g] += r * w;
            vm[g] += r * w * v;
            for c in 0..3 {
                pr[3 * g + c] += r * w * p[c];
            }
        }
    })?;
    for g in 0..n {
        if wsum[g] > 0.0 {
            vm[g] /= wsum[g];
            for c in 0..3 {
                pr[3 * g + c] /= wsum[g];
            }
        }
    }
    Ok((vm, pr))
}

/// The shell's attachment points (reference positions, 3 each), read instead of typed points.
const ATTACHMENT_REFERENCE: &str = "attachment_reference";

impl ArteryParticipant {
    /// Locates the shell's attachment points in the wall (first input of
    /// `attachment_reference`), checking that `attachment_force` has their length.
    fn locate_shared_attachment(
        &mut self,
        reference: &[f64],
        inputs: &Inputs<'_>,
    ) -> SolverResult<Attachment> {
        if reference.is_empty() || !reference.len().is_multiple_of(3) {
            return Err(format!(
                "artery: `attachment_reference` holds {} values, not a positive multiple of 3",
                reference.len()
            )
            .into());
        }
        let nf = inputs.get("attachment_force")?.len();
        if nf != reference.len() {
            return Err(format!(
                "artery: `attachment_force` holds {nf} values for the {} points of `attachment_reference`",
                reference.len() / 3
            )
            .into());
        }
        let points: Vec<[f64; 3]> = reference
            .chunks_exact(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        let (att, moved) = self
            .wall
            .as_ref()
            .expect("initialized")
            .locate_points_within(&points, ATTACHMENT_REFERENCE, self.params.attachment_reach)
            .map_err(|e| format!("artery: the shell's attachment points: {e}"))?;
        self.attachment_outside = moved;
        Ok(att)
    }

    /// Builds the wall and declares the fields (no output written).
    fn setup(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        let wall = build_wall(&self.params, std::path::Path::new(&cfg.case_dir))?;
        self.lumen_nodes = wall.mesh().boundary_nodes(&self.params.lumen)?;
        if !self.params.attachment.is_empty() {
            self.attachment = Some(wall.attach(&self.params.attachment)?);
        }
        if !self.params.probe.is_empty() {
            let x: Vec<[f64; 3]> = self.params.probe.iter().map(|p| p.x).collect();
            self.probes = Some(wall.locate_points(&x, "probe")?);
        }
        let na = 3 * self.params.attachment.len();
        let shared = cfg.inputs.iter().any(|i| i == ATTACHMENT_REFERENCE);
        if shared && na > 0 {
            return Err(
                "artery: `attachment` points and the input `attachment_reference` both name the attachment: keep one"
                    .into(),
            );
        }
        if shared
            && !(cfg.inputs.iter().any(|i| i == "attachment_force")
                && cfg.outputs.iter().any(|o| o == "attachment_displacement"))
        {
            return Err("artery: with `attachment_reference` it reads `attachment_force` and writes `attachment_displacement` (add them)".into());
        }
        let n = wall.num_dofs();
        self.state = State::zeros(n);
        self.next = State::zeros(n);
        self.wall = Some(wall);
        let nl = 3 * self.lumen_nodes.len();
        let mut decl = Vec::new();
        for name in &cfg.inputs {
            let len = match name.as_str() {
                "pressure" => 1,
                "lumen_force" => nl,
                "attachment_force" if na > 0 => na,
                "attachment_force" | ATTACHMENT_REFERENCE if shared => {
                    decl.push(FieldDecl::any(name.clone()));
                    continue;
                }
                other => {
                    return Err(format!(
                        "artery: input `{other}` is not one it reads (pressure, lumen_force, \
                         attachment_force with `attachment` points or `attachment_reference`, \
                         attachment_reference)"
                    )
                    .into());
                }
            };
            decl.push(FieldDecl::fixed(name.clone(), len));
        }
        for name in &cfg.outputs {
            let len = match name.as_str() {
                "lumen_displacement" | "lumen_velocity" | "lumen_reference" => nl,
                "lumen_stretch" => 1,
                "attachment_displacement" if na > 0 => na,
                "attachment_displacement" if shared => {
                    decl.push(FieldDecl::follows(name.clone(), ATTACHMENT_REFERENCE, 1));
                    continue;
                }
                other => {
                    return Err(format!(
                        "artery: output `{other}` is not one it writes (lumen_displacement, lumen_velocity, lumen_reference, lumen_stretch)"
                    )
                    .into());
                }
            };
            decl.push(FieldDecl {
                name: name.clone(),
                len: Some(len),
                follows: None,
            });
        }
        Ok(decl)
    }
}

/// The sample points of `artery.h5` (2 per element edge) and their reference positions.
fn tessellation(wall: &Wall) -> (Tessellation, Vec<f64>) {
    Tessellation::volume_with_geometry(wall.mesh(), 2)
}

impl Subsolver for ArteryParticipant {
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
        let st = self.state.clone();
        self.write_outputs(&st, None, 1.0, outputs)
    }

    fn predict(&mut self, step: &StepInfo) -> SolverResult<()> {
        self.next = predict(&self.state, step.dt, step.alpha);
        Ok(())
    }

    fn solve(
        &mut self,
        step: &StepInfo,
        iteration: u32,
        inputs: &Inputs<'_>,
        outputs: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let mut loads = Loads::default();
        let n = self.state.u.len();
        let lumen = self.params.lumen.clone();
        let mut nodal = None;
        for k in 0..inputs.len() {
            let data = inputs.at(k);
            if data.iter().any(|x| !x.is_finite()) {
                return Err(format!(
                    "artery: input {k} holds a non-finite value at step {}",
                    step.step
                )
                .into());
            }
        }
        if self.attachment.is_none()
            && let Ok(r) = inputs.get(ATTACHMENT_REFERENCE)
        {
            self.attachment = Some(self.locate_shared_attachment(r, inputs)?);
        }
        if let Ok(p) = inputs.get("pressure") {
            loads.pressure.push((lumen, p[0]));
        }
        if let Ok(f) = inputs.get("lumen_force") {
            let mut full = vec![0.0; n];
            for (j, &g) in self.lumen_nodes.iter().enumerate() {
                for c in 0..3 {
                    full[3 * g + c] = f[3 * j + c];
                }
            }
            nodal = Some(full);
        }
        if let (Ok(f), Some(att)) = (inputs.get("attachment_force"), &self.attachment) {
            let full = nodal.get_or_insert_with(|| vec![0.0; n]);
            att.add_forces(f, full);
        }
        loads.nodal = nodal;
        if self.params.rigid {
            self.last_info = 0;
            self.next = self.state.clone();
            let st = self.state.clone();
            return self.write_outputs(&st, Some(&st), step.alpha.alpha_f, outputs);
        }
        // Every coupling iteration restarts from the accepted state; Newton starts from the
        // prediction, or from the last iterate (warm), so outputs depend on inputs only (to
        // the tolerance).
        let mut next = predict(&self.state, step.dt, step.alpha);
        let mut newton = NewtonParams::default();
        if self.params.warm_start && self.iterate {
            next.u.copy_from_slice(&self.next.u);
            newton.min_iterations = 1;
        }
        self.iterate = false;
        let prev = self.state.clone();
        let info = self
            .wall()
            .step(&prev, &mut next, step.dt, step.alpha, &loads, &newton)
            .map_err(|e| {
                format!(
                    "artery at step {} (t = {:.6e} s), coupling iteration {iteration}: {e}",
                    step.step, step.t
                )
            })?;
        self.last_info = info.residuals.len();
        self.next = next;
        self.iterate = true;
        let nx = self.next.clone();
        self.write_outputs(&nx, Some(&prev), step.alpha.alpha_f, outputs)
    }

    fn reject(&mut self, _step: &StepInfo) -> SolverResult<()> {
        self.iterate = false;
        Ok(())
    }

    fn accept(&mut self, step: &StepInfo) -> SolverResult<Vec<Quantity>> {
        self.t_accepted = step.t_end();
        self.iterate = false;
        self.state = self.next.clone();
        if self.params.output_every > 0 && (step.step + 1).is_multiple_of(self.params.output_every)
        {
            self.write_results(step.t_end())?;
        }
        let max = self
            .state
            .u
            .chunks(3)
            .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
            .fold(0.0, f64::max);
        let mut q = vec![
            Quantity {
                name: "artery_max_displacement".into(),
                value: max,
            },
            Quantity {
                name: "artery_newton_iterations".into(),
                value: self.last_info as f64,
            },
        ];
        if self.attachment.is_some() {
            q.push(Quantity {
                name: "attachment_outside".into(),
                value: self.attachment_outside as f64,
            });
        }
        if let Some(probes) = &self.probes {
            let mut d = vec![0.0; 3 * probes.len()];
            probes.displacement(&self.state.u, &mut d);
            for (p, u) in self.params.probe.iter().zip(d.chunks(3)) {
                for (c, axis) in ["x", "y", "z"].iter().enumerate() {
                    q.push(Quantity {
                        name: format!("{}_displacement_{axis}", p.name),
                        value: u[c],
                    });
                }
                let r = p.x[0].hypot(p.x[1]);
                let radial = if r > 0.0 {
                    (u[0] * p.x[0] + u[1] * p.x[1]) / r
                } else {
                    0.0
                };
                q.push(Quantity {
                    name: format!("{}_radial", p.name),
                    value: radial,
                });
            }
        }
        Ok(q)
    }

    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        // The kept (stale) Cholesky factor changes the iterates in the last bits: dropped
        // at every checkpoint, resumed or not.
        self.wall.as_mut().expect("initialized").drop_caches();
        Ok(protocol::message::encode(&(&self.state, self.t_accepted)))
    }

    fn read_checkpoint(&mut self, bytes: &[u8]) -> SolverResult<()> {
        let (st, t): (State, f64) =
            protocol::message::decode(bytes).map_err(|e| format!("artery checkpoint: {e}"))?;
        st.check_len(self.state.u.len(), "artery")?;
        self.state = st;
        self.iterate = false;
        self.t_accepted = t;
        let wall = self.wall.as_mut().expect("initialized");
        wall.drop_caches();
        if self.params.output_every > 0
            && let Some(w) = XdmfWriter::reopen(&self.out_dir, "artery", t)?
        {
            self.writer = Some((tessellation(self.wall.as_ref().expect("initialized")).0, w));
        }
        Ok(())
    }
}
