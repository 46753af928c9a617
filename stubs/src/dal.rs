//! Two masses tied by the dynamic augmented Lagrangian (kind `dal-mass`): the verification of
//! the multiplier update, in the form the fluid and the leaflets use it.
//!
//! Each participant is a mass on a spring, m ẍ + k x = F. The "fluid" side (velocity u_f) and
//! the "structure" side (u_s) are tied by the velocity constraint u_f = u_s, enforced by the
//! penalty β (u_f − u_s) and the multiplier λ that the coupler holds:
//! F_f = −(β (u_f − u_s) + λ), F_s = +(β (u_f − u_s) + λ), everything at n+αf, λ = λⁿ fixed
//! during the step and updated by the coupler afterwards (paper eq. 17–18). The exact solution
//! of the constrained problem is one oscillator of mass m_f + m_s and stiffness k_f + k_s, and λ
//! tends to the constraint force on the structure, m_s ẍ + k_s x.
//!
//! Expected rates, with β = C m/Δt (the point analogue of β_NOR = C_NOR ρ h/Δt) and r = 0:
//! the update gives (u_f − u_s)ⁿ⁺ᵅᶠ = (λⁿ⁺¹ − λⁿ)/β ≈ Δt λ̇/β = Δt² λ̇/(C m), so the velocity
//! mismatch is second order; λ is held at λⁿ through step n+1 and so lags the constraint force
//! by one step, which makes the multiplier error first order. `valsalva verify dal-masses`
//! measures 1.00 and 2.00 over four halvings. (The error analysis of Yu, Kamensky, Hsu, Lu,
//! Bazilevs & Hughes, M3AS 2018, could not be read here to compare its stated rates with
//! these; the asserted rates are the ones derived above and measured.)

use nalgebra::{DMatrix, DVector};
use protocol::message::{Configure, FieldDecl, Quantity, StepInfo};
use protocol::{Inputs, Outputs, SolverResult, Subsolver};
use serde::{Deserialize, Serialize};

use crate::genalpha::LinearGenAlpha;
use crate::parse;

/// Which side of the constraint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Plays the fluid: the constraint force is −(β Δu + λ).
    Fluid,
    /// Plays the structure: the constraint force is +(β Δu + λ).
    Structure,
}

/// Parameters of one mass.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DalMass {
    /// The side.
    pub role: Role,
    /// Mass.
    pub mass: f64,
    /// Spring stiffness to the ground.
    pub stiffness: f64,
    /// Initial displacement.
    #[serde(default)]
    pub x0: f64,
    /// Initial velocity (both sides start with the same).
    #[serde(default)]
    pub v0: f64,
}

/// The participant.
pub struct DalPart {
    p: DalMass,
    beta: f64,
    sys: LinearGenAlpha,
    /// Position of the multiplier among the inputs, and of the other side's velocity.
    lambda_input: usize,
    velocity_input: usize,
}

impl DalPart {
    /// From the participant's parameters; it must read the multiplier field.
    ///
    /// # Errors
    /// Bad parameters, or no multiplier configured for this participant.
    pub fn new(cfg: &Configure) -> SolverResult<Self> {
        let p: DalMass = parse(&cfg.params_toml)?;
        if !(p.mass > 0.0 && p.stiffness >= 0.0) {
            return Err("mass must be positive and stiffness non-negative".into());
        }
        let mult = cfg
            .multiplier
            .as_ref()
            .ok_or("kind `dal-mass` needs the [multiplier] section and the multiplier field among its inputs")?;
        if cfg.inputs.len() != 2 || cfg.outputs.len() != 1 {
            return Err(format!(
                "kind `dal-mass` reads 2 fields (the other velocity and `{}`) and writes 1 (its velocity); the case gives {} and {}",
                mult.field,
                cfg.inputs.len(),
                cfg.outputs.len()
            )
            .into());
        }
        let lambda_input = cfg
            .inputs
            .iter()
            .position(|n| n == &mult.field)
            .ok_or_else(|| {
                format!(
                    "the multiplier field `{}` is not among the inputs",
                    mult.field
                )
            })?;
        // The constraint force at t = 0 is taken as zero (start with equal velocities and no
        // multiplier); the penalty acts as damping on the own velocity.
        let c = DMatrix::from_element(1, 1, mult.beta);
        let sys = LinearGenAlpha::new(
            DMatrix::from_element(1, 1, p.mass),
            c,
            DMatrix::from_element(1, 1, p.stiffness),
            DVector::from_element(1, p.x0),
            DVector::from_element(1, p.v0),
            &DVector::from_element(1, mult.beta * p.v0),
        );
        Ok(Self {
            beta: mult.beta,
            p,
            sys,
            lambda_input,
            velocity_input: 1 - lambda_input,
        })
    }
}

impl Subsolver for DalPart {
    fn initialize(&mut self, cfg: &Configure) -> SolverResult<Vec<FieldDecl>> {
        Ok(cfg
            .inputs
            .iter()
            .chain(&cfg.outputs)
            .map(|n| FieldDecl {
                name: n.clone(),
                len: Some(1),
                follows: None,
            })
            .collect())
    }
    fn initial_outputs(&mut self, out: &mut Outputs<'_, '_>) -> SolverResult<()> {
        out.at(0)[0] = self.sys.state.v[0];
        Ok(())
    }
    fn solve(
        &mut self,
        st: &StepInfo,
        _: u32,
        i: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let lambda = i.at(self.lambda_input)[0];
        let other = i.at(self.velocity_input)[0];
        // Fluid: F = −β (u − u_s) − λ = −β u + (β u_s − λ); structure: F = −β u + (β u_f + λ).
        let f = match self.p.role {
            Role::Fluid => self.beta * other - lambda,
            Role::Structure => self.beta * other + lambda,
        };
        self.sys
            .solve(st.dt, &st.alpha, &DVector::from_element(1, f));
        o.at(0)[0] = self.sys.v_alpha(&st.alpha)[0];
        Ok(())
    }
    fn accept(&mut self, _: &StepInfo) -> SolverResult<Vec<Quantity>> {
        self.sys.accept();
        let s = &self.sys.state;
        Ok(vec![
            Quantity {
                name: "x".into(),
                value: s.d[0],
            },
            Quantity {
                name: "v".into(),
                value: s.v[0],
            },
            Quantity {
                name: "energy".into(),
                value: 0.5 * self.p.mass * s.v[0] * s.v[0]
                    + 0.5 * self.p.stiffness * s.d[0] * s.d[0],
            },
        ])
    }
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        Ok(crate::flat_bytes(&[&self.sys.to_flat()]))
    }
    fn read_checkpoint(&mut self, bytes: &[u8]) -> SolverResult<()> {
        let v = crate::flat_parts(bytes, 1, 3)?.remove(0);
        self.sys.from_flat(&v)?;
        Ok(())
    }
}
