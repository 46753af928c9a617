//! Replay of recorded interface data (kind `replay`): the outputs of a participant of an
//! earlier run, read from that run's `interface.h5`, step by step. Lets one physics be rerun
//! alone against exactly the data its partners produced.
//!
//! ```toml
//! [participants.params]
//! file = "../run-1/interface.h5"   # relative to the case file
//! participant = "fluid"            # whose outputs to replay (default: this participant's name)
//! ```

use std::path::PathBuf;

use protocol::message::{Configure, FieldDecl, Quantity, StepInfo, history};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};
use serde::{Deserialize, Serialize};

use crate::parse;

/// Parameters of the replay stub.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayParams {
    /// The recorded history.
    pub file: PathBuf,
    /// The recorded participant (default: the same name).
    pub participant: Option<String>,
}

struct Track {
    initial: Vec<f64>,
    values: Vec<f64>,
    len: usize,
}

/// The replay stub.
pub struct Replay {
    tracks: Vec<Track>,
    steps: Vec<u64>,
    file: PathBuf,
}

impl Replay {
    /// Opens the history and reads the recorded outputs.
    ///
    /// # Errors
    /// A missing file, a field not recorded, a record that does not fit.
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let p: ReplayParams = parse(&cfg.params_toml)?;
        let file = PathBuf::from(&cfg.case_dir).join(&p.file);
        let who = p.participant.unwrap_or_else(|| cfg.participant.clone());
        // Without HDF5's file lock: the recorded run has ended, and its writer's lock can
        // outlive it in a process forked while the file was open.
        let h5 = hdf5::File::with_options()
            .with_fapl(|p| p.file_locking(false))
            .open(&file)
            .map_err(|e| format!("file = {}: {e}", file.display()))?;
        let steps: Vec<u64> = h5
            .dataset(history::STEPS)
            .and_then(|d| d.read_raw::<u64>())
            .map_err(|e| format!("{}: {}: {e}", file.display(), history::STEPS))?;
        let mut tracks = Vec::new();
        for name in &cfg.outputs {
            let g = history::field_group(&who, name);
            let read = |ds: &str| -> SolverResult<(Vec<f64>, Vec<usize>)> {
                let d = h5.dataset(&format!("{g}/{ds}")).map_err(|e| {
                    format!(
                        "{}: no recorded output `{name}` of `{who}` ({g}/{ds}): {e}",
                        file.display()
                    )
                })?;
                Ok((d.read_raw::<f64>()?, d.shape()))
            };
            let (initial, _) = read("initial")?;
            let (values, shape) = read("values")?;
            if shape.len() != 2 || shape[1] != initial.len() || shape[0] < steps.len() {
                return Err(format!(
                    "{}: {g}/values has shape {shape:?}, expected ({}, {})",
                    file.display(),
                    steps.len(),
                    initial.len()
                )
                .into());
            }
            tracks.push(Track {
                len: initial.len(),
                initial,
                values,
            });
        }
        if cfg.steps > steps.len() as u64 {
            return Err(format!(
                "{} holds {} recorded steps; this run takes {}",
                file.display(),
                steps.len(),
                cfg.steps
            )
            .into());
        }
        Ok(Self {
            tracks,
            steps,
            file,
        })
    }
}

impl Subsolver for Replay {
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
        for (n, t) in cfg.outputs.iter().zip(&self.tracks) {
            d.push(FieldDecl {
                name: n.clone(),
                len: Some(t.len),
                follows: None,
            });
        }
        Ok(d)
    }
    fn initial_outputs(&mut self, out: &mut Outputs<'_, '_>) -> SolverResult<()> {
        for (k, t) in self.tracks.iter().enumerate() {
            out.at(k).copy_from_slice(&t.initial);
        }
        Ok(())
    }
    fn solve(
        &mut self,
        st: &StepInfo,
        _: u32,
        _: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let row = self
            .steps
            .iter()
            .position(|s| *s == st.step)
            .ok_or_else(|| format!("{}: step {} was not recorded", self.file.display(), st.step))?;
        for (k, t) in self.tracks.iter().enumerate() {
            o.at(k)
                .copy_from_slice(&t.values[row * t.len..(row + 1) * t.len]);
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
