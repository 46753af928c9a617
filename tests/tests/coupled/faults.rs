//! Faults and bad input, with real processes: a killed or hung participant ends the run within
//! seconds with a message naming it and its stage, leaves no process and no shared memory, and
//! keeps the results written so far; two runs at once stay apart; bad cases are refused before
//! anything starts; SIGTERM stops the run in order.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::Duration;

use valsalva_tests::*;

/// The spring-chain case with `steps` steps (long enough to be interrupted).
fn chain_case(dir: &Path, steps: u64, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(verify_cases().join("spring-chain.toml")).unwrap();
    let text = text.replace("steps = 1000", &format!("steps = {steps}")) + extra;
    let p = dir.join("case.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn start(case: &Path, out: &Path, extra: &[&str]) -> Guard {
    Guard(
        valsalva()
            .arg("run")
            .arg(case)
            .arg("--out")
            .arg(out)
            .arg("--quiet")
            .args(extra)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

/// Waits until the run has children that are past their first steps (interface.h5 exists).
fn children_running(v: &Child, out: &Path) -> Vec<u32> {
    assert!(
        wait_until(Duration::from_secs(20), || children_of(v.id()).len() == 2
            && out.join("interface.h5").is_file()),
        "the run never started"
    );
    std::thread::sleep(Duration::from_millis(300));
    children_of(v.id())
}

fn stderr_of(v: &mut Child) -> String {
    use std::io::Read;
    let mut s = String::new();
    v.stderr.take().unwrap().read_to_string(&mut s).unwrap();
    s
}

/// After a failed run: no process, no shared memory, readable results with some steps.
fn assert_clean_and_readable(out: &Path, kids: &[u32]) {
    for k in kids {
        assert!(!exists(*k), "participant process {k} outlived the run");
    }
    let s = summary(out);
    let run_id = s["run_id"].as_str().unwrap();
    let left = protocol::ipc::leftovers(run_id, &protocol::ipc::default_root());
    assert!(left.is_empty(), "resources left by run {run_id}: {left:?}");
    assert!(
        s["status"].as_str().unwrap().starts_with("error"),
        "{}",
        s["status"]
    );
    let f = valsalva_tests::open_h5(&out.join("interface.h5"))
        .expect("interface.h5 opens after the failure");
    let steps = f.dataset("/steps/step").unwrap().read_raw::<u64>().unwrap();
    assert!(!steps.is_empty(), "no step was recorded");
    assert_eq!(
        steps.len() as u64,
        s["steps"].as_u64().unwrap(),
        "every step in the summary is in the history"
    );
}

#[test]
fn kill_9_of_any_participant_ends_the_run_within_2_s() {
    for (victim, name) in [(0usize, "left"), (1, "right")] {
        let dir = scratch(&format!("kill-{name}"));
        let case = chain_case(&dir, 10_000_000, "");
        kill_one(&case, &dir.join("out"), victim, name, 0);
    }
}

/// Runs `case` into `out`, waits until `steps` steps are done, SIGKILLs child `victim` (children
/// start in case order) and asserts that the run ends within 2 s naming `name` and its stage,
/// clean and readable.
fn kill_one(case: &Path, out: &Path, victim: usize, name: &str, steps: u64) {
    let mut v = start(case, out, &[]);
    let kids = children_running(&v, out);
    // summary.json is rewritten about every 2 s.
    let stepped = || {
        std::fs::read_to_string(out.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|s| s["steps"].as_u64())
            .is_some_and(|n| n >= steps)
    };
    assert!(
        steps == 0 || wait_until(Duration::from_secs(60), stepped),
        "the run never got past {steps} steps"
    );
    let mut sorted = kids.clone();
    sorted.sort();
    // SAFETY: kill(2) of a child process of the run.
    unsafe { libc::kill(sorted[victim] as i32, libc::SIGKILL) };
    let (st, took) = wait_exit(&mut v, Duration::from_secs(10)).expect("valsalva did not exit");
    let err = stderr_of(&mut v);
    eprintln!("kill {name}: exit {st:?} after {took:?}: {err}");
    assert!(!st.success());
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert!(err.contains(&format!("participant `{name}`")), "{err}");
    assert!(err.contains("killed by signal 9 (SIGKILL)"), "{err}");
    assert!(err.contains("during step "), "{err}");
    assert_clean_and_readable(out, &kids);
}

#[test]
fn a_hung_participant_ends_the_run_after_the_timeout() {
    let dir = scratch("hang");
    let out = dir.join("out");
    let case = chain_case(&dir, 10_000_000, "");
    let mut v = start(&case, &out, &["--timeout", "1"]);
    let kids = children_running(&v, &out);
    // SAFETY: SIGSTOP freezes the child: it stays alive but never answers.
    unsafe { libc::kill(*kids.iter().max().unwrap() as i32, libc::SIGSTOP) };
    let (st, took) = wait_exit(&mut v, Duration::from_secs(10)).expect("valsalva did not exit");
    let err = stderr_of(&mut v);
    eprintln!("hang: exit {st:?} after {took:?}: {err}");
    assert!(!st.success());
    assert!(took < Duration::from_secs(3), "took {took:?}");
    assert!(
        err.contains("participant `right`") && err.contains("did not answer within 1.0 s"),
        "{err}"
    );
    assert_clean_and_readable(&out, &kids);
}

#[test]
fn two_runs_at_once_never_exchange_data() {
    // Two chains with different initial states run at the same time; each conserves its own
    // energy to 1e-10, which mixed-up data would break.
    let mut runs = Vec::new();
    for (k, scale) in [(0, 1.0), (1, 3.0)] {
        let dir = scratch(&format!("twin-{k}"));
        let text = std::fs::read_to_string(verify_cases().join("spring-chain.toml")).unwrap();
        let text = text.replace(
            "v0 = [0.0, 0.5, 0.0, -0.5, 1.0, 0.0, 0.0, 0.3]",
            &format!("v0 = [0.0, {}, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", scale),
        );
        let case = dir.join("case.toml");
        std::fs::write(&case, text).unwrap();
        let out = dir.join("out");
        runs.push((start(&case, &out, &[]), out));
    }
    let mut energies = Vec::new();
    for (mut v, out) in runs {
        let (st, _) = wait_exit(&mut v, Duration::from_secs(60)).expect("run did not end");
        assert!(st.success(), "{}", stderr_of(&mut v));
        let s = summary(&out);
        let drift = chain_energy_drift(&s);
        assert!(drift < 1e-10, "energy drift {drift}");
        let e0 = s["series"]["left.energy"][0].as_f64().unwrap()
            + s["series"]["right.energy"][0].as_f64().unwrap();
        energies.push(e0);
    }
    // E(0) = ½ Σ m v² + ½ xᵀ K x: the v0 scale changes only the kinetic part (m₁ = 1.5).
    let kinetic = |s: f64| 0.5 * 1.5 * s * s;
    let diff = energies[1] - energies[0];
    assert!(
        (diff - (kinetic(3.0) - kinetic(1.0))).abs() < 1e-9,
        "{energies:?}"
    );
}

fn refused(text: &str, expect: &[&str]) {
    let dir = scratch("bad");
    let case = dir.join("bad.toml");
    std::fs::write(&case, text).unwrap();
    for cmd in ["check", "run"] {
        let out = dir.join(format!("out-{cmd}"));
        let o = valsalva()
            .arg(cmd)
            .arg(&case)
            .arg("--out")
            .arg(&out)
            .output();
        let o = if cmd == "check" {
            valsalva().arg(cmd).arg(&case).output()
        } else {
            o
        }
        .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{cmd} accepted: {text}");
        assert!(err.contains("bad.toml"), "{cmd}: no file named: {err}");
        for e in expect {
            assert!(err.contains(e), "{cmd}: `{e}` missing from: {err}");
        }
        assert!(!out.join("logs").exists(), "{cmd} started processes");
    }
}

#[test]
fn bad_cases_are_refused_before_anything_starts() {
    let good = std::fs::read_to_string(verify_cases().join("elastic-tube-1d.toml")).unwrap();
    // A typo in a key.
    refused(
        &good.replace("max_iterations = 40", "max_iteratons = 40"),
        &["unknown field `max_iteratons`"],
    );
    // A wrong type.
    refused(
        &good.replace("dt = 0.01", "dt = \"fast\""),
        &["invalid type"],
    );
    // A negative Δt.
    refused(
        &good.replace("dt = 0.01", "dt = -0.01"),
        &["time.dt", "-0.01", "positive"],
    );
    // A missing file.
    refused(
        &good.replace(
            "kind = \"tube1d-fluid\"",
            "kind = \"tube1d-fluid\"\nprogram = \"no/such/fluid-proc\"",
        ),
        &["participant[0] (fluid).program", "no such file"],
    );
    refused(
        &good
            .replace("kind = \"tube1d-fluid\"", "kind = \"replay\"")
            .replace(
                "writes = [\"pressure\"]",
                "writes = [\"pressure\"]\n[participant.params]\nfile = \"missing.h5\"",
            ),
        &["params.file", "missing.h5", "no such file"],
    );
    // A prestress flow case that is not there.
    refused(
        &format!("{good}\n[prestress]\ncase = \"no-such-flow.toml\"\n"),
        &["prestress.case", "no-such-flow.toml", "no such file"],
    );
    // An unknown stub kind.
    refused(
        &good.replace("kind = \"tube1d-solid\"", "kind = \"tube-law\""),
        &["participant[1] (solid).kind", "unknown kind `tube-law`"],
    );
    // A bad parameter of a stub.
    refused(
        &good.replace(
            "kind = \"tube1d-solid\"",
            "kind = \"tube1d-solid\"\n[participant.params]\ncells = \"many\"",
        ),
        &["participant[1] (solid).params"],
    );
    // An unknown stub on the command line.
    let dir = scratch("bad-stub");
    let case = dir.join("ok.toml");
    std::fs::write(&case, &good).unwrap();
    let o = valsalva()
        .arg("run")
        .arg(&case)
        .args(["--stub", "fluid=magic", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("unknown kind `magic`"),
        "{err}"
    );
    assert!(!dir.join("out/logs").exists());
}

#[test]
fn sigterm_stops_the_children_and_keeps_the_results() {
    let dir = scratch("sigterm");
    let out = dir.join("out");
    let case = chain_case(&dir, 10_000_000, "");
    let mut v = start(&case, &out, &[]);
    let kids = children_running(&v, &out);
    // SAFETY: kill(2) of our own child.
    unsafe { libc::kill(v.id() as i32, libc::SIGTERM) };
    let (st, took) = wait_exit(&mut v, Duration::from_secs(10)).expect("valsalva did not stop");
    let err = stderr_of(&mut v);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(took < Duration::from_secs(3), "{took:?}");
    assert!(err.contains("interrupted by SIGTERM"), "{err}");
    assert_clean_and_readable(&out, &kids);
    assert!(
        summary(&out)["status"]
            .as_str()
            .unwrap()
            .contains("interrupted")
    );
}

#[test]
fn a_failing_participant_is_named_with_its_message() {
    // The 1-D tube's fluid parameters are not the 3-D fluid solver's: asking the solver to run
    // them is a clear error (naming the parameter), reported by the participant and relayed
    // by the coupler.
    let dir = scratch("solver-missing");
    let o = valsalva()
        .arg("run")
        .arg(verify_cases().join("elastic-tube-1d.toml"))
        .args(["--stub", "fluid=solver", "--quiet", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("participant `fluid` failed during configure"),
        "{err}"
    );
}

/// The stderr of a run or check that must fail (asserted).
fn failure(o: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{err}");
    err
}

/// The prestressed-tube case (the real fluid and artery) with `steps` steps and `edit` applied.
fn fsi_text(steps: u64, edit: &dyn Fn(String) -> String) -> String {
    let text = std::fs::read_to_string(verify_cases().join("prestressed-tube.toml")).unwrap();
    edit(text.replace("steps = 30", &format!("steps = {steps}")))
}

/// With the real solvers on both sides: SIGKILL to the fluid or to the artery in the middle of
/// a coupling window ends the run within 2 s, naming the process and its stage, with nothing
/// left running or in shared memory and every step so far readable.
#[test]
fn kill_9_of_a_real_solver_ends_the_fsi_run_within_2_s() {
    for (victim, name) in [(0usize, "fluid"), (1, "artery")] {
        let dir = scratch(&format!("kill-fsi-{name}"));
        let case = dir.join("case.toml");
        std::fs::write(&case, fsi_text(1000, &|t| t)).unwrap();
        // Past two steps: the kill lands in the middle of a later window.
        kill_one(&case, &dir.join("out"), victim, name, 2);
    }
}

/// A window of the real FSI that does not converge in the allowed iterations stops the run,
/// naming the step, the field and its residual history; `on_max_iterations = "continue"` runs
/// on and reports the step in summary.json.
#[test]
fn an_unconverged_fsi_window_stops_the_run_with_its_history() {
    let dir = scratch("fsi-unconverged");
    let few = |t: String| t.replace("max_iterations = 60", "max_iterations = 2");
    let o = run_case(&dir, &fsi_text(2, &few), "run");
    let err = failure(&o);
    assert!(
        err.contains("did not converge in 2 iterations at step 0")
            && err.contains("lumen_displacement"),
        "{err}"
    );
    assert!(
        summary(&dir.join("out"))["status"]
            .as_str()
            .unwrap()
            .starts_with("error")
    );
    let accept = |t: String| {
        few(t).replace(
            "max_iterations = 2",
            "max_iterations = 2\non_max_iterations = \"continue\"",
        )
    };
    let dir = scratch("fsi-unconverged-accepted");
    let o = run_case(&dir, &fsi_text(2, &accept), "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&dir.join("out"));
    assert_eq!(s["unconverged_steps"].as_u64(), Some(2), "{s}");
}

/// Non-matching fluid and wall meshes are refused: a wall of another resolution at
/// `valsalva check` (the field lengths differ, both participants named), a wall of the same
/// resolution in another place at the first exchange (the node, the field and the fluid's face
/// named).
#[test]
fn non_matching_fluid_and_wall_meshes_are_refused() {
    let dir = scratch("fsi-nonmatching");
    let coarse = |t: String| t.replace("elements = [1, 2, 10]", "elements = [1, 2, 8]");
    let o = run_case(&dir, &fsi_text(2, &coarse), "check");
    let err = failure(&o);
    assert!(
        err.contains("lumen_") && err.contains("fluid") && err.contains("artery"),
        "{err}"
    );
    let moved = |t: String| {
        t.replace("inner_radius = 0.5", "inner_radius = 0.51")
            .replace("x = [0.0, 0.5, 2.5]", "x = [0.0, 0.55, 2.5]")
    };
    let o = run_case(&dir, &fsi_text(2, &moved), "run");
    let err = failure(&o);
    assert!(
        err.contains("lumen_reference")
            && err.contains("face `lumen`")
            && err.contains("not conforming"),
        "{err}"
    );
}

/// A wall element inverted by the solid in a coupled run (the elastic tube under constant
/// under-relaxation 0.1, which overshoots in the first window) ends the run naming the
/// process, the step, the coupling iteration and the element.
#[test]
fn an_inverted_wall_element_is_named_with_its_step() {
    let dir = scratch("fsi-inverted");
    let text = std::fs::read_to_string(verify_cases().join("elastic-tube-3d.toml")).unwrap();
    let text = text
        .replace("steps = 200", "steps = 2")
        .replace("elements = [2, 20]", "elements = [2, 10]")
        .replace("elements = [1, 2, 20]", "elements = [1, 2, 10]")
        .replace("method = \"iqn-ils\"", "method = \"constant\"");
    let o = run_case(&dir, &text, "run");
    let err = failure(&o);
    assert!(
        err.contains("participant `artery`")
            && err.contains("at step 0")
            && err.contains("coupling iteration")
            && err.contains("inverted element: patch"),
        "{err}"
    );
    assert!(
        summary(&dir.join("out"))["status"]
            .as_str()
            .unwrap()
            .starts_with("error")
    );
}

/// A NaN from a participant after a checkpoint (the prescribed pressure on the real artery
/// turns NaN at t > 1 ms, past the checkpoint after step 7) stops the run naming the
/// participant, the field and the step, with a non-zero exit; the summary's status says so,
/// every file written so far is readable and the last checkpoint is kept: a resumed run starts
/// from it and stops at the same step, naming the same cause.
#[test]
fn a_nan_after_a_checkpoint_stops_the_run_and_keeps_the_checkpoint() {
    let good = std::fs::read_to_string(repo().join("cases/artery/pressurized-tube.toml")).unwrap();
    let text = good
        .replace("steps = 300", "steps = 20")
        .replace("output_every = 50", "output_every = 2")
        .replace(
            "table = [[0.0, 0.0], [0.005, 133322.0]]",
            "table = [[0.0, 0.0], [0.001, 26664.4], [0.0015, nan]]",
        )
        + "\n[output]\ncheckpoint_every = 4\n";
    let dir = scratch("nan-after-checkpoint");
    let o = run_case(&dir, &text, "run");
    let err = failure(&o);
    assert!(
        err.contains("at step 10")
            && err.contains("`load` wrote NaN")
            && err.contains("`pressure`"),
        "{err}"
    );
    let out = dir.join("out");
    let s = summary(&out);
    let status = s["status"].as_str().unwrap();
    assert!(
        status.starts_with("error") && status.contains("wrote NaN"),
        "{status}"
    );
    let done = s["steps"].as_u64().unwrap();
    assert_eq!(done, 10, "steps done before the NaN: {s}");
    let ck = coupler::checkpoint::latest(&out).expect("the checkpoint is kept");
    let c = coupler::checkpoint::Checkpoint::read(&ck.join(coupler::checkpoint::FILE)).unwrap();
    assert_eq!(c.step, 7);
    for f in ["interface.h5", "artery.h5"] {
        open_h5(&out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    // Resumed from the checkpoint after step 7: the same NaN at the same step.
    let o = valsalva()
        .arg("run")
        .arg(dir.join("case.toml"))
        .arg("--out")
        .arg(&out)
        .args(["--quiet", "--resume"])
        .output()
        .unwrap();
    let again = failure(&o);
    assert!(
        again.contains("at step 10") && again.contains("`load` wrote NaN"),
        "{again}"
    );
    assert_eq!(summary(&out)["steps"].as_u64(), Some(done));
}
