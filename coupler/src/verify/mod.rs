//! The verification ladder (`valsalva verify`): coupled problems with closed-form or published
//! references, run by real processes through the real transport.
//!
//! Every check loads its case from `cases/verify/`, runs it (possibly at several Δt), and
//! returns rows ([`Row`]): case, quantity, computed, reference, error, the tolerance of the
//! reference and the regression guard (about 3 × the error reached when the row was written);
//! a row is `pass`, `FAIL` or only `reported`.
//!
//! | check | what it asserts |
//! |---|---|
//! | `spring-chain-energy` | ρ∞ = 1: the discrete energy of the split chain is conserved to the coupling tolerance over 1,000 steps |
//! | `spring-chain-rate` | displacement error against the modal solution converges at rate 2 ± 0.1 over four halvings of Δt |
//! | `spring-chain-damping` | ρ∞ = 0.5: the decay per step of the highest mode equals the spectral radius of the method |
//! | `dal-masses` | the multiplier tends to the constraint force and the velocity mismatch shrinks as Δt is halved |
//! | `elastic-tube-1d` | IQN-ILS needs at most 8.6 coupling iterations per window (preCICE 3.4.1); plain Dirichlet–Neumann diverges |
//! | `elastic-tube-3d` | fluid–artery FSI with the real solvers: the pressure wave's peak at mid-length, its speed against Moens–Korteweg, coupling iterations, the lumen's mass balance |
//! | `fsi-prestress` | S₀ from a rigid-wall flow (`valsalva prestress --from-fluid`): the prestressed tube (full: and the M0 aortic root) under the same coupled flow moves by less than 1e-2 of the unprestressed one |
//! | `immersed-sealed-disk` | fluid–shell coupling with the multiplier: a clamped disk sealing a pipe deflects as the shell alone does under the pressure jump the fluid shows across it, λ's area mean is that jump, the normal mismatch vanishes; the leak and the block passes per step are guarded (full: on a second mesh) |
//! | `immersed-leaflets-in-channel` | two flexible leaflets in a pulsatile channel (Kamensky et al. 2015 §4.7): the outflow equals the prescribed inflow, the leaflets mirror each other, the block iteration takes a few passes, and the tip histories draw together over N = 4, 8 (full: 16) |
//! | `immersed-valve` | the valve x* in the rigid M0 root, closing (inlet 0, outlet 80 mmHg) and opening (inlet 120 mmHg, outlet p0 + RQ): the lumen's mass balance and the block passes; the closed valve's regurgitant flow under 1 % of 310 mL/s (missed on M0); CA and the Gorlin EOA on M0 and a coarser lumen mesh, with their relative differences, reported; the deforming-wall closing run: mass balance through the moving wall, attachment gap under 10 % of the thickness (quick: three opening steps, two deforming closing steps) |
//! | `valve-cycle` | the README's main job, `cases/valve/demo.toml`: the valve opens before 0.2 s, its Gorlin EOA at peak systole in 3.0–4.5 cm², closed by about 0.4 s, every leaflet in contact over diastole, the lumen's mass balance; EOA and CA next to the paper's, the volumes and the cost per step reported (quick: the first three steps: mass balance and passes) |
//! | `artery-*` | the artery's standalone checks (`artery-proc verify`: Lamé, finite inflation, sliding ends, prestress, breathing mode) |
//! | `fluid-*` | the fluid's standalone checks (`fluid-proc verify`: Poiseuille, Womersley, ALE, resistance outlet, RCR Windkessel, immersed disk, Schäfer–Turek 3D-1Z) |
//! | `shell-*` | the shell's standalone checks (`shell-proc verify`: Scordelis–Lo, pinched cylinder, hemisphere, Sze cantilever, plate vibration, balloon, Fung tube, contact) |

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::case::{Case, Method};
use crate::output::Summary;
use crate::run::{RunOptions, run_case};
use crate::supervisor::ProcessLauncher;

mod channel;
mod cycle;
mod immersed;
mod prestress;
mod tube3d;
mod valve;

/// One checked quantity: the ladder's one row type ([`protocol::verify::Check`]).
pub use protocol::verify::Check as Row;

/// Where checks find cases and programs and put their runs.
#[derive(Clone, Debug)]
pub struct Setup {
    /// `cases/verify`.
    pub cases: PathBuf,
    /// Output root.
    pub out: PathBuf,
    /// Participant programs (default: next to the running executable).
    pub bin_dir: Option<PathBuf>,
    /// Continue each run from its last checkpoint in `out/<tag>` when it has one
    /// (`valsalva verify --resume`: a long verification stopped part-way goes on, and is judged
    /// on the whole run).
    pub resume: bool,
}

impl Setup {
    fn load(&self, name: &str) -> Result<Case, String> {
        Case::load(&self.cases.join(format!("{name}.toml"))).map_err(|e| e.to_string())
    }

    /// Runs a case into `out/<tag>` with processes; the summary, or the error with the summary.
    /// The case is prepared as `valsalva run` prepares it ([`crate::run::prepare`]): its
    /// `[design]` built into `out/<tag>/design`, its `[prestress]` computed.
    pub fn run(&self, case: &Case, tag: &str) -> Result<Summary, (String, Summary)> {
        let out_dir = self.out.join(tag);
        let resume = self.resume && crate::checkpoint::latest(&out_dir).is_some();
        let opts = RunOptions {
            out_dir,
            run_id: None,
            progress: false,
            timeout: Some(120.0),
            resume,
        };
        let mut launcher =
            ProcessLauncher::new(self.bin_dir.clone(), protocol::ipc::default_root());
        launcher.participant_timeout = 600.0;
        // The path of `valsalva run`: the design, the prestress, then the run.
        let mut case = case.clone();
        crate::run::prepare(&mut case, &opts, &mut launcher)
            .map_err(|e| (e.to_string(), Summary::default()))?;
        case.validate()
            .map_err(|e| (e.to_string(), Summary::default()))?;
        run_case(&case, &opts, &mut launcher).map_err(|(e, s)| (e.to_string(), s))
    }
}

/// The names of all checks.
pub const CHECKS: &[&str] = &[
    "spring-chain-energy",
    "spring-chain-rate",
    "spring-chain-damping",
    "dal-masses",
    "elastic-tube-1d",
    "elastic-tube-3d",
    "fsi-prestress",
    "immersed-sealed-disk",
    "immersed-leaflets-in-channel",
    "immersed-valve",
    "valve-cycle",
    "artery-lame",
    "artery-inflation",
    "artery-sliding",
    "artery-prestress",
    "artery-breathing",
    "shell-scordelis-lo",
    "shell-pinched-cylinder",
    "shell-hemisphere",
    "shell-cantilever-shear",
    "shell-plate-vibration",
    "shell-sphere-inflation",
    "shell-fung-tube",
    "shell-contact-plates",
    "shell-contact-crossing",
    "shell-cantilever-moment",
    "shell-valve-closure",
    "shell-design-valve-closure",
    "fluid-poiseuille",
    "fluid-womersley",
    "fluid-ale",
    "fluid-resistance",
    "fluid-windkessel",
    "fluid-immersed-disk",
    "fluid-backflow",
    "fluid-large-step",
    "fluid-schafer-turek",
];

/// Runs one check.
///
/// # Errors
/// A case that cannot be loaded or a run that fails where it should not.
pub fn check(name: &str, quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    match name {
        "spring-chain-energy" => chain_energy(quick, s),
        "spring-chain-rate" => chain_rate(quick, s),
        "spring-chain-damping" => chain_damping(quick, s),
        "dal-masses" => dal(quick, s),
        "elastic-tube-1d" => tube(quick, s),
        "elastic-tube-3d" => tube3d::check(quick, s),
        "fsi-prestress" => prestress::check(quick, s),
        "immersed-sealed-disk" => immersed::check(quick, s),
        "immersed-leaflets-in-channel" => channel::check(quick, s),
        "immersed-valve" => valve::check(quick, s),
        "valve-cycle" => cycle::check(quick, s),
        n if n.starts_with("artery-") => physics("artery", &n["artery-".len()..], quick, s),
        n if n.starts_with("shell-") => physics("shell", &n["shell-".len()..], quick, s),
        n if n.starts_with("fluid-") => physics("fluid", &n["fluid-".len()..], quick, s),
        _ => Err(format!(
            "unknown check `{name}`; the checks are {}",
            CHECKS.join(", ")
        )),
    }
}

/// A standalone physics check, run by its program (`<role>-proc verify CHECK --json`) so that the
/// coupler links no solver.
fn physics(role: &str, check: &str, quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let name = format!("{role}-proc");
    let dirs = s.bin_dir.clone().into_iter().chain(
        std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(Path::to_path_buf)),
    );
    let program = dirs
        .map(|d| d.join(&name))
        .find(|p| p.is_file())
        .unwrap_or_else(|| PathBuf::from(&name));
    let mut cmd = std::process::Command::new(&program);
    cmd.arg("verify").arg(check).arg("--json");
    if quick {
        cmd.arg("--quick");
    }
    let out = cmd
        .output()
        .map_err(|e| format!("{}: {e}", program.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<protocol::verify::Check> = serde_json::from_str(text.trim()).map_err(|e| {
        format!(
            "{} verify {check}: no result ({e}); stderr: {}",
            program.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        )
    })?;
    if rows.is_empty() && !out.status.success() {
        return Err(format!(
            "{} verify {check}: {}",
            program.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(rows
        .into_iter()
        .map(|r| Row {
            case: format!("{role}-{}", r.case),
            ..r
        })
        .collect())
}

fn ok(r: Result<Summary, (String, Summary)>) -> Result<Summary, String> {
    r.map_err(|(e, _)| e)
}

fn series<'a>(s: &'a Summary, key: &str) -> Result<&'a [f64], String> {
    s.series
        .get(key)
        .map(Vec::as_slice)
        .ok_or_else(|| format!("the run reported no `{key}`"))
}

fn set_both(case: &mut Case, key: &str, v: toml::Value) {
    for p in &mut case.participant {
        p.params.insert(key.into(), v.clone());
    }
}

fn chain_of(case: &Case) -> Result<stubs::chain::Chain, String> {
    let text = toml::to_string(&case.participant[0].params).map_err(|e| e.to_string())?;
    toml::from_str(&text).map_err(|e| e.to_string())
}

fn chain_energy(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let mut case = s.load("spring-chain")?;
    if quick {
        case.time.steps = Some(200);
    }
    let sum = ok(s.run(&case, "spring-chain-energy"))?;
    let (l, r) = (series(&sum, "left.energy")?, series(&sum, "right.energy")?);
    let chain = chain_of(&case)?;
    let (m, k) = chain.matrices(0..chain.masses.len());
    let x0 = nalgebra::DVector::from_column_slice(&chain.x0);
    let v0 = nalgebra::DVector::from_column_slice(&chain.v0);
    let e0 = 0.5 * v0.dot(&(&m * &v0)) + 0.5 * x0.dot(&(&k * &x0));
    let drift = l
        .iter()
        .zip(r)
        .map(|(a, b)| ((a + b - e0) / e0).abs())
        .fold(0.0, f64::max);
    Ok(vec![
        Row::new(
            "spring-chain-energy",
            format!("max |E(t) − E(0)|/E(0) over {} steps, ρ∞ = 1", sum.steps),
            drift,
            0.0,
            1e-10,
        )
        // Reached: 1.5e-14 over 1,000 steps, 6.0e-15 over 200.
        .guard(1e-13),
        Row::at_most(
            "spring-chain-energy",
            "mean coupling iterations per step",
            sum.mean_iterations,
            6.0,
        ),
    ])
}

fn chain_rate(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    // Δt from 0.005 (ω_max Δt ≈ 0.17): the asymptotic range of the stiffest mode.
    const DT0: f64 = 0.005;
    let base = s.load("spring-chain")?;
    let chain = chain_of(&base)?;
    let t_end = 2.0;
    let runs = if quick { 3 } else { 5 };
    let mut errors = Vec::new();
    for j in 0..runs {
        let mut case = base.clone();
        case.time.rho_inf = 0.5;
        case.time.dt = DT0 / f64::from(1u32 << j);
        case.time.steps = Some((t_end / case.time.dt).round() as u64);
        case.output.history = false;
        let sum = ok(s.run(&case, &format!("spring-chain-rate-{j}")))?;
        let exact = chain.exact(t_end);
        let mut e2 = 0.0;
        for i in 0..chain.masses.len() {
            let side = if i < chain.split { "left" } else { "right" };
            let x = *series(&sum, &format!("{side}.x{i}"))?
                .last()
                .ok_or("no steps")?;
            e2 += (x - exact[i]).powi(2);
        }
        errors.push(e2.sqrt());
    }
    let mut rows = Vec::new();
    for j in 1..errors.len() {
        let rate = (errors[j - 1] / errors[j]).log2();
        rows.push(
            Row::new(
                "spring-chain-rate",
                format!(
                    "rate of ‖x − x_exact‖ at t = 2, Δt {} → {}, ρ∞ = 0.5",
                    DT0 / f64::from(1u32 << (j - 1)),
                    DT0 / f64::from(1u32 << j)
                ),
                rate,
                2.0,
                0.05,
            )
            // Reached: |rate − 2| = 1.5e-2, 3.9e-3, 1.1e-3, 3.6e-4 over the four halvings
            // (shrinking by about 4 each): guard 3 × that.
            .guard(3.0 * 1.5e-2 / 4f64.powi(j as i32 - 1)),
        );
    }
    Ok(rows)
}

fn chain_damping(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let mut case = s.load("spring-chain")?;
    let chain = chain_of(&case)?;
    let (w, shapes) = chain.modes();
    let n = chain.masses.len();
    let wmax = w[n - 1];
    let omega_dt = 10.0;
    let rho = 0.5;
    case.time.rho_inf = rho;
    case.time.dt = omega_dt / wmax;
    case.time.steps = Some(if quick { 40 } else { 80 });
    let v0: Vec<toml::Value> = (0..n)
        .map(|i| toml::Value::Float(shapes[(i, n - 1)]))
        .collect();
    set_both(&mut case, "v0", toml::Value::Array(v0));
    set_both(
        &mut case,
        "x0",
        toml::Value::Array(vec![toml::Value::Float(0.0); n]),
    );
    let sum = ok(s.run(&case, "spring-chain-damping"))?;
    let (l, r) = (series(&sum, "left.energy")?, series(&sum, "right.energy")?);
    // Least-squares slope of ln E over the steps after the start-up: ln E ≈ c + 2 n ln ρ.
    let pts: Vec<(f64, f64)> = l
        .iter()
        .zip(r)
        .enumerate()
        .skip(10)
        .map(|(k, (a, b))| (k as f64, (a + b).ln()))
        .collect();
    let m = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / m, sy / m);
    let slope = pts.iter().map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / pts.iter().map(|(x, _)| (x - mx).powi(2)).sum::<f64>();
    let measured = (slope / 2.0).exp();
    // The closed-form amplification matrix of the parameters, not the integrator stepped.
    let p = timeint::GenAlpha::from_rho_inf(rho);
    let reference = timeint::amplification::second_order_radius(omega_dt, &p);
    Ok(vec![
        Row::new(
            "spring-chain-damping",
            format!("decay per step of the highest mode, ωΔt = {omega_dt}, ρ∞ = {rho}"),
            measured,
            reference,
            0.01,
        )
        // Reached: 3.3e-5 fitted over 70 steps, 1.8e-3 over 30 (quick).
        .guard(if quick { 5.5e-3 } else { 1e-4 }),
    ])
}

fn dal(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let base = s.load("dal-masses")?;
    let (mf, kf, ms, ks): (f64, f64, f64, f64) = (1.0, 300.0, 2.0, 100.0);
    let w = ((kf + ks) / (mf + ms)).sqrt();
    let v0 = 1.0;
    let force = |t: f64| (ks - ms * w * w) * (v0 / w) * (w * t).sin();
    let dt0 = 0.004;
    let runs = if quick { 3 } else { 5 };
    let (mut lam_err, mut mismatch, mut x_err, mut diss) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for j in 0..runs {
        let mut case = base.clone();
        case.time.dt = dt0 / f64::from(1u32 << j);
        case.time.end = None;
        case.time.steps = Some((0.5 / case.time.dt).round() as u64);
        case.output.history = false;
        if let Some(m) = &mut case.multiplier {
            m.beta = 3.0 * (mf + ms) / case.time.dt;
        }
        let sum = ok(s.run(&case, &format!("dal-masses-{j}")))?;
        let lam = series(&sum, "coupler.lambda_mean")?;
        let mis = series(&sum, "coupler.normal_mismatch_max")?;
        let xs = series(&sum, "structure-mass.x")?;
        let dt = case.time.dt;
        let fmax = (ks - ms * w * w).abs() * v0 / w;
        // λⁿ⁺¹ is formed from the velocities at n+αf (= n+½ for ρ∞ = 1).
        let le = lam
            .iter()
            .enumerate()
            .map(|(n, l)| (l - force((n as f64 + 0.5) * dt)).abs())
            .fold(0.0, f64::max)
            / fmax;
        let xe = xs
            .iter()
            .enumerate()
            .map(|(n, x)| (x - (v0 / w) * (w * (n as f64 + 1.0) * dt).sin()).abs())
            .fold(0.0, f64::max);
        lam_err.push(le);
        mismatch.push(mis.iter().copied().fold(0.0, f64::max));
        x_err.push(xe);
        diss.push(
            *series(&sum, "coupler.penalty_dissipation")?
                .last()
                .unwrap_or(&0.0),
        );
    }
    let mut rows = Vec::new();
    let rate = |v: &[f64], j: usize| (v[j - 1] / v[j]).log2();
    for j in 1..runs {
        let dts = format!(
            "Δt {} → {}",
            dt0 / f64::from(1u32 << (j - 1)),
            dt0 / f64::from(1u32 << j)
        );
        // Reached on the first halving: |rate − expected| = 4.0e-3 (λ), 2.5e-3 (mismatch),
        // 9.7e-4 (x_s), shrinking by about 4, 4 and 2 per halving: guards 3 × that.
        let g = |first: f64, factor: f64| 3.0 * first / factor.powi(j as i32 - 1);
        rows.push(
            Row::new(
                "dal-masses",
                format!("rate of max |λ − F_exact|/max|F|, {dts}"),
                rate(&lam_err, j),
                1.0,
                0.1,
            )
            .guard(g(4.0e-3, 4.0)),
        );
        rows.push(
            Row::new(
                "dal-masses",
                format!("rate of max |u_f − u_s|, {dts}"),
                rate(&mismatch, j),
                2.0,
                0.1,
            )
            .guard(g(2.5e-3, 4.0)),
        );
        rows.push(
            Row::new(
                "dal-masses",
                format!("rate of max |x_s − x_exact|, {dts}"),
                rate(&x_err, j),
                2.0,
                0.1,
            )
            .guard(g(9.7e-4, 2.0)),
        );
    }
    let e0 = 0.5 * (mf + ms) * v0 * v0;
    let dt_last = dt0 / f64::from(1u32 << (runs - 1));
    rows.push(
        Row::new(
            "dal-masses",
            format!("energy dissipated by the penalty / initial energy, Δt = {dt_last}"),
            diss[runs - 1] / e0,
            0.0,
            1e-3,
        )
        // Reached: 4.75e-7 at Δt 1e-3 and 7.44e-9 at 2.5e-4 (as Δt³): guard 3 × that.
        .guard(3.0 * 4.75e-7 * (dt_last / 1e-3).powi(3)),
    );
    Ok(rows)
}

fn tube(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let mut rows = Vec::new();
    let case = s.load("elastic-tube-1d")?;
    let iqn = ok(s.run(&case, "elastic-tube-1d-iqn"))?;
    rows.push(Row::at_most(
        "elastic-tube-1d",
        "IQN-ILS mean coupling iterations per window (preCICE 3.4.1: 8.6)",
        iqn.mean_iterations,
        8.6,
    ));
    rows.push(Row::at_most(
        "elastic-tube-1d",
        "IQN-ILS max coupling iterations in a window (preCICE: 20)",
        f64::from(iqn.max_iterations),
        20.0,
    ));
    rows.push(Row::new(
        "elastic-tube-1d",
        "IQN-ILS windows not converged",
        iqn.unconverged_steps as f64,
        0.0,
        0.0,
    ));
    // Plain Dirichlet–Neumann (no relaxation) must fail: divergence is the expected outcome.
    let mut dn = case.clone();
    dn.coupling.acceleration[0].method = Method::Constant;
    dn.coupling.acceleration[0].initial_relaxation = 1.0;
    dn.coupling.max_iterations = 200;
    dn.output.history = false;
    let diverged = match s.run(&dn, "elastic-tube-1d-dn") {
        Ok(sum) => sum.unconverged_steps > 0,
        Err((e, _)) => e.contains("diverged") || e.contains("did not converge"),
    };
    rows.push(Row::new(
        "elastic-tube-1d",
        "plain Dirichlet–Neumann diverges (1 = yes)",
        f64::from(u8::from(diverged)),
        1.0,
        0.0,
    ));
    if !quick {
        let mut c01 = case.clone();
        c01.coupling.acceleration[0].method = Method::Constant;
        c01.coupling.max_iterations = 2000;
        c01.output.history = false;
        let sum = ok(s.run(&c01, "elastic-tube-1d-constant"))?;
        rows.push(
            Row::new(
                "elastic-tube-1d",
                "constant relaxation 0.01: mean iterations (preCICE: 313)",
                sum.mean_iterations,
                313.0,
                0.02,
            )
            // Reached: 312.99 (3.2e-5).
            .guard(1e-3),
        );
        // The reference run of preCICE 3.4.1 capped Aitken at 500 iterations per window.
        let mut ait = case.clone();
        ait.coupling.acceleration[0].method = Method::Aitken;
        ait.coupling.max_iterations = 500;
        // A window at the cap is accepted (as preCICE's reference run did) and counted.
        ait.coupling.on_max_iterations = crate::case::OnMax::Continue;
        ait.output.history = false;
        let sum = ok(s.run(&ait, "elastic-tube-1d-aitken"))?;
        rows.push(Row::at_most(
            "elastic-tube-1d",
            format!(
                "Aitken (ω₀ 0.01, cap 500): mean iterations per window, {} windows at the cap (preCICE: 83.5)",
                sum.unconverged_steps
            ),
            sum.mean_iterations,
            83.5,
        ));
    }
    Ok(rows)
}

/// Finds `cases/verify` next to the working directory or above the executable.
pub fn default_cases() -> PathBuf {
    let here = PathBuf::from("cases/verify");
    if here.is_dir() {
        return here;
    }
    if let Ok(exe) = std::env::current_exe() {
        for up in exe.ancestors().skip(1) {
            let c = up.join("cases/verify");
            if c.is_dir() {
                return c;
            }
        }
    }
    here
}

/// `valsalva verify`.
pub fn main(
    names: &[String],
    quick: bool,
    json: bool,
    cases: Option<PathBuf>,
    out: &Path,
    resume: bool,
) -> ExitCode {
    let setup = Setup {
        cases: cases.unwrap_or_else(default_cases),
        out: out.into(),
        bin_dir: None,
        resume,
    };
    let names: Vec<String> = if names.is_empty() {
        CHECKS.iter().map(|s| s.to_string()).collect()
    } else {
        names.to_vec()
    };
    let mut all = Vec::new();
    let mut failed = false;
    for n in &names {
        match check(n, quick, &setup) {
            Ok(rows) => {
                for r in rows {
                    failed |= !r.pass();
                    if !json {
                        println!("{}", r.line());
                    }
                    all.push(r);
                }
            }
            Err(e) => {
                failed = true;
                eprintln!("valsalva verify: {n}: {e}");
            }
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&all).unwrap_or_default());
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
