//! # stubs: test doubles and verification models behind the [`Subsolver`] trait
//!
//! Any role of a case (fluid, artery, shell) can be played by one of these instead of the real
//! physics, which is how a user profiles one physics alone and how the coupling is verified
//! against closed-form references. Every `*-proc` binary can host every kind.
//!
//! | kind | what it does |
//! |---|---|
//! | `prescribed` | outputs are given functions of time ([`prescribed`]) |
//! | `replay` | outputs replayed from an earlier run's `interface.h5` ([`replay`]) |
//! | `spring-chain` | one part of a linear mass–spring chain ([`chain`]) |
//! | `dal-mass` | a mass tied to another by the dynamic augmented Lagrangian ([`dal`]) |
//! | `tube1d-fluid` | quasi-1-D flow in an elastic tube ([`tube1d`]) |
//! | `tube1d-solid` | the algebraic tube law ([`tube1d`]) |
#![deny(missing_docs)]

pub mod chain;
pub mod dal;
pub mod genalpha;
pub mod prescribed;
pub mod replay;
pub mod tube1d;

use protocol::message::{Configure, FieldDecl};
use protocol::{SolverResult, Subsolver};

/// The stub and model kinds, with a line each.
pub const KINDS: &[(&str, &str)] = &[
    (
        "prescribed",
        "outputs are prescribed functions of time; inputs are read and ignored",
    ),
    (
        "replay",
        "outputs replayed from an earlier run's interface.h5",
    ),
    (
        "spring-chain",
        "one part of a linear mass-spring chain (generalized-alpha verification)",
    ),
    (
        "dal-mass",
        "a mass tied by the dynamic augmented Lagrangian (multiplier verification)",
    ),
    (
        "tube1d-fluid",
        "quasi-1-D flow in an elastic tube (added-mass benchmark)",
    ),
    (
        "tube1d-solid",
        "the algebraic tube law of the 1-D elastic tube",
    ),
];

/// Builds the stub or model `cfg.kind`.
///
/// # Errors
/// An unknown kind, or bad parameters (the message names the parameter).
pub fn build(cfg: &Configure) -> SolverResult<Box<dyn Subsolver>> {
    Ok(match cfg.kind.as_str() {
        "prescribed" => Box::new(prescribed::Prescribed::new(cfg)?),
        "replay" => Box::new(replay::Replay::new(cfg)?),
        "spring-chain" => Box::new(chain::ChainPart::new(cfg)?),
        "dal-mass" => Box::new(dal::DalPart::new(cfg)?),
        "tube1d-fluid" => Box::new(tube1d::TubeFluid::new(cfg)?),
        "tube1d-solid" => Box::new(tube1d::TubeSolid::new(cfg)?),
        k => return Err(unknown_kind(k).into()),
    })
}

/// The message for an unknown kind.
pub fn unknown_kind(kind: &str) -> String {
    let names: Vec<&str> = KINDS.iter().map(|k| k.0).collect();
    format!(
        "unknown kind `{kind}`: expected `solver` or one of {}",
        names.join(", ")
    )
}

/// Checks a kind's parameters without building it (no files are opened), for `valsalva check`.
///
/// # Errors
/// The message names the parameter.
pub fn validate(kind: &str, params_toml: &str, outputs: &[String]) -> Result<(), String> {
    let e = |r: Result<(), String>| r;
    match kind {
        "prescribed" => e(parse::<prescribed::PrescribedParams>(params_toml)
            .map_err(|e| e.to_string())?
            .check(outputs)),
        "replay" => parse::<replay::ReplayParams>(params_toml)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        "spring-chain" => parse::<chain::Chain>(params_toml)
            .map_err(|e| e.to_string())?
            .check(),
        "dal-mass" => parse::<dal::DalMass>(params_toml)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        "tube1d-fluid" | "tube1d-solid" => parse::<tube1d::TubeParams>(params_toml)
            .map_err(|e| e.to_string())?
            .check(),
        k => Err(unknown_kind(k)),
    }
}

/// Parses a parameter table; unknown or mistyped keys are errors that name the key.
///
/// # Errors
/// The TOML error, which names the key and what was expected.
pub fn parse<T: for<'de> serde::Deserialize<'de>>(params_toml: &str) -> SolverResult<T> {
    toml::from_str(params_toml).map_err(|e| e.message().to_string().into())
}

/// Declares one input of length `lin` and one output of length `lout`.
///
/// # Errors
/// If the case gives the participant another number of fields.
pub fn one_input_one_output(
    cfg: &Configure,
    lin: usize,
    lout: usize,
) -> SolverResult<Vec<FieldDecl>> {
    if cfg.inputs.len() != 1 || cfg.outputs.len() != 1 {
        return Err(format!(
            "kind `{}` reads one field and writes one; the case gives it {} inputs and {} outputs",
            cfg.kind,
            cfg.inputs.len(),
            cfg.outputs.len()
        )
        .into());
    }
    Ok(vec![
        FieldDecl {
            name: cfg.inputs[0].clone(),
            len: Some(lin),
            follows: None,
        },
        FieldDecl {
            name: cfg.outputs[0].clone(),
            len: Some(lout),
            follows: None,
        },
    ])
}

/// Flattens f64 vectors into checkpoint bytes (little endian).
pub fn flat_bytes(parts: &[&[f64]]) -> Vec<u8> {
    parts
        .iter()
        .flat_map(|p| p.iter())
        .flat_map(|x| x.to_le_bytes())
        .collect()
}

/// Splits checkpoint bytes into `count` vectors of `len` values.
///
/// # Errors
/// If the size does not fit.
pub fn flat_parts(bytes: &[u8], count: usize, len: usize) -> SolverResult<Vec<Vec<f64>>> {
    if bytes.len() != 8 * count * len {
        return Err(format!(
            "checkpoint of {} bytes, expected {}",
            bytes.len(),
            8 * count * len
        )
        .into());
    }
    let all: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    Ok(all.chunks(len).map(<[f64]>::to_vec).collect())
}
