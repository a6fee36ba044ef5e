//! The one system model every integrator steps: particles, springs, external forces,
//! colliders and animated handles.
//!
//! Forces on particle `i` (pinned particles feel none):
//!
//! ```text
//! F_i = m_i g  -  drag (v_i - wind)  +  sum over incident springs
//! ```
//!
//! (linear air drag toward the wind velocity, N s/m). The potential energy is gravity's
//! `-sum m_i g . x_i` over free particles plus the springs' `sum 1/2 k (l - L)^2`; the
//! kinetic energy is `sum 1/2 m_i |v_i|^2` over free particles.

use glam::DVec3;
use rayon::prelude::*;

use super::contact::Collider;
use super::particles::Particles;
use super::springs::Springs;
use crate::error::{Error, Result};

/// External force field: gravity, air drag and wind.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Environment {
    /// Gravitational acceleration (m/s^2). Default `(0, -9.81, 0)`.
    pub gravity: DVec3,
    /// Linear air drag coefficient (N s/m per particle), `F = -drag (v - wind)`. Default 0.
    pub drag: f64,
    /// Wind velocity the drag pulls toward (m/s). Default 0.
    pub wind: DVec3,
}

impl Default for Environment {
    fn default() -> Self {
        Environment {
            gravity: DVec3::new(0.0, -9.81, 0.0),
            drag: 0.0,
            wind: DVec3::ZERO,
        }
    }
}

/// Where an animated handle's pinned particle should be at time `t`.
pub enum HandleTarget {
    /// Stays where it is.
    Fixed(DVec3),
    /// Piecewise-linear through `(time, position)` keys sorted by time; held constant
    /// before the first and after the last.
    Keyframes(Vec<(f64, DVec3)>),
    /// Any function of time.
    Function(Box<dyn Fn(f64) -> DVec3 + Send + Sync>),
}

impl std::fmt::Debug for HandleTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HandleTarget::Fixed(p) => f.debug_tuple("Fixed").field(p).finish(),
            HandleTarget::Keyframes(k) => f.debug_tuple("Keyframes").field(&k.len()).finish(),
            HandleTarget::Function(_) => f.write_str("Function(..)"),
        }
    }
}

impl HandleTarget {
    /// The target position at time `t`.
    pub fn at(&self, t: f64) -> DVec3 {
        match self {
            HandleTarget::Fixed(p) => *p,
            HandleTarget::Function(f) => f(t),
            HandleTarget::Keyframes(keys) => {
                let Some(first) = keys.first() else {
                    return DVec3::ZERO;
                };
                if t <= first.0 {
                    return first.1;
                }
                for w in keys.windows(2) {
                    let ((t0, p0), (t1, p1)) = (w[0], w[1]);
                    if t <= t1 {
                        let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
                        return p0.lerp(p1, s);
                    }
                }
                keys[keys.len() - 1].1
            }
        }
    }
}

/// A moving attachment: a pinned particle whose position follows a target.
#[derive(Debug)]
pub struct Handle {
    /// The particle (pinned when the handle is added).
    pub particle: usize,
    /// Where it goes.
    pub target: HandleTarget,
}

/// Particles, springs, external forces, colliders and handles: the system model shared
/// by all integrators of [`super::MassSpringSimulation`].
#[derive(Debug)]
pub struct MassSpringSystem {
    /// The state.
    pub particles: Particles,
    /// The springs (topology fixed after construction).
    pub springs: Springs,
    /// Gravity, drag and wind.
    pub environment: Environment,
    /// Collision shapes, resolved after every (sub)step.
    pub colliders: Vec<Collider>,
    /// Animated handles, applied at the start of every (sub)step.
    handles: Vec<Handle>,
}

impl MassSpringSystem {
    /// A system of `particles` and `springs` (the springs' incidence must have been built
    /// for this many particles).
    pub fn new(particles: Particles, springs: Springs) -> Result<Self> {
        if springs.particle_count() != particles.len() {
            return Err(Error::DimensionMismatch {
                what: "springs' particle count",
                expected: particles.len(),
                got: springs.particle_count(),
            });
        }
        Ok(MassSpringSystem {
            particles,
            springs,
            environment: Environment::default(),
            colliders: Vec::new(),
            handles: Vec::new(),
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether the system has no particles.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// Pins particle `i` and makes it follow `target`.
    pub fn add_handle(&mut self, particle: usize, target: HandleTarget) -> Result<()> {
        self.particles.pin(particle)?;
        self.handles.push(Handle { particle, target });
        Ok(())
    }

    /// The handles.
    pub fn handles(&self) -> &[Handle] {
        &self.handles
    }

    /// Gives every handle particle the velocity that takes it to its target at `t + h`
    /// over a step of `h`: all integrators then move it to the target exactly (its
    /// inverse mass is zero, so no force changes that velocity).
    pub(crate) fn drive_handles(&mut self, t: f64, h: f64) {
        for handle in &self.handles {
            let p = handle.particle;
            let target = handle.target.at(t + h);
            self.particles.vel[p] = (target - self.particles.pos[p]) / h;
        }
    }

    /// Snaps handle particles to their targets at `t` and zeroes their velocity.
    pub(crate) fn settle_handles(&mut self, t: f64) {
        for handle in &self.handles {
            self.particles.pos[handle.particle] = handle.target.at(t);
            self.particles.vel[handle.particle] = DVec3::ZERO;
        }
    }

    /// The total force on every particle at state `(pos, vel)` (zero on pinned ones),
    /// written into `forces`. Allocation-free.
    pub fn forces(&mut self, pos: &[DVec3], vel: &[DVec3], forces: &mut [DVec3]) {
        compute_forces(
            &mut self.springs,
            &self.environment,
            &self.particles.inv_mass,
            pos,
            vel,
            forces,
        );
    }

    /// Accelerations `M^-1 F` at state `(pos, vel)`, written into `acc`.
    pub fn accelerations(&mut self, pos: &[DVec3], vel: &[DVec3], acc: &mut [DVec3]) {
        self.forces(pos, vel, acc);
        scale_by_inverse_mass(&self.particles.inv_mass, acc);
    }

    /// Accelerations at the current state.
    pub fn current_accelerations(&mut self, acc: &mut [DVec3]) {
        let p = &self.particles;
        compute_forces(
            &mut self.springs,
            &self.environment,
            &p.inv_mass,
            &p.pos,
            &p.vel,
            acc,
        );
        scale_by_inverse_mass(&p.inv_mass, acc);
    }

    /// Accelerations at positions `pos` with the current velocities.
    pub fn accelerations_with_velocity(&mut self, pos: &[DVec3], acc: &mut [DVec3]) {
        let p = &self.particles;
        compute_forces(
            &mut self.springs,
            &self.environment,
            &p.inv_mass,
            pos,
            &p.vel,
            acc,
        );
        scale_by_inverse_mass(&p.inv_mass, acc);
    }

    /// One explicit or symplectic Euler substep of `h`, fused into two parallel passes
    /// (spring forces per spring, then per particle: external force, gathered spring
    /// forces, `a = w F`, and the update), so the state is read and written once.
    pub(crate) fn euler_substep(&mut self, h: f64, symplectic: bool) {
        let p = &mut self.particles;
        self.springs.compute_spring_forces(&p.pos, &p.vel);
        let springs = &self.springs;
        let env = self.environment;
        let update = |i: usize, x: &mut DVec3, v: &mut DVec3, w: f64| {
            if w == 0.0 {
                *x += h * *v;
                return;
            }
            let f = env.gravity / w - env.drag * (*v - env.wind) + springs.gathered(i);
            let a = w * f;
            if symplectic {
                *v += h * a;
                *x += h * *v;
            } else {
                *x += h * *v;
                *v += h * a;
            }
        };
        const PARTICLES_PER_TASK: usize = 4096;
        if p.pos.len() >= 2 * PARTICLES_PER_TASK {
            p.pos
                .par_chunks_mut(PARTICLES_PER_TASK)
                .zip(p.vel.par_chunks_mut(PARTICLES_PER_TASK))
                .zip(p.inv_mass.par_chunks(PARTICLES_PER_TASK))
                .enumerate()
                .for_each(|(c, ((xs, vs), ws))| {
                    let first = c * PARTICLES_PER_TASK;
                    for k in 0..xs.len() {
                        update(first + k, &mut xs[k], &mut vs[k], ws[k]);
                    }
                });
        } else {
            for i in 0..p.pos.len() {
                update(i, &mut p.pos[i], &mut p.vel[i], p.inv_mass[i]);
            }
        }
    }

    /// Kinetic, potential and total energy of the current state.
    pub fn energy(&self) -> Energy {
        self.energy_at(&self.particles.pos, &self.particles.vel)
    }

    /// [`MassSpringSystem::energy`] and [`MassSpringSystem::max_strain`], with one pass
    /// over the springs for both.
    pub fn energy_and_max_strain(&self) -> (Energy, f64) {
        let (pos, vel) = (&self.particles.pos, &self.particles.vel);
        let (elastic, strain) = self.springs.energy_and_max_strain(pos);
        (self.energy_with_elastic(pos, vel, elastic), strain)
    }

    /// [`MassSpringSystem::energy`] of any state with this system's masses.
    pub fn energy_at(&self, pos: &[DVec3], vel: &[DVec3]) -> Energy {
        self.energy_with_elastic(pos, vel, self.springs.energy(pos))
    }

    /// The kinetic and gravitational energy of a state, plus the given elastic energy.
    fn energy_with_elastic(&self, pos: &[DVec3], vel: &[DVec3], elastic: f64) -> Energy {
        let g = self.environment.gravity;
        let mut kinetic = 0.0;
        let mut gravity = 0.0;
        for (i, &w) in self.particles.inv_mass.iter().enumerate() {
            if w > 0.0 {
                kinetic += 0.5 * vel[i].length_squared() / w;
                gravity -= g.dot(pos[i]) / w;
            }
        }
        Energy {
            kinetic,
            potential: gravity + elastic,
            total: kinetic + gravity + elastic,
        }
    }

    /// An estimate of the largest angular frequency of the linearized spring system at
    /// rest length, the Gershgorin bound on the spectrum of `M^-1/2 K M^-1/2` with the
    /// pinned particles removed:
    ///
    /// ```text
    /// omega_max^2 <= max_i  sum_{s incident to i} k_s (w_i + sqrt(w_i w_j))
    /// ```
    ///
    /// (`w` inverse masses; each spring block `k d d^T` has norm `k`). It is an upper
    /// bound, exact for one particle on a spring to a pinned one (`k/m`) and for two free
    /// equal masses (`2k/m`); for a chain or a cloth it overestimates by at most a factor
    /// of about 2 in `omega^2`.
    pub fn omega_max(&self) -> f64 {
        let w = &self.particles.inv_mass;
        let mut best: f64 = 0.0;
        for i in 0..self.len() {
            if w[i] == 0.0 {
                continue;
            }
            let mut row = 0.0;
            for &(s, _) in self.springs.incident(i) {
                let [a, b] = self.springs.ends[s as usize];
                let j = if a as usize == i { b } else { a } as usize;
                row += self.springs.stiffness[s as usize] * (w[i] + (w[i] * w[j]).sqrt());
            }
            best = best.max(row);
        }
        best.sqrt()
    }

    /// The estimated critical time step of explicit and symplectic Euler, `2 / omega_max`
    /// with [`MassSpringSystem::omega_max`] (infinite without springs). Symplectic Euler
    /// on an undamped oscillator is stable exactly for `h < 2 / omega`; since
    /// `omega_max` is an upper bound, the estimate errs on the safe side.
    pub fn critical_time_step(&self) -> f64 {
        let omega = self.omega_max();
        if omega > 0.0 {
            2.0 / omega
        } else {
            f64::INFINITY
        }
    }

    /// Largest `|l - L| / L` over the structural springs.
    pub fn max_strain(&self) -> f64 {
        self.springs.max_strain(&self.particles.pos)
    }

    /// Resolves collisions of every particle against every collider
    /// ([`super::contact::resolve_all`]).
    pub fn resolve_contacts(&mut self) {
        if self.colliders.is_empty() {
            return;
        }
        let p = &mut self.particles;
        for i in 0..p.pos.len() {
            if p.inv_mass[i] == 0.0 {
                continue;
            }
            super::contact::resolve_all(&self.colliders, &mut p.pos[i], &mut p.vel[i]);
        }
    }
}

/// Gravity, drag and spring forces (zero on pinned particles) at `(pos, vel)`.
fn compute_forces(
    springs: &mut Springs,
    env: &Environment,
    inv_mass: &[f64],
    pos: &[DVec3],
    vel: &[DVec3],
    forces: &mut [DVec3],
) {
    for (i, f) in forces.iter_mut().enumerate() {
        let w = inv_mass[i];
        *f = if w > 0.0 {
            env.gravity / w - env.drag * (vel[i] - env.wind)
        } else {
            DVec3::ZERO
        };
    }
    springs.accumulate_forces(pos, vel, forces);
    for (f, &w) in forces.iter_mut().zip(inv_mass) {
        if w == 0.0 {
            *f = DVec3::ZERO;
        }
    }
}

/// `acc *= w` per particle; pinned particles (`w = 0`) get zero.
fn scale_by_inverse_mass(inv_mass: &[f64], acc: &mut [DVec3]) {
    for (a, &w) in acc.iter_mut().zip(inv_mass) {
        *a *= w;
    }
}

/// Kinetic, potential (gravity + springs) and total energy (J).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energy {
    /// `sum 1/2 m |v|^2` over free particles.
    pub kinetic: f64,
    /// Gravity plus spring energy.
    pub potential: f64,
    /// `kinetic + potential`.
    pub total: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframes_interpolate_linearly_and_hold_at_the_ends() {
        let a = DVec3::new(0.0, 0.0, 0.0);
        let b = DVec3::new(2.0, 0.0, 0.0);
        let c = DVec3::new(2.0, 4.0, 0.0);
        let target = HandleTarget::Keyframes(vec![(1.0, a), (2.0, b), (4.0, c)]);
        assert_eq!(target.at(0.0), a);
        assert_eq!(target.at(1.5), DVec3::new(1.0, 0.0, 0.0));
        assert_eq!(target.at(3.0), DVec3::new(2.0, 2.0, 0.0));
        assert_eq!(target.at(9.0), c);
    }
}
