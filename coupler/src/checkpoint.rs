//! The coupler's side of checkpoint and restart (preCICE's checkpointing, from the coupler's
//! side): what a restarted run needs from the coupler to go on from step n exactly as if it
//! had not stopped. Each participant keeps its own state (`Down::WriteCheckpoint`: its
//! generalized-α state, the fluid's outlets, λ's consumers their copies); this module keeps
//! what only the coupler holds:
//!
//! - the step reached and its end time, the case it belongs to (its whole text, so that a
//!   checkpoint of another case is refused naming the first entry that differs) and the
//!   program's version;
//! - every interface field: the value its readers get next, the producer's last output and
//!   the one before, the value its readers used in the step's last coupling iteration (what
//!   the history records) and the window start (the extrapolation's xⁿ⁻¹): the multiplier
//!   λⁿ and the coupler's other fields resume bit for bit;
//! - the penalty dissipation summed so far, the summary so far (every series and step
//!   record) and the number of records in `interface.h5`.
//!
//! **What a checkpoint resets.** The acceleration's kept columns (IQN-ILS reuse, Aitken's
//! last ω) and the participants' speed caches (the fluid's kept ILU factors and its point
//! location hints) are not written: at every checkpoint step the run drops them, whether or
//! not it is interrupted there, so that a resumed run and an uninterrupted one take the same
//! iterations from the checkpoint on (bit-identical results), at the price of a few more
//! coupling iterations in the window after each checkpoint.
//!
//! **Layout.** `<out>/checkpoint/` holds `coupler.ckpt` and `<participant>.ckpt` of one step.
//! A new checkpoint is written into `<out>/checkpoint.new/` (each participant its file, then
//! the coupler its own, last: a directory without `coupler.ckpt` is incomplete), which then
//! replaces `checkpoint/` by two renames; a crash or a full disk at any point leaves one
//! complete checkpoint, found by [`latest`].

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::CouplerError;
use crate::case::Case;
use crate::fields::Field;
use crate::output::Summary;

/// The coupler's file in a checkpoint directory.
pub const FILE: &str = "coupler.ckpt";
/// The directory of the last complete checkpoint, in the output directory.
pub const DIR: &str = "checkpoint";
/// Where the next one is written.
const NEW: &str = "checkpoint.new";
/// Where the previous one is while the new one takes its place.
const OLD: &str = "checkpoint.old";

/// The format version written in every checkpoint.
const VERSION: u32 = 3;

/// One field's values in a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldState {
    /// Its name in the case.
    pub name: String,
    /// x: what its readers get next.
    pub value: Vec<f64>,
    /// x̃: the producer's last output.
    pub raw: Vec<f64>,
    /// The output before it.
    pub prev_raw: Vec<f64>,
    /// What its readers used in the last coupling iteration of the step.
    pub consumed: Vec<f64>,
    /// x at the start of the step's window.
    pub window_start: Vec<f64>,
}

/// The coupler's state after step `step` was accepted.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Format version ([`VERSION`]).
    pub version: u32,
    /// The program's version (`valsalva --version`).
    pub program: String,
    /// The case's name.
    pub case: String,
    /// The case as the run read it (TOML, without `time.steps` and `time.end`: a resumed run
    /// may go further).
    pub case_text: String,
    /// The last accepted step.
    pub step: u64,
    /// Its end time, s.
    pub t: f64,
    /// Penalty dissipation so far.
    pub dissipation: f64,
    /// Every interface field.
    pub fields: Vec<FieldState>,
    /// The summary after the step.
    pub summary: Summary,
    /// Records in `interface.h5`.
    pub history_records: u64,
}

/// The case's text as a checkpoint keeps it: the case as given ([`Case::as_given`]: before
/// its design was built and its prestress computed, so that a resumed run is compared before
/// either is done again), without `time.steps` and `time.end`.
fn case_text(case: &Case) -> String {
    let mut v = case.as_given.clone().unwrap_or_else(|| {
        toml::Value::try_from(case).unwrap_or(toml::Value::Table(Default::default()))
    });
    if let Some(t) = v.get_mut("time").and_then(toml::Value::as_table_mut) {
        t.remove("steps");
        t.remove("end");
    }
    toml::to_string(&v).unwrap_or_default()
}

/// The keys of iteration caps (Newton, coupling, GMRES, prestress) and of the coupling
/// passes after which an accelerated window counts as stalled (`stalled_after`, see
/// [`crate::accel`]): a resumed run may change them. Raising a cap leaves every iterate the
/// same until the old cap would have been reached, so that a run stopped by a cap can be given
/// more iterations and go on from its last checkpoint; `stalled_after` likewise changes
/// nothing in a window that converges before it. Any other change is another case.
pub const ITERATION_CAPS: [&str; 5] = [
    "max_iterations",
    "max_newton_iterations",
    "max_iter",
    "max_gmres",
    "stalled_after",
];

/// The policy at the coupling's pass cap (`coupling.on_max_iterations`: fail, or accept the
/// window): a resumed run may change it too. Every iterate is the same until a window reaches
/// the cap; a run that failed there stopped, so its checkpoints are all before it, and a run
/// that accepted windows keeps them (listed in `unconverged`) and is held to the new policy
/// from its checkpoint on.
pub const CAP_POLICY: &str = "on_max_iterations";

/// The first entry where `a` and `b` differ (a dotted path, arrays indexed), with both values;
/// an iteration cap ([`ITERATION_CAPS`]) or the policy at the cap ([`CAP_POLICY`]) that differs
/// is not one, but is listed in `caps`.
fn first_difference(
    path: &str,
    a: &toml::Value,
    b: &toml::Value,
    caps: &mut Vec<String>,
) -> Option<String> {
    use toml::Value as V;
    let show = |v: Option<&V>| v.map_or("absent".to_owned(), ToString::to_string);
    match (a, b) {
        (V::Table(x), V::Table(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                let (u, w) = (x.get(k), y.get(k));
                let both = |is: fn(&V) -> bool| u.is_none_or(is) && w.is_none_or(is);
                if (ITERATION_CAPS.contains(&k.as_str()) && both(V::is_integer))
                    || (k == CAP_POLICY && both(V::is_str))
                {
                    if u != w {
                        caps.push(format!("`{p}` {} → {}", show(u), show(w)));
                    }
                    return None;
                }
                match (u, w) {
                    (Some(u), Some(w)) => first_difference(&p, u, w, caps),
                    (u, w) => Some(format!("`{p}` is {} there, {} here", show(u), show(w))),
                }
            })
        }
        (V::Array(x), V::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (u, w))| first_difference(&format!("{path}[{i}]"), u, w, caps)),
        // (A NaN in a case, e.g. a table, is the same NaN on resume.)
        (V::Float(x), V::Float(y)) if x.is_nan() && y.is_nan() => None,
        _ if a == b => None,
        _ => Some(format!("`{path}` is {a} there, {b} here")),
    }
}

impl Checkpoint {
    /// The coupler's state after step `step` (ending at `t`) of `case`.
    pub(crate) fn take(
        case: &Case,
        step: u64,
        t: f64,
        dissipation: f64,
        fields: &[Field],
        summary: &Summary,
        history_records: u64,
    ) -> Self {
        Self {
            version: VERSION,
            program: env!("CARGO_PKG_VERSION").to_owned(),
            case: case.case.name.clone(),
            case_text: case_text(case),
            step,
            t,
            dissipation,
            fields: fields
                .iter()
                .map(|f| FieldState {
                    name: f.name.clone(),
                    value: f.value.clone(),
                    raw: f.raw.clone(),
                    prev_raw: f.prev_raw.clone(),
                    consumed: f.consumed.clone(),
                    window_start: f.window_start.clone(),
                })
                .collect(),
            summary: summary.clone(),
            history_records,
        }
    }

    /// Refuses a checkpoint of another case or another program version, naming the
    /// difference (the first entry of the case that differs). Returns the iteration caps and
    /// the policy at the cap that the case changes ([`ITERATION_CAPS`], [`CAP_POLICY`]:
    /// allowed), each as "`path` old → new".
    ///
    /// # Errors
    /// [`CouplerError::Checkpoint`].
    pub fn check_against(&self, case: &Case) -> Result<Vec<String>, CouplerError> {
        let here = env!("CARGO_PKG_VERSION");
        if self.program != here {
            return Err(CouplerError::Checkpoint(format!(
                "written by valsalva {}, this is {here}",
                self.program
            )));
        }
        if self.case != case.case.name {
            return Err(CouplerError::Checkpoint(format!(
                "of case `{}`, not `{}`",
                self.case, case.case.name
            )));
        }
        let theirs: toml::Value = toml::from_str(&self.case_text)
            .map_err(|e| CouplerError::Checkpoint(format!("its case text: {e}")))?;
        let ours: toml::Value = toml::from_str(&case_text(case))
            .map_err(|e| CouplerError::Checkpoint(format!("the case text: {e}")))?;
        let mut caps = Vec::new();
        if let Some(d) = first_difference("", &theirs, &ours, &mut caps) {
            return Err(CouplerError::Checkpoint(format!(
                "of another version of case `{}`: {d}",
                self.case
            )));
        }
        Ok(caps)
    }

    /// Puts the values back into `fields` (every field's length already negotiated), marking
    /// each as changed so that its readers are sent it.
    ///
    /// # Errors
    /// [`CouplerError::Interface`] naming the first field missing, extra or of another length.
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
            f.raw.copy_from_slice(&s.raw);
            f.prev_raw.copy_from_slice(&s.prev_raw);
            f.consumed.copy_from_slice(&s.consumed);
            f.window_start.copy_from_slice(&s.window_start);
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
        // The version first (a u32 in bincode's varint), so that an older format is named
        // as such rather than as garbage.
        let (version, _): (u32, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
                .map_err(|e| err(format!("not a coupler checkpoint: {e}")))?;
        if version != VERSION {
            return Err(err(format!(
                "checkpoint format {version} (this coupler reads {VERSION})"
            )));
        }
        let (c, used): (Self, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
                .map_err(|e| err(format!("not a coupler checkpoint: {e}")))?;
        if used != bytes.len() {
            return Err(err(format!(
                "{} bytes after the checkpoint",
                bytes.len() - used
            )));
        }
        Ok(c)
    }
}

/// The directory a new checkpoint is written into (emptied first).
///
/// # Errors
/// [`CouplerError::Output`].
pub(crate) fn begin(out: &Path) -> Result<PathBuf, CouplerError> {
    let d = out.join(NEW);
    let err = |e: std::io::Error| CouplerError::Output {
        path: d.display().to_string(),
        detail: e.to_string(),
    };
    if d.exists() {
        std::fs::remove_dir_all(&d).map_err(err)?;
    }
    std::fs::create_dir_all(&d).map_err(err)?;
    Ok(d)
}

/// Makes the checkpoint written into [`begin`]'s directory the last complete one.
///
/// # Errors
/// [`CouplerError::Output`].
pub(crate) fn commit(out: &Path) -> Result<(), CouplerError> {
    let (new, cur, old) = (out.join(NEW), out.join(DIR), out.join(OLD));
    let err = |p: &Path, e: std::io::Error| CouplerError::Output {
        path: p.display().to_string(),
        detail: e.to_string(),
    };
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| err(&old, e))?;
    }
    if cur.exists() {
        std::fs::rename(&cur, &old).map_err(|e| err(&cur, e))?;
    }
    std::fs::rename(&new, &cur).map_err(|e| err(&new, e))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| err(&old, e))?;
    }
    Ok(())
}

/// The directory of the last complete checkpoint in `out`, if any: `checkpoint/`, or, after
/// a crash between [`commit`]'s two renames, `checkpoint.old/`.
pub fn latest(out: &Path) -> Option<PathBuf> {
    [DIR, OLD]
        .into_iter()
        .map(|d| out.join(d))
        .find(|d| d.join(FILE).is_file())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::Producer;

    fn field(name: &str, values: &[f64]) -> Field {
        let mut f = Field::new(name, Producer::Coupler, vec![0]);
        f.allocate(values.len());
        f.value.copy_from_slice(values);
        f.raw.iter_mut().zip(values).for_each(|(c, v)| *c = 2.0 * v);
        f.prev_raw
            .iter_mut()
            .zip(values)
            .for_each(|(c, v)| *c = 3.0 * v);
        f.consumed
            .iter_mut()
            .zip(values)
            .for_each(|(c, v)| *c = 0.5 * v);
        f.window_start
            .iter_mut()
            .zip(values)
            .for_each(|(c, v)| *c = -v);
        f
    }

    fn case() -> Case {
        Case::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/verify/spring-chain.toml"))
            .unwrap()
    }

    #[test]
    fn a_checkpoint_restores_every_field_bit_for_bit_through_its_file() {
        let lambda = [1.0 / 3.0, -2.5e-17, 7.0e12];
        let fields = vec![field("lambda", &lambda), field("u", &[0.1, 0.2])];
        let mut summary = Summary::default();
        summary
            .series
            .insert("a.b".into(), vec![0.1, f64::MIN_POSITIVE]);
        let c = Checkpoint::take(&case(), 41, 0.42, 3.5e-9, &fields, &summary, 42);
        let dir = std::env::temp_dir().join(format!("ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("coupler.ckpt");
        c.write(&path).unwrap();
        let back = Checkpoint::read(&path).unwrap();
        assert_eq!(back.fields, c.fields);
        assert_eq!(back.summary.series, summary.series);
        assert_eq!((back.step, back.t, back.history_records), (41, 0.42, 42));
        back.check_against(&case()).unwrap();
        let mut fresh = vec![field("lambda", &[0.0; 3]), field("u", &[0.0; 2])];
        back.restore(&mut fresh).unwrap();
        for (a, b) in fresh.iter().zip(&fields) {
            assert_eq!(a.value, b.value);
            assert_eq!(a.raw, b.raw);
            assert_eq!(a.prev_raw, b.prev_raw);
            assert_eq!(a.consumed, b.consumed);
            assert_eq!(a.window_start, b.window_start);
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
    fn a_checkpoint_of_another_case_or_version_is_refused_naming_the_difference() {
        let c = Checkpoint::take(&case(), 3, 0.03, 0.0, &[], &Summary::default(), 3);
        let mut other = case();
        other.time.dt *= 2.0;
        let e = c.check_against(&other).unwrap_err().to_string();
        assert!(e.contains("`time.dt`"), "{e}");
        // More steps is the same case (a run taken further).
        let mut longer = case();
        longer.time.steps = longer.time.steps.map(|n| n + 10);
        c.check_against(&longer).unwrap();
        let mut renamed = case();
        renamed.case.name = "other".into();
        let e = c.check_against(&renamed).unwrap_err().to_string();
        assert!(e.contains("not `other`"), "{e}");
        let mut old = c.clone();
        old.program = "0.0.1".into();
        let e = old.check_against(&case()).unwrap_err().to_string();
        assert!(e.contains("valsalva 0.0.1"), "{e}");
    }

    /// A run stopped by an iteration cap may be resumed with a larger one (its iterates are
    /// the same until the old cap), or with the other policy at the coupling's cap; a
    /// tolerance, or a cap given as another type, is another case.
    #[test]
    fn a_resumed_run_may_change_iteration_caps_and_nothing_else() {
        let c = Checkpoint::take(&case(), 3, 0.03, 0.0, &[], &Summary::default(), 3);
        assert!(c.check_against(&case()).unwrap().is_empty());
        let mut raised = case();
        raised.coupling.max_iterations += 20;
        raised.participant[0]
            .params
            .insert("max_newton_iterations".into(), toml::Value::Integer(60));
        raised.coupling.on_max_iterations = crate::case::OnMax::Continue;
        raised.coupling.acceleration[0].stalled_after = Some(20);
        let caps = c.check_against(&raised).unwrap();
        assert_eq!(caps.len(), 4, "{caps:?}");
        assert!(
            caps.iter()
                .any(|s| s.contains("`coupling.acceleration[0].stalled_after` absent → 20")),
            "{caps:?}"
        );
        assert!(
            caps.iter()
                .any(|s| s.contains("`coupling.on_max_iterations` \"fail\" → \"continue\"")),
            "{caps:?}"
        );
        assert!(
            caps.iter().any(|s| s.contains("`coupling.max_iterations`")),
            "{caps:?}"
        );
        assert!(
            caps.iter()
                .any(|s| s.contains("`participant[0].params.max_newton_iterations` absent → 60")),
            "{caps:?}"
        );
        let mut tighter = case();
        tighter.coupling.convergence[0].relative *= 0.5;
        let e = c.check_against(&tighter).unwrap_err().to_string();
        assert!(e.contains("coupling.convergence[0].relative"), "{e}");
        let mut typed = case();
        typed.participant[0]
            .params
            .insert("max_iterations".into(), toml::Value::String("60".into()));
        let e = c.check_against(&typed).unwrap_err().to_string();
        assert!(e.contains("params.max_iterations"), "{e}");
    }

    /// The run keeps the case as given (its `[design]`, `"$design/…"` parameters), and
    /// `--resume` compares the case file as loaded, before the design is built again.
    #[test]
    fn a_checkpoint_of_a_built_design_is_this_case_as_loaded() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/valve/demo.toml");
        let loaded = Case::load(&path).unwrap();
        let mut built = loaded.clone();
        let dir = std::env::temp_dir().join(format!("ckpt-design-{}", std::process::id()));
        built.build_design(&dir).unwrap();
        assert!(built.design.is_none() && built.as_given.is_some());
        let c = Checkpoint::take(&built, 10, 0.025, 0.0, &[], &Summary::default(), 10);
        c.check_against(&loaded).unwrap();
        // … and once more after a second build (a resumed run's).
        let mut again = loaded.clone();
        again.build_design(&dir).unwrap();
        c.check_against(&again).unwrap();
        let mut edited = loaded.clone();
        edited.design.as_mut().unwrap().x1 = 0.06;
        let e = c.check_against(&edited).unwrap_err().to_string();
        assert!(e.contains("`design.x1` is 0.05 there, 0.06 here"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_checkpoint_of_other_fields_is_refused_by_name_and_length() {
        let s = Summary::default();
        let c = Checkpoint::take(
            &case(),
            3,
            0.03,
            0.0,
            &[field("lambda", &[1.0, 2.0])],
            &s,
            3,
        );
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

    #[test]
    fn an_incomplete_new_checkpoint_leaves_the_last_complete_one() {
        let out = std::env::temp_dir().join(format!("ckpt-dirs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&out).unwrap();
        assert_eq!(latest(&out), None);
        let d = begin(&out).unwrap();
        std::fs::write(d.join(FILE), b"1").unwrap();
        commit(&out).unwrap();
        assert_eq!(latest(&out), Some(out.join(DIR)));
        // A second one that dies before the coupler's file (a full disk): the first stays.
        let d = begin(&out).unwrap();
        std::fs::write(d.join("fluid.ckpt"), b"2").unwrap();
        assert_eq!(latest(&out), Some(out.join(DIR)));
        assert_eq!(std::fs::read(out.join(DIR).join(FILE)).unwrap(), b"1");
        // … or between the two renames of its commit.
        std::fs::write(d.join(FILE), b"2").unwrap();
        std::fs::rename(out.join(DIR), out.join(OLD)).unwrap();
        assert_eq!(latest(&out), Some(out.join(OLD)));
        std::fs::remove_dir_all(&out).unwrap();
    }
}
