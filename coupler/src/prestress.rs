//! The artery's prestress S₀: `valsalva prestress CASE`, and inside a run (`[prestress]`).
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
//!
//! [`compute_s0`] is the one path from a load to S₀ (a uniform pressure, a traction file, or
//! the rigid-wall flow): `valsalva prestress` calls it, and so does [`prepare`], which a run
//! with a `[prestress]` table ([`crate::case::PrestressSpec`]) calls before its first step,
//! so that the paper's setup is one command.

use std::path::{Path, PathBuf};

use protocol::message::history;

use crate::case::{Case, Producer};
use crate::check::{find_participant, participant_tool};
use crate::error::CouplerError;
use crate::output::Summary;
use crate::run::{RunOptions, run_case};
use crate::supervisor::{Launcher, ProcessLauncher};

/// The load the prestress S₀ balances.
#[derive(Clone, Debug, PartialEq)]
pub enum Load {
    /// A uniform lumen pressure, mmHg.
    Pressure(f64),
    /// A traction file (`/lumen_force`, lumen nodes × 3, dyn).
    Traction(PathBuf),
    /// The lumen traction of the case's own rigid-wall flow ([`rigid_wall_traction`]).
    FromFluid,
}

/// How S₀'s fixed point is run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct S0Params {
    /// Stop when max |y| ≤ tolerance × max |y| of the first iteration.
    pub tolerance: f64,
    /// Iterations allowed.
    pub max_iterations: usize,
}

/// S₀ of participant `artery` of `case` (a built case: no `"$design/…"` left) for `load`,
/// written to `out` by the artery program (`artery-proc prestress`). With [`Load::FromFluid`]
/// the rigid-wall flow runs first into `<out stem>-rigid-flow/`, its traction into
/// `<out stem>-lumen_force.h5`; what it gave is returned.
///
/// # Errors
/// The rigid-wall run's error, or [`CouplerError::Reported`] when the artery program fails
/// (its message on stderr).
pub fn compute_s0(
    case: &Case,
    artery: usize,
    load: &Load,
    out: &Path,
    params: S0Params,
    launcher: &mut ProcessLauncher,
    progress: bool,
) -> Result<Option<RigidFlow>, CouplerError> {
    let mut args = vec!["prestress".to_string()];
    let mut flow = None;
    match load {
        Load::Pressure(p) => args.extend(["--pressure-mmhg".into(), p.to_string()]),
        Load::Traction(t) => args.extend(["--traction".into(), t.display().to_string()]),
        Load::FromFluid => {
            let stem = out.with_extension("");
            let stem = stem.display();
            let run_dir = PathBuf::from(format!("{stem}-rigid-flow"));
            let traction = PathBuf::from(format!("{stem}-lumen_force.h5"));
            eprintln!(
                "valsalva prestress: the rigid-wall flow ({} steps of {} s) into {}",
                case.time.n_steps(),
                case.time.dt,
                run_dir.display()
            );
            let f = rigid_wall_traction(case, artery, &run_dir, &traction, launcher, progress)?;
            let [fx, fy, fz] = f.resultant;
            eprintln!(
                "valsalva prestress: lumen traction of step {} ({} nodes, resultant ({fx:.4e}, \
                 {fy:.4e}, {fz:.4e}) dyn) in {}",
                f.summary.steps,
                f.nodes,
                traction.display()
            );
            args.extend(["--traction".into(), traction.display().to_string()]);
            flow = Some(f);
        }
    }
    args.extend([
        "--out".into(),
        out.display().to_string(),
        "--tolerance".into(),
        params.tolerance.to_string(),
        "--max-iterations".into(),
        params.max_iterations.to_string(),
    ]);
    let status = participant_tool(case, launcher, artery, &args)?;
    if !status.success() {
        return Err(CouplerError::Reported {
            participant: case.participant[artery].name.clone(),
            stage: "the prestress S₀".into(),
            message: format!(
                "the artery program's `prestress` ended with {status} (its message is above)"
            ),
        });
    }
    Ok(flow)
}

/// The directory of a run's own prestress, and its S₀ file there.
pub const DIR: &str = "prestress";
/// S₀ in [`DIR`].
pub const FILE: &str = "s0.h5";

/// A run's `[prestress]` ([`crate::case::PrestressSpec`]), before its first step: loads the
/// flow case (this case's file by default), points its `"$design/…"` files at this run's
/// built design `<out_dir>/design` (its `[design]`, if any, must be this case's), computes S₀
/// into `<out_dir>/prestress/s0.h5` by [`compute_s0`] with [`Load::FromFluid`], and names it
/// as the artery's `prestress`; the case then holds no `[prestress]` (its
/// [`Case::as_given`] does). A resumed run (`resume`) reads the S₀ of its first start (a
/// checkpoint exists only after it was written). Returns the S₀ file, or `None` without a
/// `[prestress]`.
///
/// # Errors
/// [`CouplerError::Case`] naming the table's entry at fault (the flow case, the artery, a
/// design that differs), or [`compute_s0`]'s.
pub fn prepare(
    case: &mut Case,
    out_dir: &Path,
    launcher: &mut ProcessLauncher,
    resume: bool,
    progress: bool,
) -> Result<Option<PathBuf>, CouplerError> {
    let Some(spec) = case.prestress.clone() else {
        return Ok(None);
    };
    let bad = |field: &str, message: String| crate::case::CaseError {
        file: case.file.clone(),
        field: field.into(),
        message,
    };
    let artery = find_participant(case, "artery", spec.artery.as_deref())
        .map_err(|e| bad("prestress.artery", e.to_string()))?;
    let dir = std::path::absolute(out_dir.join(DIR)).unwrap_or_else(|_| out_dir.join(DIR));
    let s0 = dir.join(FILE);
    if !(resume && s0.is_file()) {
        // This case itself (as built: its design's files resolved), or another file whose
        // design, if it has one, is this case's.
        let (mut flow, flow_file) = match &spec.case {
            None => (case.clone(), case.file.clone()),
            Some(c) => {
                let file = case.dir.join(c);
                let mut flow =
                    Case::load(&file).map_err(|e| bad("prestress.case", e.to_string()))?;
                let given = case
                    .as_given
                    .as_ref()
                    .and_then(|v| v.get("design"))
                    .cloned()
                    .or_else(|| {
                        case.design
                            .as_ref()
                            .and_then(|d| toml::Value::try_from(d).ok())
                    });
                let theirs = flow
                    .design
                    .as_ref()
                    .and_then(|d| toml::Value::try_from(d).ok());
                if theirs.is_some() && theirs != given {
                    return Err(bad(
                        "prestress.case",
                        format!(
                            "{}: its [design] differs from this case's (the prestress is of \
                             this case's wall: give the same [design], or none)",
                            file.display()
                        ),
                    )
                    .into());
                }
                if theirs.is_some() {
                    flow.use_design(&out_dir.join("design"))?;
                }
                (flow, file)
            }
        };
        flow.prestress = None;
        flow.validate()?;
        let fa = find_participant(&flow, "artery", spec.artery.as_deref())
            .map_err(|e| bad("prestress.case", format!("{}: {e}", flow_file.display())))?;
        std::fs::create_dir_all(&dir).map_err(|e| CouplerError::Output {
            path: dir.display().to_string(),
            detail: e.to_string(),
        })?;
        let _ = std::fs::remove_file(&s0);
        compute_s0(
            &flow,
            fa,
            &Load::FromFluid,
            &s0,
            S0Params {
                tolerance: spec.tolerance,
                max_iterations: spec.max_iterations,
            },
            launcher,
            progress,
        )?;
    } else {
        eprintln!(
            "valsalva: the prestress S₀ of the first start: {}",
            s0.display()
        );
    }
    case.freeze_as_given();
    case.participant[artery].params.insert(
        "prestress".into(),
        toml::Value::String(s0.display().to_string()),
    );
    case.prestress = None;
    Ok(Some(s0))
}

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
    // A run of a few steps, redone whole if stopped: no checkpoints of its own.
    c.output.checkpoint_every = 0;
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
    let resultant = resultant(last);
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

/// The node count and the resultant (Σ of the nodal forces, dyn) of a traction file.
///
/// # Errors
/// [`CouplerError::Output`] naming the file.
pub fn read_traction(path: &Path) -> Result<(usize, [f64; 3]), CouplerError> {
    let err = |e: hdf5::Error| CouplerError::Output {
        path: path.display().to_string(),
        detail: e.to_string(),
    };
    let f = hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(path)
        .map_err(err)?;
    let all: Vec<f64> = f
        .dataset("lumen_force")
        .and_then(|d| d.read_raw())
        .map_err(err)?;
    Ok((all.len() / 3, resultant(&all)))
}

/// Σ of the nodal forces (3 per node), dyn.
fn resultant(forces: &[f64]) -> [f64; 3] {
    let mut r = [0.0; 3];
    for node in forces.chunks_exact(3) {
        for c in 0..3 {
            r[c] += node[c];
        }
    }
    r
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
    fn a_prestress_table_and_a_prestress_file_are_refused_together() {
        let mut case = tube();
        case.prestress = Some(crate::case::PrestressSpec {
            case: None,
            artery: None,
            tolerance: 1e-4,
            max_iterations: 40,
        });
        case.validate().unwrap();
        let artery = case.index_of("artery").unwrap();
        case.participant[artery]
            .params
            .insert("prestress".into(), toml::Value::String("s0.h5".into()));
        let e = case.validate().unwrap_err().to_string();
        assert!(
            e.contains(&format!("participant[{artery}].params.prestress"))
                && e.contains("name no file as well"),
            "{e}"
        );
        case.participant[artery].params.remove("prestress");
        case.prestress.as_mut().unwrap().tolerance = 1.5;
        let e = case.validate().unwrap_err().to_string();
        assert!(e.contains("prestress.tolerance"), "{e}");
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
