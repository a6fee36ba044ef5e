//! Particle state in structure-of-arrays form.
//!
//! A mass-spring system's state is four parallel arrays, one entry per particle:
//! positions `pos`, the positions at the start of the last step `prev_pos`, velocities
//! `vel` and inverse masses `inv_mass`. An inverse mass of zero means the particle is
//! pinned: no force moves it, only a [`Handle`](super::Handle) (or the caller) does.
//! The arrays map one to one onto GPU storage buffers.

use glam::DVec3;

use crate::error::{Error, Result};

/// Positions, previous positions, velocities and inverse masses of a particle set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// Positions (m).
    pub pos: Vec<DVec3>,
    /// Positions at the start of the last step (m); Verlet-style schemes and XPBD read it.
    pub prev_pos: Vec<DVec3>,
    /// Velocities (m/s).
    pub vel: Vec<DVec3>,
    /// Inverse masses (1/kg); 0 = pinned.
    pub inv_mass: Vec<f64>,
}

impl Particles {
    /// Particles at rest at `positions`, each of mass `mass` (kg).
    ///
    /// Errors: a mass that is not positive and finite (`mass`), a non-finite position.
    pub fn new(positions: Vec<DVec3>, mass: f64) -> Result<Self> {
        if !(mass.is_finite() && mass > 0.0) {
            return Err(Error::invalid_parameter(
                "mass",
                format!("must be positive and finite, got {mass}"),
            ));
        }
        let mut particles = Self::with_masses(positions, &[])?;
        particles.inv_mass.fill(1.0 / mass);
        Ok(particles)
    }

    /// Particles at rest at `positions` with per-particle masses (kg); an empty `masses`
    /// means unit masses.
    ///
    /// Errors: a mass that is not positive and finite (`masses`), a length mismatch, a
    /// non-finite position.
    pub fn with_masses(positions: Vec<DVec3>, masses: &[f64]) -> Result<Self> {
        let n = positions.len();
        if !masses.is_empty() && masses.len() != n {
            return Err(Error::DimensionMismatch {
                what: "masses",
                expected: n,
                got: masses.len(),
            });
        }
        if let Some(index) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "particle positions",
                index,
            });
        }
        let mut inv_mass = vec![1.0; n];
        for (i, &m) in masses.iter().enumerate() {
            if !(m.is_finite() && m > 0.0) {
                return Err(Error::invalid_parameter(
                    "masses",
                    format!("particle {i}: mass must be positive and finite, got {m}"),
                ));
            }
            inv_mass[i] = 1.0 / m;
        }
        Ok(Particles {
            prev_pos: positions.clone(),
            pos: positions,
            vel: vec![DVec3::ZERO; n],
            inv_mass,
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Pins particle `i` (inverse mass 0, velocity 0).
    ///
    /// Errors: [`Error::ParticleIndex`] when `i` is out of range.
    pub fn pin(&mut self, i: usize) -> Result<()> {
        self.check_index("pin", i)?;
        self.inv_mass[i] = 0.0;
        self.vel[i] = DVec3::ZERO;
        Ok(())
    }

    /// Whether particle `i` is pinned.
    pub fn is_pinned(&self, i: usize) -> bool {
        self.inv_mass.get(i).is_some_and(|&w| w == 0.0)
    }

    /// Mass of particle `i` (kg); infinite for a pinned particle.
    pub fn mass(&self, i: usize) -> f64 {
        1.0 / self.inv_mass[i]
    }

    /// Checks that `i` names a particle.
    pub fn check_index(&self, what: &str, i: usize) -> Result<()> {
        if i >= self.len() {
            return Err(Error::ParticleIndex {
                what: what.to_string(),
                index: i,
                count: self.len(),
            });
        }
        Ok(())
    }

    /// Whether every position and velocity is finite.
    pub fn is_finite(&self) -> bool {
        self.pos.iter().all(|p| p.is_finite()) && self.vel.iter().all(|v| v.is_finite())
    }
}
