//! The pressure wave in a straight elastic tube (Formaggia et al. 2001; the data of preCICE's
//! elastic-tube-3d and solids4foam's 3dTube): the fluid and the artery solvers as two
//! processes under the coupler (`cases/verify/elastic-tube-3d.toml`), with the integrator and
//! the coupling settings a user's run has.
//!
//! L 5 cm, R 0.5 cm, h 0.1 cm, E 3e6 dyn/cm², ν 0.3, ρs 1.2, ρf 1.0 g/cm³, μ 0.03 P; 10 mmHg at
//! the inlet for 3 ms, released by 3.1 ms; outlet traction-free; both ends clamped; Δt 1e-4 s.
//!
//! Rows: the radial displacement at the inner wall at mid-length (its first peak and when),
//! the pulse speed from the arrival of the displacement front at z = 1, 2, 3, 4 cm against
//! Moens–Korteweg, the coupling iterations per window at the two tolerances the peers
//! publish, and the mass balance of the lumen at every step.

use super::{Row, Setup, ok, series};
use crate::case::{Case, Convergence};
use crate::output::Summary;

/// The stations of the front, cm, and their probes.
const STATIONS: [(f64, &str); 4] = [(1.0, "z1"), (2.0, "z2"), (3.0, "z3"), (4.0, "z4")];

/// Moens–Korteweg with the 1/(1 − ν²) factor of a wall held axially (both ends clamped: plane
/// strain along the axis), on the inner radius, where the fluid sees the wall:
/// c = √(E h / (2 ρf R (1 − ν²))).
fn moens_korteweg(e: f64, h: f64, rho_f: f64, r: f64, nu: f64) -> f64 {
    (e * h / (2.0 * rho_f * r * (1.0 - nu * nu))).sqrt()
}

/// The first local maximum of `u` above half its largest value: (index, value), refined by
/// the parabola through the three samples around it.
pub(crate) fn first_peak(u: &[f64]) -> Option<(f64, f64)> {
    let top = u.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if top.is_nan() || top <= 0.0 {
        return None;
    }
    (1..u.len().saturating_sub(1))
        .find(|&k| u[k] >= 0.5 * top && u[k] >= u[k - 1] && u[k] >= u[k + 1])
        .map(|k| {
            let (a, b, c) = (u[k - 1], u[k], u[k + 1]);
            let den = a - 2.0 * b + c;
            let s = if den < 0.0 { 0.5 * (a - c) / den } else { 0.0 };
            (k as f64 + s, b - 0.25 * (a - c) * s)
        })
}

/// The (fractional) index where `u` first reaches `level`, linearly between samples.
pub(crate) fn crossing(u: &[f64], level: f64) -> Option<f64> {
    (1..u.len())
        .find(|&k| u[k] >= level && u[k - 1] < level)
        .map(|k| (k - 1) as f64 + (level - u[k - 1]) / (u[k] - u[k - 1]))
}

/// The least-squares slope of y over x.
pub(crate) fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    x.iter()
        .zip(y)
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / x.iter().map(|a| (a - mx).powi(2)).sum::<f64>()
}

/// Sets `[participant.params.mesh] elements` of participant `name`.
fn set_elements(case: &mut Case, name: &str, e: &[i64]) -> Result<(), String> {
    let p = case
        .participant
        .iter_mut()
        .find(|p| p.name == name)
        .ok_or_else(|| format!("the case has no participant `{name}`"))?;
    let mesh = p
        .params
        .get_mut("mesh")
        .and_then(toml::Value::as_table_mut)
        .ok_or_else(|| format!("participant `{name}` has no mesh table"))?;
    mesh.insert(
        "elements".into(),
        toml::Value::Array(e.iter().map(|&v| toml::Value::Integer(v)).collect()),
    );
    Ok(())
}

/// Participant `name`'s parameter table.
fn params<'c>(case: &'c mut Case, name: &str) -> Result<&'c mut toml::Table, String> {
    case.participant
        .iter_mut()
        .find(|p| p.name == name)
        .map(|p| &mut p.params)
        .ok_or_else(|| format!("the case has no participant `{name}`"))
}

/// The inlet stub's pressure table.
fn set_inlet(case: &mut Case, field: &str, table: &[[f64; 2]]) -> Result<(), String> {
    let outputs = params(case, "inlet")?
        .get_mut("outputs")
        .and_then(toml::Value::as_table_mut)
        .ok_or("participant `inlet` has no outputs")?;
    let mut t = toml::Table::new();
    t.insert("len".into(), toml::Value::Integer(1));
    t.insert(
        "table".into(),
        toml::Value::Array(
            table
                .iter()
                .map(|r| toml::Value::Array(r.iter().map(|&v| toml::Value::Float(v)).collect()))
                .collect(),
        ),
    );
    outputs.clear();
    outputs.insert(field.into(), toml::Value::Table(t));
    Ok(())
}

/// The quasi-static inflation under 10 mmHg: the tube filled through both ends at the inlet's
/// pressure (ramped over 20 ms), the wall damped (C_damp 1e4 1/s) and stepped at Δt 5 ms with
/// ρ∞ = 0 until the fluid column's sloshing has died out; and the same wall under the same
/// pressure alone (a prescribed follower pressure, no fluid). Returns u_r at mid-length of
/// both.
fn quasi_static(base: &Case, s: &Setup, tag: &str) -> Result<(f64, f64), String> {
    const P: f64 = 13_332.0;
    let ramp = [[0.0, 0.0], [0.02, P]];
    let mut fsi = base.clone();
    fsi.time.dt = 5e-3;
    fsi.time.steps = Some(40);
    fsi.time.rho_inf = 0.0;
    fsi.output.history = false;
    set_inlet(&mut fsi, "inlet_pressure", &ramp)?;
    let outlet = params(&mut fsi, "fluid")?
        .get_mut("boundary")
        .and_then(toml::Value::as_array_mut)
        .and_then(|b| {
            b.iter_mut()
                .find(|f| f.get("face").and_then(toml::Value::as_str) == Some("outlet"))
        })
        .and_then(toml::Value::as_table_mut)
        .ok_or("the fluid has no outlet boundary")?;
    outlet.insert("value".into(), toml::Value::Float(P));
    params(&mut fsi, "artery")?.insert("damping".into(), toml::Value::Float(1e4));
    let mut alone = fsi.clone();
    alone.participant.retain(|p| p.name != "fluid");
    set_inlet(&mut alone, "pressure", &ramp)?;
    for p in &mut alone.participant {
        (p.reads, p.writes) = if p.name == "inlet" {
            (vec!["lumen_stretch".into()], vec!["pressure".into()])
        } else {
            (vec!["pressure".into()], vec!["lumen_stretch".into()])
        };
    }
    alone.coupling.order = None;
    alone.coupling.convergence.clear();
    alone.coupling.acceleration.clear();
    alone.coupling.max_iterations = 1;
    let last = |sum: &Summary| -> Result<f64, String> {
        series(sum, "artery.mid_radial")?
            .last()
            .copied()
            .ok_or_else(|| "no steps".to_string())
    };
    let coupled = last(&ok(s.run(&fsi, &format!("{tag}-static")))?)?;
    let wall = last(&ok(s.run(&alone, &format!("{tag}-static-wall")))?)?;
    Ok((coupled, wall))
}

/// The pressure wave at the probes.
struct Front {
    /// Mid-length first peak: time (s) and radial displacement (cm).
    peak: (f64, f64),
    /// Arrival times of the front at the stations (s).
    arrivals: Vec<f64>,
    /// Pulse speed fitted to them (cm/s).
    speed: f64,
}

fn front(sum: &Summary, dt: f64) -> Result<Front, String> {
    let mid = series(sum, "artery.mid_radial")?;
    let (k, u) = first_peak(mid).ok_or("the mid-length wall never moved outward")?;
    // The front: where each station first reaches half of the mid-length peak.
    let mut arrivals = Vec::new();
    for (z, probe) in STATIONS {
        let s = series(sum, &format!("artery.{probe}_radial"))?;
        let k = crossing(s, 0.5 * u)
            .ok_or_else(|| format!("the front never reached z = {z} cm (half of {u:.3e} cm)"))?;
        // Step k ends at (k + 1) Δt.
        arrivals.push((k + 1.0) * dt);
    }
    let z: Vec<f64> = STATIONS.iter().map(|s| s.0).collect();
    Ok(Front {
        peak: ((k + 1.0) * dt, u),
        speed: slope(&arrivals, &z),
        arrivals,
    })
}

/// The largest |net outward flow| over the steps against the largest face flow of the run.
fn imbalance(sum: &Summary) -> Result<f64, String> {
    let net = series(sum, "fluid.net_outward_flow")?;
    let mut scale: f64 = 0.0;
    for key in [
        "fluid.inlet_flow_rate",
        "fluid.outlet_flow_rate",
        "fluid.wall_flow_rate",
    ] {
        scale = series(sum, key)?.iter().fold(scale, |m, q| m.max(q.abs()));
    }
    Ok(net.iter().fold(0.0, |m: f64, q| m.max(q.abs())) / scale)
}

/// `elastic-tube-3d`.
pub(super) fn check(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    const CASE: &str = "elastic-tube-3d";
    let base = s.load(CASE)?;
    let dt = base.time.dt;
    let mut rows = Vec::new();
    // Meshes (fluid: across per patch, along; artery: radial, around per quarter, along).
    // One element across a patch integrates the rational O-grid too coarsely for the mass
    // balance (2e-3 of the flow); two hold it to 1e-5.
    const COARSE: ([i64; 2], [i64; 3]) = ([1, 10], [1, 1, 10]);
    let meshes: &[([i64; 2], [i64; 3])] = if quick {
        &[([2, 10], [1, 2, 10])]
    } else {
        &[([2, 10], [1, 2, 10]), ([2, 20], [1, 2, 20])]
    };
    // The quick run stops before the front reaches the far stations.
    let steps = if quick { 30 } else { base.time.n_steps() };
    let mut runs = Vec::new();
    for (j, (fe, ae)) in meshes.iter().enumerate() {
        let mut case = base.clone();
        set_elements(&mut case, "fluid", fe)?;
        set_elements(&mut case, "artery", ae)?;
        case.time.steps = Some(steps);
        case.output.history = false;
        let sum = ok(s.run(&case, &format!("{CASE}-{j}")))?;
        let f = if quick { None } else { Some(front(&sum, dt)?) };
        runs.push((format!("{}×{} fluid elements", fe[0], fe[1]), f, sum));
    }
    if !quick {
        // The benchmark's second step size, 2.5e-5 s, on the first mesh.
        let (fe, ae) = meshes[0];
        let mut fine = base.clone();
        set_elements(&mut fine, "fluid", &fe)?;
        set_elements(&mut fine, "artery", &ae)?;
        let dt_fine = 0.25 * dt;
        fine.time.dt = dt_fine;
        fine.time.steps = Some(4 * steps);
        fine.output.history = false;
        let sum = ok(s.run(&fine, &format!("{CASE}-quarter-dt")))?;
        let f = Some(front(&sum, dt_fine)?);
        runs.push((
            format!("{}×{} fluid elements, Δt {dt_fine:.1e} s", fe[0], fe[1]),
            f,
            sum,
        ));
    }
    let (e, h, r, nu, rho_f) = (3e6, 0.1, 0.5, 0.3, 1.0);
    let c = moens_korteweg(e, h, rho_f, r, nu);
    // The static compliance of the thick wall in plane strain (Lamé):
    // u_r(a) = a p (1 + ν)((1 − 2ν) a² + b²) / (E (b² − a²)).
    let b = r + h;
    let lame =
        r * 13_332.0 * (1.0 + nu) * ((1.0 - 2.0 * nu) * r * r + b * b) / (e * (b * b - r * r));
    // Bramwell–Hill on that compliance: c² = A / (ρf dA/dp), dA/dp / A = 2 u_r / (a p).
    let c_bh = (r * 13_332.0 / (2.0 * rho_f * lame)).sqrt();
    // preCICE's tutorial tolerance: 1e-3 relative on the force and on the displacement.
    let (fe, ae) = if quick { COARSE } else { meshes[0] };
    let mut loose = base.clone();
    set_elements(&mut loose, "fluid", &fe)?;
    set_elements(&mut loose, "artery", &ae)?;
    loose.time.steps = Some(if quick { 40 } else { 200 });
    loose.output.history = false;
    loose.coupling.convergence = ["lumen_force", "lumen_displacement"]
        .iter()
        .map(|f| Convergence {
            field: (*f).into(),
            relative: 1e-3,
            absolute: 0.0,
            residual_relative: 0.0,
        })
        .collect();
    let sum = ok(s.run(&loose, &format!("{CASE}-precice-tolerance")))?;
    let first = sum.step_records.first().map_or(0, |r| r.iterations);
    rows.push(Row::reported(
        CASE,
        format!(
            "{}×{} fluid elements, {} steps: IQN-ILS coupling iterations per window at 1e-3 \
             on force and displacement (max {}, first window {first}; preCICE: 8–12, first ≈ \
             34)",
            fe[0], fe[1], sum.steps, sum.max_iterations
        ),
        sum.mean_iterations,
        8.0,
    ));
    let (fe, ae) = COARSE;
    let mut coarse = base.clone();
    set_elements(&mut coarse, "fluid", &fe)?;
    set_elements(&mut coarse, "artery", &ae)?;
    let (coupled, alone) = quasi_static(&coarse, s, CASE)?;
    rows.push(
        Row::new(
            CASE,
            format!(
                "{}×{} fluid elements: quasi-static u_r at (0, 0.5, 2.5) under 10 mmHg through \
                 the fluid, cm, against the wall under the same follower pressure alone",
                fe[0], fe[1]
            ),
            coupled,
            alone,
            1e-3,
        )
        .guard(3e-4),
    );
    rows.push(Row::reported(
        CASE,
        "the wall alone under 10 mmHg, u_r(mid), cm, against the linear thick wall (Lamé, \
         plane strain; published: 0.0121): the neo-Hookean wall under a follower pressure",
        alone,
        lame,
    ));
    for (mesh, f, sum) in &runs {
        if let Some(w) = f {
            rows.push(Row::reported(
                CASE,
                format!(
                    "{mesh}: first peak of u_r at (0, 0.5, 2.5), cm (published curves: about \
                     0.012)"
                ),
                w.peak.1,
                0.012,
            ));
            rows.push(Row::reported(
                CASE,
                format!("{mesh}: time of that peak, ms (published curves: about 7)"),
                1e3 * w.peak.0,
                7.0,
            ));
            rows.push(Row::reported(
                CASE,
                format!(
                    "{mesh}: front arrival at z = 1, 2, 3, 4 cm, ms: {}",
                    w.arrivals
                        .iter()
                        .map(|t| format!("{:.3}", 1e3 * t))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                1e3 * w.arrivals[3],
                1e3 * 4.0 / c_bh,
            ));
            rows.push(Row::reported(
                CASE,
                format!(
                    "{mesh}: pulse speed from the front's arrivals (half the mid-length peak), \
                     cm/s, against Bramwell–Hill on the thick wall's static compliance \
                     (Moens–Korteweg on the inner radius: {:.0}; with 1/(1 − ν²): {c:.0})",
                    c * (1.0 - nu * nu).sqrt()
                ),
                w.speed,
                c_bh,
            ));
        }
        rows.push(
            Row::new(
                CASE,
                format!(
                    "{mesh}, {} steps: max |net outward flow (inlet, outlet, wall) at n + αf| / \
                     the run's largest face flow",
                    sum.steps
                ),
                imbalance(sum)?,
                0.0,
                1e-4,
            )
            // Reached: 9.4e-6 (2×10, 60 steps), 1.3e-5 (2×20, 200 steps).
            .guard(4e-5),
        );
        // Reached: 9.43 (2×10, 30 steps), 8.37 (2×20, 200 steps): the limit guards them.
        rows.push(Row::at_most(
            CASE,
            format!(
                "{mesh}, {} steps: IQN-ILS coupling iterations per window at 1e-6 on the \
                 displacement (max {}, first window {}; solids4foam: 8–10; limit: a guard)",
                sum.steps,
                sum.max_iterations,
                sum.step_records.first().map_or(0, |r| r.iterations)
            ),
            sum.mean_iterations,
            12.0,
        ));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wave_helpers_find_a_peak_a_crossing_and_a_slope() {
        // A parabola sampled at integers peaks at 3.3 with value 2.
        let u: Vec<f64> = (0..8).map(|k| 2.0 - (k as f64 - 3.3).powi(2)).collect();
        let (k, v) = first_peak(&u).unwrap();
        assert!(
            (k - 3.3).abs() < 1e-12 && (v - 2.0).abs() < 1e-12,
            "{k} {v}"
        );
        assert!((crossing(&[0.0, 1.0, 3.0], 2.0).unwrap() - 1.5).abs() < 1e-15);
        assert!((slope(&[1.0, 2.0, 3.0], &[2.0, 4.5, 7.0]) - 2.5).abs() < 1e-14);
        assert!((moens_korteweg(3e6, 0.1, 1.0, 0.5, 0.0) - 547.72).abs() < 0.01);
    }
}
