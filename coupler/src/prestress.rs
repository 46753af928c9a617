//! The fluid traction for the prestress: `valsalva prestress CASE --from-fluid`.
//!
//! The imaged configuration of the wall is loaded by the flow it carries (paper §2.3.1): its
//! prestress S₀ balances the lumen traction h̃_f of that flow in the reference configuration
//! (eq. 6). This module gets h̃_f from a rigid-wall flow run of the case itself: the case's
//! artery participant is held at its reference (`rigid = true`: no solve, zero displacement
//! and velocity written, its lumen nodes still sent as `lumen_reference`), the fluid runs the
//! case's own boundary conditions for the case's steps, and the consistent nodal force it
//! writes as `lumen_force` at the last step (its n + αf level, the state the flow has settled
//! to) is stored as the traction file that `artery-proc prestress --traction` reads:
//! `/lumen_force`, (lumen nodes × 3) in dyn, the artery's lumen order, with the step and time
//! it was taken at as attributes. The rigid run's results stay in their own directory.
//!
//! The loads are the case's: the paper's prestress uses the peak systolic LV pressure
//! (127 mmHg) at the inlet and the resistance outlet −(p₀ + RQ)n, so a prestress case holds
//! those constant and runs long enough for the flow to settle (a few of the outlet's time
//! constants ρL/(A R)).

use std::path::{Path, PathBuf};

use protocol::message::history;

use crate::case::{Case, Producer};
use crate::error::CouplerError;
use crate::output::Summary;
use crate::run::{RunOptions, run_case};
use crate::supervisor::Launcher;

/// What the rigid-wall run gave.
#[derive(Clone, Debug)]
pub struct RigidFlow {
    /// The traction file written.
    pub traction: PathBuf,
    /// Lumen nodes in it.
    pub nodes: usize,
    /// Its resultant (Σ of the nodal forces), dyn.
    pub resultant: [f64; 3],
    /// The rigid run's summary.
    pub summary: Summary,
}

/// The case with its artery participant `artery` held rigid (its prestress file dropped: a
/// rigid wall has no use for it) and the interface history recorded at every step.
///
/// # Errors
/// [`CouplerError::Interface`] when `artery` is not a solver or no participant writes
/// `lumen_force`.
pub fn rigid_wall_case(case: &Case, artery: usize) -> Result<(Case, usize), CouplerError> {
    let mut c = case.clone();
    let p = &mut c.participant[artery];
    if p.kind != "solver" {
        return Err(CouplerError::Interface(format!(
            "participant `{}` is of kind `{}`; --from-fluid holds a `solver` artery rigid",
            p.name, p.kind
        )));
    }
    p.params.insert("rigid".into(), toml::Value::Boolean(true));
    p.params.remove("prestress");
    let fluid = match c.fields().get("lumen_force") {
        Some(Producer::Participant(j)) => *j,
        _ => {
            return Err(CouplerError::Interface(
                "no participant of the case writes `lumen_force` (the fluid's force on the \
                 wall that --from-fluid takes)"
                    .into(),
            ));
        }
    };
    if !c.participant[artery]
        .reads
        .iter()
        .any(|f| f == "lumen_force")
    {
        return Err(CouplerError::Interface(format!(
            "participant `{}` does not read `lumen_force`: it is not the wall the fluid loads",
            c.participant[artery].name
        )));
    }
    c.output.history = true;
    c.output.every = 1;
    Ok((c, fluid))
}

/// Runs the rigid-wall flow of `case` into `run_dir` and writes the last step's `lumen_force`
/// to `traction` (see the module docs).
///
/// # Errors
/// The run's error, or [`CouplerError::Output`] for the files.
pub fn rigid_wall_traction(
    case: &Case,
    artery: usize,
    run_dir: &Path,
    traction: &Path,
    launcher: &mut dyn Launcher,
    progress: bool,
) -> Result<RigidFlow, CouplerError> {
    let (c, fluid) = rigid_wall_case(case, artery)?;
    c.validate()?;
    let opts = RunOptions {
        out_dir: run_dir.to_path_buf(),
        run_id: None,
        progress,
        timeout: None,
        resume: false,
    };
    let summary = run_case(&c, &opts, launcher).map_err(|(e, _)| e)?;
    let history = run_dir.join("interface.h5");
    let err = |path: &Path| {
        let path = path.display().to_string();
        move |e: hdf5::Error| CouplerError::Output {
            path: path.clone(),
            detail: e.to_string(),
        }
    };
    let name = format!("/fields/{}/lumen_force/values", c.participant[fluid].name);
    // Without HDF5's file lock: the run has ended, and the lock of its writer's descriptor can
    // outlive it in any process forked while the file was open (a participant of another run
    // in the same process, as in the parallel tests), which would refuse the open.
    let f = hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(&history)
        .map_err(err(&history))?;
    let ds = f.dataset(&name).map_err(err(&history))?;
    let shape = ds.shape();
    let (records, len) = match shape[..] {
        [r, l] if r > 0 && l % 3 == 0 => (r, l),
        _ => {
            return Err(CouplerError::Output {
                path: history.display().to_string(),
                detail: format!("`{name}` has shape {shape:?}: no step recorded"),
            });
        }
    };
    let all: Vec<f64> = ds.read_raw().map_err(err(&history))?;
    let last = &all[(records - 1) * len..];
    if let Some(k) = last.iter().position(|x| !x.is_finite()) {
        return Err(CouplerError::Output {
            path: history.display().to_string(),
            detail: format!("`{name}` node {} is not finite at the last step", k / 3),
        });
    }
    let steps: Vec<u64> = f
        .dataset(history::STEPS)
        .and_then(|d| d.read_raw())
        .unwrap_or_default();
    let times: Vec<f64> = f
        .dataset(history::TIME)
        .and_then(|d| d.read_raw())
        .unwrap_or_default();
    drop(f);
    let mut resultant = [0.0; 3];
    for node in last.chunks(3) {
        for c in 0..3 {
            resultant[c] += node[c];
        }
    }
    let nodes = len / 3;
    let write = || -> hdf5::Result<()> {
        let out = hdf5::File::create(traction)?;
        let ds = out
            .new_dataset::<f64>()
            .shape([nodes, 3])
            .create("lumen_force")?;
        ds.write_raw(last)?;
        if let Some(s) = steps.last() {
            ds.new_attr::<u64>().create("step")?.write_scalar(s)?;
        }
        if let Some(t) = times.last() {
            ds.new_attr::<f64>().create("time")?.write_scalar(t)?;
        }
        Ok(())
    };
    write().map_err(err(traction))?;
    Ok(RigidFlow {
        traction: traction.to_path_buf(),
        nodes,
        resultant,
        summary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tube() -> Case {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases/verify/prestressed-tube.toml");
        Case::load(&path).unwrap()
    }

    #[test]
    fn the_rigid_case_holds_the_artery_and_records_the_force() {
        let mut case = tube();
        let artery = case.index_of("artery").unwrap();
        case.participant[artery]
            .params
            .insert("prestress".into(), toml::Value::String("old.h5".into()));
        case.output.every = 7;
        let (rigid, fluid) = rigid_wall_case(&case, artery).unwrap();
        assert_eq!(rigid.participant[fluid].name, "fluid");
        let p = &rigid.participant[artery].params;
        assert_eq!(p.get("rigid"), Some(&toml::Value::Boolean(true)));
        assert!(p.get("prestress").is_none());
        assert!(rigid.output.history && rigid.output.every == 1);
    }

    #[test]
    fn a_case_without_the_fluid_force_is_refused_by_name() {
        let mut case = tube();
        let artery = case.index_of("artery").unwrap();
        let fluid = case.index_of("fluid").unwrap();
        case.participant[fluid]
            .writes
            .retain(|f| f != "lumen_force");
        case.participant[artery].reads.clear();
        let e = rigid_wall_case(&case, artery).unwrap_err().to_string();
        assert!(e.contains("writes `lumen_force`"), "{e}");
        let mut stub = tube();
        stub.participant[artery].kind = "prescribed".into();
        let e = rigid_wall_case(&stub, artery).unwrap_err().to_string();
        assert!(e.contains("kind `prescribed`"), "{e}");
    }
}
