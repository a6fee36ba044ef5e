//! Real-time f32 stepping of spring cloth: symplectic Euler springs ([`ExplicitClothF32`])
//! and XPBD distance constraints ([`XpbdF32`]), the way game engines and Warp run cloth.
//!
//! Both are built from a [`MassSpringSystem`] (its f64 state, springs, environment and
//! colliders are copied once) and step their own f32 state: positions, velocities and
//! inverse masses each in one contiguous array, the springs or constraints packed as an
//! array of structs (both ends, rest length, stiffness or compliance, damping and, for
//! XPBD, the end inverse masses) so a sweep streams one array and gathers only positions.
//! Half the bytes of the f64 state and twice the SIMD width; the f64 integrators of
//! [`super::MassSpringSimulation`] remain the reference the tests compare against.
//!
//! Positions and velocities are `Vec3A` (four f32 lanes, 16 bytes: one SSE register on
//! x86-64, and the stride of a WGSL `array<vec3<f32>>`), so every vector operation of the
//! kernels is one SIMD instruction. What makes the kernels fast is first what they do
//! not do: no intermediate per-spring buffer, no second pass over an incidence list, no
//! dependency chain through memory (see below). On x86-64 CPUs with AVX2 (detected at
//! run time) both also work on eight springs or constraints at once: their end rows are
//! loaded and transposed into eight-lane registers, the lengths, square roots and
//! divisions run on the eight lanes, and the results go back as rows. The portable
//! one-at-a-time loops do the same operations in the same order: both evaluate the one
//! definition of each model in [`super::model`], instantiated on `Vec3A` and on eight
//! AVX2 lanes, and the tests check that both paths give the same bits.
//!
//! The code is split by kernel: `state` (the f32 state and per-particle passes both
//! paths share), `explicit` ([`ExplicitClothF32`]), `xpbd` ([`XpbdF32`]) and `lanes` (the
//! AVX2 row transposes and eight-lane types).
//!
//! A step of either runs its substeps (or sweeps) in one lock-step job on rayon's
//! threads, the phases (forces, update; or colour after colour) separated by a
//! spinning barrier rather than a fork-join each. The job's threads are capped by the
//! work: one per particle block for the explicit path, and for XPBD one per
//! `CONSTRAINTS_PER_TASK` constraints of the largest colour, so a small system or a
//! short colour does not wake the whole pool. The threads write through the safe
//! partitions of the crate's `parallel` module: contiguous parts for the explicit
//! path's force runs, positions and velocities, and a validated colouring for the XPBD
//! sweeps, whose constraints write particles that are disjoint only by colour.
//!
//! # Explicit springs (symplectic Euler)
//!
//! With `x_ij = x_i - x_j`, `l = |x_ij|`, `v_ij = v_i - v_j`, the force of spring `s` on
//! its end `i` is ([`super::model::spring::force`], as for [`super::Springs`])
//!
//! ```text
//! F_i = -(k (l - L) + c (v_ij . x_ij) / l) x_ij / l,      F_j = -F_i,
//! ```
//!
//! and a substep of `h` is `v += h (g + w (F_springs - drag (v - wind)))`, `x += h v`
//! for free particles (`w` the inverse mass), `x += h v` for pinned ones. The springs
//! are stored with their lower end first and sorted by it, and cut into runs by blocks of
//! particles: run `r` holds the springs whose lower end lies in block `r`. A run keeps the
//! force on the current lower end in a register while consecutive springs share it (six
//! springs a particle on a grid cloth), scatters `-F` into the upper ends, and writes into
//! its own force buffer, which covers only the particles it touches (its block and a halo
//! of a few rows after it), so runs need no atomics and run in parallel. The particle
//! update then sums, per particle, its block's buffer and the halos of the runs before.
//!
//! # XPBD distance constraints
//!
//! Macklin, Muller and Chentanez 2016 ("XPBD: position-based simulation of compliant
//! constrained dynamics", equations 18 and 26), exactly as [`super::xpbd`] (both
//! evaluate [`super::model::distance::project`]): per
//! constraint `C = |p_i - p_j| - L`, compliance `alpha = 1/k`, `alpha~ = alpha / h^2`,
//! `gamma = alpha c / h`, `n = (p_i - p_j) / |p_i - p_j|`,
//!
//! ```text
//! dlambda = (-C - alpha~ lambda - gamma n.((p_i - x_i) - (p_j - x_j)))
//!           / ((1 + gamma)(w_i + w_j) + alpha~)
//! lambda += dlambda,  p_i += w_i dlambda n,  p_j -= w_j dlambda n,
//! ```
//!
//! after the prediction `v += h (g - w drag (v - wind))`, `p = x + h v`, and followed by
//! `v = (p - x) / h`, `x = p`. The constraints are swept in the colour order of
//! [`super::xpbd::Xpbd`] (the same Gauss-Seidel order as the f64 path; constraints that
//! join two pinned particles or have zero stiffness are dropped, they never move
//! anything); a colour's constraints share no particle, so large colours are split
//! between the threads, and the constraints of a colour are stored in blocks of eight,
//! field by field.
//!
//! # What the f32 paths do and refuse
//!
//! Pins (inverse mass 0), gravity, drag, wind and every [`Collider`] (plane, sphere,
//! capsule; resolved after every substep, in f64 through [`Collider::resolve`]) are
//! handled as in the f64 integrators. Animated handles are refused
//! ([`Error::InvalidParameter`] naming `handles`): their targets are closures owned by
//! the system. Blow-up is detected only as a non-finite state ([`Error::Unstable`]), not
//! by the energy test of [`super::MassSpringSimulation`], which would cost a pass over the springs
//! every step; [`ExplicitClothF32::energy`] computes the energy on request.

#![allow(unsafe_code)]

#[cfg(doc)]
use super::{Collider, MassSpringSystem};
#[cfg(doc)]
use crate::error::Error;

mod explicit;
#[cfg(target_arch = "x86_64")]
mod lanes;
mod state;
mod xpbd;

pub use explicit::ExplicitClothF32;
pub use xpbd::XpbdF32;

/// Particles per block: the unit of the parallel per-particle passes and of the explicit
/// path's spring runs. Systems with fewer than two blocks run serially.
const PARTICLES_PER_TASK: usize = 2048;

/// Springs or constraints per eight-lane group (and per XPBD constraint block): the
/// eight f32 lanes of an AVX2 register.
const LANES: usize = 8;

#[cfg(test)]
mod tests {
    use glam::{DVec3, Vec3A};

    use super::*;
    use crate::error::Error;
    use crate::sim::test_cloth::hanging;
    use crate::sim::{
        Collider, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
        MassSpringSystem, Shape,
    };

    pub(super) fn max_deviation(a: &[Vec3A], b: &[DVec3]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x.as_dvec3() - *y).length())
            .fold(0.0, f64::max)
    }

    /// Relative tolerance of the f32 paths against the f64 ones. f32 rounds each position
    /// update to about 6e-8 of the cloth's 1 m extent; over the few thousand substeps of
    /// these runs, rounding errors that add up as a random walk (and are damped, not
    /// amplified, by a hanging cloth's dissipation) stay near 1e-5 m, so 1e-4 of the
    /// extent bounds the rounding of a correct f32 path with margin, while any error in
    /// the formulas (a missing term, a wrong sign or factor) moves the cloth by
    /// centimetres.
    pub(super) const RELATIVE: f64 = 1e-4;

    pub(super) fn settings(dt: f64, substeps: usize, iterations: usize) -> MassSpringStepOptions {
        MassSpringStepOptions {
            dt,
            substeps,
            iterations,
            ..Default::default()
        }
    }

    /// A cloth dropped on a sphere above a ground plane: both f32 paths follow their f64
    /// references to rounding in free fall (and symplectic Euler to a few substeps of
    /// travel through contact and friction), the cloth reaches the sphere, and no free
    /// particle is ever inside a collider by more than rounding.
    #[test]
    fn contact_with_a_sphere_and_the_ground_matches_f64() {
        let mut cloth = hanging(10);
        for w in cloth.particles.inv_mass.iter_mut() {
            *w = 100.0;
        }
        let sphere = Collider::new(Shape::Sphere {
            center: DVec3::new(0.5, -0.9, -0.3),
            radius: 0.3,
        })
        .unwrap();
        let ground = Collider::new(Shape::Plane {
            point: DVec3::new(0.0, -1.4, 0.0),
            normal: DVec3::Y,
        })
        .unwrap();
        cloth.colliders = vec![sphere, ground];
        // Lay the cloth flat above the sphere so it falls onto it.
        for p in cloth.particles.pos.iter_mut() {
            *p = DVec3::new(p.x, -0.4, p.y);
        }
        let check = |pos: &[Vec3A]| {
            for x in pos {
                for c in [sphere, ground] {
                    let (phi, _) = c.signed_distance(x.as_dvec3());
                    assert!(phi > -1e-5, "particle {x} is {phi} m inside a collider");
                }
            }
        };
        for integrator in [
            MassSpringIntegrator::SymplecticEuler,
            MassSpringIntegrator::Xpbd,
        ] {
            let s = if integrator == MassSpringIntegrator::Xpbd {
                settings(1.0 / 60.0, 10, 2)
            } else {
                settings(0.004, 20, 1)
            };
            let mut copy = clone_system(&cloth);
            copy.colliders = cloth.colliders.clone();
            let mut reference = MassSpringSimulation::new(copy, integrator, s).unwrap();
            let (mut explicit, mut xpbd) = if integrator == MassSpringIntegrator::Xpbd {
                (None, Some(XpbdF32::new(&cloth, s).unwrap()))
            } else {
                (Some(ExplicitClothF32::new(&cloth, s).unwrap()), None)
            };
            let mut touched = false;
            let mut worst: f64 = 0.0;
            // 0.6 s: the cloth falls 0.2 m onto the sphere and drapes over it.
            let steps = (0.6 / s.dt).round() as usize;
            for _ in 0..steps {
                reference.step().unwrap();
                let pos = if let Some(e) = explicit.as_mut() {
                    e.step().unwrap();
                    e.positions().to_vec()
                } else {
                    let x = xpbd.as_mut().unwrap();
                    x.step().unwrap();
                    x.positions().to_vec()
                };
                check(&pos);
                let dev = max_deviation(&pos, &reference.system.particles.pos);
                if reference.time() < 0.15 {
                    // Free fall, well before contact: rounding only.
                    assert!(
                        dev <= RELATIVE,
                        "{}: in free fall {dev:e} m",
                        integrator.name()
                    );
                }
                worst = worst.max(dev);
                touched |= pos
                    .iter()
                    .any(|x| sphere.signed_distance(x.as_dvec3()).0 < 1e-3);
            }
            assert!(
                touched,
                "{}: the cloth never reached the sphere",
                integrator.name()
            );
            // Contact is a discrete event: where rounding puts a particle just inside
            // the sphere in one path and just outside in the other, the two paths
            // resolve it a substep apart, and friction then holds the particles where
            // they touched. Symplectic Euler's paths then differ by up to a few substeps
            // of travel at the impact speed (fall height 0.2 m), not by rounding. XPBD's
            // velocity `(p - x) / h` amplifies the f32 rounding of positions by
            // `|x| / (|v| h)` (about 100 here) before contact already, and the draping
            // that follows is too sensitive for a pointwise comparison: for it only the
            // contact invariants above are checked.
            let impact_speed = (2.0 * 9.81 * 0.2f64).sqrt();
            let bound = 5.0 * impact_speed * s.h();
            println!(
                "{}: largest deviation through contact {worst:e} m (bound for symplectic Euler {bound:e})",
                integrator.name()
            );
            if integrator == MassSpringIntegrator::SymplecticEuler {
                assert!(
                    worst <= bound,
                    "{}: differs by {worst:e} m",
                    integrator.name()
                );
            }
        }
    }

    /// A copy of a system without handles (the test systems have none).
    fn clone_system(s: &MassSpringSystem) -> MassSpringSystem {
        let mut copy = MassSpringSystem::new(s.particles.clone(), s.springs.clone()).unwrap();
        copy.environment = s.environment;
        copy
    }

    /// What the f32 paths refuse: handles, values beyond f32, bad settings.
    #[test]
    fn refuses_handles_and_values_beyond_f32() {
        let mut cloth = hanging(4);
        cloth
            .add_handle(5, crate::sim::HandleTarget::Fixed(DVec3::ZERO))
            .unwrap();
        let s = settings(0.01, 1, 1);
        for err in [
            ExplicitClothF32::new(&cloth, s).unwrap_err(),
            XpbdF32::new(&cloth, s).unwrap_err(),
        ] {
            assert!(matches!(
                err,
                Error::InvalidParameter {
                    name: "handles",
                    ..
                }
            ));
        }
        let mut cloth = hanging(4);
        cloth.springs.stiffness[3] = 1e300;
        let err = ExplicitClothF32::new(&cloth, s).unwrap_err();
        assert!(matches!(
            err,
            Error::InvalidParameter {
                name: "stiffness",
                ..
            }
        ));
        let bad = MassSpringStepOptions { dt: -1.0, ..s };
        assert!(matches!(
            XpbdF32::new(&hanging(4), bad).unwrap_err(),
            Error::InvalidParameter { name: "dt", .. }
        ));
    }
}
