//! Results of a run: the HDF5 interface history and `summary.json`.
//!
//! `interface.h5` (layout in [`protocol::message::history`]): per field a group
//! `/fields/<producer>/<field>` with `initial` (len) and `values` (records × len: what the
//! consumers used in the last coupling iteration of the step, the accelerated value for an
//! accelerated field), and per record
//! `/steps/step`, `/steps/time`, `/steps/iterations`. Each record is flushed as it is written,
//! so a run that is killed leaves a readable file with every step recorded so far.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use protocol::message::{Timings, history};
use serde::{Deserialize, Serialize};

use crate::error::CouplerError;

fn h5err(path: &Path) -> impl Fn(hdf5::Error) -> CouplerError + '_ {
    move |e| CouplerError::Output {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

/// The writer of `interface.h5`.
pub struct History {
    path: PathBuf,
    file: hdf5::File,
    fields: Vec<(hdf5::Dataset, usize)>,
    step: hdf5::Dataset,
    time: hdf5::Dataset,
    iterations: hdf5::Dataset,
    records: usize,
}

impl History {
    /// Creates the file with one track per `(producer, field, initial values)`.
    ///
    /// # Errors
    /// [`CouplerError::Output`].
    pub fn create(path: &Path, tracks: &[(String, String, &[f64])]) -> Result<Self, CouplerError> {
        let e = h5err(path);
        let file = hdf5::File::create(path).map_err(&e)?;
        let fields_g = file.create_group("fields").map_err(&e)?;
        let mut fields = Vec::new();
        for (producer, name, initial) in tracks {
            let pg = match fields_g.group(producer) {
                Ok(g) => g,
                Err(_) => fields_g.create_group(producer).map_err(&e)?,
            };
            let g = pg.create_group(name).map_err(&e)?;
            let len = initial.len();
            g.new_dataset::<f64>()
                .shape(len)
                .create("initial")
                .map_err(&e)?
                .write_raw(initial)
                .map_err(&e)?;
            let ds = g
                .new_dataset::<f64>()
                .chunk((1, len.max(1)))
                .shape((0.., len))
                .create("values")
                .map_err(&e)?;
            fields.push((ds, len));
        }
        file.create_group("steps").map_err(&e)?;
        let step = file
            .new_dataset::<u64>()
            .chunk(1024)
            .shape(0..)
            .create(history::STEPS)
            .map_err(&e)?;
        let time = file
            .new_dataset::<f64>()
            .chunk(1024)
            .shape(0..)
            .create(history::TIME)
            .map_err(&e)?;
        let iterations = file
            .new_dataset::<u64>()
            .chunk(1024)
            .shape(0..)
            .create(history::ITERATIONS)
            .map_err(&e)?;
        file.flush().map_err(&e)?;
        Ok(Self {
            path: path.into(),
            file,
            fields,
            step,
            time,
            iterations,
            records: 0,
        })
    }

    /// Opens the file of a run being resumed, keeping its first `records` records (those up
    /// to the checkpoint) and dropping the rest, which the resumed run writes again. The
    /// tracks must be the file's.
    ///
    /// # Errors
    /// [`CouplerError::Output`]: no such file, another set of tracks, fewer records.
    pub fn reopen(
        path: &Path,
        tracks: &[(String, String, &[f64])],
        records: u64,
    ) -> Result<Self, CouplerError> {
        let e = h5err(path);
        let bad = |detail: String| CouplerError::Output {
            path: path.display().to_string(),
            detail,
        };
        let file = hdf5::File::open_rw(path).map_err(&e)?;
        let n = usize::try_from(records).unwrap_or(usize::MAX);
        let mut fields = Vec::new();
        for (producer, name, initial) in tracks {
            let ds = file
                .dataset(&format!("fields/{producer}/{name}/values"))
                .map_err(|_| bad(format!("no track {producer}/{name}: another run's file")))?;
            let shape = ds.shape();
            if shape.len() != 2 || shape[1] != initial.len() || shape[0] < n {
                return Err(bad(format!(
                    "track {producer}/{name} is {shape:?}, the resumed run needs at least \
                     {n} records of {}",
                    initial.len()
                )));
            }
            ds.resize((n, initial.len())).map_err(&e)?;
            fields.push((ds, initial.len()));
        }
        let open = |name: &str| -> Result<hdf5::Dataset, CouplerError> {
            let ds = file.dataset(name).map_err(&e)?;
            ds.resize(n).map_err(&e)?;
            Ok(ds)
        };
        let (step, time, iterations) = (
            open(history::STEPS)?,
            open(history::TIME)?,
            open(history::ITERATIONS)?,
        );
        file.flush().map_err(&e)?;
        Ok(Self {
            path: path.into(),
            file,
            fields,
            step,
            time,
            iterations,
            records: n,
        })
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records as u64
    }

    /// Appends one record (the fields in the order of `create`) and flushes.
    ///
    /// # Errors
    /// [`CouplerError::Output`].
    pub fn record(
        &mut self,
        step: u64,
        time: f64,
        iterations: u32,
        values: &[&[f64]],
    ) -> Result<(), CouplerError> {
        let e = h5err(&self.path);
        let n = self.records;
        for ((ds, len), v) in self.fields.iter().zip(values) {
            ds.resize((n + 1, *len)).map_err(&e)?;
            ds.write_slice(*v, (n, ..)).map_err(&e)?;
        }
        for (ds, v) in [
            (&self.step, step as f64),
            (&self.time, time),
            (&self.iterations, f64::from(iterations)),
        ] {
            ds.resize(n + 1).map_err(&e)?;
            if ds.dtype().map_err(&e)?.is::<u64>() {
                ds.write_slice(&[v as u64][..], n..n + 1).map_err(&e)?;
            } else {
                ds.write_slice(&[v][..], n..n + 1).map_err(&e)?;
            }
        }
        self.records += 1;
        self.file.flush().map_err(&e)?;
        Ok(())
    }
}

/// One step in the summary.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step index.
    pub step: u64,
    /// t(n+1).
    pub time: f64,
    /// Coupling iterations.
    pub iterations: u32,
    /// Whether every convergence measure held.
    pub converged: bool,
    /// Final relative residual ‖x̃ − x‖/‖x̃‖ per measured field.
    pub residuals: BTreeMap<String, f64>,
    /// Wall time of the step (prediction, coupling iterations, multiplier update and
    /// acceptance), s.
    #[serde(default)]
    pub seconds: f64,
}

/// What the summary says of one participant.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ParticipantSummary {
    /// Role.
    pub role: String,
    /// Kind.
    pub kind: String,
    /// Program.
    pub program: String,
    /// Process id.
    pub pid: Option<u32>,
    /// Wall time split into solve, exchange, waiting, in s.
    pub timings: Timings,
    /// The quantities of its last step or of its end.
    pub quantities: BTreeMap<String, f64>,
}

/// The coupler's own time, in s.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct CouplerTimings {
    /// Acceleration, convergence tests, multiplier update, output.
    pub compute: f64,
    /// Writing and reading fields, sending messages.
    pub exchange: f64,
    /// Waiting for participants.
    pub waiting: f64,
    /// Writing results.
    pub output: f64,
}

/// `summary.json`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Summary {
    /// "ok", "running", or the error.
    pub status: String,
    /// Case name.
    pub case: String,
    /// Case file.
    pub case_file: String,
    /// Run id.
    pub run_id: String,
    /// Steps done.
    pub steps: u64,
    /// Steps asked for.
    pub steps_planned: u64,
    /// Simulated time reached, in s.
    pub simulated_time: f64,
    /// Wall time, in s.
    pub wall_time: f64,
    /// Mean coupling iterations per step.
    pub mean_iterations: f64,
    /// Largest coupling iterations in a step.
    pub max_iterations: u32,
    /// What the case does at the iteration limit: "fail" (default) or "continue".
    pub on_max_iterations: String,
    /// Steps accepted without convergence (`on_max_iterations = "continue"`).
    pub unconverged_steps: u64,
    /// Their indices.
    pub unconverged: Vec<u64>,
    /// Per step.
    pub step_records: Vec<StepRecord>,
    /// Per participant.
    pub participants: BTreeMap<String, ParticipantSummary>,
    /// The coupler's time.
    pub coupler: CouplerTimings,
    /// Time series of the quantities every participant (and the coupler) report per step,
    /// keyed `participant.quantity`.
    pub series: BTreeMap<String, Vec<f64>>,
    /// The checkpoint steps this run was resumed from (`--resume`), in order.
    #[serde(default)]
    pub resumed_from: Vec<u64>,
    /// The valve's figures over the cycle, for a case with `[cycle]` ([`crate::cycle`]).
    #[serde(default)]
    pub cycle: Option<crate::cycle::CycleFigures>,
}

impl Summary {
    /// Writes `summary.json` atomically (a reader never sees half a file).
    ///
    /// # Errors
    /// [`CouplerError::Output`].
    pub fn write(&self, dir: &Path) -> Result<(), CouplerError> {
        let path = dir.join("summary.json");
        let tmp = dir.join(".summary.json.tmp");
        let e = |x: String| CouplerError::Output {
            path: path.display().to_string(),
            detail: x,
        };
        let text = serde_json::to_string_pretty(self).map_err(|x| e(x.to_string()))?;
        std::fs::write(&tmp, text).map_err(|x| e(x.to_string()))?;
        std::fs::rename(&tmp, &path).map_err(|x| e(x.to_string()))
    }

    /// Reads a `summary.json`.
    ///
    /// # Errors
    /// A message with the path.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}
