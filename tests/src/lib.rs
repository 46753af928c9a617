//! Helpers for the cross-process tests: where the binaries and cases are, temporary output
//! directories, and process inspection.
//!
//! The binaries (`valsalva`, `valsalva-stub`, `fluid-proc`, `artery-proc`, `shell-proc`) are built by
//! `cargo test --workspace` before any test runs (each of their packages has integration tests);
//! they sit next to the `deps/` directory of the test executables.
#![deny(missing_docs)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The directory of the workspace's binaries (`target/<profile>`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/..")
        .to_path_buf();
    for b in [
        "valsalva",
        "valsalva-stub",
        "fluid-proc",
        "artery-proc",
        "shell-proc",
    ] {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: run `cargo test --workspace`",
            dir.join(b).display()
        );
    }
    dir
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// `cases/verify`.
pub fn verify_cases() -> PathBuf {
    repo().join("cases/verify")
}

/// A fresh, empty directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("valsalva-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch directory");
    d
}

/// A `valsalva` command.
pub fn valsalva() -> Command {
    Command::new(bin_dir().join("valsalva"))
}

/// Direct children of a process (from /proc).
pub fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect()
}

/// True while a process exists (a zombie counts as gone).
pub fn exists(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => !s
            .rsplit(')')
            .next()
            .unwrap_or("")
            .trim_start()
            .starts_with('Z'),
        Err(_) => false,
    }
}

/// Waits for a child to exit, up to `limit`: its status and how long it took.
pub fn wait_exit(
    child: &mut Child,
    limit: Duration,
) -> Option<(std::process::ExitStatus, Duration)> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if let Ok(Some(st)) = child.try_wait() {
            return Some((st, t0.elapsed()));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

/// Waits until `f` holds, up to `limit`.
pub fn wait_until(limit: Duration, mut f: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// Opens a finished run's HDF5 file for reading without HDF5's file lock: a participant of
/// another test, forked while the file was open, may still hold its writer's lock (the lock
/// belongs to the descriptor, which the child inherits).
pub fn open_h5(path: &Path) -> hdf5::Result<hdf5::File> {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(path)
}

/// Reads `summary.json` of an output directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// The verification setup for `coupler::verify::check`.
pub fn verify_setup(name: &str) -> coupler::verify::Setup {
    coupler::verify::Setup {
        cases: verify_cases(),
        out: scratch(name),
        bin_dir: Some(bin_dir()),
        resume: false,
    }
}

/// Runs the quick version of `valsalva verify NAME`, prints its rows and asserts that none
/// fails and, when given, how many there are.
pub fn assert_verify(name: &str, rows_expected: Option<usize>) {
    let rows = coupler::verify::check(name, true, &verify_setup(name))
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    for r in &rows {
        eprintln!("{}", r.line());
    }
    match rows_expected {
        Some(n) => assert_eq!(rows.len(), n, "{name}: rows"),
        None => assert!(!rows.is_empty(), "{name}: no rows"),
    }
    for r in &rows {
        assert!(r.pass(), "{}", r.line());
    }
}

/// A child process that is killed when dropped (a failing test leaves nothing running).
pub struct Guard(pub Child);

impl std::ops::Deref for Guard {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Guard {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Largest relative drift of the total energy (`left.energy` + `right.energy`) of a spring-chain
/// run from its first step.
pub fn chain_energy_drift(summary: &serde_json::Value) -> f64 {
    let series = |k: &str| -> Vec<f64> {
        summary["series"][k]
            .as_array()
            .expect("energy series")
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let e: Vec<f64> = series("left.energy")
        .iter()
        .zip(series("right.energy"))
        .map(|(a, b)| a + b)
        .collect();
    e.iter()
        .map(|x| (x - e[0]).abs() / e[0])
        .fold(0.0, f64::max)
}

/// Writes `text` as `dir/case.toml` and runs `valsalva CMD` on it (`run` writes to
/// `dir/out`, quietly).
pub fn run_case(dir: &Path, text: &str, cmd: &str) -> std::process::Output {
    let case = dir.join("case.toml");
    std::fs::write(&case, text).expect("case file");
    let mut c = valsalva();
    c.arg(cmd).arg(&case);
    if cmd == "run" {
        c.arg("--out").arg(dir.join("out")).arg("--quiet");
    }
    c.output().expect("valsalva")
}

/// The last recorded value of component 0 of `participant`'s field `field` in a run's
/// `interface.h5` (the row-major dataset's final entry for a scalar field).
pub fn last_field_value(out: &Path, participant: &str, field: &str) -> f64 {
    let f = open_h5(&out.join("interface.h5")).expect("interface.h5");
    let v: Vec<f64> = f
        .dataset(&format!("/fields/{participant}/{field}/values"))
        .expect("the field")
        .read_raw()
        .expect("values");
    *v.last().expect("a recorded step")
}

#[cfg(test)]
mod architecture {
    //! The dependency rules of ARCHITECTURE.md, read off `cargo metadata` so they stay true.

    use std::collections::{BTreeMap, BTreeSet};

    /// Workspace package → the workspace packages it depends on (normal dependencies) and those
    /// it uses in dev-dependencies.
    fn graph() -> BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)> {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let out = std::process::Command::new(cargo)
            .args(["metadata", "--format-version", "1", "--no-deps"])
            .current_dir(super::repo())
            .output()
            .expect("cargo metadata");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata JSON");
        let members: BTreeSet<String> = m["packages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap().to_string())
            .collect();
        let mut g = BTreeMap::new();
        for p in m["packages"].as_array().unwrap() {
            let (mut normal, mut dev) = (BTreeSet::new(), BTreeSet::new());
            for d in p["dependencies"].as_array().unwrap() {
                let name = d["name"].as_str().unwrap().to_string();
                if !members.contains(&name) {
                    continue;
                }
                match d["kind"].as_str() {
                    Some("dev") => dev.insert(name),
                    _ => normal.insert(name),
                };
            }
            g.insert(p["name"].as_str().unwrap().to_string(), (normal, dev));
        }
        g
    }

    #[test]
    fn the_crate_graph_keeps_the_documented_rules() {
        let g = graph();
        let deps = |p: &str| -> BTreeSet<&str> {
            let (n, d) = &g[p];
            n.iter().chain(d).map(String::as_str).collect()
        };
        let allowed = |p: &str, ok: &[&str]| {
            let extra: Vec<&str> = deps(p).into_iter().filter(|d| !ok.contains(d)).collect();
            assert!(
                extra.is_empty(),
                "{p} depends on {extra:?}; allowed: {ok:?}"
            );
        };
        // The time integrator and the spline core stand alone.
        allowed("timeint", &[]);
        allowed("iga", &[]);
        // protocol knows no numerics: only the integrator's parameter type it carries.
        allowed("protocol", &["timeint"]);
        allowed("geometry", &["iga"]);
        // Solvers: protocol, the integrator, the spline core (and the geometry pipeline);
        // never the coupler, never the stubs.
        for s in ["fluid-proc", "artery-proc", "shell-proc"] {
            allowed(s, &["protocol", "timeint", "iga", "geometry"]);
        }
        allowed("stubs", &["protocol", "timeint"]);
        // The coupler never links a physics solver (the spline core's XDMF series it reads for
        // the run's results.xdmf).
        allowed(
            "coupler",
            &["protocol", "timeint", "stubs", "geometry", "iga"],
        );
    }
}
