//! The shell participant's case parameters (`[participant.params]`; the table and its
//! defaults are in [`super`]'s documentation).

use super::*;

/// The participant's parameters.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// `fung`, `neo-hookean` or `st-venant-kirchhoff`.
    pub material: String,
    /// Fung c₀, dyn/cm².
    pub c0: Option<f64>,
    /// Fung c₁, dyn/cm².
    pub c1: Option<f64>,
    /// Fung c₂.
    pub c2: Option<f64>,
    /// Neo-Hookean μ, dyn/cm².
    pub shear_modulus: Option<f64>,
    /// St. Venant–Kirchhoff E, dyn/cm².
    pub youngs_modulus: Option<f64>,
    /// St. Venant–Kirchhoff ν.
    pub poisson_ratio: Option<f64>,
    /// Thickness, cm.
    pub thickness: f64,
    /// Gauss points through the thickness.
    #[serde(default = "three")]
    pub thickness_points: usize,
    /// ρ, g/cm³.
    #[serde(default = "one")]
    pub density: f64,
    /// Mass-proportional damping, 1/s.
    #[serde(default)]
    pub damping: f64,
    /// Steps between outputs.
    #[serde(default = "ten")]
    pub output_every: u64,
    /// Geometry file.
    pub geometry: Option<PathBuf>,
    /// Its surfaces to use (default all).
    pub surfaces: Option<Vec<String>>,
    /// Refinement of every patch.
    pub refine: Option<Refine>,
    /// Inline patches.
    #[serde(default)]
    pub patch: Vec<InlinePatch>,
    /// Constraints.
    #[serde(default)]
    pub constraint: Vec<ConstraintSpec>,
    /// Contact.
    pub contact: Option<ContactSpec>,
    /// Monitored points.
    #[serde(default)]
    pub monitor: Vec<Monitor>,
    /// Leaflet–wall penalty regions (eq. 12).
    #[serde(default)]
    pub attach: Vec<AttachSpec>,
    /// The orifice disk on which the valve's open area (`open_area`) is measured.
    pub orifice: Option<crate::orifice::OrificeSpec>,
    /// Loads given in the case (added to the inputs at every solve).
    #[serde(default)]
    pub loads: LoadSpec,
    /// Newton iterations allowed per solve.
    #[serde(default = "thirty")]
    pub max_newton_iterations: usize,
    /// A window's later coupling iterations start Newton from the window's last iterate
    /// (true, the default) rather than from the predictor.
    #[serde(default = "yes")]
    pub warm_start: bool,
    /// The immersed fluid's penalties: `qp_force` is then the fluid's part G = w (C u_f + λ n)
    /// of its force, and the shell takes the rest, −w C u_s, implicitly in its own velocity
    /// ([`crate::shell::ImmersedPenalty`]). The same values as the fluid's `immersed`.
    pub immersed: Option<ImmersedSpec>,
}

/// The immersed fluid's penalties as the shell takes them.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImmersedSpec {
    /// β_NOR, g/(cm² s).
    pub beta_nor: f64,
    /// β_TAN, g/(cm² s).
    pub beta_tan: f64,
}

fn one() -> f64 {
    1.0
}
fn three() -> usize {
    3
}
fn ten() -> u64 {
    10
}
fn yes() -> bool {
    true
}

fn thirty() -> usize {
    30
}

/// Refinement of every patch: degree elevation, then each knot span split in parts.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Refine {
    /// Degree (default: unchanged).
    pub degree: Option<usize>,
    /// Parts per span in u and v.
    #[serde(default = "ones")]
    pub parts: [usize; 2],
}

fn ones() -> [usize; 2] {
    [1, 1]
}

/// A patch written in the case.
#[derive(Clone, Debug, Deserialize)]
pub struct InlinePatch {
    /// Its name.
    pub name: String,
    /// The surface.
    #[serde(flatten)]
    pub surface: SurfaceSpec,
}

/// One constraint of the case.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// clamped | fixed | symmetry | merge.
    pub kind: String,
    /// Patch name.
    pub patch: String,
    /// Edge.
    pub edge: String,
    /// Components (fixed).
    pub components: Option<Vec<usize>>,
    /// Axis (symmetry).
    pub axis: Option<usize>,
}

/// Contact parameters.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// r_c, cm.
    pub radius: f64,
    /// k_c, dyn/cm⁵.
    pub stiffness: f64,
    /// Exclusion distance in the reference, cm.
    #[serde(default)]
    pub exclude: f64,
    /// What a leaflet through another does: `"fail"` (default) stops the run there naming the
    /// point; `"report"` counts the points beyond another surface in the step's
    /// `contact_crossings` and goes on.
    #[serde(default)]
    pub on_crossing: OnCrossing,
}

/// [`ContactSpec::on_crossing`].
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum OnCrossing {
    /// Stop the run.
    #[default]
    Fail,
    /// Count and go on.
    Report,
}

/// Loads given in the case: a benchmark needs no code.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// Dead force per unit reference area, dyn/cm² (e.g. a self-weight).
    #[serde(default)]
    pub area_force: [f64; 3],
    /// Point loads.
    #[serde(default)]
    pub point: Vec<PointSpec>,
    /// Dead loads per unit reference length on edges.
    #[serde(default)]
    pub edge: Vec<EdgeSpec>,
    /// Follower pressure per patch name (dyn/cm², along a₁ × a₂), added to the `pressure` input.
    #[serde(default)]
    pub pressure: std::collections::BTreeMap<String, f64>,
}

/// A point load of the case.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointSpec {
    /// Patch name.
    pub patch: String,
    /// (u, v).
    pub uv: [f64; 2],
    /// Force, dyn.
    pub force: [f64; 3],
}

/// An edge load of the case.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeSpec {
    /// Patch name.
    pub patch: String,
    /// Edge (named, or u0 … v1).
    pub edge: String,
    /// Force per unit reference length, dyn/cm.
    pub force: [f64; 3],
}

/// A leaflet–wall penalty region.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttachSpec {
    /// Patch name.
    pub patch: String,
    /// [[u₀, u₁], [v₀, v₁]].
    pub region: [[f64; 2]; 2],
    /// β_disp, dyn/cm³.
    #[serde(default = "beta_disp")]
    pub beta: f64,
}

fn beta_disp() -> f64 {
    1e8
}

/// A monitored point.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Monitor {
    /// Name (quantities `<name>_ux`, …).
    pub name: String,
    /// Patch name.
    pub patch: String,
    /// Parametric position.
    pub uv: [f64; 2],
}

fn need(v: Option<f64>, field: &str, material: &str) -> Result<f64, ShellError> {
    v.ok_or_else(|| ShellError::param(field, format!("needed for material `{material}`")))
}

impl Params {
    pub(super) fn material(&self) -> Result<Material, ShellError> {
        let m = self.material.as_str();
        match m {
            "fung" => Material::fung(
                need(self.c0, "c0", m)?,
                need(self.c1, "c1", m)?,
                need(self.c2, "c2", m)?,
            ),
            "neo-hookean" => Material::neo_hookean(need(self.shear_modulus, "shear_modulus", m)?),
            "st-venant-kirchhoff" => Material::st_venant_kirchhoff(
                need(self.youngs_modulus, "youngs_modulus", m)?,
                need(self.poisson_ratio, "poisson_ratio", m)?,
            ),
            other => Err(ShellError::param(
                "material",
                format!("`{other}`: expected fung, neo-hookean or st-venant-kirchhoff"),
            )),
        }
    }
}

/// A monitored point resolved: name, patch index, (u, v).
pub type MonitorPoint = (String, usize, [f64; 2]);
