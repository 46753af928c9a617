//! A linear mass–spring chain split across two participants (kind `spring-chain`): the
//! verification of generalized-α synchronization through the coupler.
//!
//! Masses m₀ … m_{N−1} from left to right; spring kᵢ joins mass i−1 and mass i (k₀ joins m₀ to
//! the left wall; k_N, if given, joins m_{N−1} to the right wall). The left participant owns
//! masses 0 … s−1 and reads the interface force f on its last mass; the right participant owns
//! masses s … N−1 and the interface spring k_s, reads the left's last displacement x_L and
//! writes f = k_s (x_s − x_L). Both exchange their data at n+αf, so at convergence of the
//! coupling iterations the split chain is the monolithic generalized-α solution of the whole
//! chain, which [`Chain::exact`] gives in closed form (modal superposition).

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use protocol::message::{Configure, FieldDecl, Quantity, StepInfo};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};
use serde::{Deserialize, Serialize};

use crate::genalpha::LinearGenAlpha;
use crate::{one_input_one_output, parse};

/// Which part of the chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Masses 0 … s−1.
    Left,
    /// Masses s … N−1.
    Right,
}

/// The whole chain and the part this participant owns.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Chain {
    /// The part this participant owns.
    pub side: Side,
    /// Masses, left to right.
    pub masses: Vec<f64>,
    /// Springs: N (right end free) or N+1 (right end on a wall).
    pub springs: Vec<f64>,
    /// Number of masses of the left part, 1 ≤ s < N.
    pub split: usize,
    /// Initial displacements of all masses.
    pub x0: Vec<f64>,
    /// Initial velocities of all masses.
    pub v0: Vec<f64>,
}

impl Chain {
    /// Validates the description.
    ///
    /// # Errors
    /// A message naming the parameter.
    pub fn check(&self) -> Result<(), String> {
        let n = self.masses.len();
        if n < 2 {
            return Err("masses: need at least 2".into());
        }
        if self.springs.len() != n && self.springs.len() != n + 1 {
            return Err(format!(
                "springs: {} given, need {n} or {}",
                self.springs.len(),
                n + 1
            ));
        }
        if self.split == 0 || self.split >= n {
            return Err(format!("split = {}: need 1 ≤ split < {n}", self.split));
        }
        if self.x0.len() != n || self.v0.len() != n {
            return Err(format!("x0 and v0: need {n} values each"));
        }
        if let Some(m) = self.masses.iter().find(|m| !(**m > 0.0 && m.is_finite())) {
            return Err(format!("masses: {m} is not positive"));
        }
        if let Some(k) = self.springs.iter().find(|k| !(**k > 0.0 && k.is_finite())) {
            return Err(format!("springs: {k} is not positive"));
        }
        Ok(())
    }

    /// Mass and stiffness matrices of masses `range` (springs inside it, the left wall spring,
    /// the right wall spring, and, for the right part, the interface spring on its first mass).
    pub fn matrices(&self, range: std::ops::Range<usize>) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = self.masses.len();
        let len = range.len();
        let m = DMatrix::from_diagonal(&DVector::from_iterator(
            len,
            range.clone().map(|i| self.masses[i]),
        ));
        let mut k = DMatrix::zeros(len, len);
        for (local, i) in range.clone().enumerate() {
            // Spring i joins i−1 and i; spring i+1 joins i and i+1.
            k[(local, local)] += self.springs[i];
            if i + 1 < n || self.springs.len() == n + 1 {
                k[(local, local)] += self.springs[i + 1];
            }
            if local + 1 < len {
                k[(local, local + 1)] -= self.springs[i + 1];
                k[(local + 1, local)] -= self.springs[i + 1];
            }
        }
        // The left part's last mass sees spring s only through the exchanged force.
        if range.end < n {
            k[(len - 1, len - 1)] -= self.springs[range.end];
        }
        (m, k)
    }

    /// The exact displacements of the whole chain at time t (modal superposition).
    pub fn exact(&self, t: f64) -> DVector<f64> {
        let n = self.masses.len();
        let (m, k) = self.matrices(0..n);
        let s = DMatrix::from_diagonal(&m.diagonal().map(|x| 1.0 / x.sqrt()));
        let eig = SymmetricEigen::new(&s * k * &s);
        let y0 = m
            .diagonal()
            .map(f64::sqrt)
            .component_mul(&DVector::from_column_slice(&self.x0));
        let w0 = m
            .diagonal()
            .map(f64::sqrt)
            .component_mul(&DVector::from_column_slice(&self.v0));
        let mut y = DVector::zeros(n);
        for j in 0..n {
            let w = eig.eigenvalues[j].sqrt();
            let phi = eig.eigenvectors.column(j);
            let (a, b) = (phi.dot(&y0), phi.dot(&w0) / w);
            y += phi * (a * (w * t).cos() + b * (w * t).sin());
        }
        s * y
    }

    /// Angular eigenfrequencies of the whole chain, ascending, and the mode shapes (columns, as
    /// displacements).
    pub fn modes(&self) -> (Vec<f64>, DMatrix<f64>) {
        let n = self.masses.len();
        let (m, k) = self.matrices(0..n);
        let s = DMatrix::from_diagonal(&m.diagonal().map(|x| 1.0 / x.sqrt()));
        let eig = SymmetricEigen::new(&s * k * &s);
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|a, b| eig.eigenvalues[*a].total_cmp(&eig.eigenvalues[*b]));
        let w = idx.iter().map(|&j| eig.eigenvalues[j].sqrt()).collect();
        let shapes = DMatrix::from_fn(n, n, |r, c| (&s * eig.eigenvectors.column(idx[c]))[r]);
        (w, shapes)
    }
}

/// One part of the chain, as a participant.
pub struct ChainPart {
    chain: Chain,
    range: std::ops::Range<usize>,
    sys: LinearGenAlpha,
    /// Right part: the left neighbour's displacement at tₙ (for the interface spring's energy).
    x_left: f64,
    x_left_trial: f64,
}

impl ChainPart {
    /// From the participant's parameters.
    ///
    /// # Errors
    /// Bad parameters.
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let chain: Chain = parse(&cfg.params_toml)?;
        chain.check()?;
        let n = chain.masses.len();
        let s = chain.split;
        let range = match chain.side {
            Side::Left => 0..s,
            Side::Right => s..n,
        };
        let (m, k) = chain.matrices(range.clone());
        let d0 = DVector::from_iterator(range.len(), range.clone().map(|i| chain.x0[i]));
        let v0 = DVector::from_iterator(range.len(), range.clone().map(|i| chain.v0[i]));
        // Force of the interface spring at t = 0, known from the whole chain's initial state.
        let f_int = chain.springs[s] * (chain.x0[s] - chain.x0[s - 1]);
        let mut f0 = DVector::zeros(range.len());
        match chain.side {
            Side::Left => f0[range.len() - 1] = f_int,
            Side::Right => f0[0] = chain.springs[s] * chain.x0[s - 1],
        }
        let c = DMatrix::zeros(range.len(), range.len());
        let sys = LinearGenAlpha::new(m, c, k, d0, v0, &f0);
        let x_left = chain.x0[s - 1];
        Ok(Self {
            chain,
            range,
            sys,
            x_left,
            x_left_trial: x_left,
        })
    }

    fn interface_force(&self, x_left: f64, x_first: f64) -> f64 {
        self.chain.springs[self.chain.split] * (x_first - x_left)
    }
}

impl Subsolver for ChainPart {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        one_input_one_output(cfg, 1, 1)
    }
    fn initial_outputs(&mut self, out: &mut Outputs<'_, '_>) -> SolverResult<()> {
        let s = &self.sys.state;
        out.at(0)[0] = match self.chain.side {
            Side::Left => s.d[s.d.len() - 1],
            Side::Right => self.interface_force(self.x_left, s.d[0]),
        };
        Ok(())
    }
    fn solve(
        &mut self,
        st: &StepInfo,
        _: u32,
        i: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let input = i.at(0)[0];
        let len = self.range.len();
        let mut f = DVector::zeros(len);
        match self.chain.side {
            Side::Left => f[len - 1] = input,
            Side::Right => f[0] = self.chain.springs[self.chain.split] * input,
        }
        self.sys.solve(st.dt, &st.alpha, &f);
        let d = self.sys.d_alpha(&st.alpha);
        o.at(0)[0] = match self.chain.side {
            Side::Left => d[len - 1],
            Side::Right => {
                // x_L at n+1 from its value at n+αf: x_L¹ = (x_L^α − (1−αf) x_L⁰)/αf.
                let af = st.alpha.alpha_f;
                self.x_left_trial = (input - (1.0 - af) * self.x_left) / af;
                self.interface_force(input, d[0])
            }
        };
        Ok(())
    }
    fn accept(&mut self, _: &StepInfo) -> SolverResult<Vec<Quantity>> {
        self.sys.accept();
        let mut energy = self.sys.energy();
        if self.chain.side == Side::Right {
            self.x_left = self.x_left_trial;
            let k = self.chain.springs[self.chain.split];
            // The stiffness matrix holds ½ k x_s² of the interface spring; replace it by ½ k (x_s − x_L)².
            let xs = self.sys.state.d[0];
            energy += 0.5 * k * ((xs - self.x_left).powi(2) - xs * xs);
        }
        let mut q = vec![Quantity {
            name: "energy".into(),
            value: energy,
        }];
        for (local, i) in self.range.clone().enumerate() {
            q.push(Quantity {
                name: format!("x{i}"),
                value: self.sys.state.d[local],
            });
            q.push(Quantity {
                name: format!("v{i}"),
                value: self.sys.state.v[local],
            });
        }
        Ok(q)
    }
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        let mut v = self.sys.to_flat();
        v.push(self.x_left);
        Ok(crate::flat_bytes(&[&v]))
    }
    fn read_checkpoint(&mut self, bytes: &[u8]) -> SolverResult<()> {
        let mut v = crate::flat_parts(bytes, 1, 3 * self.range.len() + 1)?.remove(0);
        self.x_left = v.pop().unwrap();
        self.x_left_trial = self.x_left;
        self.sys.from_flat(&v)?;
        Ok(())
    }
}
