//! The state of a second-order system under generalized-α (Chung–Hulbert), shared by the
//! structural solvers: displacement, velocity and acceleration coefficients, the
//! same-velocity predictor, the Newmark update and the checkpoint encoding.

use serde::{Deserialize, Serialize};

use crate::message::GenAlpha;

/// uₙ, vₙ, aₙ (cm, cm/s, cm/s²), one value per unknown.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Displacement.
    pub u: Vec<f64>,
    /// Velocity.
    pub v: Vec<f64>,
    /// Acceleration.
    pub a: Vec<f64>,
}

impl State {
    /// At rest, undeformed.
    pub fn zeros(n: usize) -> Self {
        Self {
            u: vec![0.0; n],
            v: vec![0.0; n],
            a: vec![0.0; n],
        }
    }

    /// Sets v and a from u by the Newmark relations of `alpha` after a step of `dt` from `prev`.
    pub fn complete_step(&mut self, prev: &State, dt: f64, alpha: GenAlpha) {
        let (a, v) = alpha.newmark(dt, &prev.u, &prev.v, &prev.a, &self.u);
        self.a = a;
        self.v = v;
    }

    /// The checkpoint bytes (bincode).
    pub fn encode(&self) -> Vec<u8> {
        crate::message::encode(self)
    }

    /// A state from checkpoint bytes that must hold `len` unknowns; `what` names the solver in
    /// the error.
    ///
    /// # Errors
    /// Bytes that are not a state, or a state of another size.
    pub fn decode(bytes: &[u8], len: usize, what: &str) -> Result<Self, String> {
        let st: State =
            crate::message::decode(bytes).map_err(|e| format!("{what} checkpoint: {e}"))?;
        if st.u.len() != len || st.v.len() != len || st.a.len() != len {
            return Err(format!(
                "{what} checkpoint of {} values; this {what} has {len}",
                st.u.len()
            ));
        }
        Ok(st)
    }
}

/// The same-velocity predictor (v = vₙ, a = (γ − 1)/γ aₙ, u from the Newmark formula).
pub fn predict(prev: &State, dt: f64, alpha: GenAlpha) -> State {
    let (u, v, a) = alpha.predict(dt, &prev.u, &prev.v, &prev.a);
    State { u, v, a }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Constant acceleration is integrated exactly: predictor then Newmark update of the exact
    /// u(t) = ½ a t² reproduce v and a; the checkpoint round-trips and refuses another size.
    #[test]
    fn constant_acceleration_and_checkpoint_round_trip() {
        let alpha = GenAlpha::from_rho_inf(0.5);
        let (acc, dt) = (3.0, 0.1);
        let prev = State {
            u: vec![0.0],
            v: vec![0.0],
            a: vec![acc],
        };
        let mut next = predict(&prev, dt, alpha);
        next.u = vec![0.5 * acc * dt * dt];
        next.complete_step(&prev, dt, alpha);
        assert!(
            (next.a[0] - acc).abs() < 1e-12 && (next.v[0] - acc * dt).abs() < 1e-12,
            "{next:?}"
        );
        let back = State::decode(&next.encode(), 1, "test").unwrap();
        assert_eq!(back, next);
        assert!(
            State::decode(&next.encode(), 2, "shell")
                .unwrap_err()
                .contains("this shell has 2")
        );
    }
}
