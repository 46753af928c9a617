//! `valsalva study`: designs evaluated by real coupled runs (fluid and leaflets as processes
//! under the coupler, one design process each), the table read off the runs' own series, an
//! inadmissible design listed and not run, and a study run again skipping what is done.

use valsalva_tests::{repo, scratch, summary, valsalva};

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

/// The quasi-steady pair of the M0 cases on the demo's coarse lumen (1,408 elements), two
/// steps each, for two designs and one that leaves the lumen (x1 = 4 cm).
#[test]
fn a_study_evaluates_its_designs_lists_the_inadmissible_one_and_skips_what_is_done() {
    let dir = scratch("study");
    let cases = repo().join("cases/immersed");
    let file = dir.join("quick.toml");
    std::fs::write(
        &file,
        format!(
            "[study]\nname = \"quick\"\nmode = \"quasi-steady\"\njobs = 1\n\
             [quasi_steady]\nclosing = \"{}\"\nopening = \"{}\"\naverage = 2\nsteps = 2\n\
             [design.volume]\naround = 4\nradial = 3\naxial = 22\nmorph_around = 4\n\
             morph_axial = 22\n\
             [space]\npoints = [[0.05, 0.1, 0.8], [0.25, 0.3, 1.1], [4.0, 0.1, 0.8]]\n",
            cases.join("closing-valve-m0.toml").display(),
            cases.join("opening-valve-m0.toml").display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let run = || {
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
    let first = run();
    assert!(
        first.contains("3 designs evaluated, 0 done before"),
        "{first}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (k, row) in rows.iter().take(2).enumerate() {
        assert_eq!(row["status"], "ok", "{row}");
        let d = out.join(format!("designs/design-{k:03}"));
        // The table holds the runs' own figures: the means of their last two steps.
        let closing = summary(&d.join("closing"));
        let opening = summary(&d.join("opening"));
        let ca = mean_last(&closing["series"]["valve.ca"], 2);
        let eoa = mean_last(&opening["series"]["fluid.gorlin_eoa"], 2);
        assert_eq!(row["ca"].as_f64().unwrap(), ca);
        assert_eq!(row["eoa"].as_f64().unwrap(), eoa);
        assert!(eoa.is_finite() && eoa > 0.0, "EOA {eoa}");
        // Each run built this design.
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
    let again = run();
    assert!(
        again.contains("0 designs evaluated, 3 done before"),
        "{again}"
    );
    assert_eq!(std::fs::read(out.join("study.csv")).unwrap(), csv);
    std::fs::remove_dir_all(&dir).unwrap();
}
