//! The leaflets behind the [`Subsolver`] trait (kind `solver`).
//!
//! ```toml
//! [[participant]]
//! name = "valve"
//! role = "shell"
//! reads = ["pressure"]                 # and/or "qp_force"
//! writes = ["qp_position"]             # and/or "qp_velocity", "qp_normal", "qp_weight"
//! [participant.params]
//! material = "fung"                    # fung | neo-hookean | st-venant-kirchhoff
//! c0 = 2.0e6                           # dyn/cm² (fung)
//! c1 = 2.0e5                           # dyn/cm² (fung)
//! c2 = 100.0                           # (fung)
//! # shear_modulus = 4.225e5            # (neo-hookean)
//! # youngs_modulus = 1e6               # (st-venant-kirchhoff)
//! # poisson_ratio = 0.3                # (st-venant-kirchhoff)
//! thickness = 0.0386                   # cm
//! thickness_points = 3                 # Gauss points through the thickness
//! density = 1.0                        # g/cm³
//! damping = 0.0                        # mass-proportional, 1/s
//! output_every = 10                    # steps between XDMF outputs (0: none)
//! max_newton_iterations = 30           # per solve
//! warm_start = true                    # a window's later iterations from its last iterate
//! geometry = "leaflets.json"           # surfaces of a geometry file (iga::io) …
//! # surfaces = ["leaflet-1"]           # … all of them by default
//! refine = { degree = 3, parts = [4, 4] }   # optional, every patch
//! [[participant.params.patch]]         # … and/or inline patches (the file's surface fields)
//! name = "plate"
//! degrees = [2, 2]
//! knots = [[0, 0, 0, 1, 1, 1], [0, 0, 0, 1, 1, 1]]
//! points = [[0, 0, 0], …]              # u fastest; optional weights = […]
//! edges = { clamped = ["u0"] }         # named edge sets
//! [[participant.params.constraint]]
//! kind = "clamped"                     # clamped | fixed | symmetry | merge
//! patch = "plate"
//! edge = "clamped"                     # a named edge, u0 … v1, or * (every control point)
//! # components = [0, 1, 2]             # (fixed)
//! # axis = 0                           # (symmetry: the plane's normal)
//! [participant.params.contact]         # optional leaflet–leaflet contact
//! radius = 0.01                        # cm
//! stiffness = 1e12                     # dyn/cm⁵
//! exclude = 0.05                       # cm: pairs closer in the reference never touch
//! on_crossing = "fail"                 # fail (default) | report: a leaflet through another
//! [[participant.params.attach]]        # leaflet–wall penalty (eq. 12) over a parametric box
//! patch = "plate"
//! region = [[0.0, 1.0], [0.0, 0.1]]    # [u₀, u₁] × [v₀, v₁]
//! beta = 1e8                           # β_disp, dyn/cm³
//! [participant.params.loads]           # loads of the case, added at every step
//! area_force = [0.0, 0.0, -90.0]       # dyn/cm² of reference area (a self-weight)
//! pressure = { plate = 100.0 }         # follower, dyn/cm², per patch
//! point = [{ patch = "plate", uv = [1.0, 1.0], force = [0.0, 0.0, -1.0] }]
//! edge = [{ patch = "plate", edge = "u1", force = [0.0, 0.0, 0.4] }]   # dyn/cm
//! [participant.params.immersed]        # qp_force from an immersed fluid: its penalties, with
//! beta_nor = 4000.0                    # which the shell takes the force implicitly in its own
//! beta_tan = 100.0                     # velocity (g/(cm² s), the fluid's `immersed` values)
//! [[participant.params.monitor]]       # points whose displacement is reported every step
//! name = "tip"
//! patch = "plate"
//! uv = [1.0, 0.5]
//! ```
//! Inputs: `pressure` (one value, dyn/cm², a follower pressure along a₁ × a₂ of every patch)
//! and `qp_force` (3 per quadrature point, dyn: a force, or with `immersed` the immersed fluid's
//! part G of its force, to which the shell adds −w C u_s itself). Outputs at n+αf,
//! per quadrature point in [`Shell::quadrature_points`] order: `qp_position`, `qp_velocity`,
//! `qp_normal` (3 each), `qp_weight` (current area weight |a₁ × a₂| dξ, cm²). With `attach`
//! regions also the input `attachment_displacement` (the wall's displacement at the penalty
//! points, 3 each, zero if not read) and the output `attachment_force` (the penalty force on
//! the wall there); the points' reference positions are the output `attachment_reference` (3
//! each, constant: the artery reads it and locates the points in its wall on its first input)
//! and go to `<participant>-attachment-points.json` in the output directory, in the order of
//! those fields (for the artery's `attachment` parameter). Quantities per
//! step: `ca` (coaptation area, cm², all patches: the area within r_c of another leaflet's
//! midsurface, [`crate::shell::Shell::coaptation_area`]), `ca_<patch>`, `ca_pairs` (the paper's
//! count: the quadrature points in an active contact pair), `<monitor>_u{x,y,z}`,
//! `newton_iterations`, with `attach` regions `attachment_gap` (max |y_sh − y_so| over the
//! penalty points at n + αf, cm), `attachment_gap_mean` (its area-weighted mean),
//! `attachment_gap_at_z` and `attachment_gap_at_angle` (the largest's reference point: height,
//! cm, and angle about the z axis, degrees), `contact_crossings` (points beyond another surface,
//! [`Shell::check_crossings`]), `kinetic_energy` and `strain_energy` (erg; the stored energy with the
//! contact potential), with `orifice` (origin, normal, radius, cells: [`crate::orifice`])
//! `open_area` (the orifice disk's area that no leaflet covers seen along the axis, cm²). Results: `shell.h5`/`shell.xdmf` on the tessellated midsurfaces:
//! displacement, velocity, von Mises of the midsurface Cauchy stress and the contact status
//! (quadrature-point values lumped onto the control points, then sampled).

use std::path::{Path, PathBuf};

use iga::io::{GeometryFile, SurfaceSpec};
use iga::output::{Tessellation, XdmfWriter};
use protocol::message::{Configure, FieldDecl, Quantity, StepInfo};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};
use serde::Deserialize;

use crate::ShellError;
use crate::contact::ContactParams;
use crate::kinematics::Section;
use crate::material::Material;
use crate::orifice::Orifice;
use crate::shell::{
    Constraint, ContactMemory, ImmersedPenalty, Loads, NewtonParams, Patch, Shell, State,
    WallPenalty, predict,
};

mod params;
pub use params::*;

/// The case's loads resolved against `shell` (patch names, edges, parameter domains).
///
/// # Errors
/// Unknown patches or edges, points outside the parameter domain, non-finite values.
pub fn case_loads(spec: &LoadSpec, shell: &Shell) -> Result<Loads, ShellError> {
    let patch = |name: &str, field: &str| -> Result<usize, ShellError> {
        shell
            .patches()
            .iter()
            .position(|p| p.name == name)
            .ok_or_else(|| ShellError::param(field, format!("no patch `{name}`")))
    };
    let finite = |v: &[f64], field: &str| -> Result<(), ShellError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(ShellError::param(field, format!("{v:?} is not finite")))
        }
    };
    finite(&spec.area_force, "loads.area_force")?;
    let mut loads = Loads {
        area_force: spec.area_force,
        pressure: vec![0.0; shell.patches().len()],
        ..Loads::default()
    };
    for (name, p) in &spec.pressure {
        let i = patch(name, &format!("loads.pressure.{name}"))?;
        finite(&[*p], &format!("loads.pressure.{name}"))?;
        loads.pressure[i] = *p;
    }
    for (k, pt) in spec.point.iter().enumerate() {
        let field = format!("loads.point[{k}]");
        let i = patch(&pt.patch, &format!("{field}.patch"))?;
        finite(&pt.force, &format!("{field}.force"))?;
        let (ku, kv) = shell.patches()[i].surface.knot_vectors();
        let (du, dv) = (ku.domain(), kv.domain());
        if !(du.0..=du.1).contains(&pt.uv[0]) || !(dv.0..=dv.1).contains(&pt.uv[1]) {
            return Err(ShellError::param(
                &format!("{field}.uv"),
                format!("{:?} lies outside {du:?} × {dv:?}", pt.uv),
            ));
        }
        loads.points.push(crate::shell::PointLoad {
            patch: i,
            uv: pt.uv,
            force: pt.force,
        });
    }
    for (k, e) in spec.edge.iter().enumerate() {
        let field = format!("loads.edge[{k}]");
        let i = patch(&e.patch, &format!("{field}.patch"))?;
        finite(&e.force, &format!("{field}.force"))?;
        let p = &shell.patches()[i];
        let edges = match p.edges.get(&e.edge) {
            Some(f) => f.clone(),
            None => vec![
                iga::io::parse_face(&e.edge, 2, &format!("{field}.edge")).map_err(|_| {
                    ShellError::param(
                        &format!("{field}.edge"),
                        format!("patch `{}` has no edge `{}`", p.name, e.edge),
                    )
                })?,
            ],
        };
        loads.edges.push(crate::shell::EdgeLoad {
            patch: i,
            edges,
            force: e.force,
        });
    }
    Ok(loads)
}

/// The sample points of `shell.h5` (4 per element edge) and their reference positions.
fn tessellation(shell: &Shell) -> (Tessellation, Vec<f64>) {
    let surfaces: Vec<_> = shell.patches().iter().map(|p| p.surface.clone()).collect();
    let numbering: Vec<Vec<usize>> = shell
        .patches()
        .iter()
        .zip(shell.offsets())
        .map(|(p, o)| (0..p.surface.points().len()).map(|i| i + o).collect())
        .collect();
    let tess = Tessellation::surface(&surfaces, &numbering, 4);
    let flat: Vec<f64> = shell.reference_points().iter().flatten().copied().collect();
    let mut geom = Vec::new();
    tess.sample(&flat, 3, &mut geom);
    (tess, geom)
}

/// Builds the shell of `params` (files relative to `case_dir`); returns it with the monitored
/// points resolved to (patch index, uv).
///
/// # Errors
/// Bad parameters or geometry, naming the field.
pub fn build_shell(
    params: &Params,
    case_dir: &Path,
) -> Result<(Shell, Vec<MonitorPoint>), ShellError> {
    let material = params.material()?;
    if params.thickness_points == 0 {
        return Err(ShellError::param("thickness_points", "must be ≥ 1".into()));
    }
    let mut specs: Vec<(String, SurfaceSpec, String)> = Vec::new();
    if let Some(file) = &params.geometry {
        let path = case_dir.join(file);
        let g =
            GeometryFile::read(&path).map_err(|e| ShellError::param("geometry", e.to_string()))?;
        let names: Vec<String> = match &params.surfaces {
            Some(list) => list.clone(),
            None => g.surfaces.keys().cloned().collect(),
        };
        for n in names {
            let s = g.surfaces.get(&n).ok_or_else(|| {
                ShellError::param(
                    "surfaces",
                    format!(
                        "{} has no surface `{n}` (it has: {})",
                        path.display(),
                        g.surfaces.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                )
            })?;
            specs.push((
                n.clone(),
                s.clone(),
                format!("{}: surfaces.{n}", path.display()),
            ));
        }
    } else if params.surfaces.is_some() {
        return Err(ShellError::param("surfaces", "needs `geometry`".into()));
    }
    for (i, p) in params.patch.iter().enumerate() {
        specs.push((p.name.clone(), p.surface.clone(), format!("patch[{i}]")));
    }
    if specs.is_empty() {
        return Err(ShellError::param(
            "patch",
            "no patches: give `geometry` or `[[patch]]`".into(),
        ));
    }
    let mut patches = Vec::new();
    for (name, spec, what) in specs {
        if patches.iter().any(|p: &Patch| p.name == name) {
            return Err(ShellError::param(
                &what,
                format!("a second patch named `{name}`"),
            ));
        }
        let (mut s, edges) = spec
            .build(&what)
            .map_err(|e| ShellError::param(&what, e.to_string()))?;
        if let Some(r) = params.refine {
            if r.parts.contains(&0) {
                return Err(ShellError::param(
                    "refine.parts",
                    "every count must be ≥ 1".into(),
                ));
            }
            for d in 0..2 {
                let have = if d == 0 {
                    s.knot_vectors().0.degree()
                } else {
                    s.knot_vectors().1.degree()
                };
                let want = r.degree.unwrap_or(have);
                if want < have {
                    return Err(ShellError::param(
                        "refine.degree",
                        format!("{want} is below the degree {have} of patch `{name}`"),
                    ));
                }
                for _ in have..want {
                    s = s.elevate_degree(d);
                }
            }
            s = s.subdivide(0, r.parts[0]).subdivide(1, r.parts[1]);
        }
        patches.push(Patch {
            name,
            surface: s,
            edges,
        });
    }
    let constraints = params
        .constraint
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let field = format!("constraint[{k}]");
            let (patch, edge) = (c.patch.clone(), c.edge.clone());
            Ok(match c.kind.as_str() {
                "clamped" => Constraint::Clamped { patch, edge },
                "merge" => Constraint::Merge { patch, edge },
                "fixed" => Constraint::Fixed {
                    patch,
                    edge,
                    components: c.components.clone().unwrap_or_else(|| vec![0, 1, 2]),
                },
                "symmetry" => Constraint::Symmetry {
                    patch,
                    edge,
                    axis: c.axis.ok_or_else(|| {
                        ShellError::param(
                            &format!("{field}.axis"),
                            "needed for kind `symmetry`".into(),
                        )
                    })?,
                },
                other => {
                    return Err(ShellError::param(
                        &format!("{field}.kind"),
                        format!("`{other}`: expected clamped, fixed, symmetry or merge"),
                    ));
                }
            })
        })
        .collect::<Result<Vec<_>, ShellError>>()?;
    let section = Section::new(material, params.thickness, params.thickness_points);
    let mut shell = Shell::new(
        patches,
        section,
        params.density,
        params.damping,
        &constraints,
    )?;
    if let Some(c) = params.contact {
        shell.set_contact(Some(ContactParams {
            radius: c.radius,
            stiffness: c.stiffness,
            exclude: c.exclude,
        }))?;
    }
    let mut regions = Vec::new();
    for (k, a) in params.attach.iter().enumerate() {
        let pi = shell
            .patches()
            .iter()
            .position(|p| p.name == a.patch)
            .ok_or_else(|| {
                ShellError::param(
                    &format!("attach[{k}].patch"),
                    format!("no patch `{}`", a.patch),
                )
            })?;
        regions.push(WallPenalty {
            patch: pi,
            region: a.region,
            beta: a.beta,
        });
    }
    shell.set_wall_penalty(&regions)?;
    let mut monitors = Vec::new();
    for (k, m) in params.monitor.iter().enumerate() {
        let pi = shell
            .patches()
            .iter()
            .position(|p| p.name == m.patch)
            .ok_or_else(|| {
                ShellError::param(
                    &format!("monitor[{k}].patch"),
                    format!("no patch `{}`", m.patch),
                )
            })?;
        let s = &shell.patches()[pi].surface;
        let (ku, kv) = s.knot_vectors();
        let (du, dv) = (ku.domain(), kv.domain());
        if !(du.0..=du.1).contains(&m.uv[0]) || !(dv.0..=dv.1).contains(&m.uv[1]) {
            return Err(ShellError::param(
                &format!("monitor[{k}].uv"),
                format!(
                    "{:?} lies outside the patch's parameter domain {du:?} × {dv:?}",
                    m.uv
                ),
            ));
        }
        monitors.push((m.name.clone(), pi, m.uv));
    }
    Ok((shell, monitors))
}

/// The shell participant.
pub struct ShellParticipant {
    params: Params,
    shell: Option<Shell>,
    monitors: Vec<MonitorPoint>,
    base_loads: Loads,
    state: State,
    next: State,
    out_dir: PathBuf,
    writer: Option<(Tessellation, XdmfWriter)>,
    last_iterations: usize,
    /// Whether the last solve was restarted from the accepted displacement.
    last_restarted: bool,
    /// The attachment gap of the last coupling iteration (n + αf, cm).
    last_gap: crate::shell::AttachmentGap,
    /// The end time of the last accepted step (a checkpoint's time).
    t_accepted: f64,
    /// The open area's disk, the midsurfaces' tessellation and its triangles.
    orifice: Option<(Orifice, Tessellation, Vec<[usize; 3]>)>,
}

impl ShellParticipant {
    /// From the participant's configuration.
    ///
    /// # Errors
    /// Parameters that do not parse.
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let params: Params = toml::from_str(&cfg.params_toml)
            .map_err(|e| format!("shell parameters: {}", e.message()))?;
        Ok(Self {
            params,
            shell: None,
            monitors: Vec::new(),
            base_loads: Loads::default(),
            state: State::zeros(0),
            next: State::zeros(0),
            out_dir: PathBuf::from(&cfg.out_dir),
            writer: None,
            last_iterations: 0,
            last_restarted: false,
            last_gap: Default::default(),
            t_accepted: 0.0,
            orifice: None,
        })
    }

    fn setup(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        let (shell, monitors) = build_shell(&self.params, Path::new(&cfg.case_dir))?;
        let nq = shell.num_quadrature_points();
        let na = shell.wall_points().len();
        if let Some(im) = self.params.immersed {
            if !(im.beta_nor.is_finite()
                && im.beta_tan.is_finite()
                && im.beta_nor >= 0.0
                && im.beta_tan >= 0.0)
            {
                return Err(format!(
                    "shell: `immersed`: penalties must be finite and ≥ 0, got beta_nor {} and beta_tan {}",
                    im.beta_nor, im.beta_tan
                )
                .into());
            }
            if !cfg.inputs.iter().any(|i| i == "qp_force") {
                return Err(
                    "shell: `immersed` corrects the fluid's `qp_force`, which it does not read (add it to `reads`)"
                        .into(),
                );
            }
        }
        let mut decl = Vec::new();
        for name in &cfg.inputs {
            let len = match name.as_str() {
                "pressure" => 1,
                "qp_force" => 3 * nq,
                "attachment_displacement" if na > 0 => 3 * na,
                other => {
                    return Err(format!(
                        "shell: input `{other}` is not one it reads (pressure, qp_force, attachment_displacement with `attach` regions)"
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
        for name in &cfg.outputs {
            let len = match name.as_str() {
                "qp_position" | "qp_velocity" | "qp_normal" => 3 * nq,
                "qp_weight" => nq,
                "attachment_force" | "attachment_reference" if na > 0 => 3 * na,
                other => {
                    return Err(format!(
                        "shell: output `{other}` is not one it writes (qp_position, qp_velocity, qp_normal, qp_weight, attachment_force and attachment_reference with `attach` regions)"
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
        self.state = State::zeros(3 * shell.num_nodes());
        self.next = self.state.clone();
        self.base_loads = case_loads(&self.params.loads, &shell)?;
        // The sides the surfaces start on, for the crossing check of every accepted step.
        let mut shell = shell;
        shell.check_crossings(&self.state.u);
        if let Some(spec) = &self.params.orifice {
            let o = Orifice::new(spec)?;
            let (tess, _) = tessellation(&shell);
            let tri = crate::orifice::triangles(
                tess.cells(),
                tess.cells().len() / tess.num_cells().max(1),
            );
            self.orifice = Some((o, tess, tri));
        }
        self.shell = Some(shell);
        self.monitors = monitors;
        Ok(decl)
    }

    fn shell(&self) -> &Shell {
        self.shell.as_ref().expect("initialized")
    }

    /// Writes the outputs for the displacement/velocity at n+αf (and the wall displacement the
    /// penalty acted against).
    fn write_outputs(
        &self,
        u: &[f64],
        v: &[f64],
        wall: Option<&[f64]>,
        outputs: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let shell = self.shell();
        let x = shell.quadrature_positions(u);
        let vq = shell.quadrature_values(v);
        let (normals, weights) = shell.quadrature_normals(u);
        for k in 0..outputs.len() {
            let name = outputs.name(k).to_string();
            let out = outputs.at(k);
            match name.as_str() {
                // Straight into the shared-memory sample.
                "qp_position" => out.copy_from_slice(x.as_flattened()),
                "qp_velocity" => out.copy_from_slice(vq.as_flattened()),
                "qp_normal" => out.copy_from_slice(normals.as_flattened()),
                "qp_weight" => out.copy_from_slice(&weights),
                "attachment_force" => out.copy_from_slice(&shell.wall_forces(u, wall)),
                "attachment_reference" => {
                    out.copy_from_slice(shell.wall_points().as_flattened());
                }
                other => return Err(format!("shell: unknown output `{other}`").into()),
            }
        }
        Ok(())
    }

    fn write_results(&mut self, t: f64) -> Result<(), ShellError> {
        let shell = self.shell.as_ref().expect("initialized");
        if self.writer.is_none() {
            let (tess, geom) = tessellation(shell);
            let w = XdmfWriter::create(&self.out_dir, "shell", &tess, &geom)?;
            self.writer = Some((tess, w));
        }
        let moved: Vec<f64> = shell
            .reference_points()
            .iter()
            .flatten()
            .zip(&self.state.u)
            .map(|(x, d)| x + d)
            .collect();
        let vm = shell.lump(&shell.von_mises(&self.state.u)?);
        let contact = shell.lump(&shell.contact_status());
        let (tess, w) = self.writer.as_mut().expect("created");
        let (mut geom, mut d, mut v, mut s1, mut c1) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        tess.sample(&moved, 3, &mut geom);
        tess.sample(&self.state.u, 3, &mut d);
        tess.sample(&self.state.v, 3, &mut v);
        tess.sample(&vm, 1, &mut s1);
        tess.sample(&contact, 1, &mut c1);
        w.write_step(
            t,
            Some(&geom),
            &[
                ("displacement", 3, &d),
                ("velocity", 3, &v),
                ("von_mises", 1, &s1),
                ("contact", 1, &c1),
            ],
        )?;
        Ok(())
    }
}

impl Subsolver for ShellParticipant {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        let decl = self.setup(cfg)?;
        // A resumed run's files are put back to its checkpoint by `read_checkpoint`.
        if self.params.output_every > 0 && !cfg.resume {
            std::fs::create_dir_all(&self.out_dir)?;
            self.write_results(0.0)?;
        }
        let pts = self.shell().wall_points();
        if !pts.is_empty() {
            // For the artery's `attachment` parameter (same points, same order).
            std::fs::create_dir_all(&self.out_dir)?;
            let path = self
                .out_dir
                .join(format!("{}-attachment-points.json", cfg.participant));
            std::fs::write(&path, serde_json::to_string(&pts)?)?;
        }
        Ok(decl)
    }

    fn check(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        self.setup(cfg)
    }

    fn initial_outputs(&mut self, outputs: &mut Outputs<'_, '_>) -> SolverResult<()> {
        let (u, v) = (self.state.u.clone(), self.state.v.clone());
        self.write_outputs(&u, &v, None, outputs)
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
        for k in 0..inputs.len() {
            if inputs.at(k).iter().any(|x| !x.is_finite()) {
                return Err(format!(
                    "shell: input {k} holds a non-finite value at step {}",
                    step.step
                )
                .into());
            }
        }
        let mut loads = self.base_loads.clone();
        if let Ok(p) = inputs.get("pressure") {
            for x in &mut loads.pressure {
                *x += p[0];
            }
        }
        if let Ok(f) = inputs.get("qp_force") {
            loads.qp_forces = Some(f.to_vec());
            loads.immersed_penalty = self.params.immersed.map(|i| ImmersedPenalty {
                beta_nor: i.beta_nor,
                beta_tan: i.beta_tan,
            });
        }
        if let Ok(w) = inputs.get("attachment_displacement") {
            loads.wall = Some(w.to_vec());
        }
        let params = NewtonParams {
            max_iterations: self.params.max_newton_iterations,
            ..NewtonParams::default()
        };
        // A window's first coupling iteration starts from the predictor; its later ones from
        // the window's last iterate (`self.next`, set by the last solve that succeeded), which
        // is near the answer once the coupling settles. A checkpoint is at a window's start,
        // so a resumed run takes the same path. Failing from there, `Shell::step` solves
        // again from the accepted displacement.
        let prev = self.state.clone();
        let mut next = if self.params.warm_start && iteration > 1 {
            self.next.clone()
        } else {
            predict(&prev, step.dt, step.alpha)
        };
        let shell = self.shell.as_mut().expect("initialized");
        let info = shell
            .step(&prev, &mut next, step.dt, step.alpha, &loads, &params)
            .map_err(|e| {
                format!(
                    "shell at step {} (t = {:.6e} s), coupling iteration {iteration}: {e}",
                    step.step, step.t
                )
            })?;
        self.last_iterations = info.residuals.len().saturating_sub(1);
        self.last_restarted = info.restarted;
        let af = step.alpha.alpha_f;
        let u: Vec<f64> = (0..prev.u.len())
            .map(|i| prev.u[i] + af * (next.u[i] - prev.u[i]))
            .collect();
        let v: Vec<f64> = (0..prev.v.len())
            .map(|i| prev.v[i] + af * (next.v[i] - prev.v[i]))
            .collect();
        self.next = next;
        self.last_gap = self.shell().attachment_gap(&u, loads.wall.as_deref());
        self.write_outputs(&u, &v, loads.wall.as_deref(), outputs)
    }

    fn accept(&mut self, step: &StepInfo) -> SolverResult<Vec<Quantity>> {
        self.t_accepted = step.t_end();
        self.state = self.next.clone();
        let shell = self.shell.as_mut().expect("initialized");
        // Contact pairs at the accepted state (for CA and the written contact status).
        shell.update_contact(&self.state.u);
        // A leaflet through another stops the run here, with what was written so far (or,
        // with on_crossing = "report", is counted).
        let crossed = shell.check_crossings(&self.state.u);
        let report = self
            .params
            .contact
            .as_ref()
            .is_some_and(|c| c.on_crossing == OnCrossing::Report);
        if let (Some(c), false) = (crossed.first(), report) {
            return Err(format!(
                "shell at step {} (t = {:.6e} s): {}",
                step.step,
                step.t_end(),
                c.error()
            )
            .into());
        }
        if self.params.output_every > 0 && (step.step + 1).is_multiple_of(self.params.output_every)
        {
            self.write_results(step.t_end())?;
        }
        let shell = self.shell.as_mut().expect("initialized");
        // CA against the surfaces (converges with the mesh), and the paper's count of the
        // quadrature points in an active pair.
        let ca = shell.coaptation_area(&self.state.u);
        let ca_pairs: f64 = shell.contact_area().iter().sum();
        let mut q = vec![
            Quantity {
                name: "ca".into(),
                value: ca.iter().sum(),
            },
            Quantity {
                name: "ca_pairs".into(),
                value: ca_pairs,
            },
            Quantity {
                name: "newton_iterations".into(),
                value: self.last_iterations as f64,
            },
            // 1 when the accepted solve failed from the predictor and was solved from the
            // last accepted displacement ([`Shell::step`]).
            Quantity {
                name: "newton_restarted".into(),
                value: f64::from(u8::from(self.last_restarted)),
            },
            Quantity {
                name: "contact_crossings".into(),
                value: crossed.len() as f64,
            },
            // The energy budget: ½vᵀMv, and the stored energy (strain, contact potential,
            // leaflet–wall penalty against a wall at rest), erg.
            Quantity {
                name: "kinetic_energy".into(),
                value: shell.kinetic_energy(&self.state.v),
            },
            Quantity {
                name: "strain_energy".into(),
                value: shell.strain_energy(&self.state.u)?,
            },
        ];
        if !shell.wall_points().is_empty() {
            // How far the leaflets' attachment bands are from the wall points they are held
            // to (eq. 12's penalty gap at n + αf of the accepted iteration).
            // The largest, its point (height and angle about the z axis in the reference),
            // and the mean over the bands.
            let g = self.last_gap;
            for (name, value) in [
                ("attachment_gap", g.max),
                ("attachment_gap_mean", g.mean),
                ("attachment_gap_at_z", g.at[2]),
                (
                    "attachment_gap_at_angle",
                    g.at[1].atan2(g.at[0]).to_degrees(),
                ),
            ] {
                q.push(Quantity {
                    name: name.into(),
                    value,
                });
            }
        }
        if let Some((o, tess, tri)) = self.orifice.as_mut() {
            let moved: Vec<f64> = shell
                .reference_points()
                .iter()
                .flatten()
                .zip(&self.state.u)
                .map(|(x, d)| x + d)
                .collect();
            let mut flat = Vec::new();
            tess.sample(&moved, 3, &mut flat);
            let points: Vec<[f64; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            q.push(Quantity {
                name: "open_area".into(),
                value: o.open_area(&points, tri),
            });
        }
        if ca.len() > 1 {
            for (p, a) in shell.patches().iter().zip(&ca) {
                q.push(Quantity {
                    name: format!("ca_{}", p.name),
                    value: *a,
                });
            }
        }
        for (name, pi, uv) in &self.monitors {
            let (_, d) = shell.point(*pi, *uv, &self.state.u);
            for (c, x) in ["x", "y", "z"].iter().zip(d) {
                q.push(Quantity {
                    name: format!("{name}_u{c}"),
                    value: x,
                });
            }
        }
        Ok(q)
    }

    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        let shell = self.shell.as_mut().expect("initialized");
        shell.drop_caches();
        let memory = shell.contact_memory();
        Ok(protocol::message::encode(&(
            &self.state,
            self.t_accepted,
            memory,
        )))
    }

    fn read_checkpoint(&mut self, bytes: &[u8]) -> SolverResult<()> {
        let (st, t, memory): (State, f64, ContactMemory) =
            protocol::message::decode(bytes).map_err(|e| format!("shell checkpoint: {e}"))?;
        st.check_len(self.state.u.len(), "shell")?;
        self.state = st;
        self.t_accepted = t;
        self.shell
            .as_mut()
            .expect("initialized")
            .set_contact_memory(&memory);
        if self.params.output_every > 0
            && let Some(w) = XdmfWriter::reopen(&self.out_dir, "shell", t)?
        {
            self.writer = Some((tessellation(self.shell()).0, w));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A benchmark written as case parameters only: the Scordelis–Lo roof (quarter, one
    /// rational quadratic patch refined to cubic 8×8, self-weight, diaphragm and symmetry
    /// edges) gives the free-edge deflection 0.3006 within 1 %.
    #[test]
    fn scordelis_lo_from_case_parameters() {
        let (r, phi) = (25.0f64, 40.0f64.to_radians());
        let h = (0.5 * phi).cos();
        let m = r / h;
        // The arc (x = R sin θ, z = R cos θ) × y ∈ [0, 25], u along the arc.
        let arc = [
            [0.0, r],
            [m * (0.5 * phi).sin(), m * (0.5 * phi).cos()],
            [r * phi.sin(), r * phi.cos()],
        ];
        let mut pts = Vec::new();
        let mut ws = Vec::new();
        for y in [0.0, 25.0] {
            for (k, a) in arc.iter().enumerate() {
                pts.push(format!("[{:e}, {y:e}, {:e}]", a[0], a[1]));
                ws.push(if k == 1 { h } else { 1.0 });
            }
        }
        let text = format!(
            r#"
material = "st-venant-kirchhoff"
youngs_modulus = 4.32e8
poisson_ratio = 0.0
thickness = 0.25
thickness_points = 1
refine = {{ degree = 3, parts = [8, 8] }}
[[patch]]
name = "roof"
degrees = [2, 1]
knots = [[0, 0, 0, 1, 1, 1], [0, 0, 1, 1]]
points = [{}]
weights = [{}]
edges = {{ diaphragm = ["v0"], crown = ["u0"], middle = ["v1"] }}
[[constraint]]
kind = "fixed"
patch = "roof"
edge = "diaphragm"
components = [0, 2]
[[constraint]]
kind = "symmetry"
patch = "roof"
edge = "middle"
axis = 1
[[constraint]]
kind = "symmetry"
patch = "roof"
edge = "crown"
axis = 0
[loads]
area_force = [0.0, 0.0, -90.0]
"#,
            pts.join(", "),
            ws.iter()
                .map(|w| format!("{w:e}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let params: Params = toml::from_str(&text).unwrap();
        let (mut shell, _) = build_shell(&params, Path::new(".")).unwrap();
        let loads = case_loads(&params.loads, &shell).unwrap();
        let u = shell.solve_linear(&loads).unwrap();
        let (_, d) = shell.point(0, [1.0, 1.0], &u);
        assert!(
            (-d[2] - 0.3006).abs() < 0.01 * 0.3006,
            "deflection {}",
            -d[2]
        );
        // Loads on entities that do not exist are refused with the field named.
        let bad: LoadSpec =
            toml::from_str("edge = [{ patch = \"roof\", edge = \"rim\", force = [0, 0, 1] }]")
                .unwrap();
        let e = case_loads(&bad, &shell).unwrap_err().to_string();
        assert!(e.contains("loads.edge[0].edge") && e.contains("rim"), "{e}");
    }

    /// A clamped plate under a follower pressure, one step in a coupling window: the
    /// window's first iteration solves from the predictor; a second one with the inputs
    /// unchanged starts from the first's answer, so Newton has nothing left to do (one
    /// correction, the driver's least) and returns it, where a start from the predictor
    /// (`warm_start = false`) takes the first's iterations again. With the pressure changed
    /// by 1 %, the warm start still takes fewer iterations than the predictor's.
    #[test]
    fn later_coupling_iterations_start_from_the_last_iterate() {
        let run = |warm: bool| {
            let params = format!(
                r#"
material = "st-venant-kirchhoff"
youngs_modulus = 1e6
poisson_ratio = 0.3
thickness = 0.01
density = 1.0
output_every = 0
warm_start = {warm}
refine = {{ degree = 2, parts = [4, 4] }}
[[patch]]
name = "plate"
degrees = [1, 1]
knots = [[0, 0, 1, 1], [0, 0, 1, 1]]
points = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
edges = {{ rim = ["u0", "u1", "v0", "v1"] }}
[[constraint]]
kind = "clamped"
patch = "plate"
edge = "rim"
"#
            );
            let cfg = Configure {
                participant: "valve".into(),
                kind: "solver".into(),
                params_toml: params,
                case_dir: ".".into(),
                out_dir: std::env::temp_dir().to_string_lossy().into_owned(),
                inputs: vec!["pressure".into()],
                outputs: vec!["qp_position".into()],
                dt: 1e-3,
                steps: 1,
                alpha: protocol::message::GenAlpha::from_rho_inf(0.5),
                multiplier: None,
                resume: false,
            };
            let mut p = ShellParticipant::new(&cfg).unwrap();
            let decl = p.initialize(&cfg).unwrap();
            let n = decl
                .iter()
                .find(|d| d.name == "qp_position")
                .and_then(|d| d.len)
                .unwrap();
            let step = StepInfo {
                step: 0,
                t: 0.0,
                dt: cfg.dt,
                alpha: cfg.alpha,
            };
            p.predict(&step).unwrap();
            let mut solve = |k: u32, pressure: f64| {
                let mut x = vec![0.0; n];
                let ins = [&[pressure][..]];
                let mut outs = [&mut x[..]];
                p.solve(
                    &step,
                    k,
                    &Inputs::new(&cfg.inputs, &ins),
                    &mut Outputs::new(&cfg.outputs, &mut outs),
                )
                .unwrap();
                (p.last_iterations, x)
            };
            let first = solve(1, 1e3);
            let again = solve(2, 1e3);
            let changed = solve(3, 1.01e3);
            (first, again, changed)
        };
        let ((n1, x1), (n2, x2), (n3, _)) = run(true);
        let ((c1, _), (c2, _), (c3, _)) = run(false);
        assert_eq!(
            n1, c1,
            "the first iteration starts from the predictor either way"
        );
        assert!(n1 >= 3, "the predictor's solve takes {n1} iterations");
        assert_eq!(
            c2, c1,
            "from the predictor, the same inputs take {c2} iterations"
        );
        assert_eq!(
            n2, 1,
            "from the last iterate, the same inputs take {n2} iterations"
        );
        let deflection = x1
            .iter()
            .zip(&x2)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(deflection < 1e-12, "the answer moved by {deflection:e} cm");
        assert!(
            n3 < c3,
            "1 % more pressure: {n3} iterations warm, {c3} cold"
        );
    }
}
