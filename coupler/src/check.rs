//! `valsalva check`: the case file's own validation ([`Case::load`]), then each physics
//! participant's (`<role>-proc check`, see [`protocol::process`]): its parameters, mesh, named
//! faces, files and points, and the lengths of the fields it declares against those of the
//! participants it exchanges them with. Nothing is written and no run starts.
//!
//! [`participant_tool`] runs any other one-off command of a participant program the same way
//! (its [`Configure`](protocol::message::Configure) on stdin): `valsalva prestress` runs
//! `artery-proc prestress`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use protocol::message::GenAlpha;

use crate::CouplerError;
use crate::case::Case;
use crate::supervisor::ProcessLauncher;

/// The scratch directory of this process's `valsalva check` (`what` = "check") or participant
/// tool ("tool"): where a case's design is built and the participants' outputs would go.
pub fn scratch_dir(what: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("valsalva-{what}-{}", std::process::id()))
}

/// What a participant declared: field name → length (`None`: any).
pub type Declared = BTreeMap<String, Option<usize>>;

/// Runs `<role>-proc check` for every participant of kind `solver` that uses the built-in
/// program, and compares the lengths of the fields they exchange. Returns the declarations by
/// participant name.
///
/// # Errors
/// [`CouplerError::Check`] naming the participant and the cause (its own message names the
/// parameter); [`CouplerError::Spawn`] if its program cannot be started;
/// [`CouplerError::Interface`] for two declared lengths of one field that differ.
pub fn check_participants(
    case: &Case,
    launcher: &ProcessLauncher,
) -> Result<BTreeMap<String, Declared>, CouplerError> {
    let alpha = GenAlpha::from_rho_inf(case.time.rho_inf);
    let scratch = scratch_dir("check");
    let mut raw = BTreeMap::new();
    for (i, p) in case.participant.iter().enumerate() {
        if p.kind != "solver" || p.program.is_some() {
            continue;
        }
        let program = launcher.program_for(case, i);
        let cfg = crate::run::configure(case, i, &scratch, alpha, case.time.n_steps(), false);
        let decl = run_check(&program, &p.name, &cfg)?;
        raw.insert(p.name.clone(), decl);
    }
    let out = resolve(case, &raw);
    // Lengths of a field as its producer and its consumers declare them.
    for (name, producer) in case.fields() {
        let crate::case::Producer::Participant(pi) = producer else {
            continue;
        };
        let pname = &case.participant[pi].name;
        let Some(Some(len)) = out.get(pname).and_then(|d| d.get(&name)).copied() else {
            continue;
        };
        for c in case.participant.iter().filter(|c| c.reads.contains(&name)) {
            if let Some(Some(l)) = out.get(&c.name).and_then(|d| d.get(&name)).copied()
                && l != len
            {
                return Err(CouplerError::Interface(format!(
                    "field `{name}`: `{pname}` writes {len} values, `{}` reads {l}",
                    c.name
                )));
            }
        }
    }
    Ok(out)
}

fn run_check(
    program: &Path,
    participant: &str,
    cfg: &protocol::message::Configure,
) -> Result<Raw, CouplerError> {
    let spawn_err = |detail: String| CouplerError::Spawn {
        participant: participant.to_owned(),
        program: program.display().to_string(),
        detail,
    };
    let mut child = Command::new(program)
        .arg("check")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| spawn_err(e.to_string()))?;
    let bytes = protocol::message::encode(cfg);
    if let Some(mut stdin) = child.stdin.take() {
        // A child that exits early closes its end; its status says why.
        let _ = stdin.write_all(&bytes);
    }
    let output = child
        .wait_with_output()
        .map_err(|e| spawn_err(e.to_string()))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if !output.status.success() {
        let detail = stderr.trim();
        return Err(CouplerError::Check {
            participant: participant.to_owned(),
            program: program.display().to_string(),
            detail: if detail.is_empty() {
                format!("exited with {}", output.status)
            } else {
                detail.to_owned()
            },
        });
    }
    let mut decl = Raw::new();
    for line in stdout.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w[..] {
            ["field", name, len] => {
                decl.insert((*name).to_owned(), (len.parse().ok(), None));
            }
            ["field", name, "follows", input, k] => {
                let k = k.parse().ok();
                decl.insert(
                    (*name).to_owned(),
                    (None, k.map(|k| ((*input).to_owned(), k))),
                );
            }
            _ => {}
        }
    }
    Ok(decl)
}

/// A participant's declarations as its `check` prints them: a length, or `(input, k)` for an
/// output of k values per value of its input.
type Raw = BTreeMap<String, (Option<usize>, Option<(String, usize)>)>;

/// The lengths the exchange will have: an input of any length takes its producer's, an output
/// that follows an input k × that input's, the coupler's multiplier one per point of its
/// fluid velocity (as the run's handshake resolves them), repeated until nothing changes; a
/// length still unknown stays `None`.
fn resolve(case: &Case, raw: &BTreeMap<String, Raw>) -> BTreeMap<String, Declared> {
    let mut out: BTreeMap<String, Declared> = raw
        .iter()
        .map(|(p, d)| {
            (
                p.clone(),
                d.iter().map(|(f, (l, _))| (f.clone(), *l)).collect(),
            )
        })
        .collect();
    let fields = case.fields();
    loop {
        let written = |out: &BTreeMap<String, Declared>, name: &str| match fields.get(name) {
            Some(crate::case::Producer::Participant(pi)) => out
                .get(&case.participant[*pi].name)
                .and_then(|d| d.get(name).copied().flatten()),
            _ => None,
        };
        let produced = |out: &BTreeMap<String, Declared>, name: &str| match fields.get(name) {
            Some(crate::case::Producer::Coupler) => case
                .multiplier
                .as_ref()
                .and_then(|m| written(out, &m.fluid_velocity).map(|l| l / m.dim.max(1))),
            _ => written(out, name),
        };
        let mut changes = Vec::new();
        for (p, d) in raw {
            let Some(part) = case.participant.iter().find(|q| &q.name == p) else {
                continue;
            };
            for (f, (l, follows)) in d {
                if l.is_some() || out[p][f].is_some() {
                    continue;
                }
                let len = match follows {
                    Some((input, k)) => produced(&out, input).map(|n| k * n),
                    None if part.reads.contains(f) => produced(&out, f),
                    None => None,
                };
                if let Some(len) = len {
                    changes.push((p.clone(), f.clone(), len));
                }
            }
        }
        if changes.is_empty() {
            return out;
        }
        for (p, f, len) in changes {
            out.get_mut(&p).expect("a participant").insert(f, Some(len));
        }
    }
}

/// The participant `name` of `case`, or the only one playing `role` when `name` is `None`.
///
/// # Errors
/// [`CouplerError::Case`]-like messages as [`CouplerError::Interface`]: no such participant,
/// or several of the role.
pub fn find_participant(
    case: &Case,
    role: &str,
    name: Option<&str>,
) -> Result<usize, CouplerError> {
    let of_role: Vec<usize> = (0..case.participant.len())
        .filter(|&i| case.participant[i].role == role && case.participant[i].kind == "solver")
        .collect();
    match name {
        Some(n) => of_role
            .iter()
            .copied()
            .find(|&i| case.participant[i].name == n)
            .ok_or_else(|| {
                CouplerError::Interface(format!(
                    "no {role} participant of kind `solver` named `{n}` in the case"
                ))
            }),
        None => match of_role[..] {
            [i] => Ok(i),
            [] => Err(CouplerError::Interface(format!(
                "the case has no {role} participant of kind `solver`"
            ))),
            _ => Err(CouplerError::Interface(format!(
                "the case has {} {role} participants; name one with --participant",
                of_role.len()
            ))),
        },
    }
}

/// Runs `<program> ARGS…` for participant `i` with its configuration on stdin and its output
/// passed through; returns whether it succeeded.
///
/// # Errors
/// [`CouplerError::Spawn`] if the program cannot be started.
pub fn participant_tool(
    case: &Case,
    launcher: &ProcessLauncher,
    i: usize,
    args: &[String],
) -> Result<std::process::ExitStatus, CouplerError> {
    let program = launcher.program_for(case, i);
    let p = &case.participant[i];
    let alpha = GenAlpha::from_rho_inf(case.time.rho_inf);
    let scratch = scratch_dir("tool");
    let cfg = crate::run::configure(case, i, &scratch, alpha, case.time.n_steps(), false);
    let spawn_err = |detail: String| CouplerError::Spawn {
        participant: p.name.clone(),
        program: program.display().to_string(),
        detail,
    };
    let mut child = Command::new(&program)
        .args(args)
        .stdin(Stdio::piped())
        .spawn()
        .map_err(|e| spawn_err(e.to_string()))?;
    if let Some(mut stdin) = child.stdin.take() {
        let _ = stdin.write_all(&protocol::message::encode(&cfg));
    }
    child.wait().map_err(|e| spawn_err(e.to_string()))
}
