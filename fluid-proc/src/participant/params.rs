//! The fluid participant's case parameters (`[participant.params]`; the table and its
//! defaults are in [`super`]'s documentation).

use std::path::PathBuf;

use iga::multipatch::Multipatch;
use iga::multipatch::ogrid_pipe as pipe;
use serde::Deserialize;

use crate::FluidError;
use crate::vms::Stabilization;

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
    /// Newton's relative tolerance per solve, against the window's first (predictor)
    /// residual (default 1e-8, [`crate::solver::NewtonParams`]). Under a coupling converged
    /// to a relative 1e-3, a solve to 1e-6 leaves an error a thousand times below the
    /// coupling's (on the closing case: 1.80 tangent solves per coupling iteration
    /// against 2.17, README).
    #[serde(default = "newton_rtol")]
    pub newton_rtol: f64,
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
    /// The Gorlin effective orifice area, every step.
    pub gorlin: Option<GorlinSpec>,
    /// The VMS constants (`c_i`, `c_t`, `s_shell`; [`Stabilization`]).
    #[serde(default)]
    pub stabilization: StabilizationSpec,
}

/// The VMS constants a case may set; those it leaves out keep [`Stabilization::default`].
#[derive(Clone, Copy, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilizationSpec {
    /// C_I.
    pub c_i: Option<f64>,
    /// C_t.
    pub c_t: Option<f64>,
    /// The factor on τ_M in the elements an immersed surface cuts.
    pub s_shell: Option<f64>,
    /// The band around the surface where τ_M is scaled too, cm (≥ 0).
    pub shell_band: Option<f64>,
    /// The factor on τ_M in the band's uncut elements.
    pub s_band: Option<f64>,
}

impl StabilizationSpec {
    /// The constants.
    ///
    /// # Errors
    /// A constant that is not finite and positive, naming it.
    pub fn build(&self) -> Result<Stabilization, FluidError> {
        let d = Stabilization::default();
        let get = |v: Option<f64>, name: &str, default: f64| match v {
            None => Ok(default),
            Some(x) if x.is_finite() && x > 0.0 => Ok(x),
            Some(x) => Err(FluidError::parameter(
                &format!("stabilization.{name}"),
                format!("must be finite and > 0, got {x}"),
            )),
        };
        Ok(Stabilization {
            c_i: get(self.c_i, "c_i", d.c_i)?,
            c_t: get(self.c_t, "c_t", d.c_t)?,
            s_shell: get(self.s_shell, "s_shell", d.s_shell)?,
            shell_band: match self.shell_band {
                None => d.shell_band,
                Some(x) if x.is_finite() && x >= 0.0 => x,
                Some(x) => {
                    return Err(FluidError::parameter(
                        "stabilization.shell_band",
                        format!("must be finite and ≥ 0, got {x}"),
                    ));
                }
            },
            s_band: get(self.s_band, "s_band", d.s_band)?,
        })
    }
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

/// The Gorlin formula (paper eq. 19): EOA = Q / (50 √Δp), Q in mL/s through a face, Δp in
/// mmHg from a probe upstream (the LV outflow tract) to the fastest point of the flow beyond a
/// plane downstream (the jet's vena contracta).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GorlinSpec {
    /// The upstream probe (one of `probe`).
    pub upstream: String,
    /// The face whose flow rate is Q (its magnitude).
    pub flow: String,
    /// A point of the plane beyond which the fastest point is sought, cm.
    pub origin: [f64; 3],
    /// Its normal, pointing downstream.
    pub normal: [f64; 3],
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

fn newton_rtol() -> f64 {
    crate::solver::NewtonParams::default().rtol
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

/// The lumen mesh: an O-grid pipe, a box, or a named volume of a geometry file.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshParams {
    /// A box of uniform elements (faces `x0`, `x1`, `y0`, `y1`, `z0`, `z1`).
    #[serde(rename = "box")]
    pub block: Option<BoxMesh>,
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

/// A box [lo, hi] of `elements` uniform elements per axis, of degree `degree` (default 2).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxMesh {
    /// The low corner, cm.
    pub lo: [f64; 3],
    /// The high corner, cm.
    pub hi: [f64; 3],
    /// Elements along x, y, z.
    pub elements: [usize; 3],
    /// The degree in every direction.
    #[serde(default = "two")]
    pub degree: usize,
}

fn two() -> usize {
    2
}

impl BoxMesh {
    fn build(&self) -> Result<Multipatch, FluidError> {
        let ok = (0..3)
            .all(|d| self.lo[d].is_finite() && self.hi[d].is_finite() && self.hi[d] > self.lo[d]);
        if !ok || self.elements.contains(&0) || !(1..=4).contains(&self.degree) {
            return Err(FluidError::parameter(
                "mesh.box",
                format!(
                    "need finite lo < hi on every axis, element counts ≥ 1 and degree 1–4, got \
                     lo {:?}, hi {:?}, elements {:?}, degree {}",
                    self.lo, self.hi, self.elements, self.degree
                ),
            ));
        }
        let e = self.elements;
        iga::multipatch::block(self.lo, self.hi)
            .refined_with(|_| ([self.degree; 3], e))
            .map_err(|err| FluidError::parameter("mesh.box", err.to_string()))
    }
}

impl MeshParams {
    /// The mesh (files relative to `case_dir`).
    ///
    /// # Errors
    /// Missing or contradictory fields, a bad file, naming the field.
    pub fn build(&self, case_dir: &std::path::Path) -> Result<Multipatch, FluidError> {
        if let Some(b) = &self.block {
            if self.file.is_some()
                || self.radius.is_some()
                || self.length.is_some()
                || self.elements.is_some()
            {
                return Err(FluidError::parameter(
                    "mesh",
                    "give either `box`, `file` or the pipe's radius, length, elements",
                ));
            }
            return b.build();
        }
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
    /// The same table from a CSV file relative to the case file (t s, p mmHg; one header row;
    /// [`crate::waveform::read_csv_mmhg`]).
    pub table_csv: Option<String>,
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
    /// The velocity components a `velocity` face prescribes (0, 1, 2; default all): `[2]`
    /// on a plane z = const is a slip wall.
    pub components: Option<Vec<usize>>,
    /// A parabolic profile across the face on a `velocity` face.
    pub parabola: Option<Parabola>,
    /// A pulsatile time factor on a `velocity` face.
    pub pulse: Option<Pulse>,
}

/// The profile 4 (s − lo)(hi − s)/(hi − lo)² of the coordinate s = x[axis]: 1 midway, 0 at
/// lo and hi (a channel's Poiseuille profile; `value` is then the peak velocity).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parabola {
    /// The axis across the face (0, 1, 2).
    pub axis: usize,
    /// Where the profile vanishes, cm.
    pub lo: f64,
    /// Where it vanishes again, cm.
    pub hi: f64,
}

impl Parabola {
    /// The factor at `x`.
    pub fn at(&self, x: [f64; 3]) -> f64 {
        let s = x[self.axis];
        4.0 * (s - self.lo) * (self.hi - s) / ((self.hi - self.lo) * (self.hi - self.lo))
    }
}

/// The time factor mean + amplitude sin(2π t / period), reached linearly from 0 over the first
/// `ramp` seconds (the factor at t < ramp is t/ramp times the factor at `ramp`).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pulse {
    /// The mean.
    pub mean: f64,
    /// The amplitude.
    #[serde(default)]
    pub amplitude: f64,
    /// The period, s.
    #[serde(default = "one")]
    pub period: f64,
    /// The ramp, s (default 0: none).
    #[serde(default)]
    pub ramp: f64,
}

impl Pulse {
    fn wave(&self, t: f64) -> f64 {
        self.mean + self.amplitude * (2.0 * std::f64::consts::PI * t / self.period).sin()
    }

    /// The factor at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        if t < self.ramp {
            t / self.ramp * self.wave(self.ramp)
        } else {
            self.wave(t)
        }
    }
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

/// A `velocity` face whose datum changes in time: its profile, projected once (less the
/// unknowns a no-slip face holds), and its time factor.
pub(super) struct TimedVelocity {
    pub data: Vec<(usize, f64)>,
    pub pulse: Pulse,
}

impl TimedVelocity {
    /// Prescribes the face's velocity at time `t`.
    pub fn set(&self, s: &mut crate::solver::FluidSolver, t: f64) {
        s.set_velocity_data(&self.data, self.pulse.at(t));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pulse starts from rest, meets the wave at the end of its ramp, and is the wave
    /// after it; the parabola is 1 midway and 0 at its ends.
    #[test]
    fn the_pulse_ramps_onto_its_wave_and_the_parabola_peaks_midway() {
        let p = Pulse {
            mean: 1.1,
            amplitude: 1.0,
            period: 1.0,
            ramp: 0.02,
        };
        let wave = |t: f64| 1.1 + (2.0 * std::f64::consts::PI * t).sin();
        assert_eq!(p.at(0.0), 0.0);
        assert!((p.at(0.01) - 0.5 * wave(0.02)).abs() < 1e-15);
        assert!((p.at(0.02) - wave(0.02)).abs() < 1e-15);
        assert!((p.at(0.25) - 2.1).abs() < 1e-15);
        let q = Parabola {
            axis: 1,
            lo: 0.0,
            hi: 1.61,
        };
        assert!((q.at([3.0, 0.805, 0.5]) - 1.0).abs() < 1e-15);
        assert!(q.at([3.0, 0.0, 0.5]).abs() < 1e-15 && q.at([3.0, 1.61, 0.5]).abs() < 1e-15);
    }

    /// A box of 5 × 2 × 1 quadratic elements has those elements and its six faces.
    #[test]
    fn a_box_mesh_has_its_elements_and_faces() {
        let m = BoxMesh {
            lo: [0.0; 3],
            hi: [8.0, 1.61, 1.0],
            elements: [5, 2, 1],
            degree: 2,
        }
        .build()
        .unwrap();
        assert_eq!(m.num_elements(), 10);
        for f in ["x0", "x1", "y0", "y1", "z0", "z1"] {
            assert!(m.boundary(f).is_ok(), "{f}");
        }
        let bad = BoxMesh {
            lo: [0.0; 3],
            hi: [1.0, -1.0, 1.0],
            elements: [1, 1, 1],
            degree: 2,
        }
        .build()
        .unwrap_err();
        assert!(bad.to_string().contains("mesh.box"), "{bad}");
    }
}
