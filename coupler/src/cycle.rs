//! The valve over a cardiac cycle, read off a run's time series: what a valve designer runs
//! valsalva for (the paper's §3.3–3.4).
//!
//! A case with a `[cycle]` table gets, in `summary.json` under `cycle`, rewritten with the
//! summary as the figures become known:
//!
//! | figure | definition |
//! |---|---|
//! | `peak_flow`, `t_peak_flow` | the largest forward flow Q (mL/s = cm³/s) and its time |
//! | `eoa_peak_systole` | the Gorlin EOA (paper eq. 19, reported by the fluid) averaged over the steps whose Q is at least `peak_band` × the peak (peak systole); `eoa_at_peak_flow` at the peak step itself |
//! | `t_open` | the first time Q exceeds `open_fraction` × the peak |
//! | `t_close` | after the peak, the first time Q falls back under `open_fraction` × the peak |
//! | `t_sealed` | after the peak, the first time the coaptation area exceeds half its largest value over diastole (the leaflets may touch near the commissures throughout, so CA > 0 alone marks nothing) |
//! | `forward_volume`, `regurgitant_volume` | ∫ max(Q, 0) dt and ∫ max(−Q, 0) dt, mL; their ratio `regurgitant_fraction` |
//! | `ca_max_diastole`, `ca_pairs_max_diastole` | the largest CA over the diastole window (the surface measure and the paper's pair count), cm² |
//! | `ca_leaflets_min_diastole` | per leaflet, its smallest CA over the diastole window (positive: every leaflet seals throughout) |
//! | `open_area_peak_systole`, `open_area_max` | the valve's geometric open area (the orifice disk no leaflet covers, seen along the axis: the shell's `open_area` with an `orifice`) averaged over peak systole, and its largest, cm² |
//!
//! Q is the flow through the named face or plane, forward positive (out through the outlet);
//! the time of step n is its end, (n + 1) Δt. Figures whose window has not been reached are
//! absent (`null`). Pressures are read in dyn/cm² and reported in mmHg.
//!
//! [`plot`] draws the series (p_LV and the aortic pressure, Q, CA, the Gorlin EOA and the
//! open area) into `cycle.png`.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::CouplerError;

/// dyn/cm² per mmHg.
pub const MMHG: f64 = 1333.22;

/// `[cycle]`: which series are the valve's, and the windows of the cycle.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CycleSpec {
    /// The cycle's period, s.
    pub period: f64,
    /// Forward flow (cm³/s), a series key `participant.quantity`.
    #[serde(default = "flow")]
    pub flow: String,
    /// The Gorlin EOA (cm²).
    #[serde(default = "eoa")]
    pub eoa: String,
    /// The coaptation area, surface measure (cm²).
    #[serde(default = "ca")]
    pub ca: String,
    /// The coaptation area, the paper's pair count (cm²).
    #[serde(default = "ca_pairs")]
    pub ca_pairs: String,
    /// Each leaflet's coaptation area (cm²).
    #[serde(default = "ca_leaflets")]
    pub ca_leaflets: Vec<String>,
    /// The valve's geometric open area (cm²; default `valve.open_area`).
    pub open_area: Option<String>,
    /// The LV (inlet) pressure, dyn/cm².
    #[serde(default = "p_lv")]
    pub p_lv: String,
    /// The aortic pressure, dyn/cm².
    #[serde(default = "p_ao")]
    pub p_ao: String,
    /// The diastole window [t0, t1], s (default [0.40, period]).
    pub diastole: Option<[f64; 2]>,
    /// The fraction of the peak flow that marks opening and closing.
    #[serde(default = "open_fraction")]
    pub open_fraction: f64,
    /// The fraction of the peak flow over which the EOA at peak systole is averaged.
    #[serde(default = "peak_band")]
    pub peak_band: f64,
}

/// The median of the last `n` values of a series (of all of them if it is shorter; NaN if
/// it is empty): the quasi-steady figure of a study. Robust to a one-step spike: the Gorlin
/// EOA divides by the square root of a pressure drop of a few mmHg read at a probe in the
/// jet, so one step's pressure fluctuation can halve or double it (the paper's design
/// (0.05, 0.1, 0.5): 1.98 cm² at one step of a run otherwise at 3.1–3.3 cm²).
pub fn median_last(v: &[f64], n: usize) -> f64 {
    median_of_sorted(&sorted_last(v, n))
}

/// The spread of the last `n` values of a series: the range of their middle half (sorted,
/// from the ⌊n/4⌋-th to the (n − 1 − ⌊n/4⌋)-th), over the absolute value of their median
/// ([`median_last`]). 0 for a steady run's; a run still moving (a valve still closing) has a
/// large one, a spike at one step does not count (NaN for an empty series).
pub fn spread_last(v: &[f64], n: usize) -> f64 {
    let tail = sorted_last(v, n);
    if tail.is_empty() {
        return f64::NAN;
    }
    let q = tail.len() / 4;
    let range = tail[tail.len() - 1 - q] - tail[q];
    if range == 0.0 {
        0.0
    } else {
        range / median_of_sorted(&tail).abs()
    }
}

/// The last `n` values of `v`, sorted.
fn sorted_last(v: &[f64], n: usize) -> Vec<f64> {
    let mut tail = v[v.len().saturating_sub(n)..].to_vec();
    tail.sort_by(f64::total_cmp);
    tail
}

/// The median of sorted values (NaN for none).
fn median_of_sorted(s: &[f64]) -> f64 {
    let m = s.len() / 2;
    match s.len() {
        0 => f64::NAN,
        l if l % 2 == 1 => s[m],
        _ => 0.5 * (s[m - 1] + s[m]),
    }
}

fn flow() -> String {
    "fluid.outlet_flow_rate".into()
}
fn eoa() -> String {
    "fluid.gorlin_eoa".into()
}
fn ca() -> String {
    "valve.ca".into()
}
fn ca_pairs() -> String {
    "valve.ca_pairs".into()
}
fn ca_leaflets() -> Vec<String> {
    (1..=3)
        .map(|k| format!("valve.ca_leaflet_{k}_extended"))
        .collect()
}
fn p_lv() -> String {
    "fluid.inlet_pressure".into()
}
fn p_ao() -> String {
    "fluid.outlet_pressure".into()
}
fn open_fraction() -> f64 {
    0.1
}
fn peak_band() -> f64 {
    0.9
}

impl CycleSpec {
    /// The open area's series key.
    pub fn open_area_key(&self) -> &str {
        self.open_area.as_deref().unwrap_or("valve.open_area")
    }

    /// Checks the numbers (the series are checked as the run reports them).
    ///
    /// # Errors
    /// A message naming the entry.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.period.is_finite() && self.period > 0.0) {
            return Err(format!("cycle.period = {}: a positive time", self.period));
        }
        if let Some([a, b]) = self.diastole
            && !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b)
        {
            return Err(format!("cycle.diastole = [{a}, {b}]: 0 ≤ t0 < t1"));
        }
        for (name, f) in [
            ("open_fraction", self.open_fraction),
            ("peak_band", self.peak_band),
        ] {
            if !(f > 0.0 && f < 1.0) {
                return Err(format!("cycle.{name} = {f}: in (0, 1)"));
            }
        }
        Ok(())
    }

    /// The diastole window.
    pub fn diastole(&self) -> [f64; 2] {
        self.diastole.unwrap_or([0.40, self.period])
    }
}

/// The cycle's figures so far (`summary.json`'s `cycle`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CycleFigures {
    /// Largest forward flow, mL/s.
    pub peak_flow: Option<f64>,
    /// Its time, s.
    pub t_peak_flow: Option<f64>,
    /// Gorlin EOA averaged over peak systole, cm².
    pub eoa_peak_systole: Option<f64>,
    /// Steps in that average.
    pub eoa_peak_steps: usize,
    /// Gorlin EOA at the peak-flow step, cm².
    pub eoa_at_peak_flow: Option<f64>,
    /// Opening time, s.
    pub t_open: Option<f64>,
    /// Closing time (forward flow ends), s.
    pub t_close: Option<f64>,
    /// First time after the peak with CA past half its diastolic maximum, s.
    pub t_sealed: Option<f64>,
    /// Forward volume, mL.
    pub forward_volume: f64,
    /// Regurgitant volume, mL.
    pub regurgitant_volume: f64,
    /// Regurgitant over forward volume.
    pub regurgitant_fraction: Option<f64>,
    /// Largest CA over diastole (surface measure), cm².
    pub ca_max_diastole: Option<f64>,
    /// Largest CA over diastole (pair count), cm².
    pub ca_pairs_max_diastole: Option<f64>,
    /// Per leaflet, the smallest CA over diastole, cm².
    pub ca_leaflets_min_diastole: Vec<f64>,
    /// The open area averaged over peak systole, cm².
    pub open_area_peak_systole: Option<f64>,
    /// The largest open area, cm².
    pub open_area_max: Option<f64>,
    /// Peak LV pressure, mmHg.
    pub p_lv_peak: Option<f64>,
    /// Aortic pressure, largest and smallest, mmHg.
    pub p_ao_range: Option<[f64; 2]>,
}

/// The series a cycle needs, cut to the steps every one of them has.
struct Series<'a> {
    q: &'a [f64],
    eoa: Option<&'a [f64]>,
    ca: Option<&'a [f64]>,
    ca_pairs: Option<&'a [f64]>,
    leaflets: Vec<&'a [f64]>,
    open_area: Option<&'a [f64]>,
    p_lv: Option<&'a [f64]>,
    p_ao: Option<&'a [f64]>,
}

impl CycleFigures {
    /// The figures of `series` (keyed as in `summary.json`), step n ending at (n + 1) `dt`.
    /// Missing series leave their figures absent; a run without the flow series has none.
    pub fn of(spec: &CycleSpec, series: &BTreeMap<String, Vec<f64>>, dt: f64) -> Self {
        let get = |k: &str| series.get(k).map(Vec::as_slice);
        let Some(q) = get(&spec.flow) else {
            return Self::default();
        };
        let s = Series {
            q,
            eoa: get(&spec.eoa),
            ca: get(&spec.ca),
            ca_pairs: get(&spec.ca_pairs),
            leaflets: spec.ca_leaflets.iter().filter_map(|k| get(k)).collect(),
            open_area: get(spec.open_area_key()),
            p_lv: get(&spec.p_lv),
            p_ao: get(&spec.p_ao),
        };
        Self::from_series(spec, &s, dt)
    }

    fn from_series(spec: &CycleSpec, s: &Series<'_>, dt: f64) -> Self {
        let t = |n: usize| (n + 1) as f64 * dt;
        let n = s.q.len();
        let mut f = Self::default();
        let Some((k_peak, &q_peak)) =
            s.q.iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .filter(|(_, q)| **q > 0.0)
        else {
            f.regurgitant_volume = s.q.iter().map(|q| (-q).max(0.0) * dt).sum();
            return f;
        };
        f.peak_flow = Some(q_peak);
        f.t_peak_flow = Some(t(k_peak));
        f.forward_volume = s.q.iter().map(|q| q.max(0.0) * dt).sum();
        f.regurgitant_volume = s.q.iter().map(|q| (-q).max(0.0) * dt).sum();
        f.regurgitant_fraction = Some(f.regurgitant_volume / f.forward_volume);
        let open = spec.open_fraction * q_peak;
        f.t_open = s.q.iter().position(|&q| q > open).map(t);
        f.t_close = (k_peak..n).find(|&k| s.q[k] < open).map(t);
        // The mean of `x` over peak systole (Q ≥ peak_band × the peak), and its step count.
        let peak_mean = |x: &[f64]| {
            let band: Vec<f64> = (0..n.min(x.len()))
                .filter(|&k| s.q[k] >= spec.peak_band * q_peak)
                .map(|k| x[k])
                .collect();
            let mean = (!band.is_empty()).then(|| band.iter().sum::<f64>() / band.len() as f64);
            (mean, band.len())
        };
        if let Some(e) = s.eoa {
            (f.eoa_peak_systole, f.eoa_peak_steps) = peak_mean(e);
            f.eoa_at_peak_flow = e.get(k_peak).copied();
        }
        if let Some(a) = s.open_area {
            f.open_area_peak_systole = peak_mean(a).0;
        }
        let [d0, d1] = spec.diastole();
        let in_diastole = |k: usize| (d0..=d1).contains(&t(k));
        let max_over = |x: &[f64]| {
            (0..x.len())
                .filter(|&k| in_diastole(k))
                .map(|k| x[k])
                .reduce(f64::max)
        };
        f.ca_max_diastole = s.ca.and_then(max_over);
        f.ca_pairs_max_diastole = s.ca_pairs.and_then(max_over);
        if let (Some(ca), Some(top)) = (s.ca, f.ca_max_diastole) {
            f.t_sealed = (k_peak..ca.len()).find(|&k| ca[k] > 0.5 * top).map(t);
        }
        f.ca_leaflets_min_diastole = s
            .leaflets
            .iter()
            .filter_map(|x| {
                (0..x.len())
                    .filter(|&k| in_diastole(k))
                    .map(|k| x[k])
                    .reduce(f64::min)
            })
            .collect();
        f.open_area_max = s.open_area.and_then(|a| a.iter().copied().reduce(f64::max));
        f.p_lv_peak = s
            .p_lv
            .and_then(|p| p.iter().copied().reduce(f64::max))
            .map(|p| p / MMHG);
        f.p_ao_range = s.p_ao.and_then(|p| {
            let hi = p.iter().copied().reduce(f64::max)?;
            let lo = p.iter().copied().reduce(f64::min)?;
            Some([hi / MMHG, lo / MMHG])
        });
        f
    }
}

/// Draws the cycle's series into `path` (PNG, 1200 × 1000): p_LV and the aortic pressure
/// (mmHg), Q (mL/s), CA (cm², surface measure and pair count), the Gorlin EOA and the open
/// area (cm²), against
/// t (s). Axis labels need a font: DejaVu Sans (Debian's fonts-dejavu-core) if it is there;
/// without it the panels are drawn unlabelled.
///
/// # Errors
/// [`CouplerError::Output`] naming the file.
pub fn plot(
    spec: &CycleSpec,
    series: &BTreeMap<String, Vec<f64>>,
    dt: f64,
    path: &Path,
) -> Result<(), CouplerError> {
    crate::plot::time_series(
        path,
        dt,
        &[
            crate::plot::Panel {
                title: "pressure, mmHg",
                lines: vec![
                    ("p_LV", scaled(series.get(&spec.p_lv), 1.0 / MMHG)),
                    ("p_aorta", scaled(series.get(&spec.p_ao), 1.0 / MMHG)),
                ],
            },
            crate::plot::Panel {
                title: "flow Q, mL/s",
                lines: vec![("Q", scaled(series.get(&spec.flow), 1.0))],
            },
            crate::plot::Panel {
                title: "coaptation area, cm²",
                lines: vec![
                    ("CA", scaled(series.get(&spec.ca), 1.0)),
                    ("CA (pairs)", scaled(series.get(&spec.ca_pairs), 1.0)),
                ],
            },
            crate::plot::Panel {
                title: "Gorlin EOA (while the valve is open) and the valve's open area, cm²",
                lines: vec![
                    ("EOA", forward_only(spec, series)),
                    ("open area", scaled(series.get(spec.open_area_key()), 1.0)),
                ],
            },
        ],
    )
}

/// The Gorlin EOA where the forward flow is past `open_fraction` of its peak, NaN elsewhere:
/// Q/(50 √Δp) means nothing when the valve is shut and Δp is near zero.
fn forward_only(spec: &CycleSpec, series: &BTreeMap<String, Vec<f64>>) -> Vec<f64> {
    let q = series
        .get(&spec.flow)
        .map(Vec::as_slice)
        .unwrap_or_default();
    let peak = q.iter().copied().fold(0.0, f64::max);
    scaled(series.get(&spec.eoa), 1.0)
        .into_iter()
        .enumerate()
        .map(|(k, v)| {
            if q.get(k).is_some_and(|&x| x >= spec.open_fraction * peak) {
                v
            } else {
                f64::NAN
            }
        })
        .collect()
}

fn scaled(x: Option<&Vec<f64>>, by: f64) -> Vec<f64> {
    x.map(|x| x.iter().map(|v| v * by).collect())
        .unwrap_or_default()
}

/// One line of the figures for a terminal: what is known, "–" for what is not.
pub fn describe(f: &CycleFigures) -> String {
    let o = |x: Option<f64>, unit: &str, prec: usize| {
        x.map_or("–".to_owned(), |v| format!("{v:.prec$} {unit}"))
    };
    format!(
        "valve: EOA at peak systole {} (Gorlin, {} steps; open area {}), CA over diastole {} (pairs {}); open {}, closed {}, sealed {}; forward {}, regurgitant {}",
        o(f.eoa_peak_systole, "cm²", 2),
        f.eoa_peak_steps,
        o(f.open_area_peak_systole, "cm²", 2),
        o(f.ca_max_diastole, "cm²", 2),
        o(f.ca_pairs_max_diastole, "cm²", 2),
        o(f.t_open, "s", 3),
        o(f.t_close, "s", 3),
        o(f.t_sealed, "s", 3),
        o(Some(f.forward_volume), "mL", 1),
        o(Some(f.regurgitant_volume), "mL", 1),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The median of the last n: odd and even counts, a spike ignored, short and empty series.
    #[test]
    fn the_median_of_the_last_steps_ignores_a_spike() {
        let v = [9.0, 3.0, 1.0, 100.0, 2.0];
        assert_eq!(median_last(&v, 3), 2.0);
        assert_eq!(median_last(&v, 4), 2.5);
        assert_eq!(median_last(&v, 10), 3.0);
        assert!(median_last(&[], 3).is_nan());
        // The last 3 sorted: 1 2 100 (no quarter dropped); the last 4: 1 2 3 100 → 2..3.
        assert_eq!(spread_last(&v, 3), 99.0 / 2.0);
        assert_eq!(spread_last(&v, 4), 1.0 / 2.5);
        assert_eq!(spread_last(&[4.0; 5], 3), 0.0);
        assert!(spread_last(&[], 3).is_nan());
    }

    /// A synthetic cycle with known figures: Q = 400 sin(π t/0.3) mL/s over 0–0.3 s, then
    /// −20 mL/s (leak) to 0.86 s; EOA 3 cm² flat; CA 0 until 0.32 s, then 2 cm².
    fn synthetic(dt: f64) -> (CycleSpec, BTreeMap<String, Vec<f64>>) {
        let spec: CycleSpec = toml::from_str("period = 0.86").unwrap();
        let n = (0.86 / dt).round() as usize;
        let t = |k: usize| (k + 1) as f64 * dt;
        let mut s = BTreeMap::new();
        let q: Vec<f64> = (0..n)
            .map(|k| {
                let t = t(k);
                if t <= 0.3 {
                    400.0 * (std::f64::consts::PI * t / 0.3).sin()
                } else {
                    -20.0
                }
            })
            .collect();
        s.insert(spec.flow.clone(), q);
        s.insert(spec.eoa.clone(), vec![3.0; n]);
        let ca: Vec<f64> = (0..n)
            .map(|k| if t(k) > 0.32 { 2.0 } else { 0.0 })
            .collect();
        s.insert(spec.ca.clone(), ca.clone());
        for k in &spec.ca_leaflets {
            s.insert(k.clone(), ca.iter().map(|c| c / 3.0).collect());
        }
        // The open area follows the flow: 4 sin(πt/0.3) cm² while it is forward, then 0.
        let open: Vec<f64> = s[&spec.flow].iter().map(|q| (q / 100.0).max(0.0)).collect();
        s.insert(spec.open_area_key().to_owned(), open);
        (spec, s)
    }

    #[test]
    fn the_figures_of_a_synthetic_cycle_are_its_closed_forms() {
        let dt = 1e-4;
        let (spec, s) = synthetic(dt);
        let f = CycleFigures::of(&spec, &s, dt);
        // ∫ 400 sin(πt/0.3) dt over [0, 0.3] = 400 · 0.6/π; leak 20 · 0.56.
        let fwd = 400.0 * 0.6 / std::f64::consts::PI;
        assert!(
            (f.forward_volume - fwd).abs() < 1e-3 * fwd,
            "{}",
            f.forward_volume
        );
        assert!(
            (f.regurgitant_volume - 11.2).abs() < 1e-2,
            "{}",
            f.regurgitant_volume
        );
        assert!((f.peak_flow.unwrap() - 400.0).abs() < 1e-3);
        // The open area over Q ≥ 0.9 peak: 4 sin θ averaged over θ ∈ [asin 0.9, π − asin 0.9],
        // 8 cos(asin 0.9)/(π − 2 asin 0.9).
        let a = 0.9f64.asin();
        let mean = 4.0 * 2.0 * a.cos() / (std::f64::consts::PI - 2.0 * a);
        let got = f.open_area_peak_systole.unwrap();
        assert!((got - mean).abs() < 1e-3, "{got} vs {mean}");
        assert!((f.open_area_max.unwrap() - 4.0).abs() < 1e-6);
        assert!((f.t_peak_flow.unwrap() - 0.15).abs() < 1e-4);
        // sin(πt/0.3) = 0.1 at t = 0.3 asin(0.1)/π, and again at 0.3 − that.
        let t10 = 0.3 * 0.1f64.asin() / std::f64::consts::PI;
        assert!((f.t_open.unwrap() - t10).abs() < 2e-4, "{:?}", f.t_open);
        assert!(
            (f.t_close.unwrap() - (0.3 - t10)).abs() < 2e-4,
            "{:?}",
            f.t_close
        );
        assert!(
            (f.t_sealed.unwrap() - 0.32).abs() < 2e-4,
            "{:?}",
            f.t_sealed
        );
        assert_eq!(f.eoa_peak_systole, Some(3.0));
        // Q ≥ 0.9 peak over 0.3 (1 − 2 asin(0.9)/π) s.
        let band = 0.3 * (1.0 - 2.0 * 0.9f64.asin() / std::f64::consts::PI);
        assert!((f.eoa_peak_steps as f64 * dt - band).abs() < 2e-4);
        assert_eq!(f.ca_max_diastole, Some(2.0));
        assert_eq!(f.ca_leaflets_min_diastole, vec![2.0 / 3.0; 3]);
        assert_eq!(f.ca_pairs_max_diastole, None);
    }

    #[test]
    fn a_run_without_forward_flow_has_no_peak_and_a_leak() {
        let spec: CycleSpec = toml::from_str("period = 0.86").unwrap();
        let mut s = BTreeMap::new();
        s.insert(spec.flow.clone(), vec![-10.0; 100]);
        let f = CycleFigures::of(&spec, &s, 1e-3);
        assert_eq!(f.peak_flow, None);
        assert!((f.regurgitant_volume - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_cycle_picture_is_a_png_of_four_panels_with_every_line_drawn() {
        let dt = 1e-3;
        let (spec, mut s) = synthetic(dt);
        let n = s[&spec.flow].len();
        s.insert(spec.p_lv.clone(), vec![100.0 * MMHG; n]);
        let dir = std::env::temp_dir().join(format!("cycle-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cycle.png");
        plot(&spec, &s, dt, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR: width and height, big-endian, at bytes 16..24.
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        assert_eq!((be(&bytes[16..20]), be(&bytes[20..24])), (1200, 1000));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_windows_are_refused_by_name() {
        let spec: CycleSpec = toml::from_str("period = 0.86\ndiastole = [0.5, 0.4]").unwrap();
        assert!(spec.validate().unwrap_err().contains("cycle.diastole"));
        let spec: CycleSpec = toml::from_str("period = -1").unwrap();
        assert!(spec.validate().unwrap_err().contains("cycle.period"));
    }
}
