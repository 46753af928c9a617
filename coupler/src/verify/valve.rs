//! The valve x* in the rigid M0 root, closing and opening (the paper's Appendix A runs), as
//! processes: `cases/immersed/closing-valve-m0.toml` (inlet 0 mmHg, outlet 80 mmHg) and
//! `cases/immersed/opening-valve-m0.toml` (inlet 120 mmHg, outlet p0 + R Q), run as a user
//! runs them.
//!
//! Asserted in both runs: the flow into the lumen equals the flow out at every step (a rigid
//! wall, and the continuity equation tested with a constant), and the block iteration's passes
//! per step stay under a cap. The closing run's regurgitant flow is asserted against the
//! issue's 1 % of the systolic flow scale (310 mL/s): on M0 it is missed (the free edges stop
//! about 0.1 cm apart, under one fluid element, and the jet passes between them), so the full
//! check fails that row until it is mended. CA (surface measure and pair count) and the
//! Gorlin EOA are reported next to the paper's deforming-wall values, time-averaged over the
//! runs' last steps, on two lumen meshes (M0 and a coarser one, [`Mesh`]) with their relative
//! differences next to the paper's between M1 and M2. The quick check runs the opening case
//! for three steps (about 2 minutes) and asserts the mass balance and the passes.
//!
//! The closing run with the artery deforming (`cases/immersed/closing-valve-m0-deforming.toml`,
//! three processes: fluid, artery, valve) asserts the mass balance through the moving wall
//! (inflow + outflow + the wall's outward flow, `fluid.net_outward_flow`), the leaflets'
//! attachment (the largest penalty gap between their bands and the wall, `valve.
//! attachment_gap`, under 10 % of their thickness) and the passes, and reports the lumen's
//! growth, the regurgitant flow and CA next to the rigid-wall run's. Its quick version is two
//! steps (about 3 minutes).

use super::{Row, Setup, ok, series};
use crate::case::Case;
use crate::cycle::median_last;
use crate::output::Summary;

const CASE: &str = "immersed-valve";

/// The paper's systolic flow scale (mL/s), of which the closed valve may pass 1 %.
const SYSTOLIC_FLOW: f64 = 310.0;

/// The rows both runs share: the lumen's mass balance and the block passes.
fn common_rows(tag: &str, sum: &Summary, passes: f64, guard: f64) -> Result<Vec<Row>, String> {
    let (balance, scale) = super::cycle::mass_balance(sum)?;
    Ok(vec![
        Row::new(
            CASE,
            format!(
                "{tag}: inflow + outflow (outward) at every step / the largest of them \
                 ({scale:.4} cm³/s)"
            ),
            balance,
            0.0,
            1e-5,
        )
        .guard(guard),
        Row::at_most(
            CASE,
            format!("{tag}: block passes per step (IQN-ILS on the leaflets' qp_velocity)"),
            sum.mean_iterations,
            passes,
        ),
    ])
}

/// The steps (of 1 ms) whose median is a quasi-steady figure: the last of each run.
const QUASI_STEADY: usize = 10;

/// The two lumen meshes of the quasi-steady pair. The coarse one halves M0's axial elements and
/// has 3 instead of 4 radially; the morphed mesh that carries the root's geometry, the
/// elements around and the leaflets stay, so the two differ in the fluid's resolution alone.
#[derive(Clone, Copy)]
enum Mesh {
    M0,
    Coarse,
}

impl Mesh {
    fn name(self) -> &'static str {
        match self {
            Mesh::M0 => "m0",
            Mesh::Coarse => "coarse",
        }
    }

    fn apply(self, case: &Case) -> Result<Case, String> {
        let mut case = case.clone();
        if let Mesh::Coarse = self {
            let d = case
                .design
                .as_mut()
                .ok_or("the valve case has no [design] to coarsen")?;
            d.volume.radial = 3;
            d.volume.axial /= 2;
        }
        Ok(case)
    }
}

/// The leaflet thickness of the M0 cases (cm): the attachment gap is stated against it.
const THICKNESS: f64 = 0.0386;

/// The rows of the closing run with the artery deforming (three processes): the mass balance
/// through the moving wall, the attachment gap, the passes, and the wall's motion reported.
fn deforming_rows(
    tag: &str,
    sum: &Summary,
    dt: f64,
    passes: f64,
    mass_guard: f64,
    gap_guard: f64,
) -> Result<Vec<Row>, String> {
    let (qi, qo, qw, net) = (
        series(sum, "fluid.inlet_flow_rate")?,
        series(sum, "fluid.outlet_flow_rate")?,
        series(sum, "fluid.wall_flow_rate")?,
        series(sum, "fluid.net_outward_flow")?,
    );
    let scale = qi
        .iter()
        .chain(qo)
        .chain(qw)
        .fold(0.0_f64, |m, q| m.max(q.abs()));
    let worst = net.iter().fold(0.0_f64, |m, q| m.max(q.abs()));
    let gap = series(sum, "valve.attachment_gap")?
        .iter()
        .fold(0.0_f64, |m, g| m.max(*g));
    let growth: f64 = qw.iter().sum::<f64>() * dt;
    Ok(vec![
        Row::new(
            CASE,
            format!(
                "{tag}: inflow + outflow + wall flow (outward) at every step / the largest of \
                 them ({scale:.4} cm³/s)"
            ),
            worst / scale.max(f64::MIN_POSITIVE),
            0.0,
            1e-5,
        )
        .guard(mass_guard),
        Row::new(
            CASE,
            format!(
                "{tag}: the leaflets' largest attachment gap over the run / their thickness \
                 ({THICKNESS} cm)"
            ),
            gap / THICKNESS,
            0.0,
            0.1,
        )
        .guard(gap_guard),
        Row::at_most(
            CASE,
            format!("{tag}: coupling passes per step (fluid → artery → valve)"),
            sum.mean_iterations,
            passes,
        ),
        Row::reported(
            CASE,
            format!("{tag}: the lumen's growth, ∫ wall flow dt, cm³"),
            growth,
            0.0,
        ),
    ])
}

/// `immersed-valve`: quick, three steps of the opening case and two of the deforming closing
/// case; full, the three cases as they are (about 1.5 h on two cores for the rigid two, 2.5 h
/// for the deforming one).
pub(super) fn check(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let load = |name: &str| {
        Case::load(&s.cases.join(format!("../immersed/{name}.toml"))).map_err(|e| e.to_string())
    };
    let mut opening = load("opening-valve-m0")?;
    let mut rows = Vec::new();
    if quick {
        opening.time.steps = Some(3);
        let sum = ok(s.run(&opening, "opening-valve-quick"))?;
        // Reached: 7.4e-8 (5.8e-8 at s_shell 0.1).
        rows.extend(common_rows("opening, 3 steps", &sum, 12.0, 3e-7)?);
        let eoa = series(&sum, "fluid.gorlin_eoa")?;
        rows.push(Row::reported(
            CASE,
            "opening, 3 steps: the Gorlin EOA at the last step (not yet quasi-steady), cm² \
             (the paper's 3.92 with a deforming wall)",
            eoa.last().copied().unwrap_or(f64::NAN),
            3.92,
        ));
        let mut deforming = load("closing-valve-m0-deforming")?;
        deforming.time.steps = Some(2);
        let sum = ok(s.run(&deforming, "closing-valve-deforming-quick"))?;
        // Reached: balance 2.3e-9, gap 1.1e-3 of the thickness, 10 passes (12, 8; 15 before
        // the attachment force joined the quasi-Newton group).
        rows.extend(deforming_rows(
            "closing, deforming wall, 2 steps",
            &sum,
            deforming.time.dt,
            13.0,
            1e-8,
            3e-3,
        )?);
        return Ok(rows);
    }
    // The quasi-steady pair on M0 and on the coarser lumen mesh: the closed valve's CA and
    // the open valve's EOA, and their relative differences between the meshes.
    let closing = load("closing-valve-m0")?;
    let (mut ca, mut eoa) = (Vec::new(), Vec::new());
    for (mesh, tag) in [
        (Mesh::M0, "closing"),
        (Mesh::Coarse, "closing, coarse mesh"),
    ] {
        let case = mesh.apply(&closing)?;
        let sum = ok(s.run(&case, &format!("closing-valve-{}", mesh.name())))?;
        // Reached: 3.3e-7 on M0, 2.0e-7 on the coarse mesh (30 steps; 8.4 and 7.9 passes).
        rows.extend(common_rows(tag, &sum, 12.0, 3e-6)?);
        let n = QUASI_STEADY;
        let regurgitant = -median_last(series(&sum, "fluid.outlet_flow_rate")?, n);
        rows.push(Row::at_most(
            CASE,
            format!(
                "{tag}: regurgitant flow over the last {n} steps (median) / the systolic flow scale \
                 ({SYSTOLIC_FLOW} mL/s)"
            ),
            regurgitant / SYSTOLIC_FLOW,
            0.01,
        ));
        let area = median_last(series(&sum, "valve.ca")?, n);
        rows.push(Row::reported(
            CASE,
            format!(
                "{tag}: CA against the surfaces over the last {n} steps (median), cm² (the paper's 4.54 \
                 with a deforming wall; the shell-only closure 1.29–1.87)"
            ),
            area,
            4.54,
        ));
        rows.push(Row::reported(
            CASE,
            format!("{tag}: CA by the paper's pair count over the last {n} steps (median), cm²"),
            median_last(series(&sum, "valve.ca_pairs")?, n),
            4.54,
        ));
        ca.push(area);
    }
    for (mesh, tag) in [
        (Mesh::M0, "opening"),
        (Mesh::Coarse, "opening, coarse mesh"),
    ] {
        let case = mesh.apply(&opening)?;
        let sum = ok(s.run(&case, &format!("opening-valve-{}", mesh.name())))?;
        // Reached: 6.1e-8 on M0, 3.8e-8 on the coarse mesh (30 steps; 7.5 and 7.6 passes).
        rows.extend(common_rows(tag, &sum, 12.0, 3e-7)?);
        let n = QUASI_STEADY;
        let area = median_last(series(&sum, "fluid.gorlin_eoa")?, n);
        rows.push(Row::reported(
            CASE,
            format!(
                "{tag}: the Gorlin EOA over the last {n} steps (median), cm² (Q {:.1} mL/s, Δp {:.2} \
                 mmHg; the paper's 3.92 with a deforming wall)",
                median_last(series(&sum, "fluid.gorlin_q")?, n),
                median_last(series(&sum, "fluid.gorlin_dp")?, n),
            ),
            area,
            3.92,
        ));
        eoa.push(area);
    }
    let rel = |v: &[f64]| (v[1] - v[0]).abs() / v[0].abs().max(f64::MIN_POSITIVE);
    rows.push(Row::reported(
        CASE,
        "closing: CA's relative difference, coarse mesh against M0 (the paper's 3.69 % between \
         M1 and M2)",
        rel(&ca),
        0.0369,
    ));
    rows.push(Row::reported(
        CASE,
        "opening: EOA's relative difference, coarse mesh against M0 (the paper's 1.69 % between \
         M1 and M2)",
        rel(&eoa),
        0.0169,
    ));
    let deforming = load("closing-valve-m0-deforming")?;
    let sum = ok(s.run(&deforming, "closing-valve-m0-deforming"))?;
    rows.extend(deforming_rows(
        "closing, deforming wall",
        &sum,
        deforming.time.dt,
        20.0,
        1e-5,
        0.1,
    )?);
    let n = 20;
    // Through the valve into the LV (the inlet, outward): with a moving wall the outlet's
    // flow also fills the growing root.
    rows.push(Row::reported(
        CASE,
        format!(
            "closing, deforming wall: regurgitant flow into the LV over the last {n} steps (median) / \
             the systolic flow scale ({SYSTOLIC_FLOW} mL/s)"
        ),
        median_last(series(&sum, "fluid.inlet_flow_rate")?, n) / SYSTOLIC_FLOW,
        0.01,
    ));
    for (key, what) in [
        ("valve.ca", "against the surfaces"),
        ("valve.ca_pairs", "by the pair count"),
    ] {
        rows.push(Row::reported(
            CASE,
            format!(
                "closing, deforming wall: CA {what} over the last {n} steps (median), cm² (the paper's 4.54)"
            ),
            median_last(series(&sum, key)?, n),
            4.54,
        ));
    }
    Ok(rows)
}
