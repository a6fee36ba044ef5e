//! The f32 state both real-time paths step: positions, velocities, inverse masses,
//! environment and colliders, copied once from a [`MassSpringSystem`], and the
//! per-particle passes over it.

use glam::{DVec3, Vec3A};
use rayon::prelude::*;

use super::PARTICLES_PER_TASK;

/// Particles per group of the contact broad phase ([`StateF32::resolve_contacts`]).
const CONTACT_GROUP: usize = 32;
use crate::error::{Error, Result};
use crate::sim::contact::Collider;
use crate::sim::model::spring;
use crate::sim::system::{Energy, MassSpringSystem};

/// Gravity, drag and wind in f32.
#[derive(Clone, Copy, Debug)]
pub(super) struct EnvironmentF32 {
    pub(super) gravity: Vec3A,
    pub(super) drag: f32,
    pub(super) wind: Vec3A,
}

/// The f32 state shared by both paths, copied from a [`MassSpringSystem`].
#[derive(Clone, Debug)]
pub(super) struct StateF32 {
    pub(super) pos: Vec<Vec3A>,
    pub(super) vel: Vec<Vec3A>,
    pub(super) inv_mass: Vec<f32>,
    pub(super) env: EnvironmentF32,
    pub(super) colliders: Vec<Collider>,
}

/// `value` as f32, or an error naming `what` when it does not fit (overflows to
/// infinity or is not finite).
pub(super) fn to_f32(what: &'static str, index: usize, value: f64) -> Result<f32> {
    let v = value as f32;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::invalid_parameter(
            what,
            format!("entry {index} ({value}) is not representable as a finite f32"),
        ))
    }
}

fn vec_to_f32(what: &'static str, index: usize, v: DVec3) -> Result<Vec3A> {
    Ok(Vec3A::new(
        to_f32(what, index, v.x)?,
        to_f32(what, index, v.y)?,
        to_f32(what, index, v.z)?,
    ))
}

impl StateF32 {
    pub(super) fn from_system(system: &MassSpringSystem) -> Result<Self> {
        if !system.handles().is_empty() {
            return Err(Error::invalid_parameter(
                "handles",
                format!(
                    "the f32 real-time paths do not drive animated handles ({} present); pin the particles instead or use the f64 MassSpringSimulation",
                    system.handles().len()
                ),
            ));
        }
        let p = &system.particles;
        let pos = (p.pos.iter().enumerate())
            .map(|(i, &x)| vec_to_f32("particle positions", i, x))
            .collect::<Result<Vec<_>>>()?;
        let vel = (p.vel.iter().enumerate())
            .map(|(i, &v)| vec_to_f32("particle velocities", i, v))
            .collect::<Result<Vec<_>>>()?;
        let inv_mass = (p.inv_mass.iter().enumerate())
            .map(|(i, &w)| to_f32("inverse masses", i, w))
            .collect::<Result<Vec<_>>>()?;
        let e = system.environment;
        Ok(StateF32 {
            pos,
            vel,
            inv_mass,
            env: EnvironmentF32 {
                gravity: vec_to_f32("gravity", 0, e.gravity)?,
                drag: to_f32("drag", 0, e.drag)?,
                wind: vec_to_f32("wind", 0, e.wind)?,
            },
            colliders: system.colliders.clone(),
        })
    }

    pub(super) fn is_finite(&self) -> bool {
        self.pos.iter().all(|x| x.is_finite()) && self.vel.iter().all(|v| v.is_finite())
    }

    /// Resolves every free particle against every collider, in f64 (the one contact
    /// model, [`Collider::resolve`] through [`crate::sim::contact::resolve_all`]); a
    /// particle not in contact is left bit for bit.
    ///
    /// A broad phase first: the particles go in groups of [`CONTACT_GROUP`], and a group
    /// is tested only against the colliders whose bounds reach the group's bounds (every
    /// plane; all colliders when there are more than 64), so a cloth beside a body of
    /// capsules pays for the few capsules near each part of it.
    pub(super) fn resolve_contacts(&mut self) {
        if self.colliders.is_empty() {
            return;
        }
        let colliders = &self.colliders;
        if colliders.len() > 64 {
            for_each_particle(
                &mut self.pos,
                &mut self.vel,
                &self.inv_mass,
                |_, x, v, w| resolve_particle_contacts(colliders, x, v, w),
            );
            return;
        }
        for_each_block(
            &mut self.pos,
            &mut self.vel,
            &self.inv_mass,
            |_, xs, vs, ws| {
                for ((xs, vs), ws) in xs
                    .chunks_mut(CONTACT_GROUP)
                    .zip(vs.chunks_mut(CONTACT_GROUP))
                    .zip(ws.chunks(CONTACT_GROUP))
                {
                    let (mut lo, mut hi) =
                        (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
                    for (x, &w) in xs.iter().zip(ws) {
                        if w > 0.0 {
                            lo = lo.min(*x);
                            hi = hi.max(*x);
                        }
                    }
                    if lo.x > hi.x {
                        continue; // all pinned
                    }
                    let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
                    let mut near = 0u64;
                    for (k, c) in colliders.iter().enumerate() {
                        let reaches = c
                            .bounds()
                            .is_none_or(|(a, b)| a.cmple(hi).all() && b.cmpge(lo).all());
                        if reaches {
                            near |= 1 << k;
                        }
                    }
                    if near == 0 {
                        continue;
                    }
                    for ((x, v), &w) in xs.iter_mut().zip(vs.iter_mut()).zip(ws) {
                        if w == 0.0 {
                            continue;
                        }
                        let (mut xd, mut vd) = (x.as_dvec3(), v.as_dvec3());
                        if crate::sim::contact::resolve_near(colliders, near, &mut xd, &mut vd) {
                            *x = xd.as_vec3a();
                            *v = vd.as_vec3a();
                        }
                    }
                }
            },
        );
    }

    /// Energy in f64 of the f32 state, with the elastic part from `springs` `(i, j, L, k)`.
    pub(super) fn energy(&self, springs: impl Iterator<Item = (usize, usize, f64, f64)>) -> Energy {
        let g = self.env.gravity.as_dvec3();
        let (mut kinetic, mut gravity) = (0.0, 0.0);
        for i in 0..self.pos.len() {
            let w = self.inv_mass[i] as f64;
            if w > 0.0 {
                kinetic += 0.5 * self.vel[i].as_dvec3().length_squared() / w;
                gravity -= g.dot(self.pos[i].as_dvec3()) / w;
            }
        }
        let elastic: f64 = springs
            .map(|(i, j, rest, k)| {
                let length = self.pos[i].as_dvec3().distance(self.pos[j].as_dvec3());
                spring::energy(length, rest, k)
            })
            .sum();
        Energy {
            kinetic,
            potential: gravity + elastic,
            total: kinetic + gravity + elastic,
        }
    }
}

/// Resolves one particle against every collider, in f64 (see
/// [`StateF32::resolve_contacts`]); pinned particles (`w = 0`) and particles not in
/// contact are left bit for bit.
#[inline]
pub(super) fn resolve_particle_contacts(
    colliders: &[Collider],
    x: &mut Vec3A,
    v: &mut Vec3A,
    w: f32,
) {
    if w == 0.0 || colliders.is_empty() {
        return;
    }
    let (mut xd, mut vd) = (x.as_dvec3(), v.as_dvec3());
    if crate::sim::contact::resolve_all(colliders, &mut xd, &mut vd) {
        *x = xd.as_vec3a();
        *v = vd.as_vec3a();
    }
}

/// `update(i, &mut pos[i], &mut vel[i], inv_mass[i])` for every particle, in parallel
/// blocks of [`PARTICLES_PER_TASK`] for large systems.
pub(super) fn for_each_particle(
    pos: &mut [Vec3A],
    vel: &mut [Vec3A],
    inv_mass: &[f32],
    update: impl Fn(usize, &mut Vec3A, &mut Vec3A, f32) + Sync,
) {
    for_each_block(pos, vel, inv_mass, |c, xs, vs, ws| {
        let first = c * PARTICLES_PER_TASK;
        for (k, ((x, v), &w)) in xs.iter_mut().zip(vs.iter_mut()).zip(ws).enumerate() {
            update(first + k, x, v, w);
        }
    });
}

/// `update(c, block c of pos, of vel, of inv_mass)` for the blocks of
/// [`PARTICLES_PER_TASK`] particles, in parallel when there are two or more.
pub(super) fn for_each_block(
    pos: &mut [Vec3A],
    vel: &mut [Vec3A],
    inv_mass: &[f32],
    update: impl Fn(usize, &mut [Vec3A], &mut [Vec3A], &[f32]) + Sync,
) {
    if pos.len() >= 2 * PARTICLES_PER_TASK {
        pos.par_chunks_mut(PARTICLES_PER_TASK)
            .zip(vel.par_chunks_mut(PARTICLES_PER_TASK))
            .zip(inv_mass.par_chunks(PARTICLES_PER_TASK))
            .enumerate()
            .for_each(|(c, ((xs, vs), ws))| update(c, xs, vs, ws));
    } else {
        pos.chunks_mut(PARTICLES_PER_TASK)
            .zip(vel.chunks_mut(PARTICLES_PER_TASK))
            .zip(inv_mass.chunks(PARTICLES_PER_TASK))
            .enumerate()
            .for_each(|(c, ((xs, vs), ws))| update(c, xs, vs, ws));
    }
}
