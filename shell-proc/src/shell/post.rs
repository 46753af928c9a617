//! Post-processing: von Mises stress, lumped and quadrature-point values, normals and
//! positions at the quadrature points.

use super::*;

impl Shell {
    /// Von Mises of the midsurface Cauchy stress at each quadrature point, dyn/cm²: with the
    /// midsurface S^αβ (ξ₃ = 0), σ = S^αβ a_α ⊗ a_β / J in the tangent plane (J = 1 for the
    /// incompressible models, the area ratio for St. Venant–Kirchhoff), then
    /// √(σ₁² − σ₁σ₂ + σ₂²) of its principal values.
    ///
    /// # Errors
    /// A degenerate point.
    pub fn von_mises(&self, u: &[f64]) -> Result<Vec<f64>, ShellError> {
        let mut out = vec![0.0; self.qps.len()];
        for el in &self.elements {
            for q in el.qps.clone() {
                let qp = &self.qps[q];
                let mut qv = [[0.0; 3]; 5];
                for (a, &n) in el.nodes.iter().enumerate() {
                    for r in 0..5 {
                        for c in 0..3 {
                            qv[r][c] += qp.basis[r + 1][a] * (self.x0[n][c] + u[3 * n + c]);
                        }
                    }
                }
                let (st, _, len) = crate::kinematics::strains(&qp.reference, &qv);
                let (_, sv, _) = self.section.material.evaluate(
                    &qp.reference.metric,
                    &qp.reference.metric_inv,
                    &[st[0], st[1], st[2]],
                )?;
                let j = if self.section.material.is_incompressible() {
                    1.0
                } else {
                    len / qp.reference.area
                };
                // σ in the orthonormal tangent basis (e₁ = a₁/|a₁|, e₂ ⊥ in the plane).
                let (a1, a2) = (qv[0], qv[1]);
                let l1 = (a1[0] * a1[0] + a1[1] * a1[1] + a1[2] * a1[2]).sqrt();
                let e1 = a1.map(|x| x / l1);
                let nrm = cross(&a1, &a2).map(|x| x / len);
                let e2 = cross(&nrm, &e1);
                let comp = |a: &V3, e: &V3| a[0] * e[0] + a[1] * e[1] + a[2] * e[2];
                let g = [
                    [comp(&a1, &e1), comp(&a1, &e2)],
                    [comp(&a2, &e1), comp(&a2, &e2)],
                ];
                let sm = [[sv[0], sv[2]], [sv[2], sv[1]]];
                let mut sig = [[0.0; 2]; 2];
                for i in 0..2 {
                    for k in 0..2 {
                        for a in 0..2 {
                            for b in 0..2 {
                                sig[i][k] += sm[a][b] * g[a][i] * g[b][k] / j;
                            }
                        }
                    }
                }
                let (m, d) = (
                    0.5 * (sig[0][0] + sig[1][1]),
                    (0.25 * (sig[0][0] - sig[1][1]).powi(2) + sig[0][1] * sig[0][1]).sqrt(),
                );
                let (s1, s2) = (m + d, m - d);
                out[q] = (s1 * s1 - s1 * s2 + s2 * s2).sqrt();
            }
        }
        Ok(out)
    }

    /// Quadrature-point values lumped onto the control points: c_A = Σ_q R_A w_q f_q / Σ_q R_A w_q.
    pub fn lump(&self, f: &[f64]) -> Vec<f64> {
        let mut num = vec![0.0; self.num_nodes];
        let mut den = vec![0.0; self.num_nodes];
        for el in &self.elements {
            for q in el.qps.clone() {
                let w = self.qps[q].w * self.qps[q].reference.area;
                for (a, &n) in el.nodes.iter().enumerate() {
                    let r = self.qps[q].basis[0][a] * w;
                    num[n] += r * f[q];
                    den[n] += r;
                }
            }
        }
        num.iter()
            .zip(&den)
            .map(|(a, b)| if *b != 0.0 { a / b } else { 0.0 })
            .collect()
    }

    /// A node-space field (3 per control point) at the quadrature points.
    pub fn quadrature_values(&self, f: &[f64]) -> Vec<V3> {
        let mut x = vec![[0.0; 3]; self.qps.len()];
        for el in &self.elements {
            for q in el.qps.clone() {
                for (a, &n) in el.nodes.iter().enumerate() {
                    let r = self.qps[q].basis[0][a];
                    for c in 0..3 {
                        x[q][c] += r * f[3 * n + c];
                    }
                }
            }
        }
        x
    }

    /// Current unit normals a₁ × a₂/|a₁ × a₂| and area weights |a₁ × a₂| dξ¹dξ² at the
    /// quadrature points.
    pub fn quadrature_normals(&self, u: &[f64]) -> (Vec<V3>, Vec<f64>) {
        let mut normals = vec![[0.0; 3]; self.qps.len()];
        let mut weights = vec![0.0; self.qps.len()];
        for el in &self.elements {
            for q in el.qps.clone() {
                let (mut a1, mut a2) = ([0.0; 3], [0.0; 3]);
                for (a, &n) in el.nodes.iter().enumerate() {
                    let (ru, rv) = (self.qps[q].basis[1][a], self.qps[q].basis[2][a]);
                    for c in 0..3 {
                        let x = self.x0[n][c] + u[3 * n + c];
                        a1[c] += ru * x;
                        a2[c] += rv * x;
                    }
                }
                let at = cross(&a1, &a2);
                let len = (at[0] * at[0] + at[1] * at[1] + at[2] * at[2]).sqrt();
                normals[q] = at.map(|x| x / len);
                weights[q] = len * self.qps[q].w;
            }
        }
        (normals, weights)
    }

    /// Current positions of the quadrature points.
    pub fn quadrature_positions(&self, u: &[f64]) -> Vec<V3> {
        let mut x = self.qp_ref.clone();
        for el in &self.elements {
            for q in el.qps.clone() {
                for (a, &n) in el.nodes.iter().enumerate() {
                    let r = self.qps[q].basis[0][a];
                    for c in 0..3 {
                        x[q][c] += r * u[3 * n + c];
                    }
                }
            }
        }
        x
    }
}
