//! `valsalva study`: designs evaluated by real coupled runs (fluid and leaflets as processes
//! under the coupler, one design process each), the table read off the runs' own series, an
//! inadmissible design listed and not run, and a study run again skipping what is done.

use std::time::Duration;

use valsalva_tests::{children_of, exists, repo, scratch, summary, valsalva, wait_until};

/// The rows of a study's `study.json` without their wall times (the one entry that differs
/// between two studies).
fn rows_without_wall_time(out: &std::path::Path) -> serde_json::Value {
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    for row in json["rows"].as_array_mut().unwrap() {
        row.as_object_mut().unwrap().remove("wall_time");
    }
    json
}

fn mean_last(v: &serde_json::Value, n: usize) -> f64 {
    let a: Vec<f64> = v
        .as_array()
        .expect("a series")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect();
    let tail = &a[a.len() - n..];
    tail.iter().sum::<f64>() / n as f64
}

/// A study file in `dir` of the quasi-steady pair of the M0 cases on the demo's coarse lumen
/// (1,408 elements), two steps each, averaged over both, for the designs `points`.
fn quick_study(dir: &std::path::Path, points: &str) -> std::path::PathBuf {
    let cases = repo().join("cases/immersed");
    let file = dir.join("quick.toml");
    std::fs::write(
        &file,
        format!(
            "[study]\nname = \"quick\"\nmode = \"quasi-steady\"\njobs = 1\n\
             [quasi_steady]\nclosing = \"{}\"\nopening = \"{}\"\naverage = 2\nsteps = 2\n\
             [design.volume]\naround = 4\nradial = 3\naxial = 22\nmorph_around = 4\n\
             morph_axial = 22\n\
             [space]\npoints = {points}\n",
            cases.join("closing-valve-m0.toml").display(),
            cases.join("opening-valve-m0.toml").display()
        ),
    )
    .unwrap();
    file
}

/// Row `k` of a study's table holds design k's runs' own figures (the medians of their last
/// two steps: their means), and each of its runs built that design.
fn assert_row_is_its_runs(out: &std::path::Path, row: &serde_json::Value, k: usize) {
    assert_eq!(row["status"], "ok", "{row}");
    let d = out.join(format!("designs/design-{k:03}"));
    let closing = summary(&d.join("closing"));
    let opening = summary(&d.join("opening"));
    let ca = mean_last(&closing["series"]["valve.ca"], 2);
    let eoa = mean_last(&opening["series"]["fluid.gorlin_eoa"], 2);
    assert_eq!(row["ca"].as_f64().unwrap(), ca);
    assert_eq!(row["eoa"].as_f64().unwrap(), eoa);
    assert!(eoa.is_finite() && eoa > 0.0, "EOA {eoa}");
    // The leaflets' open area, as the opening run's shell measured it each step, and against
    // `shell-proc open-area` on its `shell.h5`: 2 ms into the 20 ms ramp the leaflets have
    // hardly moved (by 0.1 % of the area at step 10 in `paper-36`), so the open area at steps
    // 1 and 2 is the unloaded valve's, output 0 of the file.
    let open = mean_last(&opening["series"]["valve.open_area"], 2);
    assert_eq!(row["open_area"].as_f64().unwrap(), open);
    let o = std::process::Command::new(valsalva_tests::bin_dir().join("shell-proc"))
        .args(["open-area", "--radius", "1.43", "--json"])
        .arg(d.join("opening/shell.h5"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let file: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let unloaded = file["outputs"][0]["open_area"].as_f64().unwrap();
    assert_eq!(file["outputs"][0]["time"].as_f64(), Some(0.0));
    eprintln!("design {k}: open area {open:.4} cm² at steps 1-2, {unloaded:.4} unloaded");
    assert!(
        unloaded > 1.0 && (open - unloaded).abs() < 0.01 * unloaded,
        "open area {open} at steps 1-2, {unloaded} unloaded"
    );
    for run in ["closing", "opening"] {
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join(run).join("design/metrics.json")).unwrap(),
        )
        .unwrap();
        let x = &m["design"];
        assert_eq!(
            [x["x1"].as_f64(), x["x2"].as_f64(), x["x3"].as_f64()],
            [row["x1"].as_f64(), row["x2"].as_f64(), row["x3"].as_f64()],
            "{run} of design {k}"
        );
    }
}

/// The quasi-steady pair of the M0 cases on the demo's coarse lumen (1,408 elements), two
/// steps each, for two designs and one that leaves the lumen (x1 = 4 cm).
#[test]
fn a_study_evaluates_its_designs_lists_the_inadmissible_one_and_skips_what_is_done() {
    let dir = scratch("study");
    let file = quick_study(
        &dir,
        "[[0.05, 0.1, 0.8], [0.25, 0.3, 1.1], [4.0, 0.1, 0.8]]",
    );
    let out = dir.join("out");
    let run_in = |out: &std::path::Path| {
        let o = valsalva()
            .args([
                "study",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{err}");
        err
    };
    let first = run_in(&out);
    assert!(
        first.contains("3 designs evaluated, 0 done before"),
        "{first}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (k, row) in rows.iter().take(2).enumerate() {
        assert_row_is_its_runs(&out, row, k);
    }
    // The leaflet metrics of each design (the geometry's trends: a shorter free edge for the
    // larger x1, a deeper belly for the larger x3; reached 2.815 against 2.854 cm, 0.214
    // against 0.176 cm).
    let f = |k: usize, key: &str| rows[k][key].as_f64().unwrap();
    assert!(f(1, "free_edge_length") < f(0, "free_edge_length") - 0.02);
    assert!(f(1, "belly_depth") > f(0, "belly_depth") + 0.02);
    let bad = rows[2]["status"].as_str().unwrap();
    assert!(
        bad.starts_with("inadmissible") && bad.contains("leaves the lumen"),
        "{bad}"
    );
    assert!(!out.join("designs/design-002/closing").exists());
    for png in ["eoa-ca.png", "parameters.png"] {
        assert!(out.join(png).is_file(), "{png}");
    }
    // Run again: nothing to do, the same table.
    let csv = std::fs::read(out.join("study.csv")).unwrap();
    let again = run_in(&out);
    assert!(
        again.contains("0 designs evaluated, 3 done before"),
        "{again}"
    );
    assert_eq!(std::fs::read(out.join("study.csv")).unwrap(), csv);

    // The same study stopped while its second design runs, twice: by SIGTERM (it stops that
    // design in order, exit 130) during the closing run, then, started again, by SIGKILL
    // during the opening run. Either way that design's process and its solvers are gone and
    // it has no result; started again, the study runs only the designs not done, and its
    // table is the uninterrupted study's (but for the wall times).
    let out2 = dir.join("out2");
    let stop_during = |run: &str, signal: i32| {
        let mut study = valsalva()
            .args([
                "study",
                file.to_str().unwrap(),
                "--out",
                out2.to_str().unwrap(),
            ])
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let started = out2.join(format!("designs/design-001/{run}/summary.json"));
        assert!(wait_until(Duration::from_secs(900), || started.is_file()));
        let design = children_of(study.id());
        assert_eq!(design.len(), 1, "one design process at a time");
        let solvers = children_of(design[0]);
        assert!(!solvers.is_empty(), "the design's solvers");
        // One design at a time: its solvers are given every core.
        if std::env::var_os("RAYON_NUM_THREADS").is_none() {
            let cores = std::thread::available_parallelism().unwrap().get();
            for &p in &solvers {
                let env = std::fs::read(format!("/proc/{p}/environ")).unwrap_or_default();
                let threads = env
                    .split(|&b| b == 0)
                    .find_map(|v| v.strip_prefix(b"RAYON_NUM_THREADS="))
                    .map(|v| String::from_utf8_lossy(v).to_string());
                assert_eq!(threads, Some(cores.to_string()), "solver {p}");
            }
        }
        // SAFETY: kill(2) of our own child.
        unsafe { libc::kill(study.id() as i32, signal) };
        let status = study.wait().unwrap();
        if signal == libc::SIGTERM {
            assert_eq!(status.code(), Some(130), "{status}");
        }
        assert!(
            wait_until(Duration::from_secs(30), || design
                .iter()
                .chain(&solvers)
                .all(|&p| !exists(p))),
            "orphans left after signal {signal}: design {design:?}, solvers {solvers:?}"
        );
        assert!(!out2.join("designs/design-001/result.json").exists());
    };
    stop_during("closing", libc::SIGTERM);
    stop_during("opening", libc::SIGKILL);
    let resumed = run_in(&out2);
    assert!(
        resumed.contains("2 designs evaluated, 1 done before"),
        "{resumed}"
    );
    assert_eq!(rows_without_wall_time(&out2), rows_without_wall_time(&out));
    // The stopped design's wall time is all of its cost: its runs' times summed over the
    // three processes that worked on them (their summaries carry them on), not only the
    // last process's share.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("study.json")).unwrap()).unwrap();
    let d = out2.join("designs/design-001");
    let runs: f64 = ["closing", "opening"]
        .iter()
        .map(|run| summary(&d.join(run))["wall_time"].as_f64().unwrap())
        .sum();
    let wall = json["rows"][1]["wall_time"].as_f64().unwrap();
    assert!(
        wall >= runs && wall < runs + 30.0,
        "{wall} s, runs {runs} s"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The Slurm executor on a real single-node Slurm (`scripts/slurm-localhost.sh`, run by the
/// test; root): three designs as one job array, `--wait`, the table gathered from the tasks'
/// results as the local executor's is. Ignored: it installs and starts Slurm.
#[test]
#[ignore = "sets up a single-node Slurm (root, apt): scripts/slurm-localhost.sh"]
fn a_three_design_study_runs_to_completion_on_a_single_node_slurm() {
    let setup = std::process::Command::new(repo().join("scripts/slurm-localhost.sh"))
        .output()
        .unwrap();
    assert!(
        setup.status.success(),
        "{}",
        String::from_utf8_lossy(&setup.stderr)
    );
    let dir = scratch("study-slurm");
    let file = quick_study(
        &dir,
        "[[0.05, 0.1, 0.8], [0.25, 0.3, 1.1], [0.45, 0.5, 1.4]]",
    );
    let out = dir.join("out");
    let on_slurm = || {
        valsalva()
            .args([
                "study",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .args(["--executor", "slurm", "--wait"])
            .output()
            .unwrap()
    };
    let o = on_slurm();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("3 designs, 3 to run on Slurm"), "{err}");
    assert!(err.contains("3 of 3 designs done, 0 not"), "{err}");
    let script = std::fs::read_to_string(out.join("slurm/study.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-2\n"), "{script}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (k, row) in rows.iter().enumerate() {
        assert_row_is_its_runs(&out, row, k);
        let log = std::fs::read_to_string(out.join(format!("slurm/design-{k:03}.out"))).unwrap();
        assert!(
            log.contains(&format!("valsalva study: design {k}")),
            "{log}"
        );
    }
    // Submitted again: nothing to run.
    let o = on_slurm();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.contains("0 to run on Slurm"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
