//! `shell-proc`: started by `valsalva run`; see the library docs.
//!
//! `shell-proc verify [CHECK…] [--quick] [--json]` runs the shell's verification checks
//! standalone (all by default; `valsalva verify shell-*` calls it).
//!
//! `shell-proc open-area SHELL.h5 --radius R [--origin X,Y,Z] [--normal X,Y,Z] [--cells N]
//! [--json]` measures a run's geometric open area afterwards at each output of its
//! `shell.h5` ([`shell_proc::orifice::series_open_area`]).
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use shell_proc::orifice::{OrificeSpec, series_open_area};

/// The valve's geometric open area at each output of a shell series: the disk of radius R
/// about the axis through ORIGIN along NORMAL that no leaflet covers, seen along the axis.
#[derive(Parser)]
#[command(name = "shell-proc open-area")]
struct OpenArea {
    /// The shell series (a run's `shell.h5`).
    file: PathBuf,
    /// The disk's radius, cm (the default root's annulus: 1.43).
    #[arg(long, allow_negative_numbers = true)]
    radius: f64,
    /// A point on the valve's axis, cm.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_values_t = [0.0, 0.0, 0.0]
    )]
    origin: Vec<f64>,
    /// The valve's axis (towards the aorta).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_values_t = [0.0, 0.0, 1.0]
    )]
    normal: Vec<f64>,
    /// Cells per side of the disk's square.
    #[arg(long, default_value_t = 256)]
    cells: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

fn open_area(args: &[String]) -> ExitCode {
    let a = match OpenArea::try_parse_from(
        std::iter::once("shell-proc open-area".to_owned()).chain(args.iter().cloned()),
    ) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    for (name, v) in [("origin", &a.origin), ("normal", &a.normal)] {
        if v.len() != 3 {
            eprintln!("shell-proc open-area: --{name} {v:?}: three numbers X,Y,Z");
            return ExitCode::from(2);
        }
    }
    let spec = OrificeSpec {
        origin: [a.origin[0], a.origin[1], a.origin[2]],
        normal: [a.normal[0], a.normal[1], a.normal[2]],
        radius: a.radius,
        cells: a.cells,
    };
    let disk = match shell_proc::orifice::Orifice::new(&spec) {
        Ok(o) => o.disk_area(),
        Err(e) => {
            eprintln!("shell-proc open-area: {e}");
            return ExitCode::from(2);
        }
    };
    let areas = match series_open_area(&a.file, &spec) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("shell-proc open-area: {e}");
            return ExitCode::FAILURE;
        }
    };
    if a.json {
        let outputs: Vec<_> = areas
            .iter()
            .enumerate()
            .map(|(k, (t, v))| serde_json::json!({"output": k, "time": t, "open_area": v}))
            .collect();
        let doc = serde_json::json!({
            "file": a.file.display().to_string(),
            "orifice": {"origin": spec.origin, "normal": spec.normal, "radius": spec.radius,
                        "cells": spec.cells},
            "disk_area": disk,
            "outputs": outputs,
        });
        println!("{doc:#}");
    } else {
        println!(
            "# {}: the open area of the disk r = {} cm about {:?} along {:?} ({} cells a side; \
             the disk alone {disk:.4} cm²)",
            a.file.display(),
            spec.radius,
            spec.origin,
            spec.normal,
            spec.cells
        );
        println!("{:>6} {:>10} {:>16}", "output", "t (s)", "open area (cm²)");
        for (k, (t, v)) in areas.iter().enumerate() {
            println!("{k:>6} {t:>10.5} {v:>16.4}");
        }
    }
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("verify") => shell_proc::verify::main(&args[2..]),
        Some("open-area") => open_area(&args[2..]),
        _ => protocol::process::main("shell-proc", &mut shell_proc::build),
    }
}
