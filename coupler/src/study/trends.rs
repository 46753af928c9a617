//! The trend checks of a grid study: how EOA and CA move with each parameter, against the
//! signs a study file expects (the paper's §3.4: x1 up, EOA and CA down; x2 up, CA down
//! strongly and EOA up slightly; x3 up, CA up and EOA down).
//!
//! ```toml
//! [trends]
//! eoa = ["down", "up", "down"]     # the sign of EOA's change with x1, x2, x3
//! ca = ["down", "down", "up"]
//! best_eoa = [[0.05, 0.1, 0.5], [0.05, 0.1, 0.8]]   # designs expected among the widest…
//! best_of = 9                      # …the `best_of` largest EOAs
//! ```
//!
//! Each (figure, parameter) is checked by Spearman's rank correlation ρ of the figure with the
//! parameter over the designs evaluated (ties given their mean rank): the trend holds when ρ
//! has the expected sign. Beside it, every pair of neighbouring designs (one grid step apart
//! in that parameter, the others equal) where the figure moves against the sign is listed:
//! where on the grid the trend fails, and whether it moves by more than the noise of the two
//! figures: quasi-steady, a figure's spread over the steps its median is taken of (the range
//! of their middle half, [`crate::cycle::spread_last`]). A pair against by no more than the
//! mean of the two designs' spreads (in cm²) is within the noise: it does not contradict the
//! trend, and a trend whose every pair against is within it is named not resolved at this
//! resolution rather than contradicted. The result is `DIR/trends.json`, also printed.

use serde::{Deserialize, Serialize};

use super::results::DesignResult;

/// An expected direction.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Sign {
    /// The figure grows with the parameter.
    Up,
    /// The figure falls as the parameter grows.
    Down,
}

/// `[trends]` of a study file.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrendSpec {
    /// EOA's expected sign with x1, x2, x3.
    pub eoa: Option<[Sign; 3]>,
    /// CA's expected sign with x1, x2, x3.
    pub ca: Option<[Sign; 3]>,
    /// Designs expected among the widest.
    #[serde(default)]
    pub best_eoa: Vec<[f64; 3]>,
    /// How many of the widest they must be among.
    pub best_of: Option<usize>,
}

impl TrendSpec {
    /// Checks the table against the study's designs: `Err((entry, what is wrong))`.
    pub fn check(&self, designs: &[[f64; 3]]) -> Result<(), (String, String)> {
        for (i, d) in self.best_eoa.iter().enumerate() {
            if !designs.contains(d) {
                return Err((
                    format!("trends.best_eoa[{i}]"),
                    format!("{d:?} is not a design of the study"),
                ));
            }
        }
        if self.best_of == Some(0) {
            return Err(("trends.best_of".into(), "must be at least 1".into()));
        }
        Ok(())
    }
}

/// A pair of neighbouring designs where a figure moves against its expected sign.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct Against {
    /// The design with the smaller parameter.
    pub from: usize,
    /// The design one grid step up.
    pub to: usize,
    /// The figure at `from` and at `to`.
    pub values: [f64; 2],
    /// Whether it moves by more than the mean of the two designs' spreads of the figure, in
    /// cm² (unknown, `None`, where either has no spread: cycle mode).
    #[serde(default)]
    pub beyond_spread: Option<bool>,
}

impl Against {
    /// Whether this pair contradicts the trend: it moves against it by more than its spread
    /// (or its spread is unknown).
    pub fn contradicts(&self) -> bool {
        self.beyond_spread != Some(false)
    }
}

/// One (figure, parameter) check.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct Trend {
    /// "eoa" or "ca".
    pub figure: String,
    /// "x1", "x2" or "x3".
    pub parameter: String,
    /// The expected sign.
    pub expected: Sign,
    /// Spearman's ρ.
    pub rho: f64,
    /// Whether ρ has the expected sign.
    pub holds: bool,
    /// Neighbouring pairs compared.
    pub pairs: usize,
    /// Those that move against the sign.
    pub against: Vec<Against>,
}

/// The best-EOA check.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct BestEoa {
    /// Each expected design, its EOA and its place (1: the widest) among the designs.
    pub designs: Vec<([f64; 3], Option<f64>, Option<usize>)>,
    /// The places allowed.
    pub best_of: usize,
    /// Whether all are within them.
    pub holds: bool,
}

/// `trends.json`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
pub struct TrendReport {
    /// Designs with both figures.
    pub designs: usize,
    /// The (figure, parameter) checks.
    pub trends: Vec<Trend>,
    /// The best-EOA check.
    pub best_eoa: Option<BestEoa>,
}

/// Ranks of `v` (1-based), ties given their mean rank.
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && v[order[j + 1]] == v[order[i]] {
            j += 1;
        }
        for &k in &order[i..=j] {
            r[k] = (i + j) as f64 / 2.0 + 1.0;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation of `a` and `b` (the Pearson correlation of their ranks); NaN
/// when either is constant or there are fewer than two points.
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

/// Checks `spec` on the results `rows` (any order; those without both figures left out) of
/// a study whose designs are `designs` (their values are the grid's levels: neighbours are
/// one level apart, whether or not the designs between were evaluated).
pub fn check(spec: &TrendSpec, rows: &[DesignResult], designs: &[[f64; 3]]) -> TrendReport {
    let ok: Vec<&DesignResult> = rows
        .iter()
        .filter(|r| {
            r.status == "ok"
                && r.eoa.is_some_and(f64::is_finite)
                && r.ca.is_some_and(f64::is_finite)
        })
        .collect();
    let x = |r: &DesignResult| [r.x1, r.x2, r.x3];
    let mut report = TrendReport {
        designs: ok.len(),
        ..Default::default()
    };
    type Figure = fn(&DesignResult) -> f64;
    type Spread = fn(&DesignResult) -> Option<f64>;
    let figures: [(&str, Option<[Sign; 3]>, Figure, Spread); 2] = [
        (
            "eoa",
            spec.eoa,
            |r| r.eoa.unwrap_or(f64::NAN),
            |r| r.eoa_spread,
        ),
        ("ca", spec.ca, |r| r.ca.unwrap_or(f64::NAN), |r| r.ca_spread),
    ];
    for (name, signs, value, spread) in figures {
        let Some(signs) = signs else { continue };
        for (k, expected) in signs.into_iter().enumerate() {
            let p: Vec<f64> = ok.iter().map(|r| x(r)[k]).collect();
            let f: Vec<f64> = ok.iter().map(|r| value(r)).collect();
            let rho = spearman(&p, &f);
            // The grid's levels of parameter k; neighbours: one level apart, the rest equal.
            let mut levels: Vec<f64> = designs.iter().map(|d| d[k]).collect();
            levels.sort_by(f64::total_cmp);
            levels.dedup();
            let mut pairs = 0;
            let mut against = Vec::new();
            for a in &ok {
                let Some(l) = levels.iter().position(|&v| v == x(a)[k]) else {
                    continue;
                };
                let Some(&up) = levels.get(l + 1) else {
                    continue;
                };
                let next = ok.iter().find(|b| {
                    (0..3).all(|j| {
                        if j == k {
                            x(b)[j] == up
                        } else {
                            x(b)[j] == x(a)[j]
                        }
                    })
                });
                if let Some(b) = next {
                    pairs += 1;
                    let (fa, fb) = (value(a), value(b));
                    let wrong = match expected {
                        Sign::Up => fb < fa,
                        Sign::Down => fb > fa,
                    };
                    if wrong {
                        let noise = spread(a)
                            .zip(spread(b))
                            .map(|(sa, sb)| 0.5 * (sa * fa.abs() + sb * fb.abs()));
                        against.push(Against {
                            from: a.id,
                            to: b.id,
                            values: [fa, fb],
                            beyond_spread: noise.map(|n| (fb - fa).abs() > n),
                        });
                    }
                }
            }
            report.trends.push(Trend {
                figure: name.into(),
                parameter: format!("x{}", k + 1),
                expected,
                rho,
                holds: match expected {
                    Sign::Up => rho > 0.0,
                    Sign::Down => rho < 0.0,
                },
                pairs,
                against,
            });
        }
    }
    if !spec.best_eoa.is_empty() {
        let best_of = spec.best_of.unwrap_or(spec.best_eoa.len());
        let mut eoa: Vec<f64> = ok.iter().map(|r| r.eoa.unwrap_or(f64::NAN)).collect();
        eoa.sort_by(|a, b| b.total_cmp(a));
        let designs: Vec<([f64; 3], Option<f64>, Option<usize>)> = spec
            .best_eoa
            .iter()
            .map(|&d| {
                let e = ok.iter().find(|r| x(r) == d).and_then(|r| r.eoa);
                (d, e, e.map(|e| eoa.iter().filter(|&&v| v > e).count() + 1))
            })
            .collect();
        let holds = designs
            .iter()
            .all(|(_, _, p)| p.is_some_and(|p| p <= best_of));
        report.best_eoa = Some(BestEoa {
            designs,
            best_of,
            holds,
        });
    }
    report
}

/// The report as lines of text, a row per check, misses marked.
pub fn lines(r: &TrendReport) -> Vec<String> {
    let mut out = Vec::new();
    for t in &r.trends {
        let sign = match t.expected {
            Sign::Up => "up",
            Sign::Down => "down",
        };
        // (ρ is NaN where the designs evaluated so far share one value of the parameter.)
        let contradicting = t.against.iter().filter(|a| a.contradicts()).count();
        let status = if t.rho.is_nan() {
            format!("undetermined, one value of {} among them", t.parameter)
        } else if t.holds {
            "holds".into()
        } else if contradicting == 0 {
            "FAILS, not resolved (no pair moves against it beyond its designs' spread)".into()
        } else {
            "FAILS".into()
        };
        let within = t.against.len() - contradicting;
        out.push(format!(
            "{} with {}: expected {sign}, Spearman ρ = {:+.2} over {} designs: {status}; {} of {} neighbouring pairs against{}{}",
            t.figure.to_uppercase(),
            t.parameter,
            t.rho,
            r.designs,
            t.against.len(),
            t.pairs,
            if within > 0 {
                format!(", {within} of them within their spread")
            } else {
                String::new()
            },
            if t.against.is_empty() {
                String::new()
            } else {
                format!(
                    " ({})",
                    t.against
                        .iter()
                        .map(|a| format!(
                            "{}→{}: {:.3}→{:.3}{}",
                            a.from,
                            a.to,
                            a.values[0],
                            a.values[1],
                            if a.contradicts() { "" } else { " within" }
                        ))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        ));
    }
    if let Some(b) = &r.best_eoa {
        out.push(format!(
            "widest designs: {} among the {} largest EOAs: {}",
            b.designs
                .iter()
                .map(|(d, e, p)| format!(
                    "({}, {}, {}) EOA {} place {}",
                    d[0],
                    d[1],
                    d[2],
                    e.map_or("-".into(), |e| format!("{e:.3}")),
                    p.map_or("-".into(), |p| p.to_string())
                ))
                .collect::<Vec<_>>()
                .join("; "),
            b.best_of,
            if b.holds {
                "holds"
            } else if b.designs.iter().any(|(_, e, _)| e.is_none()) {
                "FAILS so far (not all of them evaluated)"
            } else {
                "FAILS"
            }
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Spearman's ρ: +1 for any increasing relation, −1 for a decreasing one, ties averaged
    /// (the textbook example: ranks of (1, 2, 2, 3) are (1, 2.5, 2.5, 4)), and the value
    /// of a worked example, ρ = 1 − 6 Σd²/(n(n² − 1)) for distinct ranks.
    #[test]
    fn spearman_is_the_correlation_of_ranks() {
        assert_eq!(ranks(&[1.0, 2.0, 2.0, 3.0]), [1.0, 2.5, 2.5, 4.0]);
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert!((spearman(&x, &[1.0, 8.0, 27.0, 64.0, 125.0]) - 1.0).abs() < 1e-15);
        assert!((spearman(&x, &[5.0, 3.0, 2.0, 1.0, 0.5]) + 1.0).abs() < 1e-15);
        // d = (0, −2, 1, 1, 0): Σd² = 6, ρ = 1 − 36/120 = 0.7.
        assert!((spearman(&x, &[1.0, 4.0, 2.0, 3.0, 5.0]) - 0.7).abs() < 1e-15);
    }

    fn result(id: usize, x: [f64; 3], eoa: f64, ca: f64) -> DesignResult {
        DesignResult {
            status: "ok".into(),
            eoa: Some(eoa),
            ca: Some(ca),
            ..DesignResult::new(&super::super::space::DesignPoint { id, x })
        }
    }

    /// On a 2 × 2 × 2 grid where EOA falls with x1 everywhere but one pair, and CA rises with
    /// x3: the trends hold, the one pair against is named, an expected sign that is wrong
    /// fails, and the best-EOA places are counted.
    #[test]
    fn trends_are_checked_by_sign_and_the_pairs_against_are_named() {
        let mut rows = Vec::new();
        let mut id = 0;
        for x1 in [0.05, 0.25] {
            for x2 in [0.1, 0.3] {
                for x3 in [0.5, 0.8] {
                    let mut eoa = 4.0 - 2.0 * x1 + 0.1 * x2 - 0.3 * x3;
                    if (x2, x3) == (0.3, 0.8) && x1 == 0.25 {
                        eoa += 1.0; // against the x1 trend at one pair
                    }
                    rows.push(result(id, [x1, x2, x3], eoa, 1.0 + x3 - x2));
                    id += 1;
                }
            }
        }
        let spec = TrendSpec {
            eoa: Some([Sign::Down, Sign::Up, Sign::Down]),
            ca: Some([Sign::Up, Sign::Down, Sign::Up]),
            best_eoa: vec![[0.05, 0.1, 0.5], [0.05, 0.3, 0.5]],
            best_of: Some(3),
        };
        let designs: Vec<[f64; 3]> = rows.iter().map(|r| [r.x1, r.x2, r.x3]).collect();
        let r = check(&spec, &rows, &designs);
        assert_eq!(r.designs, 8);
        let t = |f: &str, p: &str| {
            r.trends
                .iter()
                .find(|t| t.figure == f && t.parameter == p)
                .unwrap()
        };
        let x1 = t("eoa", "x1");
        assert!(x1.holds && x1.rho < 0.0 && x1.pairs == 4, "{x1:?}");
        assert_eq!(x1.against.len(), 1);
        assert_eq!((x1.against[0].from, x1.against[0].to), (3, 7));
        assert!(t("ca", "x3").holds && t("ca", "x3").against.is_empty());
        // CA does not depend on x1: ρ = 0, not "up".
        assert!(!t("ca", "x1").holds && t("ca", "x1").rho.abs() < 1e-12);
        let b = r.best_eoa.as_ref().unwrap();
        assert!(b.holds, "{b:?}");
        assert_eq!((b.designs[0].2, b.designs[1].2), (Some(3), Some(2)));
        assert!(
            lines(&r)
                .iter()
                .any(|l| l.contains("FAILS") && l.starts_with("CA with x1"))
        );
        // The first two designs alone (x1 = 0.05, x2 = 0.1): x1 and x2 undetermined, not
        // failed; the best-EOA design (0.05, 0.3, 0.5) not yet evaluated.
        let r = check(&spec, &rows[..2], &designs);
        let l = lines(&r);
        assert!(l[0].starts_with("EOA with x1") && l[0].contains("undetermined, one value of x1"));
        assert!(
            l[2].starts_with("EOA with x3") && l[2].contains(": holds;"),
            "{}",
            l[2]
        );
        assert!(
            l[6].ends_with("FAILS so far (not all of them evaluated)"),
            "{}",
            l[6]
        );
    }

    /// A pair against the trend by less than its designs' spreads is within the noise: on
    /// the study's first figures (designs (0.05, 0.1, 0.5), (0.05, 0.1, 0.8), (0.05, 0.1, 1.1)
    /// and (0.05, 0.3, 0.5): EOA and its spread), x2's one pair moves by 0.074 cm² against a
    /// noise of ½(0.048 · 2.596 + 0.060 · 2.522) = 0.138 (not resolved), x3's 0.8 → 1.1 by
    /// 0.293 against ½(0.043 · 2.442 + 0.084 · 2.736) = 0.167 (contradicted).
    #[test]
    fn a_pair_against_within_its_spread_does_not_contradict() {
        let rows: Vec<DesignResult> = [
            (0, [0.05, 0.1, 0.5], 2.596, 0.048),
            (1, [0.05, 0.1, 0.8], 2.442, 0.043),
            (2, [0.05, 0.1, 1.1], 2.736, 0.084),
            (4, [0.05, 0.3, 0.5], 2.522, 0.060),
        ]
        .into_iter()
        .map(|(id, x, eoa, s)| DesignResult {
            eoa_spread: Some(s),
            ..result(id, x, eoa, 1.0)
        })
        .collect();
        let spec = TrendSpec {
            eoa: Some([Sign::Down, Sign::Up, Sign::Down]),
            ca: None,
            best_eoa: vec![],
            best_of: None,
        };
        let designs: Vec<[f64; 3]> = rows.iter().map(|r| [r.x1, r.x2, r.x3]).collect();
        let r = check(&spec, &rows, &designs);
        let x2 = &r.trends[1];
        assert!(!x2.holds && x2.against.len() == 1, "{x2:?}");
        assert_eq!(x2.against[0].beyond_spread, Some(false));
        assert!(!x2.against[0].contradicts());
        let x3 = &r.trends[2];
        assert!(
            !x3.holds && x3.pairs == 2 && x3.against.len() == 1,
            "{x3:?}"
        );
        assert_eq!((x3.against[0].from, x3.against[0].to), (1, 2));
        assert_eq!(x3.against[0].beyond_spread, Some(true));
        let l = lines(&r);
        assert!(
            l[1].contains("FAILS, not resolved") && l[1].contains("1 of them within their spread"),
            "{}",
            l[1]
        );
        assert!(
            l[2].contains(": FAILS;") && l[2].contains("1→2: 2.442→2.736)"),
            "{}",
            l[2]
        );
        // Without spreads (cycle mode) a pair against contradicts.
        let bare: Vec<DesignResult> = rows
            .iter()
            .map(|r| DesignResult {
                eoa_spread: None,
                ..r.clone()
            })
            .collect();
        let r = check(&spec, &bare, &designs);
        assert_eq!(r.trends[1].against[0].beyond_spread, None);
        assert!(lines(&r)[1].contains(": FAILS;"));
    }
}
