//! `valsalva`: run, check and verify coupled valve simulations. See the `coupler` library.

#![allow(clippy::result_large_err)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use coupler::case::Case;
use coupler::prestress::{Load, S0Params, compute_s0};
use coupler::run::{self, RunOptions};
use coupler::supervisor::ProcessLauncher;

#[derive(Parser)]
#[command(
    name = "valsalva",
    version,
    about = "Patient-specific bioprosthetic heart valve design by FSI"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a case: start its participants, couple them over the cardiac cycle, write results.
    Run {
        /// The case file.
        case: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Play a role (or a participant) by a stub: ROLE=KIND, e.g. fluid=prescribed.
        #[arg(long = "stub", value_name = "ROLE=KIND")]
        stubs: Vec<String>,
        /// Longest a participant may take to answer, in s (overrides run.timeout).
        #[arg(long)]
        timeout: Option<f64>,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
        /// Directory of the participant programs (default: next to valsalva).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Continue the run in OUT from its last complete checkpoint (`[output]
        /// checkpoint_every`); a checkpoint of another case or version is refused.
        #[arg(long)]
        resume: bool,
    },
    /// Validate a case without running it: the case file, then each physics participant's
    /// parameters, mesh, faces and files (`<role>-proc check`).
    Check {
        /// The case file.
        case: PathBuf,
        /// As for run.
        #[arg(long = "stub", value_name = "ROLE=KIND")]
        stubs: Vec<String>,
        /// Directory of the participant programs (default: next to valsalva).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
    },
    /// Compute the artery prestress S₀ for a case's wall and write it to HDF5 (name the file as
    /// the artery's `prestress` parameter in later runs).
    Prestress {
        /// The case file.
        case: PathBuf,
        /// Uniform lumen pressure, mmHg.
        #[arg(
            long,
            conflicts_with_all = ["traction", "from_fluid"],
            required_unless_present_any = ["traction", "from_fluid"]
        )]
        pressure: Option<f64>,
        /// Fluid traction of a rigid-wall run: HDF5 with `/lumen_force` (lumen nodes × 3, dyn).
        #[arg(long, conflicts_with = "from_fluid")]
        traction: Option<PathBuf>,
        /// Take the traction from a rigid-wall flow run of the case itself: the artery held at
        /// its reference, the fluid under the case's loads for the case's steps, its
        /// `lumen_force` at the last step written as `<OUT stem>-lumen_force.h5` (the run in
        /// `<OUT stem>-rigid-flow/`), then S₀ for it.
        #[arg(long)]
        from_fluid: bool,
        /// The S₀ file to write.
        #[arg(long)]
        out: PathBuf,
        /// The artery participant (default: the only one).
        #[arg(long)]
        participant: Option<String>,
        /// Stop when max |y| ≤ tolerance × max |y| of the first iteration.
        #[arg(long, default_value_t = 1e-4)]
        tolerance: f64,
        /// Fixed-point iterations allowed.
        #[arg(long, default_value_t = 40)]
        max_iterations: usize,
        /// Directory of the participant programs (default: next to valsalva).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
    },
    /// Compare a run's velocity on a cutting plane with a measured series of it (PC-MRI):
    /// RMS, largest and relative L² difference per measured time and over all.
    ComparePlane {
        /// The run's plane file (`fluid_plane_<name>.h5`), or the run's directory.
        run: PathBuf,
        /// The measured series: `.h5` with /times, /points (np × 3) and /velocity
        /// (nt × np × 3), or CSV rows `t, x, y, z, u, v, w` (cm, s, cm/s).
        measured: PathBuf,
        /// The plane's name, when the run wrote several.
        #[arg(long)]
        plane: Option<String>,
        /// Added to the measured times to give the run's, s.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        time_offset: f64,
        /// Print the comparison as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the verification cases and compare with their references.
    Verify {
        /// Names of the checks (default: all).
        names: Vec<String>,
        /// The fast versions.
        #[arg(long)]
        quick: bool,
        /// Print JSON rows.
        #[arg(long)]
        json: bool,
        /// Directory of the verification cases.
        #[arg(long)]
        cases: Option<PathBuf>,
        /// Output directory of the runs.
        #[arg(long, default_value = "out/verify")]
        out: PathBuf,
        /// Continue each run from its last checkpoint in the output directory, if it has one
        /// (the case must be the same), and judge the whole run.
        #[arg(long)]
        resume: bool,
    },
    /// Run a design study: every design of STUDY.toml's space evaluated (quasi-steady pair or
    /// cardiac cycle), `jobs` at once, into DIR/designs/; the table DIR/study.csv and .json,
    /// the plots DIR/eoa-ca.png and DIR/parameters.png. Designs already done are skipped.
    Study {
        /// The study file (see the `coupler::study` docs).
        study: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        flags: StudyFlags,
        /// Directory of the participant programs (default: next to this one).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
    },
    /// Build a valve design (root, wall, leaflets) from a case's `[design]` table (default: the
    /// paper's x* on the default root) and write its geometry file, STL, IGES, XDMF and
    /// metrics.
    Design {
        /// The case file (optional).
        case: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/design")]
        out: PathBuf,
    },
    /// Benchmarks.
    Bench {
        /// What to measure: `transport` (a coupling round, iceoryx2 against a socket) or
        /// `valve-step` (the closing valve on the paper's leaflet mesh, seconds per step and
        /// their split).
        what: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Round trips per size (`transport`).
        #[arg(long, default_value_t = 200)]
        rounds: usize,
        /// The case (`valve-step`; default cases/immersed/closing-valve-m0.toml).
        #[arg(long)]
        case: Option<PathBuf>,
        /// Steps to run (`valve-step`; default 3).
        #[arg(long)]
        steps: Option<u64>,
        /// Output directory (`valve-step`; default out/bench).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Keep the case's leaflet mesh instead of the paper's 21 × 29 (`valve-step`).
        #[arg(long)]
        case_mesh: bool,
    },
    /// Internal: the peer process of `bench transport`.
    #[command(hide = true)]
    BenchPeer {
        /// Arguments.
        args: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Run {
            case,
            out,
            stubs,
            timeout,
            quiet,
            bin_dir,
            resume,
        } => {
            run::install_signal_handlers();
            let opts = RunOptions {
                out_dir: out.clone(),
                run_id: None,
                progress: !quiet,
                timeout,
                resume,
            };
            match run::run_file(&case, &stubs, &opts, bin_dir) {
                Ok(s) => {
                    let c = &s.coupler;
                    eprintln!(
                        "valsalva: {} steps to t = {:.6} s in {:.2} s wall, {:.2} coupling iterations per step (max {}), coupler {:.2} % of the wall time; results in {}",
                        s.steps,
                        s.simulated_time,
                        s.wall_time,
                        s.mean_iterations,
                        s.max_iterations,
                        100.0 * (c.compute + c.exchange + c.output) / s.wall_time.max(1e-300),
                        out.display()
                    );
                    let memory: Vec<String> = s
                        .participants
                        .iter()
                        .filter_map(|(n, p)| {
                            p.quantities
                                .get("peak_memory_mb")
                                .map(|m| format!("{n} {m:.0} MB"))
                        })
                        .collect();
                    if !memory.is_empty() {
                        eprintln!(
                            "valsalva: peak memory {}, coupler {:.0} MB",
                            memory.join(", "),
                            protocol::participant::peak_memory_mb()
                        );
                    }
                    if let Some(f) = &s.cycle {
                        eprintln!("valsalva: {}", coupler::cycle::describe(f));
                    }
                    ExitCode::SUCCESS
                }
                Err((e, s)) => {
                    eprintln!("valsalva: error: {e}");
                    if let Some(s) = s {
                        eprintln!(
                            "valsalva: {} of {} steps done; results so far in {}",
                            s.steps,
                            s.steps_planned,
                            out.display()
                        );
                    }
                    if matches!(e, coupler::CouplerError::Interrupted(_)) {
                        ExitCode::from(130)
                    } else {
                        ExitCode::FAILURE
                    }
                }
            }
        }
        Cmd::Check {
            case,
            stubs,
            bin_dir,
        } => {
            // A design is built into a scratch directory (removed after) for the participants
            // to check their files against.
            let scratch = coupler::check::scratch_dir("check");
            let _cleanup = RemoveOnDrop(scratch.clone());
            let r = Case::load(&case).and_then(|mut c| {
                for s in &stubs {
                    c.apply_stub(s)?;
                }
                c.build_design(&scratch.join("design"))?;
                Ok(c)
            });
            let c = match r {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("valsalva: error: {e}");
                    return ExitCode::from(2);
                }
            };
            let launcher = ProcessLauncher::new(bin_dir, protocol::ipc::default_root());
            match coupler::check::check_participants(&c, &launcher) {
                Ok(decl) => {
                    for (name, fields) in &decl {
                        let list: Vec<String> = fields
                            .iter()
                            .map(|(f, l)| match l {
                                Some(l) => format!("{f} ({l})"),
                                None => f.clone(),
                            })
                            .collect();
                        println!(
                            "{}: participant `{name}` ok: {}",
                            case.display(),
                            list.join(", ")
                        );
                    }
                    println!(
                        "{}: ok: case `{}`, {} participants, {} steps of {} s",
                        case.display(),
                        c.case.name,
                        c.participant.len(),
                        c.time.n_steps(),
                        c.time.dt
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("valsalva: error: {}: {e}", case.display());
                    ExitCode::from(2)
                }
            }
        }
        Cmd::Prestress {
            case,
            pressure,
            traction,
            from_fluid,
            out,
            participant,
            tolerance,
            max_iterations,
            bin_dir,
        } => {
            let mut launcher = ProcessLauncher::new(bin_dir, protocol::ipc::default_root());
            let scratch = coupler::check::scratch_dir("tool");
            let _cleanup = RemoveOnDrop(scratch.clone());
            let r = Case::load(&case)
                .and_then(|mut c| {
                    c.build_design(&scratch.join("design"))?;
                    Ok(c)
                })
                .map_err(coupler::CouplerError::from)
                .and_then(|c| {
                    let i = coupler::check::find_participant(&c, "artery", participant.as_deref())?;
                    let load = match (pressure, traction) {
                        (Some(p), _) => Load::Pressure(p),
                        (None, Some(t)) => Load::Traction(t),
                        (None, None) => {
                            debug_assert!(from_fluid, "clap requires one load");
                            Load::FromFluid
                        }
                    };
                    let params = S0Params {
                        tolerance,
                        max_iterations,
                    };
                    let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
                    compute_s0(&c, i, &load, &out, params, &mut launcher, progress)
                });
            match r {
                Ok(_) => ExitCode::SUCCESS,
                Err(e @ coupler::CouplerError::Reported { .. }) => {
                    eprintln!("valsalva: error: {}: {e}", case.display());
                    ExitCode::FAILURE
                }
                Err(e) => {
                    eprintln!("valsalva: error: {}: {e}", case.display());
                    ExitCode::from(2)
                }
            }
        }
        Cmd::Verify {
            names,
            quick,
            json,
            cases,
            out,
            resume,
        } => coupler::verify::main(&names, quick, json, cases, &out, resume),
        Cmd::Design { case, out } => design(case.as_deref(), &out),
        Cmd::Study {
            study,
            out,
            flags,
            bin_dir,
        } => study_cmd(&study, &out, flags, bin_dir),
        Cmd::ComparePlane {
            run,
            measured,
            plane,
            time_offset,
            json,
        } => compare_plane(&run, &measured, plane.as_deref(), time_offset, json),
        Cmd::Bench {
            what,
            json,
            rounds,
            case,
            steps,
            out,
            case_mesh,
        } => coupler::bench::main(
            &what,
            &coupler::bench::BenchArgs {
                json,
                rounds,
                case: case.as_deref(),
                steps,
                out: out.as_deref(),
                case_mesh,
            },
        ),
        Cmd::BenchPeer { args } => coupler::bench::peer(&args),
    }
}

/// `valsalva compare-plane`: the comparison's table (or JSON) on stdout.
fn compare_plane(
    run: &std::path::Path,
    measured: &std::path::Path,
    plane: Option<&str>,
    time_offset: f64,
    json: bool,
) -> ExitCode {
    use coupler::planes::{CompareParams, PlaneSeries, compare, run_plane_file};
    let r = run_plane_file(run, plane).and_then(|file| {
        let sim = PlaneSeries::read_run(&file)?;
        let m = PlaneSeries::read_measured(measured)?;
        compare(&sim, &file, &m, measured, CompareParams { time_offset })
    });
    let c = match r {
        Ok(c) => c,
        Err(e) => {
            eprintln!("valsalva compare-plane: error: {e}");
            return ExitCode::from(2);
        }
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&c).unwrap_or_default());
        return ExitCode::SUCCESS;
    }
    println!(
        "{} against {}: {} measured points on the run's {} × {} grid (h = {:.4} cm), {} off it; {} measured times, {} outside the run's",
        c.run.display(),
        c.measured.display(),
        c.points_compared,
        c.grid.0,
        c.grid.0,
        c.grid.1,
        c.points_outside,
        c.rows.len() + c.times_outside,
        c.times_outside
    );
    println!(
        "{:>10} {:>12} {:>12} {:>10} {:>14} {:>14}",
        "t (s)", "RMS (cm/s)", "max (cm/s)", "relative", "run u·n", "measured u·n"
    );
    for r in &c.rows {
        println!(
            "{:>10.4} {:>12.4e} {:>12.4e} {:>10.4} {:>14.4e} {:>14.4e}",
            r.t, r.rms, r.max, r.relative, r.mean_normal_run, r.mean_normal_measured
        );
    }
    println!(
        "all: RMS {:.4e} cm/s, max {:.4e} cm/s, relative L² {:.4}",
        c.rms, c.max, c.relative
    );
    ExitCode::SUCCESS
}

/// `valsalva design`: builds, checks and writes a design; prints its metrics.
fn design(case: Option<&std::path::Path>, out: &std::path::Path) -> ExitCode {
    let text = match case {
        Some(p) => match std::fs::read_to_string(p) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("valsalva design: {}: {e}", p.display());
                return ExitCode::from(2);
            }
        },
        None => String::new(),
    };
    let what = case.map_or("the default design".to_string(), |p| {
        p.display().to_string()
    });
    let dir = case
        .and_then(|p| p.parent())
        .unwrap_or(std::path::Path::new("."));
    let built = geometry::design::DesignCase::parse(&text)
        .and_then(|c| geometry::design::build_in(&c, dir));
    let d = match built {
        Ok(d) => d,
        Err(e) => {
            eprintln!("valsalva design: {what}: {e}");
            return ExitCode::from(2);
        }
    };
    let files = match geometry::design::write(&d, out) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("valsalva design: {e}");
            return ExitCode::FAILURE;
        }
    };
    println!(
        "design x = ({}, {}, {}) cm on a {} cm annulus:",
        d.case.x1, d.case.x2, d.case.x3, d.case.root.annulus_diameter
    );
    println!(
        "leaflet  free edge (cm)  height (cm)  area (cm²)  belly depth (cm)  Gaussian curvature (1/cm²)"
    );
    for (k, m) in d.metrics.iter().enumerate() {
        println!(
            "{:>7}  {:>14.4}  {:>11.4}  {:>10.4}  {:>16.4}  [{:.3}, {:.3}]",
            k + 1,
            m.free_edge_length,
            m.height,
            m.area,
            m.belly_depth,
            m.gaussian_curvature.0,
            m.gaussian_curvature.1
        );
    }
    if let Some(f) = &d.fit {
        println!(
            "image fit: {} points, distance to the NURBS rms {:.4} cm, max {:.4} cm{}",
            f.points,
            f.rms,
            f.max,
            if f.repairs.is_empty() {
                String::new()
            } else {
                format!("; repairs: {}", f.repairs.join("; "))
            }
        );
    }
    if let Some(v) = &d.volumes {
        let s = &v.stats;
        println!(
            "volumes: lumen {} and wall {} elements, {} control points, built in {:.2} s",
            s.lumen_elements, s.wall_elements, s.control_points, s.seconds
        );
        println!(
            "  min scaled Jacobian: lumen {:.3}, wall {:.3}; lumen volume {:.4} cm³ against {:.4} enclosed by the root ({:+.2e}); interface gap {:.1e} cm",
            s.min_scaled_jacobian_lumen,
            s.min_scaled_jacobian_wall,
            s.lumen_volume,
            s.enclosed_volume,
            s.volume_error,
            s.interface_gap
        );
    }
    for f in files {
        println!("wrote {}", f.display());
    }
    ExitCode::SUCCESS
}

/// Removes a scratch directory when dropped.
struct RemoveOnDrop(std::path::PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `valsalva study`'s options.
#[derive(clap::Args)]
struct StudyFlags {
    /// Designs at once (default: the study's `jobs`, else one per core and 4 GiB).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run the designs that failed before again.
    #[arg(long)]
    retry_failed: bool,
    /// Evaluate this one design (its index) and stop: what each process of the study
    /// (and each Slurm array task) runs.
    #[arg(long)]
    design: Option<usize>,
    /// Where the designs run: `local` (this machine, `--jobs` at once) or `slurm` (one
    /// job array, a task per design; the study's `[slurm]` table sets its resources).
    #[arg(long, default_value = "local")]
    executor: String,
    /// With `--executor slurm`: wait for the array to end, then write the table.
    #[arg(long)]
    wait: bool,
    /// Write the table and plots from the results there, and run nothing.
    #[arg(long)]
    collect: bool,
    /// Run the study's `[search]` on the results there, and nothing else (it also runs
    /// once every design is done).
    #[arg(long)]
    search: bool,
}

/// Prints the study's trend checks on the results in `out` (`trends.json`), if it has any.
fn print_trends(s: &coupler::study::Study, out: &std::path::Path) {
    if let Some(spec) = &s.trends {
        let rows = coupler::study::results::rows(s, out);
        let results: Vec<_> = rows.into_iter().map(|r| r.result).collect();
        let designs: Vec<[f64; 3]> = s.designs.iter().map(|d| d.x).collect();
        for line in
            coupler::study::trends::lines(&coupler::study::trends::check(spec, &results, &designs))
        {
            eprintln!("valsalva study: trend: {line}");
        }
    }
}

/// Runs the study's design search on the results in `out`, and says what it found.
fn search_cmd(s: &coupler::study::Study, out: &std::path::Path) -> ExitCode {
    match coupler::study::search::run(s, out) {
        Ok(r) => {
            eprintln!(
                "valsalva study: search: {} candidates ({} inadmissible) on the surfaces of {} designs (leave-one-out error EOA {:.3} cm², CA {:.3} cm²); {} on the front, in {}",
                r.evaluations,
                r.inadmissible,
                r.eoa_fit.designs,
                r.eoa_fit.loo_rms,
                r.ca_fit.loo_rms,
                r.front.len(),
                out.join("search").join("front.csv").display()
            );
            let best = |key: fn(&coupler::study::search::FrontDesign) -> f64, what: &str| {
                if let Some(f) = r.front.iter().max_by(|a, b| key(a).total_cmp(&key(b))) {
                    eprintln!(
                        "valsalva study: search: widest {what}: (x1, x2, x3) = ({:.3}, {:.3}, {:.3}) cm: EOA {:.2} cm², CA {:.2} cm², max |K| {:.2} /cm²",
                        f.x1, f.x2, f.x3, f.eoa, f.ca, f.max_gaussian_curvature
                    );
                }
            };
            best(|f| f.eoa, "EOA");
            best(|f| f.ca, "CA");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("valsalva: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `valsalva study`.
fn study_cmd(
    file: &std::path::Path,
    out: &std::path::Path,
    flags: StudyFlags,
    bin_dir: Option<PathBuf>,
) -> ExitCode {
    use coupler::study;
    let StudyFlags {
        jobs,
        retry_failed,
        design,
        executor,
        wait,
        collect,
        search,
    } = flags;
    run::install_signal_handlers();
    let s = match study::Study::load(file) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("valsalva: error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(id) = design {
        let Some(d) = s.designs.iter().find(|d| d.id == id) else {
            eprintln!(
                "valsalva: error: {}: no design {id} (the study has {})",
                file.display(),
                s.designs.len()
            );
            return ExitCode::from(2);
        };
        return match study::evaluate(&s, d, out, bin_dir) {
            Ok(r) => {
                eprintln!(
                    "valsalva study: design {id} (x1, x2, x3) = ({}, {}, {}): {}; EOA {} cm², CA {} cm², {:.0} s",
                    r.x1,
                    r.x2,
                    r.x3,
                    r.status,
                    r.eoa.map_or("-".into(), |v| format!("{v:.3}")),
                    r.ca.map_or("-".into(), |v| format!("{v:.3}")),
                    r.wall_time
                );
                if r.status.starts_with("failed") {
                    ExitCode::FAILURE
                } else {
                    ExitCode::SUCCESS
                }
            }
            Err(e) => {
                eprintln!("valsalva: error: {e}");
                if matches!(e, coupler::CouplerError::Interrupted(_)) {
                    ExitCode::from(130)
                } else {
                    ExitCode::FAILURE
                }
            }
        };
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("valsalva: error: cannot find this program: {e}");
            return ExitCode::FAILURE;
        }
    };
    // The table of what is there, and the designs that failed.
    let table = |s: &study::Study| -> ExitCode {
        if let Err(e) =
            study::refresh_figures(s, out).and_then(|_| study::results::write_table(s, out))
        {
            eprintln!("valsalva: error: {e}");
            return ExitCode::FAILURE;
        }
        let todo = s.todo(out, false).len();
        let failed = s.failed(out);
        eprintln!(
            "valsalva study: {} of {} designs done, {todo} not; the table in {}",
            s.designs.len() - todo,
            s.designs.len(),
            out.join("study.csv").display()
        );
        for (id, status) in &failed {
            eprintln!("valsalva study: design {id} {status}");
        }
        for row in study::results::rows(s, out) {
            let u = study::caveats(&row.result);
            if !u.is_empty() {
                eprintln!("valsalva study: design {}{u}", row.result.id);
            }
        }
        print_trends(s, out);
        if todo == 0 && failed.is_empty() {
            if s.search.is_some() {
                return search_cmd(s, out);
            }
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        }
    };
    if search {
        return search_cmd(&s, out);
    }
    if collect {
        return table(&s);
    }
    match executor.as_str() {
        "local" => {}
        "slurm" => {
            let todo = s.todo(out, retry_failed);
            eprintln!(
                "valsalva study: {} designs, {} to run on Slurm",
                s.designs.len(),
                todo.len()
            );
            if retry_failed {
                // A failed design is run again: its old result must not count as done.
                for d in &todo {
                    s.forget_result(out, d);
                }
            }
            return match study::slurm::submit(&s, out, &todo, &exe, bin_dir.as_deref(), wait) {
                Ok(None) => table(&s),
                Ok(Some(job)) if wait => {
                    eprintln!("valsalva study: Slurm job {job} ended");
                    table(&s)
                }
                Ok(Some(job)) => {
                    eprintln!(
                        "valsalva study: submitted Slurm job {job} ({} tasks); `valsalva study {} --out {} --collect` writes the table",
                        todo.len(),
                        file.display(),
                        out.display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("valsalva: error: {e}");
                    ExitCode::FAILURE
                }
            };
        }
        other => {
            eprintln!("valsalva: error: --executor `{other}`: `local` or `slurm`");
            return ExitCode::from(2);
        }
    }
    let jobs = jobs.or(s.info.jobs).unwrap_or_else(study::default_jobs);
    eprintln!(
        "valsalva study: {} designs, {jobs} at once; results in {}",
        s.designs.len(),
        out.display()
    );
    match study::run(&s, out, jobs, retry_failed, &exe, bin_dir.as_deref()) {
        Ok(info) => {
            eprintln!(
                "valsalva study: {} designs evaluated, {} done before; the table in {}",
                info.evaluated,
                info.skipped,
                out.join("study.csv").display()
            );
            for (id, status) in &info.failed {
                eprintln!("valsalva study: design {id} {status}");
            }
            print_trends(&s, out);
            if info.failed.is_empty() {
                if s.search.is_some() {
                    return search_cmd(&s, out);
                }
                ExitCode::SUCCESS
            } else {
                eprintln!(
                    "valsalva study: {} designs failed; `--retry-failed` runs them again",
                    info.failed.len()
                );
                ExitCode::FAILURE
            }
        }
        Err(e) => {
            eprintln!(
                "valsalva: error: {e}; the designs done so far are in {}",
                out.display()
            );
            if matches!(e, coupler::CouplerError::Interrupted(_)) {
                ExitCode::from(130)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
