//! Prescribed interface data (kind `prescribed`): outputs given as functions of time, inputs
//! read and reported but not acted on. Plays any role when one physics is profiled alone:
//! prescribed wall motion for the fluid, a prescribed load for a structure.
//!
//! ```toml
//! [participants.params.outputs.displacement]
//! len = 300                 # values of the field
//! value = 0.0               # g(t) = value + amplitude sin(2π frequency t + phase)
//! amplitude = 0.01
//! frequency = 1.1628
//! # table = [[0.0, 0.0], [0.25, 1.0]]   # or g(t) piecewise linear (constant outside)
//! # profile = [ ... len values ... ]     # output i = profile[i] g(t) (default 1)
//! ```

use std::collections::BTreeMap;

use protocol::message::{Configure, FieldDecl, Quantity, StepInfo};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};
use serde::{Deserialize, Serialize};

use crate::parse;

/// One prescribed output.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Prescription {
    /// Number of values.
    pub len: usize,
    /// Constant part of g(t).
    #[serde(default)]
    pub value: f64,
    /// Amplitude of the sinusoidal part of g(t).
    #[serde(default)]
    pub amplitude: f64,
    /// Frequency of the sinusoidal part, in Hz.
    #[serde(default)]
    pub frequency: f64,
    /// Phase of the sinusoidal part, in rad.
    #[serde(default)]
    pub phase: f64,
    /// g(t) as a piecewise linear table of (t, value), instead of value + sinusoid.
    pub table: Option<Vec<[f64; 2]>>,
    /// Spatial profile: output i = profile\[i\] g(t).
    pub profile: Option<Vec<f64>>,
}

impl Prescription {
    /// g(t).
    pub fn g(&self, t: f64) -> f64 {
        match &self.table {
            Some(tab) => {
                let i = tab.partition_point(|p| p[0] <= t);
                if i == 0 {
                    tab[0][1]
                } else if i == tab.len() {
                    tab[tab.len() - 1][1]
                } else {
                    let (a, b) = (tab[i - 1], tab[i]);
                    a[1] + (b[1] - a[1]) * (t - a[0]) / (b[0] - a[0])
                }
            }
            None => {
                self.value
                    + self.amplitude
                        * (2.0 * std::f64::consts::PI * self.frequency * t + self.phase).sin()
            }
        }
    }

    fn fill(&self, t: f64, out: &mut [f64]) {
        let g = self.g(t);
        match &self.profile {
            Some(p) => out.iter_mut().zip(p).for_each(|(o, p)| *o = p * g),
            None => out.fill(g),
        }
    }

    fn check(&self, name: &str) -> Result<(), String> {
        if self.len == 0 {
            return Err(format!("outputs.{name}.len: must be positive"));
        }
        if let Some(p) = &self.profile
            && p.len() != self.len
        {
            return Err(format!(
                "outputs.{name}.profile: {} values for len = {}",
                p.len(),
                self.len
            ));
        }
        if let Some(t) = &self.table {
            if t.is_empty() {
                return Err(format!("outputs.{name}.table: empty"));
            }
            if t.windows(2).any(|w| w[1][0] <= w[0][0]) {
                return Err(format!("outputs.{name}.table: times must increase"));
            }
            if self.value != 0.0 || self.amplitude != 0.0 {
                return Err(format!(
                    "outputs.{name}: give either table or value/amplitude"
                ));
            }
        }
        Ok(())
    }
}

/// Parameters of the prescribed stub.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PrescribedParams {
    /// One prescription per output field.
    #[serde(default)]
    pub outputs: BTreeMap<String, Prescription>,
}

impl PrescribedParams {
    /// Validates against the participant's outputs.
    ///
    /// # Errors
    /// A message naming the field.
    pub fn check(&self, outputs: &[String]) -> Result<(), String> {
        for name in outputs {
            self.outputs
                .get(name)
                .ok_or_else(|| {
                    format!("outputs.{name}: no prescription for output field `{name}`")
                })?
                .check(name)?;
        }
        if let Some(extra) = self.outputs.keys().find(|k| !outputs.contains(k)) {
            return Err(format!(
                "outputs.{extra}: `{extra}` is not an output of this participant"
            ));
        }
        Ok(())
    }
}

/// The prescribed stub.
pub struct Prescribed {
    p: PrescribedParams,
    names: Vec<String>,
    inputs: Vec<String>,
    norms: Vec<f64>,
}

impl Prescribed {
    /// From the participant's parameters.
    ///
    /// # Errors
    /// Bad parameters.
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let p: PrescribedParams = parse(&cfg.params_toml)?;
        p.check(&cfg.outputs)?;
        Ok(Self {
            p,
            names: cfg.outputs.clone(),
            inputs: cfg.inputs.clone(),
            norms: vec![0.0; cfg.inputs.len()],
        })
    }
}

impl Subsolver for Prescribed {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        let mut d: Vec<FieldDecl> = cfg
            .inputs
            .iter()
            .map(|n| FieldDecl {
                name: n.clone(),
                len: None,
                follows: None,
            })
            .collect();
        for n in &cfg.outputs {
            d.push(FieldDecl {
                name: n.clone(),
                len: Some(self.p.outputs[n].len),
                follows: None,
            });
        }
        Ok(d)
    }
    fn initial_outputs(&mut self, out: &mut Outputs<'_, '_>) -> SolverResult<()> {
        for (i, n) in self.names.iter().enumerate() {
            self.p.outputs[n].fill(0.0, out.at(i));
        }
        Ok(())
    }
    fn solve(
        &mut self,
        st: &StepInfo,
        _: u32,
        i: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        for k in 0..i.len() {
            self.norms[k] = i.at(k).iter().map(|x| x * x).sum::<f64>().sqrt();
        }
        for (k, n) in self.names.iter().enumerate() {
            self.p.outputs[n].fill(st.t_alpha_f(), o.at(k));
        }
        Ok(())
    }
    fn accept(&mut self, _: &StepInfo) -> SolverResult<Vec<Quantity>> {
        Ok(self
            .inputs
            .iter()
            .zip(&self.norms)
            .map(|(n, v)| Quantity {
                name: format!("{n}.norm"),
                value: *v,
            })
            .collect())
    }
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        Ok(Vec::new())
    }
    fn read_checkpoint(&mut self, _: &[u8]) -> SolverResult<()> {
        Ok(())
    }
}
