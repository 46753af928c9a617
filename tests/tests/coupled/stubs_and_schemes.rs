//! Stubs playing roles, and the parallel (Jacobi) scheme, with real processes.

use std::path::Path;

use valsalva_tests::*;

fn run(case: &Path, out: &Path) {
    let o = valsalva()
        .arg("run")
        .arg(case)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn values(file: &Path, producer: &str, field: &str) -> (Vec<f64>, usize) {
    let f = valsalva_tests::open_h5(file).unwrap();
    let ds = f
        .dataset(&format!("/fields/{producer}/{field}/values"))
        .unwrap();
    let shape = ds.shape();
    (ds.read_raw::<f64>().unwrap(), shape[1])
}

/// A prescribed pressure p(t) = 500 + 1000 sin(4πt) drives the tube law; the recorded area at
/// every step is the tube law of p at the exchange level t(n+αf), to round-off.
#[test]
fn prescribed_load_drives_the_tube_law_exactly() {
    let dir = scratch("prescribed");
    let case = dir.join("case.toml");
    std::fs::write(
        &case,
        r#"
[case]
name = "prescribed-tube-law"
[time]
dt = 0.01
steps = 50
rho_inf = 0.5
[[participant]]
name = "load"
role = "fluid"
kind = "prescribed"
writes = ["pressure"]
reads = ["area"]
[participant.params.outputs.pressure]
len = 101
value = 500.0
amplitude = 1000.0
frequency = 2.0
[[participant]]
name = "solid"
role = "artery"
kind = "tube1d-solid"
reads = ["pressure"]
writes = ["area"]
[coupling]
max_iterations = 1
[output]
checkpoint_every = 20
"#,
    )
    .unwrap();
    let out = dir.join("out");
    run(&case, &out);
    let (area, len) = values(&out.join("interface.h5"), "solid", "area");
    assert_eq!(len, 101);
    let c2 = 10_000.0 * std::f64::consts::PI.sqrt() / 2.0;
    let af = 1.0 / 1.5; // αf for ρ∞ = 0.5
    let mut worst: f64 = 0.0;
    for n in 0..50 {
        let t = (n as f64 + af) * 0.01;
        let p = 500.0 + 1000.0 * (4.0 * std::f64::consts::PI * t).sin();
        let a = 1.0 / (1.0 - p / (2.0 * c2)).powi(2);
        for i in 0..len {
            worst = worst.max((area[n * len + i] - a).abs() / a);
        }
    }
    assert!(worst < 1e-14, "worst relative error {worst}");
    // The coupler's checkpoint after the last step holds what the history recorded last.
    let dir = coupler::checkpoint::latest(&out).expect("a checkpoint");
    let c = coupler::checkpoint::Checkpoint::read(&dir.join(coupler::checkpoint::FILE)).unwrap();
    assert_eq!((c.step, c.case.as_str()), (49, "prescribed-tube-law"));
    assert!((c.t - 0.5).abs() < 1e-15, "{}", c.t);
    let a = c.fields.iter().find(|f| f.name == "area").unwrap();
    assert_eq!(a.consumed, area[49 * len..]);
    // The stub reports the norm of what it read: the area it was sent back.
    let s = summary(&out);
    let norm = s["series"]["load.area.norm"].as_array().unwrap();
    assert_eq!(norm.len(), 50);
}

/// Replaying the tube law from a recorded run reproduces the fluid's pressure history bit for bit.
#[test]
fn replayed_structure_reproduces_the_fluid() {
    let dir = scratch("replay");
    let first = dir.join("first");
    run(&verify_cases().join("elastic-tube-1d.toml"), &first);
    let text = std::fs::read_to_string(verify_cases().join("elastic-tube-1d.toml")).unwrap();
    let text = text
        .replace("kind = \"tube1d-solid\"", "kind = \"replay\"")
        .replace(
            "writes = [\"area\"]",
            "writes = [\"area\"]\n[participant.params]\nfile = \"first/interface.h5\"",
        );
    let case = dir.join("replay.toml");
    std::fs::write(&case, text).unwrap();
    let second = dir.join("second");
    run(&case, &second);
    let (p1, len) = values(&first.join("interface.h5"), "fluid", "pressure");
    let (p2, _) = values(&second.join("interface.h5"), "fluid", "pressure");
    assert_eq!(p1.len(), p2.len());
    let scale = p1.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let worst = p1
        .iter()
        .zip(&p2)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
        / scale;
    eprintln!(
        "replay: max |p_replay − p_recorded| / max |p| = {worst:.3e} over {} values",
        p1.len()
    );
    // The history records what the fluid consumed, so the fluid's last solve of every window
    // sees exactly its recorded input from exactly its recorded state: the same bits.
    assert_eq!(worst, 0.0);
    assert!(len == 101);
    // The replayed structure's output does not depend on its input: a window takes three
    // iterations (the previous window's area, the replayed area, the confirmation of the
    // pressure), where the real tube law took 8.55.
    let s = summary(&second);
    assert!(
        s["mean_iterations"].as_f64().unwrap() < 3.1,
        "{}",
        s["mean_iterations"]
    );
    assert!(
        s["max_iterations"].as_u64().unwrap() <= 4,
        "{}",
        s["max_iterations"]
    );
}

/// The parallel (Jacobi) scheme with both interface fields in one IQN-ILS group conserves the
/// chain's energy like the serial one.
#[test]
fn parallel_scheme_conserves_the_chain_energy() {
    let dir = scratch("parallel");
    let text = std::fs::read_to_string(verify_cases().join("spring-chain.toml")).unwrap();
    let text = text
        .replace("scheme = \"serial\"", "scheme = \"parallel\"")
        .replace(
            "fields = [\"force\"]",
            "fields = [\"force\", \"x_interface\"]",
        )
        .replace("steps = 1000", "steps = 300");
    let case = dir.join("case.toml");
    std::fs::write(&case, text).unwrap();
    let out = dir.join("out");
    run(&case, &out);
    let s = summary(&out);
    let drift = chain_energy_drift(&s);
    eprintln!(
        "parallel: drift {drift:.3e}, {} iterations per step",
        s["mean_iterations"]
    );
    assert!(drift < 1e-10, "{drift}");
    assert_eq!(s["unconverged_steps"].as_u64(), Some(0));
}

/// A window that reaches the iteration limit ends the run by default, naming the step and the
/// residual history of each field that did not converge (exit code 1, the summary says why);
/// with `on_max_iterations = "continue"` the windows are accepted and listed in summary.json.
#[test]
fn an_unconverged_window_fails_by_default_and_is_listed_when_accepted() {
    let dir = scratch("unconverged");
    let text = std::fs::read_to_string(verify_cases().join("spring-chain.toml")).unwrap();
    let text = text
        .replace("max_iterations = 30", "max_iterations = 2")
        .replace("steps = 1000", "steps = 5");
    let case = dir.join("fail.toml");
    std::fs::write(&case, &text).unwrap();
    let out = dir.join("fail");
    let o = valsalva()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("did not converge in 2 iterations at step 0")
            && err.contains("field `x_interface`")
            && err.contains(" → "),
        "{err}"
    );
    let s = summary(&out);
    assert!(s["status"].as_str().unwrap().contains("did not converge"));
    assert_eq!(s["on_max_iterations"], "fail");

    let case = dir.join("continue.toml");
    std::fs::write(
        &case,
        text.replace(
            "max_iterations = 2",
            "max_iterations = 2\non_max_iterations = \"continue\"",
        ),
    )
    .unwrap();
    let out = dir.join("continue");
    run(&case, &out);
    let s = summary(&out);
    assert_eq!(s["on_max_iterations"], "continue");
    assert_eq!(s["unconverged_steps"].as_u64(), Some(5));
    assert_eq!(s["unconverged"], serde_json::json!([0, 1, 2, 3, 4]));
}
