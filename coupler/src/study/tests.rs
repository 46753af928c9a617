use super::*;

fn cases() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("study-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The shipped study: 36 designs, the closing and opening runs of the M0 cases with the
/// study's coarser lumen merged into their `[design]` (the rest of it kept), the closing run
/// for 60 steps, both checkpointed.
#[test]
fn the_shipped_paper_study_is_36_designs_on_the_coarse_pair() {
    let s = Study::load(&cases().join("study/paper-36.toml")).unwrap();
    assert_eq!(s.designs.len(), 36);
    assert_eq!(s.info.mode, Mode::QuasiSteady);
    assert_eq!(s.average, 10);
    let names: Vec<&str> = s.runs.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["closing", "opening"]);
    for (name, c) in &s.runs {
        let d = c.design.as_ref().unwrap();
        assert_eq!((d.volume.radial, d.volume.axial), (3, 22));
        assert_eq!((d.volume.around, d.leaflet_elements), (4, [6, 8]));
        // Both runs past their cases' 30 steps, until the closed valve (60) and the open
        // one's EOA (50) have settled.
        let steps = if name == "closing" { 60 } else { 50 };
        assert_eq!(c.time.n_steps(), steps, "{name}");
        assert_eq!(c.output.checkpoint_every, 10, "{name}");
    }
}

/// Bad study files are refused naming the file and the entry.
#[test]
fn bad_studies_are_refused_naming_the_entry() {
    let dir = scratch("bad");
    let closing = cases().join("immersed/closing-valve-m0.toml");
    let opening = cases().join("immersed/opening-valve-m0.toml");
    let head = format!(
        "[study]\nname = \"t\"\nmode = \"quasi-steady\"\n[quasi_steady]\nclosing = \"{}\"\n\
         opening = \"{}\"\n",
        closing.display(),
        opening.display()
    );
    let refuse = |text: &str, field: &str, what: &str| {
        let f = dir.join("s.toml");
        std::fs::write(&f, text).unwrap();
        let e = Study::load(&f).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(what), "{e}");
        assert!(e.contains("s.toml"), "{e}");
    };
    refuse(
        &format!("{head}[space]\nx1 = [0.05]\nx2 = [0.1]\n"),
        "space.x3",
        "missing",
    );
    refuse(
        &format!("{head}average = 40\n[space]\npoints = [[0.05, 0.1, 0.8]]\n"),
        "quasi_steady.average",
        "the closing run has 30",
    );
    refuse(
        "[study]\nname = \"t\"\nmode = \"cycle\"\n[space]\npoints = [[0.05, 0.1, 0.8]]\n",
        "cycle",
        "needs [cycle]",
    );
    refuse(
        &format!("{head}[space]\npoints = [[0.05, 0.1, 0.8]]\n")
            .replace("closing-valve-m0.toml", "no-such-case.toml"),
        "quasi_steady.closing",
        "no such file",
    );
    refuse(
        &format!(
            "{head}[design]\nvolume = {{ radial = \"three\" }}\n[space]\npoints = [[0.05, 0.1, 0.8]]\n"
        ),
        "design",
        "",
    );
    refuse(
        &format!("{head}[spaces]\npoints = [[0.05, 0.1, 0.8]]\n"),
        "line",
        "unknown field",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The table of results written by hand: the CSV and JSON rows in the designs' order, the
/// Pareto ranks of (EOA, CA) (a failed and an inadmissible design have none), and both plots.
#[test]
fn the_table_ranks_the_designs_and_draws_the_front() {
    let s = Study::load(&cases().join("study/paper-36.toml")).unwrap();
    let out = scratch("table");
    let figures = [
        (0, "ok", Some(3.9), Some(4.5)),
        (1, "ok", Some(4.0), Some(3.5)),
        (2, "ok", Some(3.8), Some(3.4)),
        (3, "failed: fluid run: diverged", None, None),
        (4, "inadmissible: design.x3: …", None, None),
        (5, "ok", Some(4.1), Some(2.0)),
    ];
    for (id, status, eoa, ca) in figures {
        let d = &s.designs[id];
        let dir = s.design_dir(&out, d);
        std::fs::create_dir_all(&dir).unwrap();
        DesignResult {
            status: status.into(),
            eoa,
            ca,
            ..DesignResult::new(d)
        }
        .write(&dir)
        .unwrap();
    }
    results::write_table(&s, &out).unwrap();
    let rows = results::rows(&s, &out);
    let ranks: Vec<Option<usize>> = rows.iter().map(|r| r.pareto_rank).collect();
    assert_eq!(ranks, [Some(0), Some(0), Some(1), None, None, Some(0)]);
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 7);
    assert!(lines[0].starts_with("design,x1,x2,x3,status,eoa,ca,"));
    assert!(
        lines[1].starts_with("0,0.05,0.1,0.5,ok,3.9,4.5,,0,"),
        "{}",
        lines[1]
    );
    assert!(
        lines[3].starts_with("2,0.05,0.1,1.1,ok,3.8,3.4,,1,"),
        "{}",
        lines[3]
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    assert_eq!(json["designs"], 36);
    assert_eq!(json["rows"][5]["pareto_rank"], 0);
    assert_eq!(json["rows"][4]["status"], "inadmissible: design.x3: …");
    for png in ["eoa-ca.png", "parameters.png"] {
        let b = std::fs::read(out.join(png)).unwrap();
        assert_eq!(&b[1..4], b"PNG", "{png}");
    }
    // Done designs are skipped; a failed one is done unless retried.
    let r = |id: usize| DesignResult::read(&s.design_dir(&out, &s.designs[id])).unwrap();
    assert!(r(0).done(false) && r(4).done(true));
    assert!(r(3).done(false) && !r(3).done(true));
    std::fs::remove_dir_all(&out).unwrap();
}

/// A done design's figures are read again off its runs' series, by the median of the last
/// `average` steps: a design written with the mean of a series with one spike (the design
/// (0.05, 0.1, 0.5)'s opening run: 1.98 cm² among 3.1–3.3, and 4.59 the next step) is
/// corrected, one without runs kept as it is.
#[test]
fn done_designs_are_read_again_off_their_runs_by_the_median() {
    let s = Study::load(&cases().join("study/paper-36.toml")).unwrap();
    let out = scratch("refresh");
    let eoa = [
        3.4625, 3.6801, 1.9771, 4.5884, 3.2339, 3.3242, 3.3399, 3.3296, 3.2874, 3.2489, 3.1437,
        3.2403,
    ];
    let ca = [3.3; 12];
    let mean10 = eoa[2..].iter().sum::<f64>() / 10.0;
    for id in [0, 1] {
        let d = &s.designs[id];
        let dir = s.design_dir(&out, d);
        std::fs::create_dir_all(&dir).unwrap();
        DesignResult {
            status: "ok".into(),
            eoa: Some(mean10),
            ca: Some(3.3),
            ..DesignResult::new(d)
        }
        .write(&dir)
        .unwrap();
        if id == 1 {
            continue;
        }
        for (name, series) in [
            ("closing", [("valve.ca", ca), ("valve.ca_pairs", ca)]),
            (
                "opening",
                [("fluid.gorlin_eoa", eoa), ("fluid.gorlin_q", ca)],
            ),
        ] {
            let mut sum = crate::output::Summary::default();
            for (k, v) in series {
                sum.series.insert(k.into(), v.to_vec());
            }
            sum.series
                .insert("fluid.outlet_flow_rate".into(), vec![-20.0; 12]);
            if name == "opening" {
                // The leaflets' open area (an opening case with an `[orifice]`), opening.
                // A spike at step 11: the median leaves it out, a mean would not.
                let mut open: Vec<f64> = (0..12).map(|k| 1.0 + 0.25 * f64::from(k)).collect();
                open[11] = 40.0;
                sum.series.insert("valve.open_area".into(), open);
            }
            // Windows accepted at the pass cap: 2 in the closing run, 1 in the opening.
            sum.unconverged_steps = if name == "closing" { 2 } else { 1 };
            std::fs::create_dir_all(dir.join(name)).unwrap();
            sum.write(&dir.join(name)).unwrap();
        }
    }
    assert_eq!(refresh_figures(&s, &out).unwrap(), 1);
    let r = |id: usize| DesignResult::read(&s.design_dir(&out, &s.designs[id])).unwrap();
    // The sorted last ten: 1.9771 3.1437 3.2339 3.2403 3.2489 | 3.2874 3.3242 3.3296 3.3399
    // 4.5884; the mean 3.27134.
    assert!(
        (r(0).eoa.unwrap() - 3.26815).abs() < 1e-12,
        "{:?}",
        r(0).eoa
    );
    assert!((mean10 - 3.27134).abs() < 1e-12);
    assert_eq!(r(0).regurgitant_flow, Some(20.0));
    // The open area's last ten, 1.5 … 3.5 and the spike: the median 2.625 (the mean 6.25).
    assert!(
        (r(0).open_area.unwrap() - 2.625).abs() < 1e-12,
        "{:?}",
        r(0).open_area
    );
    // Its spreads: the CA steady; the EOA's middle half, 3.2339..3.3296 over its median, the
    // spikes left out: steady.
    assert_eq!(r(0).ca_spread, Some(0.0));
    assert!((r(0).eoa_spread.unwrap() - 0.0957 / 3.26815).abs() < 1e-12);
    assert_eq!(unsteady(&r(0)), "");
    // The windows accepted at the cap, summed over the two runs (read again below: not
    // counted twice).
    assert_eq!(r(0).unconverged, Some(3));
    assert_eq!(
        caveats(&r(0)),
        "; 3 coupling windows accepted at the pass cap"
    );
    // A closing run's CA still rising (design (0.05, 0.1, 0.5)'s last ten steps at 30 steps).
    let closing = [1.56, 2.51, 2.86, 3.20, 3.75, 3.97, 3.99, 3.96, 3.80, 3.75];
    let rising = DesignResult {
        ca_spread: Some(crate::cycle::spread_last(&closing, 10)),
        ..r(0)
    };
    // Sorted 1.56 2.51 | 2.86 3.20 3.75 3.75 3.80 3.96 | 3.97 3.99: 2.86..3.96 over 3.75.
    assert!((rising.ca_spread.unwrap() - 1.10 / 3.75).abs() < 1e-12);
    assert_eq!(
        unsteady(&rising),
        "; not steady: CA moves by 29 % over the last steps"
    );
    assert_eq!(r(1).eoa, Some(mean10));
    // Read again, nothing changes.
    assert_eq!(refresh_figures(&s, &out).unwrap(), 0);
    // Design 0 is done: its runs have the steps the study asks (the closing run 60, the
    // opening 50; their summaries say 12 but are "ok" only once they ran them all).
    let mark = |name: &str, steps: u64| {
        let dir = s.design_dir(&out, &s.designs[0]).join(name);
        let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
        let mut sum: crate::output::Summary = serde_json::from_str(&text).unwrap();
        sum.status = "ok".into();
        sum.steps = steps;
        sum.write(&dir).unwrap();
    };
    mark("closing", 60);
    mark("opening", 50);
    let todo = |s: &Study| s.todo(&out, false).iter().map(|d| d.id).collect::<Vec<_>>();
    assert!(!todo(&s).contains(&0));
    // A closing run of 30 steps where the study asks 60 (the study was changed since): the
    // design is to do again.
    mark("closing", 30);
    assert!(todo(&s).contains(&0));
    assert_eq!(
        s.short_run(&out, &s.designs[0]).unwrap(),
        "`closing` run: 30 of 60 steps"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

/// The shipped `paper-36` study with its `[search]` table replaced by `search` (a TOML body),
/// written to `out/s.toml`: its path.
fn paper_36_with_search(out: &std::path::Path, search: &str) -> std::path::PathBuf {
    let file = out.join("s.toml");
    let shipped = std::fs::read_to_string(cases().join("study/paper-36.toml")).unwrap();
    let head = shipped.split("[search]").next().unwrap().replace(
        "\"../immersed/",
        &format!("\"{}/", cases().join("immersed").display()),
    );
    std::fs::write(&file, format!("{head}[search]\n{search}")).unwrap();
    file
}

/// The design search on results written by hand: EOA = 4 − 2x1 − 0.5x3 and
/// CA = 1 − 2x1 − 2x2 + 2x3 on the paper's 36 designs (linear: both surfaces exact, no
/// leave-one-out error). With the curvature a loose constraint, the Pareto set is known:
/// x1 = 0.05 and x2 = 0.1 (the box's lower ends: neither objective gains from more), x3 free
/// in [0.5, 1.4], so the front is the line EOA = 3.9 − (CA − 0.7)/4. NSGA-II (24 members, 40
/// generations, 984 candidates) must put every front design within 5e-3 cm of x1 = 0.05 and
/// 2e-2 cm of x2 = 0.1 (1 % and 5 % of the box; it reaches 1.5e-3 and 1.2e-2), on that line
/// to 1e-2 cm² (it reaches 7e-3), with x3 spread over [0.6, 1.3]; its files are written.
#[test]
fn the_search_finds_the_known_front_of_analytic_surfaces() {
    let out = scratch("search");
    let s = Study::load(&paper_36_with_search(
        &out,
        "manufacturability = \"constraint\"\nmax_gaussian_curvature = 1e6\n\
         population = 24\ngenerations = 40\n",
    ))
    .unwrap();
    assert_eq!(s.designs.len(), 36);
    let eoa = |x: [f64; 3]| 4.0 - 2.0 * x[0] - 0.5 * x[2];
    let ca = |x: [f64; 3]| 1.0 - 2.0 * x[0] - 2.0 * x[1] + 2.0 * x[2];
    for d in &s.designs {
        let dir = s.design_dir(&out, d);
        std::fs::create_dir_all(&dir).unwrap();
        DesignResult {
            status: "ok".into(),
            eoa: Some(eoa(d.x)),
            ca: Some(ca(d.x)),
            ..DesignResult::new(d)
        }
        .write(&dir)
        .unwrap();
    }
    let r = search::run(&s, &out).unwrap();
    assert!(
        r.eoa_fit.loo_max < 1e-10 && r.ca_fit.loo_max < 1e-10,
        "{r:?}"
    );
    assert_eq!(r.evaluations, 24 * 41);
    assert!(r.front.len() >= 8, "{} on the front", r.front.len());
    let mut worst = [0.0f64; 3];
    for f in &r.front {
        worst[0] = worst[0].max(f.x1 - 0.05);
        worst[1] = worst[1].max(f.x2 - 0.1);
        worst[2] = worst[2].max((f.eoa - (3.9 - (f.ca - 0.7) / 4.0)).abs());
        assert!((f.eoa - eoa([f.x1, f.x2, f.x3])).abs() < 1e-12);
        assert!(f.max_gaussian_curvature.is_finite() && f.max_gaussian_curvature > 0.0);
    }
    eprintln!(
        "search: {} on the front, off x1 {:.1e}, off x2 {:.1e}, off the line {:.1e}",
        r.front.len(),
        worst[0],
        worst[1],
        worst[2]
    );
    assert!(
        worst[0] <= 5e-3 && worst[1] <= 2e-2 && worst[2] <= 1e-2,
        "{worst:?}"
    );
    let x3 = r.front.iter().map(|f| f.x3);
    let (lo, hi) = (x3.clone().fold(9.0, f64::min), x3.fold(0.0, f64::max));
    assert!(lo <= 0.6 && hi >= 1.3, "x3 in [{lo}, {hi}]");
    let json: search::SearchReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("search/search.json")).unwrap())
            .unwrap();
    assert_eq!(json.front, r.front);
    let csv = std::fs::read_to_string(out.join("search/front.csv")).unwrap();
    assert_eq!(csv.lines().count(), r.front.len() + 1);
    assert_eq!(
        &std::fs::read(out.join("search/front.png")).unwrap()[1..4],
        b"PNG"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

/// A box where every candidate exceeds the curvature bound (constraint mode, K ≤ 1e-3 1/cm²:
/// every leaflet is curved more) is an error that says so, with the count, not one naming
/// the geometry.
#[test]
fn a_search_with_no_admissible_candidate_says_why() {
    let out = scratch("search-none");
    let s = Study::load(&paper_36_with_search(
        &out,
        "manufacturability = \"constraint\"\nmax_gaussian_curvature = 1e-3\n\
         population = 8\ngenerations = 1\n",
    ))
    .unwrap();
    for d in &s.designs {
        let dir = s.design_dir(&out, d);
        std::fs::create_dir_all(&dir).unwrap();
        DesignResult {
            status: "ok".into(),
            eoa: Some(4.0 - d.x[2]),
            ca: Some(1.0 + d.x[2] - d.x[1]),
            ..DesignResult::new(d)
        }
        .write(&dir)
        .unwrap();
    }
    let e = search::run(&s, &out).unwrap_err().to_string();
    assert!(
        e.contains("no candidate of the box is admissible")
            && e.contains("16 exceeded max_gaussian_curvature = 0.001")
            && !e.contains("refused"),
        "{e}"
    );
    assert!(!out.join("search/front.csv").exists());
    std::fs::remove_dir_all(&out).unwrap();
}

/// Too few designs for the surfaces, and bad `[search]` tables, are refused with the cause.
#[test]
fn a_search_without_enough_designs_or_with_a_bad_table_is_refused() {
    let out = scratch("search-bad");
    let s = Study::load(&cases().join("study/paper-36.toml")).unwrap();
    assert!(s.search.is_some());
    for d in &s.designs[..6] {
        let dir = s.design_dir(&out, d);
        std::fs::create_dir_all(&dir).unwrap();
        DesignResult {
            status: "ok".into(),
            eoa: Some(3.0),
            ca: Some(d.x[2]),
            ..DesignResult::new(d)
        }
        .write(&dir)
        .unwrap();
    }
    let e = search::run(&s, &out).unwrap_err().to_string();
    assert!(
        e.contains("6 designs") && e.contains("10 coefficients"),
        "{e}"
    );
    for (table, what) in [
        ("manufacturability = \"constraint\"\n", "needs the bound"),
        ("x2 = [0.5, 0.1]\n", "not an interval"),
        ("population = 7\n", "even"),
    ] {
        let e = Study::load(&paper_36_with_search(&out, table))
            .unwrap_err()
            .to_string();
        assert!(e.contains("search.") && e.contains(what), "{e}");
    }
    std::fs::remove_dir_all(&out).unwrap();
}
