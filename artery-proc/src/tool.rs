//! `artery-proc prestress`: S₀ for a case's wall, written to HDF5 for later runs.
//!
//! ```text
//! valsalva prestress CASE.toml --pressure 100 --out prestress.h5        # uniform lumen pressure, mmHg
//! valsalva prestress CASE.toml --traction lumen_force.h5 --out prestress.h5
//! ```
//! `valsalva prestress` finds the artery participant of the case and runs
//! `artery-proc prestress (--pressure-mmhg P | --traction FILE) --out FILE [--tolerance T]
//! [--max-iterations N]` with the participant's [`Configure`] on standard input. The wall,
//! its constraints and its lumen face are the case's (a `prestress` file the case already
//! names is ignored: the iteration starts from S₀ = 0). The load is either a uniform follower
//! pressure on the lumen face, or the fluid traction of a rigid-wall flow run as consistent
//! nodal forces on the lumen nodes: an HDF5 file with dataset `/lumen_force` of shape
//! (lumen nodes, 3), dyn, in the order of the artery's `lumen_force` input field. The history
//! (max |y| per iteration) is printed and stored with S₀ (attributes `history`, `load`). A
//! fixed point that does not converge writes its last S₀ to `<out>.unconverged.h5`, prints the
//! history and exits with 1.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use protocol::message::Configure;

use crate::ArteryError;
use crate::participant::{Params, build_wall};
use crate::prestress::{PrestressParams, compute_prestress, write_prestress};
use crate::wall::Loads;

/// 1 mmHg in dyn/cm².
pub const MMHG: f64 = 1333.22;

/// The load of the fixed point.
#[derive(Clone, Debug, PartialEq)]
pub enum PrestressLoad {
    /// Uniform lumen pressure, dyn/cm².
    Pressure(f64),
    /// `/lumen_force` of an HDF5 file.
    Traction(PathBuf),
}

/// Computes S₀ for the wall of `cfg` under `load` and writes it to `out`. Returns the history.
///
/// # Errors
/// Bad parameters or files (named); a fixed point that does not converge (its last S₀ written
/// to `<out>.unconverged.h5`).
pub fn prestress_case(
    cfg: &Configure,
    load: &PrestressLoad,
    out: &Path,
    params: &PrestressParams,
) -> Result<Vec<f64>, ArteryError> {
    let mut p: Params = toml::from_str(&cfg.params_toml)
        .map_err(|e| ArteryError::param("params", e.message().to_owned()))?;
    p.prestress = None;
    let mut wall = build_wall(&p, Path::new(&cfg.case_dir))?;
    let lumen = wall
        .mesh()
        .boundary_nodes(&p.lumen)
        .map_err(|e| ArteryError::param("lumen", e.to_string()))?;
    let (loads, what) = match load {
        PrestressLoad::Pressure(pr) => {
            if !(pr.is_finite() && *pr > 0.0) {
                return Err(ArteryError::param(
                    "--pressure",
                    format!("must be a positive pressure, got {pr} dyn/cm²"),
                ));
            }
            (
                Loads {
                    pressure: vec![(p.lumen.clone(), *pr)],
                    ..Loads::default()
                },
                format!("uniform pressure {pr} dyn/cm² on `{}`", p.lumen),
            )
        }
        PrestressLoad::Traction(path) => {
            let f = read_lumen_force(path, lumen.len())?;
            let mut nodal = vec![0.0; wall.num_dofs()];
            for (k, g) in lumen.iter().enumerate() {
                nodal[3 * g..3 * g + 3].copy_from_slice(&f[3 * k..3 * k + 3]);
            }
            (
                Loads {
                    nodal: Some(nodal),
                    ..Loads::default()
                },
                format!("lumen_force of {}", path.display()),
            )
        }
    };
    match compute_prestress(&mut wall, &loads, params) {
        Ok(info) => {
            write_prestress(out, wall.prestress(), wall.num_elements())?;
            annotate(out, &info.history, &what)?;
            Ok(info.history)
        }
        Err(e) => {
            let keep = out.with_extension("unconverged.h5");
            write_prestress(&keep, wall.prestress(), wall.num_elements())?;
            if let ArteryError::Prestress { history, .. } = &e {
                annotate(&keep, history, &what)?;
            }
            Err(e)
        }
    }
}

fn file_err(path: &Path) -> impl Fn(hdf5::Error) -> ArteryError + '_ {
    move |e| ArteryError::File {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

fn read_lumen_force(path: &Path, nodes: usize) -> Result<Vec<f64>, ArteryError> {
    let err = file_err(path);
    let f = hdf5::File::open(path).map_err(&err)?;
    let ds = f.dataset("lumen_force").map_err(&err)?;
    if ds.shape() != [nodes, 3] {
        return Err(ArteryError::File {
            path: path.display().to_string(),
            detail: format!(
                "`/lumen_force` has shape {:?}; the wall's lumen has {nodes} nodes × 3",
                ds.shape()
            ),
        });
    }
    let v: Vec<f64> = ds.read_raw().map_err(&err)?;
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(ArteryError::File {
            path: path.display().to_string(),
            detail: format!("`/lumen_force` node {} is not finite", i / 3),
        });
    }
    Ok(v)
}

fn annotate(path: &Path, history: &[f64], what: &str) -> Result<(), ArteryError> {
    let err = file_err(path);
    let f = hdf5::File::append(path).map_err(&err)?;
    let ds = f.dataset("prestress").map_err(&err)?;
    ds.new_attr::<f64>()
        .shape(history.len())
        .create("history")
        .and_then(|a| a.write_raw(history))
        .map_err(&err)?;
    let text: hdf5::types::VarLenUnicode = what
        .parse()
        .map_err(|e| ArteryError::param("load", format!("{e:?}")))?;
    ds.new_attr::<hdf5::types::VarLenUnicode>()
        .create("load")
        .and_then(|a| a.write_scalar(&text))
        .map_err(&err)?;
    Ok(())
}

/// `artery-proc prestress …`: see the [module docs](self).
pub fn main(args: &[String]) -> ExitCode {
    let usage = "usage: artery-proc prestress (--pressure-mmhg P | --traction FILE) --out FILE \
                 [--tolerance T] [--max-iterations N] < CONFIGURE\n\
                 (run by `valsalva prestress CASE …`)";
    let mut load = None;
    let mut out = None;
    let mut params = PrestressParams::default();
    let mut it = args.iter();
    let parse = |flag: &str, v: Option<&String>| -> Result<f64, String> {
        let v = v.ok_or_else(|| format!("{flag} needs a value\n{usage}"))?;
        v.parse::<f64>()
            .map_err(|_| format!("{flag} {v}: not a number"))
    };
    let r = (|| -> Result<(), String> {
        while let Some(a) = it.next() {
            match a.as_str() {
                "--pressure-mmhg" => {
                    load = Some(PrestressLoad::Pressure(parse(a, it.next())? * MMHG));
                }
                "--traction" => {
                    load = Some(PrestressLoad::Traction(PathBuf::from(
                        it.next()
                            .ok_or_else(|| format!("--traction needs a file\n{usage}"))?,
                    )));
                }
                "--out" => {
                    out = Some(PathBuf::from(
                        it.next()
                            .ok_or_else(|| format!("--out needs a file\n{usage}"))?,
                    ));
                }
                "--tolerance" => params.tolerance = parse(a, it.next())?,
                "--max-iterations" => params.max_iterations = parse(a, it.next())? as usize,
                other => return Err(format!("unknown argument `{other}`\n{usage}")),
            }
        }
        Ok(())
    })();
    if let Err(msg) = r {
        eprintln!("{msg}");
        return ExitCode::from(2);
    }
    let (Some(load), Some(out)) = (load, out) else {
        eprintln!("a load (--pressure-mmhg or --traction) and --out are required\n{usage}");
        return ExitCode::from(2);
    };
    let cfg: Configure = {
        use std::io::Read;
        let mut bytes = Vec::new();
        let decoded = std::io::stdin()
            .read_to_end(&mut bytes)
            .map_err(|e| e.to_string())
            .and_then(|_| protocol::message::decode(&bytes).map_err(|e| e.to_string()));
        match decoded {
            Ok(c) => c,
            Err(e) => {
                eprintln!("artery-proc prestress: stdin is not a configuration: {e}\n{usage}");
                return ExitCode::from(2);
            }
        }
    };
    let t0 = std::time::Instant::now();
    match prestress_case(&cfg, &load, &out, &params) {
        Ok(history) => {
            for (k, h) in history.iter().enumerate() {
                eprintln!("prestress iteration {}: max |y| = {h:.6e} cm", k + 1);
            }
            eprintln!(
                "prestress: converged in {} iterations ({:.1} s): S₀ in {}",
                history.len(),
                t0.elapsed().as_secs_f64(),
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("artery-proc prestress ({}): {e}", cfg.participant);
            if matches!(e, ArteryError::Prestress { .. }) {
                eprintln!(
                    "the last S₀ is in {}",
                    out.with_extension("unconverged.h5").display()
                );
            }
            ExitCode::FAILURE
        }
    }
}
