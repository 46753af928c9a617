//! The coupler's own state at a step boundary (preCICE's checkpointing, from the coupler's
//! side): what a restarted run needs from the coupler to go on from step n as if it had not
//! stopped. Each participant keeps its own state (its displacements, velocities, the fluid's
//! mesh); this module keeps what only the coupler holds:
//!
//! - the step reached and its end time, and the case it belongs to;
//! - every interface field's value sent to its readers (x) and the value its readers used in
//!   the step's last coupling iteration (what the history records), by name and length, so
//!   that the multiplier λⁿ and the coupler's other fields resume exactly;
//! - the penalty dissipation summed so far.
//!
//! The acceleration's kept columns (IQN-ILS reuse) are not part of it: a restarted run starts
//! the next window with an empty history, which changes the number of coupling iterations of
//! the first windows, not the converged solution.
//!
//! The file is bincode of [`Checkpoint`]; [`Checkpoint::restore`] refuses a checkpoint whose
//! fields do not match the run's by name and length, naming the first that differs.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::CouplerError;
use crate::fields::Field;

/// The checkpoint's file name in the output directory.
pub const FILE: &str = "coupler.ckpt";

/// The format version written in every checkpoint.
const VERSION: u32 = 1;

/// One field's values in a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldState {
    /// Its name in the case.
    pub name: String,
    /// x: what its readers get next.
    pub value: Vec<f64>,
    /// What its readers used in the last coupling iteration of the step.
    pub consumed: Vec<f64>,
}

/// The coupler's state after step `step` was accepted.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Format version ([`VERSION`]).
    pub version: u32,
    /// The case's name.
    pub case: String,
    /// The last accepted step.
    pub step: u64,
    /// Its end time, s.
    pub t: f64,
    /// Penalty dissipation so far.
    pub dissipation: f64,
    /// Every interface field.
    pub fields: Vec<FieldState>,
}

impl Checkpoint {
    /// The state of `fields` after step `step` (ending at `t`) of case `case`.
    pub(crate) fn take(case: &str, step: u64, t: f64, dissipation: f64, fields: &[Field]) -> Self {
        Self {
            version: VERSION,
            case: case.to_owned(),
            step,
            t,
            dissipation,
            fields: fields
                .iter()
                .map(|f| FieldState {
                    name: f.name.clone(),
                    value: f.value.clone(),
                    consumed: f.consumed.clone(),
                })
                .collect(),
        }
    }

    /// Puts the values back into `fields` (every field's length already negotiated), marking
    /// each as changed so that its readers are sent it.
    ///
    /// # Errors
    /// [`CouplerError::Interface`] naming the first field missing, extra or of another length.
    #[cfg_attr(not(test), expect(dead_code, reason = "a restarted run reads it back"))]
    pub(crate) fn restore(&self, fields: &mut [Field]) -> Result<(), CouplerError> {
        if self.fields.len() != fields.len() {
            return Err(CouplerError::Interface(format!(
                "checkpoint of step {} has {} fields, the run {}",
                self.step,
                self.fields.len(),
                fields.len()
            )));
        }
        for (s, f) in self.fields.iter().zip(fields.iter()) {
            if s.name != f.name || s.value.len() != f.len || s.consumed.len() != f.len {
                return Err(CouplerError::Interface(format!(
                    "checkpoint of step {}: field `{}` ({} values) where the run has `{}` ({} \
                     values)",
                    self.step,
                    s.name,
                    s.value.len(),
                    f.name,
                    f.len
                )));
            }
        }
        for (s, f) in self.fields.iter().zip(fields.iter_mut()) {
            f.value.copy_from_slice(&s.value);
            f.raw.copy_from_slice(&s.value);
            f.prev_raw.copy_from_slice(&s.value);
            f.consumed.copy_from_slice(&s.consumed);
            f.version += 1;
        }
        Ok(())
    }

    /// Writes the checkpoint to `path` (a temporary file renamed over it, so a crash while
    /// writing leaves the previous checkpoint intact).
    ///
    /// # Errors
    /// [`CouplerError::Output`] naming the file.
    pub fn write(&self, path: &Path) -> Result<(), CouplerError> {
        let err = |detail: String| CouplerError::Output {
            path: path.display().to_string(),
            detail,
        };
        let bytes = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| err(e.to_string()))?;
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, bytes).map_err(|e| err(e.to_string()))?;
        std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
    }

    /// Reads a checkpoint written by [`Checkpoint::write`].
    ///
    /// # Errors
    /// [`CouplerError::Output`] naming the file: unreadable, truncated, or of another version.
    pub fn read(path: &Path) -> Result<Self, CouplerError> {
        let err = |detail: String| CouplerError::Output {
            path: path.display().to_string(),
            detail,
        };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        let (c, used): (Self, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
                .map_err(|e| err(format!("not a coupler checkpoint: {e}")))?;
        if used != bytes.len() {
            return Err(err(format!(
                "{} bytes after the checkpoint",
                bytes.len() - used
            )));
        }
        if c.version != VERSION {
            return Err(err(format!(
                "checkpoint format {} (this coupler reads {VERSION})",
                c.version
            )));
        }
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::Producer;

    fn field(name: &str, values: &[f64]) -> Field {
        let mut f = Field::new(name, Producer::Coupler, vec![0]);
        f.allocate(values.len());
        f.value.copy_from_slice(values);
        f.consumed
            .iter_mut()
            .zip(values)
            .for_each(|(c, v)| *c = 0.5 * v);
        f
    }

    #[test]
    fn a_checkpoint_restores_every_field_bit_for_bit_through_its_file() {
        let lambda = [1.0 / 3.0, -2.5e-17, 7.0e12];
        let fields = vec![field("lambda", &lambda), field("u", &[0.1, 0.2])];
        let c = Checkpoint::take("valve", 41, 0.42, 3.5e-9, &fields);
        let dir = std::env::temp_dir().join(format!("ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("coupler.ckpt");
        c.write(&path).unwrap();
        let back = Checkpoint::read(&path).unwrap();
        assert_eq!(back, c);
        let mut fresh = vec![field("lambda", &[0.0; 3]), field("u", &[0.0; 2])];
        back.restore(&mut fresh).unwrap();
        for (a, b) in fresh.iter().zip(&fields) {
            assert_eq!(a.value, b.value);
            assert_eq!(a.consumed, b.consumed);
            assert_eq!(a.raw, b.value);
            assert_eq!(a.version, 1, "readers must be sent the restored value");
        }
        // A truncated file is refused, naming the file.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let e = Checkpoint::read(&path).unwrap_err().to_string();
        assert!(e.contains("coupler.ckpt"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_checkpoint_of_other_fields_is_refused_by_name_and_length() {
        let c = Checkpoint::take("valve", 3, 0.03, 0.0, &[field("lambda", &[1.0, 2.0])]);
        let e = c
            .restore(&mut [field("lambda", &[0.0; 3])])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`lambda` (2 values)") && e.contains("(3 values)"),
            "{e}"
        );
        let e = c
            .restore(&mut [field("traction", &[0.0; 2])])
            .unwrap_err()
            .to_string();
        assert!(e.contains("`traction`"), "{e}");
        let e = c.restore(&mut []).unwrap_err().to_string();
        assert!(e.contains("1 fields, the run 0"), "{e}");
    }
}
