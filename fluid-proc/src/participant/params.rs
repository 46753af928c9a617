//! The fluid participant's case parameters (`[participant.params]`; the table and its
//! defaults are in [`super`]'s documentation).

use std::path::PathBuf;

use iga::multipatch::Multipatch;
use iga::multipatch::ogrid_pipe as pipe;
use serde::Deserialize;

use crate::FluidError;

/// The participant's parameters.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// ρ, g/cm³.
    #[serde(default = "one")]
    pub density: f64,
    /// μ, g/(cm s).
    #[serde(default = "blood_viscosity")]
    pub viscosity: f64,
    /// Steps between outputs.
    #[serde(default = "ten")]
    pub output_every: u64,
    /// How many times a time step whose Newton iteration or linear solves fail may be halved
    /// (each half retried the same way; [`FluidSolver::step`]); 0: a failing step ends the
    /// run. Every split is reported (`fluid_substeps`, and a line in the log).
    #[serde(default)]
    pub substeps: usize,
    /// Start each coupling iteration's Newton solve after a window's first from the previous
    /// iteration's solution (the step still starts from the accepted state; the tolerance is
    /// taken against the first iteration's predictor residual). Default true.
    #[serde(default = "yes")]
    pub warm_start: bool,
    /// The mesh.
    pub mesh: MeshParams,
    /// Boundary conditions.
    #[serde(default)]
    pub boundary: Vec<BoundarySpec>,
    /// An immersed shell.
    pub immersed: Option<ImmersedSpec>,
    /// Faces whose wall shear stress is written (`fluid_wss.h5`/`.xdmf`).
    #[serde(default)]
    pub wss: Vec<String>,
    /// Named points whose pressure and velocity are recorded every step.
    #[serde(default)]
    pub probe: Vec<ProbeSpec>,
    /// Named cutting planes: flow rate every step, velocity at output steps.
    #[serde(default)]
    pub plane: Vec<PlaneSpec>,
    /// A moving wall driven by a conforming solid (the artery).
    pub wall: Option<WallSpec>,
}

/// The wall the artery moves: its lumen nodes are the fluid's wall control points
/// (a conforming interface), matched once by their reference positions.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// The fluid's face on the wall.
    #[serde(default = "lumen")]
    pub face: String,
    /// Jacobian stiffening exponent χ of the mesh motion.
    #[serde(default = "one")]
    pub stiffening: f64,
}

fn lumen() -> String {
    "lumen".into()
}

/// A named point.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// The name (quantities `<name>_pressure`, `<name>_velocity_x` …).
    pub name: String,
    /// Position, cm.
    pub x: [f64; 3],
}

/// A named cutting plane (see [`crate::sampling`]).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSpec {
    /// The name (quantity `<name>_flow_rate`, files `fluid_plane_<name>.*`).
    pub name: String,
    /// Centre, cm.
    pub origin: [f64; 3],
    /// Normal (direction of positive flow).
    pub normal: [f64; 3],
    /// Half the side of the square grid, cm.
    pub half_width: f64,
    /// Points per side.
    #[serde(default = "default_samples")]
    pub samples: usize,
}

fn yes() -> bool {
    true
}

fn default_samples() -> usize {
    41
}

fn one() -> f64 {
    1.0
}

fn blood_viscosity() -> f64 {
    0.03
}

fn ten() -> u64 {
    10
}

fn half() -> f64 {
    0.5
}

/// The lumen mesh: an O-grid pipe, or a named volume of a geometry file.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshParams {
    /// Pipe radius, cm.
    pub radius: Option<f64>,
    /// Pipe length, cm.
    pub length: Option<f64>,
    /// Elements across (per patch) and along.
    pub elements: Option<[usize; 2]>,
    /// Geometry file (relative to the case directory).
    pub file: Option<PathBuf>,
    /// The volume of the file (default `lumen`).
    pub volume: Option<String>,
    /// Degree and span splits for every patch of the file's volume.
    pub refine: Option<iga::io::Refine>,
}

impl MeshParams {
    /// The mesh (files relative to `case_dir`).
    ///
    /// # Errors
    /// Missing or contradictory fields, a bad file, naming the field.
    pub fn build(&self, case_dir: &std::path::Path) -> Result<Multipatch, FluidError> {
        if let Some(file) = &self.file {
            if self.radius.is_some() || self.length.is_some() || self.elements.is_some() {
                return Err(FluidError::parameter(
                    "mesh",
                    "give either `file` or the pipe's radius, length, elements",
                ));
            }
            let name = self.volume.as_deref().unwrap_or("lumen");
            let mp = iga::io::read_volume(&case_dir.join(file), name, self.refine)
                .map_err(|(f, e)| FluidError::parameter(&format!("mesh.{f}"), e))?;
            return Ok(mp);
        }
        let (Some(r), Some(l), Some(e)) = (self.radius, self.length, self.elements) else {
            return Err(FluidError::parameter(
                "mesh",
                "give radius, length and elements = [across, along] (or `file`)",
            ));
        };
        if !(r > 0.0 && l > 0.0 && r.is_finite() && l.is_finite()) || e.contains(&0) {
            return Err(FluidError::parameter(
                "mesh",
                format!("need radius > 0, length > 0 and element counts ≥ 1, got {r}, {l}, {e:?}"),
            ));
        }
        Ok(pipe(r, l, e[0], e[1]))
    }
}

/// One boundary condition.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    /// The face.
    pub face: String,
    /// noslip | velocity | pressure | resistance | windkessel.
    pub kind: String,
    /// Pressure (dyn/cm²) or velocity ([ux, uy, uz], cm/s).
    pub value: Option<toml::Value>,
    /// Pressure in mmHg.
    pub value_mmhg: Option<f64>,
    /// The input field that sets the pressure.
    pub input: Option<String>,
    /// The pressure as a table of (t in s, p in mmHg), linear between rows ([`crate::waveform`]).
    pub table_mmhg: Option<Vec<[f64; 2]>>,
    /// The table's period in s (t is taken modulo it).
    pub period: Option<f64>,
    /// Resistance R.
    pub r: Option<f64>,
    /// Resistance offset p₀ (dyn/cm²).
    pub p0: Option<f64>,
    /// p₀ in mmHg.
    pub p0_mmhg: Option<f64>,
    /// Windkessel R_p.
    pub rp: Option<f64>,
    /// Windkessel C.
    pub c: Option<f64>,
    /// Windkessel R_d.
    pub rd: Option<f64>,
    /// Windkessel P_d (dyn/cm²).
    #[serde(default)]
    pub pd: f64,
    /// Backflow γ on traction faces.
    #[serde(default = "half")]
    pub backflow: f64,
}

/// The immersed shell.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImmersedSpec {
    /// β_NOR.
    pub beta_nor: f64,
    /// β_TAN.
    pub beta_tan: f64,
    /// The multiplier field.
    pub multiplier: Option<String>,
    /// Ignore points outside the mesh instead of failing.
    #[serde(default)]
    pub allow_outside: bool,
}
