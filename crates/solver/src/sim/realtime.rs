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
//! one-at-a-time loops do the same operations in the same order, and the tests check
//! that both paths give the same bits.
//!
//! A step of either runs its substeps (or sweeps) in one lock-step job on all of
//! rayon's threads, the phases (forces, update; or colour after colour) separated by a
//! spinning barrier rather than a fork-join each.
//!
//! # Explicit springs (symplectic Euler)
//!
//! With `x_ij = x_i - x_j`, `l = |x_ij|`, `v_ij = v_i - v_j`, the force of spring `s` on
//! its end `i` is (see [`super::Springs`])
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
//! constrained dynamics", equations 18 and 26), exactly as [`super::xpbd`]: per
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

use glam::{DVec3, Vec3A};
use rayon::prelude::*;

use super::contact::Collider;
use super::integrators::MassSpringStepOptions;
use super::system::{Energy, MassSpringSystem};
use super::xpbd::Xpbd;
use crate::error::{Error, Result};
use crate::parallel::{SharedSlice, lockstep, share};

/// Particles per block: the unit of the parallel per-particle passes and of the explicit
/// path's spring runs. Systems with fewer than two blocks run serially.
const PARTICLES_PER_TASK: usize = 2048;

/// Constraints per parallel task inside one XPBD colour; smaller colours run serially.
const CONSTRAINTS_PER_TASK: usize = 2048;

/// Gravity, drag and wind in f32.
#[derive(Clone, Copy, Debug)]
struct EnvironmentF32 {
    gravity: Vec3A,
    drag: f32,
    wind: Vec3A,
}

/// The f32 state shared by both paths, copied from a [`MassSpringSystem`].
#[derive(Clone, Debug)]
struct StateF32 {
    pos: Vec<Vec3A>,
    vel: Vec<Vec3A>,
    inv_mass: Vec<f32>,
    env: EnvironmentF32,
    colliders: Vec<Collider>,
}

/// `value` as f32, or an error naming `what` when it does not fit (overflows to
/// infinity or is not finite).
fn to_f32(what: &'static str, index: usize, value: f64) -> Result<f32> {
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
    fn from_system(system: &MassSpringSystem) -> Result<Self> {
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

    fn is_finite(&self) -> bool {
        self.pos.iter().all(|x| x.is_finite()) && self.vel.iter().all(|v| v.is_finite())
    }

    /// Resolves every free particle against every collider, in f64 (the one contact
    /// model, [`Collider::resolve`]); a particle not in contact is left bit for bit.
    fn resolve_contacts(&mut self) {
        if self.colliders.is_empty() {
            return;
        }
        let colliders = &self.colliders;
        for_each_particle(
            &mut self.pos,
            &mut self.vel,
            &self.inv_mass,
            |_, x, v, w| resolve_particle_contacts(colliders, x, v, w),
        );
    }

    /// Energy in f64 of the f32 state, with the elastic part from `springs` `(i, j, L, k)`.
    fn energy(&self, springs: impl Iterator<Item = (usize, usize, f64, f64)>) -> Energy {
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
                let stretch = self.pos[i].as_dvec3().distance(self.pos[j].as_dvec3()) - rest;
                0.5 * k * stretch * stretch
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
fn resolve_particle_contacts(colliders: &[Collider], x: &mut Vec3A, v: &mut Vec3A, w: f32) {
    if w == 0.0 || colliders.is_empty() {
        return;
    }
    let (mut xd, mut vd) = (x.as_dvec3(), v.as_dvec3());
    let mut hit = false;
    for c in colliders {
        hit |= c.resolve(&mut xd, &mut vd);
    }
    if hit {
        *x = xd.as_vec3a();
        *v = vd.as_vec3a();
    }
}

/// `update(i, &mut pos[i], &mut vel[i], inv_mass[i])` for every particle, in parallel
/// blocks of [`PARTICLES_PER_TASK`] for large systems.
fn for_each_particle(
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
fn for_each_block(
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

/// Row-to-lane transposes of the AVX2 kernels: eight `Vec3A` rows (x, y, z, pad) to
/// and from three registers of eight lanes. Inlined into the `avx2` kernels, which is
/// where their intrinsics are compiled.
#[cfg(target_arch = "x86_64")]
mod rows {
    use super::LANES;
    use std::arch::x86_64::*;

    /// Rows `r[0..8]` (x, y, z, pad) as the registers `(x, y, z)` of eight lanes.
    #[inline(always)]
    pub(super) fn transpose_in(r: [__m128; LANES]) -> [__m256; 3] {
        // SAFETY (all intrinsics here): AVX2 is enabled for the enclosing function, and
        // these are register-only operations.
        unsafe {
            let r04 = _mm256_set_m128(r[4], r[0]);
            let r15 = _mm256_set_m128(r[5], r[1]);
            let r26 = _mm256_set_m128(r[6], r[2]);
            let r37 = _mm256_set_m128(r[7], r[3]);
            let xy01 = _mm256_unpacklo_ps(r04, r15); // x0 x1 y0 y1 | x4 x5 y4 y5
            let zw01 = _mm256_unpackhi_ps(r04, r15); // z0 z1 w0 w1 | ...
            let xy23 = _mm256_unpacklo_ps(r26, r37);
            let zw23 = _mm256_unpackhi_ps(r26, r37);
            let x = _mm256_shuffle_ps::<0b01_00_01_00>(xy01, xy23); // x0 x1 x2 x3 | x4..x7
            let y = _mm256_shuffle_ps::<0b11_10_11_10>(xy01, xy23);
            let z = _mm256_shuffle_ps::<0b01_00_01_00>(zw01, zw23);
            [x, y, z]
        }
    }

    /// The inverse of [`transpose_in`] (pad lanes zero).
    #[inline(always)]
    pub(super) fn transpose_out([x, y, z]: [__m256; 3]) -> [__m128; LANES] {
        // SAFETY: as in `transpose_in`.
        unsafe {
            let zero = _mm256_setzero_ps();
            let xy01 = _mm256_unpacklo_ps(x, y); // x0 y0 x1 y1 | x4 y4 x5 y5
            let xy23 = _mm256_unpackhi_ps(x, y); // x2 y2 x3 y3 | x6 y6 x7 y7
            let z01 = _mm256_unpacklo_ps(z, zero); // z0 0 z1 0 | z4 0 z5 0
            let z23 = _mm256_unpackhi_ps(z, zero);
            let r04 = _mm256_shuffle_ps::<0b01_00_01_00>(xy01, z01);
            let r15 = _mm256_shuffle_ps::<0b11_10_11_10>(xy01, z01);
            let r26 = _mm256_shuffle_ps::<0b01_00_01_00>(xy23, z23);
            let r37 = _mm256_shuffle_ps::<0b11_10_11_10>(xy23, z23);
            [
                _mm256_castps256_ps128(r04),
                _mm256_castps256_ps128(r15),
                _mm256_castps256_ps128(r26),
                _mm256_castps256_ps128(r37),
                _mm256_extractf128_ps::<1>(r04),
                _mm256_extractf128_ps::<1>(r15),
                _mm256_extractf128_ps::<1>(r26),
                _mm256_extractf128_ps::<1>(r37),
            ]
        }
    }
}

// ------------------------------------------------------------------------------------
// Explicit springs
// ------------------------------------------------------------------------------------

/// One spring, packed (20 bytes): ends (`i < j`), rest length (m), stiffness (N/m),
/// damping (N s/m).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
struct SpringF32 {
    i: u32,
    j: u32,
    rest: f32,
    k: f32,
    c: f32,
}

/// The springs whose lower end lies in one particle block, and the force buffer they
/// scatter into, which covers the particles `lo..hi` they touch (`lo` is the block's
/// first particle).
#[derive(Clone, Debug)]
struct ForceRun {
    first: usize,
    last: usize,
    lo: usize,
    hi: usize,
    /// The first run whose buffer reaches into this run's block.
    first_overlap: usize,
    force: Vec<Vec3A>,
}

/// Symplectic Euler spring cloth in f32 (see the module documentation).
///
/// ```
/// use sinew_solver::sim::{ClothParams, MassSpringStepOptions, cloth_grid};
/// use sinew_solver::sim::realtime::ExplicitClothF32;
/// let mut cloth = cloth_grid(16, 16, 1.0, 1.0, &ClothParams::default()).unwrap();
/// cloth.particles.pin(0).unwrap();
/// let settings = MassSpringStepOptions { dt: 1.0 / 60.0, substeps: 40, ..Default::default() };
/// let mut fast = ExplicitClothF32::new(&cloth, settings).unwrap();
/// fast.step().unwrap();
/// assert!(fast.velocities()[255].y < 0.0); // falling
/// ```
#[derive(Clone, Debug)]
pub struct ExplicitClothF32 {
    state: StateF32,
    /// The springs sorted by lower end, then one sentinel (in no run).
    springs: Vec<SpringF32>,
    runs: Vec<ForceRun>,
    settings: MassSpringStepOptions,
    time: f64,
    steps: usize,
    dt_critical: f64,
}

impl ExplicitClothF32 {
    /// Copies `system` (state, springs, environment, colliders) into f32 and packs its
    /// springs; `settings.dt` and `settings.substeps` set the step (`iterations` and
    /// `tolerance` are unused).
    ///
    /// Errors: invalid settings (the field is named), animated handles (`handles`),
    /// values that do not fit in f32.
    pub fn new(system: &MassSpringSystem, settings: MassSpringStepOptions) -> Result<Self> {
        settings.validate()?;
        let state = StateF32::from_system(system)?;
        let s = &system.springs;
        let mut springs = Vec::with_capacity(s.len());
        for k in 0..s.len() {
            let [a, b] = s.ends[k];
            springs.push(SpringF32 {
                i: a.min(b),
                j: a.max(b),
                rest: to_f32("rest lengths", k, s.rest[k])?,
                k: to_f32("stiffness", k, s.stiffness[k])?,
                c: to_f32("damping", k, s.damping[k])?,
            });
        }
        springs.sort_by_key(|s| (s.i, s.j));
        let n = state.pos.len();
        let blocks = n.div_ceil(PARTICLES_PER_TASK);
        let mut runs: Vec<ForceRun> = Vec::with_capacity(blocks);
        let mut first = 0;
        for b in 0..blocks {
            let lo = b * PARTICLES_PER_TASK;
            let end = (lo + PARTICLES_PER_TASK).min(n);
            let mut last = first;
            while last < springs.len() && (springs[last].i as usize) < end {
                last += 1;
            }
            let hi = springs[first..last]
                .iter()
                .map(|s| s.j as usize + 1)
                .fold(end, usize::max);
            let first_overlap = runs.iter().position(|r| r.hi > lo).unwrap_or(b);
            runs.push(ForceRun {
                first,
                last,
                lo,
                hi,
                first_overlap,
                force: vec![Vec3A::ZERO; hi - lo],
            });
            first = last;
        }
        // The sentinel after the last spring (in no run) that the AVX2 kernel's row loads
        // may touch; see `spring_forces_avx2`.
        springs.push(SpringF32 {
            i: 0,
            j: 0,
            rest: 0.0,
            k: 0.0,
            c: 0.0,
        });
        Ok(ExplicitClothF32 {
            state,
            springs,
            runs,
            settings,
            time: 0.0,
            steps: 0,
            dt_critical: system.critical_time_step(),
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.state.pos.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.state.pos.is_empty()
    }

    /// Number of springs.
    pub fn spring_count(&self) -> usize {
        self.springs.len() - 1
    }

    /// Positions (m).
    pub fn positions(&self) -> &[Vec3A] {
        &self.state.pos
    }

    /// Velocities (m/s).
    pub fn velocities(&self) -> &[Vec3A] {
        &self.state.vel
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The settings.
    pub fn settings(&self) -> &MassSpringStepOptions {
        &self.settings
    }

    /// Kinetic, potential and total energy of the current state, evaluated in f64 (one
    /// pass over the springs; not done by [`ExplicitClothF32::step`]).
    pub fn energy(&self) -> Energy {
        self.state.energy(
            self.springs[..self.spring_count()]
                .iter()
                .map(|s| (s.i as usize, s.j as usize, s.rest as f64, s.k as f64)),
        )
    }

    /// Advances by `settings.dt` in `settings.substeps` symplectic Euler substeps.
    /// Allocates nothing itself; on more than one thread the step is one
    /// `rayon::broadcast`, which allocates its small per-thread job list.
    ///
    /// Errors: [`Error::Unstable`] when the state is no longer finite (it is left as the
    /// failing step made it).
    pub fn step(&mut self) -> Result<()> {
        let h = self.settings.h();
        if self.runs.len() > 1 && rayon::current_num_threads() >= 2 {
            self.substeps_lockstep(h as f32);
            for _ in 0..self.settings.substeps {
                self.time += h;
            }
        } else {
            for _ in 0..self.settings.substeps {
                self.substep(h as f32);
                self.state.resolve_contacts();
                self.time += h;
            }
        }
        self.steps += 1;
        if !self.state.is_finite() {
            return Err(Error::Unstable {
                integrator: "symplectic-euler-f32",
                step: self.steps,
                time: self.time,
                dt: h,
                dt_critical: self.dt_critical,
                reason: "the state is no longer finite",
            });
        }
        Ok(())
    }

    fn substep(&mut self, h: f32) {
        let springs = &self.springs;
        let (pos, vel) = (&self.state.pos, &self.state.vel);
        let accumulate = |run: &mut ForceRun| run.accumulate(springs, pos, vel);
        if self.runs.len() > 1 {
            self.runs.par_iter_mut().for_each(accumulate);
        } else {
            self.runs.iter_mut().for_each(accumulate);
        }
        let runs = &self.runs;
        let env = self.state.env;
        let s = &mut self.state;
        for_each_block(&mut s.pos, &mut s.vel, &s.inv_mass, |b, xs, vs, ws| {
            update_block(runs, b, xs, vs, ws, &env, h)
        });
    }

    /// All substeps of a step in one [`lockstep`] job: each thread accumulates its share
    /// of the spring runs, waits, updates its share of the particle blocks (and resolves
    /// their contacts), waits; the same arithmetic as [`ExplicitClothF32::substep`]
    /// followed by the contact pass, without a fork-join per pass.
    fn substeps_lockstep(&mut self, h: f32) {
        let substeps = self.settings.substeps;
        let springs = &self.springs[..];
        let env = self.state.env;
        let colliders = &self.state.colliders[..];
        let inv_mass = &self.state.inv_mass[..];
        let n = inv_mass.len();
        let blocks = n.div_ceil(PARTICLES_PER_TASK);
        let runs = SharedSlice::new(&mut self.runs);
        let pos = SharedSlice::new(&mut self.state.pos);
        let vel = SharedSlice::new(&mut self.state.vel);
        lockstep(|thread, threads, barrier| {
            for _ in 0..substeps {
                {
                    // SAFETY: in this phase the positions and velocities are only read,
                    // and each thread writes its own share of the runs.
                    let (pos, vel) = unsafe { (pos.view(), vel.view()) };
                    let mine = share(0..runs.len(), thread, threads);
                    for run in unsafe { runs.part(mine) } {
                        run.accumulate(springs, pos, vel);
                    }
                }
                barrier.wait();
                {
                    // SAFETY: in this phase the runs are only read, and each thread
                    // writes the particles of its own share of the blocks.
                    let runs = unsafe { runs.view() };
                    for b in share(0..blocks, thread, threads) {
                        let range = b * PARTICLES_PER_TASK..((b + 1) * PARTICLES_PER_TASK).min(n);
                        let (xs, vs) =
                            unsafe { (pos.part(range.clone()), vel.part(range.clone())) };
                        let ws = &inv_mass[range];
                        update_block(runs, b, xs, vs, ws, &env, h);
                        for ((x, v), &w) in xs.iter_mut().zip(vs.iter_mut()).zip(ws) {
                            resolve_particle_contacts(colliders, x, v, w);
                        }
                    }
                }
                barrier.wait();
            }
        });
    }
}

impl ForceRun {
    /// Zeroes the buffer and scatters the run's spring forces into it.
    fn accumulate(&mut self, springs: &[SpringF32], pos: &[Vec3A], vel: &[Vec3A]) {
        self.force.fill(Vec3A::ZERO);
        spring_forces(
            &springs[self.first..self.last],
            pos,
            vel,
            self.lo,
            &mut self.force,
        );
    }
}

/// The symplectic Euler update of particle block `b` (`xs`, `vs`, `ws`) from the force
/// buffers of its own run and of the earlier runs that reach into it.
#[inline]
fn update_block(
    runs: &[ForceRun],
    b: usize,
    xs: &mut [Vec3A],
    vs: &mut [Vec3A],
    ws: &[f32],
    env: &EnvironmentF32,
    h: f32,
) {
    let lo = b * PARTICLES_PER_TASK;
    let own = &runs[b];
    let before = &runs[own.first_overlap..b];
    for (k, ((x, v), &w)) in xs.iter_mut().zip(vs.iter_mut()).zip(ws).enumerate() {
        if w == 0.0 {
            *x += h * *v;
            continue;
        }
        let p = lo + k;
        let mut f = own.force[k];
        for run in before {
            if p < run.hi {
                f += run.force[p - run.lo];
            }
        }
        let a = env.gravity + w * (f - env.drag * (*v - env.wind));
        *v += h * a;
        *x += h * *v;
    }
}

/// Scatters the forces of `springs` (sorted by lower end `i`) into `force` (indexed by
/// particle minus `lo`): eight springs at a time in AVX2 when the CPU has it (chosen at
/// run time), else one at a time; both give the same bits. `springs` must be a
/// sub-slice of an [`ExplicitClothF32`]'s springs, which end in a sentinel (see
/// [`spring_forces_avx2`]).
fn spring_forces(
    springs: &[SpringF32],
    pos: &[Vec3A],
    vel: &[Vec3A],
    lo: usize,
    force: &mut [Vec3A],
) {
    #[cfg(target_arch = "x86_64")]
    if crate::rig::simd::available() {
        // SAFETY: the CPU has AVX2 (checked above); the sentinel is the caller's.
        return unsafe { spring_forces_avx2(springs, pos, vel, lo, force) };
    }
    spring_forces_one_at_a_time(springs, pos, vel, lo, force)
}

/// The running sum of the forces on the current lower end: kept in a register until
/// the lower end changes, so consecutive springs do not wait on each other's stores.
struct LowerEnd {
    index: usize,
    force: Vec3A,
}

impl LowerEnd {
    /// The running sum for the first spring of `springs` (none for no springs).
    fn first(springs: &[SpringF32]) -> Option<Self> {
        springs.first().map(|head| LowerEnd {
            index: head.i as usize,
            force: Vec3A::ZERO,
        })
    }

    /// Computes spring `s`'s force from the positions and velocities and adds it.
    #[inline(always)]
    fn add_spring(
        &mut self,
        s: &SpringF32,
        pos: &[Vec3A],
        vel: &[Vec3A],
        lo: usize,
        force: &mut [Vec3A],
    ) {
        let (i, j) = (s.i as usize, s.j as usize);
        let x = pos[i] - pos[j];
        let f = spring_scale(x, vel[i] - vel[j], s.rest, s.k, s.c) * x;
        self.add(s, f, lo, force);
    }

    /// Writes the sum of the last lower end.
    fn finish(self, lo: usize, force: &mut [Vec3A]) {
        force[self.index - lo] += self.force;
    }

    /// Adds `f` (the force of spring `s` on its lower end) and `-f` on its upper end.
    #[inline(always)]
    fn add(&mut self, s: &SpringF32, f: Vec3A, lo: usize, force: &mut [Vec3A]) {
        let i = s.i as usize;
        if i != self.index {
            force[self.index - lo] += self.force;
            self.force = Vec3A::ZERO;
            self.index = i;
        }
        self.force += f;
        force[s.j as usize - lo] -= f;
    }
}

/// [`spring_forces`] one spring at a time.
fn spring_forces_one_at_a_time(
    springs: &[SpringF32],
    pos: &[Vec3A],
    vel: &[Vec3A],
    lo: usize,
    force: &mut [Vec3A],
) {
    let Some(mut end) = LowerEnd::first(springs) else {
        return;
    };
    for s in springs {
        end.add_spring(s, pos, vel, lo, force);
    }
    end.finish(lo, force);
}

/// [`spring_forces`] eight springs at a time: the eight end differences `x_i - x_j`
/// and `v_i - v_j`, and the eight `(L, k, c)`, are loaded as rows and transposed into
/// lanes, the eight force factors computed at once, and the forces scattered one
/// spring at a time as in the portable path.
///
/// # Safety
/// The CPU must support AVX2, and the spring after the last one of `springs` must be
/// readable: a spring's `(L, k, c)` row is one 16-byte load that also reads the next
/// spring's first field (an [`ExplicitClothF32`] ends its springs with a sentinel that no
/// run contains).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn spring_forces_avx2(
    springs: &[SpringF32],
    pos: &[Vec3A],
    vel: &[Vec3A],
    lo: usize,
    force: &mut [Vec3A],
) {
    use rows::transpose_in;
    use std::arch::x86_64::*;

    let Some(mut end) = LowerEnd::first(springs) else {
        return;
    };
    let mut chunks = springs.chunks_exact(LANES);
    for chunk in &mut chunks {
        let x: [Vec3A; LANES] =
            std::array::from_fn(|k| pos[chunk[k].i as usize] - pos[chunk[k].j as usize]);
        let v: [Vec3A; LANES] =
            std::array::from_fn(|k| vel[chunk[k].i as usize] - vel[chunk[k].j as usize]);
        let [xx, xy, xz] = transpose_in(x.map(__m128::from));
        let [vx, vy, vz] = transpose_in(v.map(__m128::from));
        // SAFETY: `rest`, `k`, `c` and the next spring's `i` are 16 contiguous bytes
        // (`repr(C)`), the next spring existing by the caller's contract.
        let [rest, k, c] = transpose_in(std::array::from_fn(|s| unsafe {
            _mm_loadu_ps(std::ptr::from_ref(&chunk[s].rest))
        }));
        let mut scale = [0.0f32; LANES];
        // SAFETY: register arithmetic, and a store of eight floats into `scale`.
        unsafe {
            let zero = _mm256_setzero_ps();
            let len = _mm256_sqrt_ps(_mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(xx, xx), _mm256_mul_ps(xy, xy)),
                _mm256_mul_ps(xz, xz),
            ));
            let positive = _mm256_cmp_ps::<_CMP_GT_OQ>(len, zero);
            let inv = _mm256_and_ps(_mm256_div_ps(_mm256_set1_ps(1.0), len), positive);
            let along = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(vx, xx), _mm256_mul_ps(vy, xy)),
                _mm256_mul_ps(vz, xz),
            );
            let sum = _mm256_add_ps(
                _mm256_mul_ps(k, _mm256_sub_ps(len, rest)),
                _mm256_mul_ps(_mm256_mul_ps(c, along), inv),
            );
            let negated = _mm256_xor_ps(sum, _mm256_set1_ps(-0.0));
            _mm256_storeu_ps(scale.as_mut_ptr(), _mm256_mul_ps(negated, inv));
        }
        for s in 0..LANES {
            end.add(&chunk[s], scale[s] * x[s], lo, force);
        }
    }
    for s in chunks.remainder() {
        end.add_spring(s, pos, vel, lo, force);
    }
    end.finish(lo, force);
}

/// The factor `-(k (l - L) + c (v . x) / l) / l` with `F_i = factor x`; 0 for `l = 0`.
/// Written component by component, in the operation order of the SIMD kernel.
#[inline(always)]
fn spring_scale(x: Vec3A, v: Vec3A, rest: f32, k: f32, c: f32) -> f32 {
    let len = ((x.x * x.x + x.y * x.y) + x.z * x.z).sqrt();
    let inv = if len > 0.0 { 1.0 / len } else { 0.0 };
    let along = (v.x * x.x + v.y * x.y) + v.z * x.z;
    -(k * (len - rest) + c * along * inv) * inv
}

// ------------------------------------------------------------------------------------
// XPBD
// ------------------------------------------------------------------------------------

/// Constraints per [`ConstraintBlock`]: the eight f32 lanes of an AVX2 register.
const LANES: usize = 8;

/// Eight distance constraints of one colour, field by field (32 bytes a constraint),
/// with the per-substep constants of the projection precomputed (the substep `h` is
/// fixed by the settings): `alpha~ = alpha / h^2`, `gamma = alpha c / h` and the
/// reciprocal of the denominator `(1 + gamma)(w_i + w_j) + alpha~`, so a projection
/// costs one division (the normalization) instead of two. The fields of eight
/// constraints load as eight registers; the last block of a colour may hold fewer
/// (padding lanes join particle 0 to itself with zero weights, and are never stored).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
struct ConstraintBlock {
    i: [u32; LANES],
    j: [u32; LANES],
    wi: [f32; LANES],
    wj: [f32; LANES],
    rest: [f32; LANES],
    alpha_tilde: [f32; LANES],
    gamma: [f32; LANES],
    inv_denominator: [f32; LANES],
}

/// One constraint's fields, before they are packed into blocks.
#[derive(Clone, Copy, Debug)]
struct ConstraintF32 {
    i: u32,
    j: u32,
    wi: f32,
    wj: f32,
    rest: f32,
    alpha_tilde: f32,
    gamma: f32,
    inv_denominator: f32,
}

impl ConstraintBlock {
    /// Packs up to [`LANES`] constraints.
    fn pack(constraints: &[ConstraintF32]) -> Self {
        debug_assert!(constraints.len() <= LANES);
        let mut block = ConstraintBlock::default();
        for (lane, c) in constraints.iter().enumerate() {
            block.i[lane] = c.i;
            block.j[lane] = c.j;
            block.wi[lane] = c.wi;
            block.wj[lane] = c.wj;
            block.rest[lane] = c.rest;
            block.alpha_tilde[lane] = c.alpha_tilde;
            block.gamma[lane] = c.gamma;
            block.inv_denominator[lane] = c.inv_denominator;
        }
        block
    }
}

/// XPBD distance constraints in f32 (see the module documentation).
///
/// ```
/// use sinew_solver::sim::{ClothParams, MassSpringStepOptions, cloth_grid};
/// use sinew_solver::sim::realtime::XpbdF32;
/// let mut cloth = cloth_grid(16, 16, 1.0, 1.0, &ClothParams::default()).unwrap();
/// cloth.particles.pin(0).unwrap();
/// let settings = MassSpringStepOptions { dt: 1.0 / 60.0, substeps: 4, iterations: 2, ..Default::default() };
/// let mut fast = XpbdF32::new(&cloth, settings).unwrap();
/// fast.step().unwrap();
/// assert!(fast.velocities()[255].y < 0.0); // falling
/// ```
#[derive(Clone, Debug)]
pub struct XpbdF32 {
    state: StateF32,
    prev: Vec<Vec3A>,
    /// The constraints in blocks of [`LANES`], colour by colour.
    blocks: Vec<ConstraintBlock>,
    /// Colour `c` owns `blocks[colour_offsets[c]..colour_offsets[c + 1]]`.
    colour_offsets: Vec<usize>,
    /// Constraints of colour `c` (its last block holds the remainder modulo [`LANES`]).
    colour_lens: Vec<usize>,
    /// Lagrange multipliers, per block and lane.
    lambda: Vec<[f32; LANES]>,
    /// Ends, rest length and stiffness of every spring, for [`XpbdF32::energy`].
    springs: Vec<(u32, u32, f64, f64)>,
    settings: MassSpringStepOptions,
    time: f64,
    steps: usize,
}

impl XpbdF32 {
    /// Copies `system` into f32 and packs its springs as constraints in the colour order
    /// of [`Xpbd`]. Pin particles before building it (the end masses are stored).
    /// `settings.iterations` sweeps run per substep.
    ///
    /// Errors: as [`ExplicitClothF32::new`].
    pub fn new(system: &MassSpringSystem, settings: MassSpringStepOptions) -> Result<Self> {
        settings.validate()?;
        let state = StateF32::from_system(system)?;
        let xpbd = Xpbd::new(system)?;
        let s = &system.springs;
        let w = &state.inv_mass;
        let order: Vec<usize> = xpbd.sweep_order().collect();
        let offsets = xpbd.colour_offsets();
        let h = settings.h();
        let mut blocks = Vec::with_capacity(order.len().div_ceil(LANES));
        let mut colour_offsets = vec![0];
        let mut colour_lens = Vec::with_capacity(xpbd.colour_count());
        let mut colour = Vec::new();
        // The invariant the parallel and SIMD sweeps rely on, checked here rather than
        // assumed: no two constraints of a colour share a particle.
        let mut stamp = vec![usize::MAX; state.pos.len()];
        for c in 0..xpbd.colour_count() {
            colour.clear();
            for &k in &order[offsets[c]..offsets[c + 1]] {
                let [i, j] = s.ends[k];
                let (wi, wj) = (w[i as usize], w[j as usize]);
                let stiffness = s.stiffness[k];
                if wi + wj == 0.0 || stiffness == 0.0 {
                    continue;
                }
                for p in [i as usize, j as usize] {
                    if stamp[p] == c {
                        return Err(Error::LinearAlgebra(format!(
                            "XPBD colour {c} touches particle {p} twice"
                        )));
                    }
                    stamp[p] = c;
                }
                // The constants in f64, then rounded once.
                let compliance = 1.0 / stiffness;
                let alpha_tilde = compliance / (h * h);
                let gamma = compliance * s.damping[k] / h;
                let denominator = (1.0 + gamma) * (f64::from(wi) + f64::from(wj)) + alpha_tilde;
                colour.push(ConstraintF32 {
                    i,
                    j,
                    wi,
                    wj,
                    rest: to_f32("rest lengths", k, s.rest[k])?,
                    alpha_tilde: to_f32("stiffness", k, alpha_tilde)?,
                    gamma: to_f32("damping", k, gamma)?,
                    inv_denominator: to_f32("stiffness", k, 1.0 / denominator)?,
                });
            }
            blocks.extend(colour.chunks(LANES).map(ConstraintBlock::pack));
            colour_offsets.push(blocks.len());
            colour_lens.push(colour.len());
        }
        let springs = (0..s.len())
            .map(|k| (s.ends[k][0], s.ends[k][1], s.rest[k], s.stiffness[k]))
            .collect();
        Ok(XpbdF32 {
            prev: state.pos.clone(),
            lambda: vec![[0.0; LANES]; blocks.len()],
            state,
            blocks,
            colour_offsets,
            colour_lens,
            springs,
            settings,
            time: 0.0,
            steps: 0,
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.state.pos.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.state.pos.is_empty()
    }

    /// Number of active constraints (springs that can move a particle).
    pub fn constraint_count(&self) -> usize {
        self.colour_lens.iter().sum()
    }

    /// Number of colours (independent batches).
    pub fn colour_count(&self) -> usize {
        self.colour_offsets.len() - 1
    }

    /// Positions (m).
    pub fn positions(&self) -> &[Vec3A] {
        &self.state.pos
    }

    /// Velocities (m/s).
    pub fn velocities(&self) -> &[Vec3A] {
        &self.state.vel
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The settings.
    pub fn settings(&self) -> &MassSpringStepOptions {
        &self.settings
    }

    /// Kinetic, potential and total energy of the current state (in f64).
    pub fn energy(&self) -> Energy {
        self.state.energy(
            self.springs
                .iter()
                .map(|&(i, j, rest, k)| (i as usize, j as usize, rest, k)),
        )
    }

    /// Advances by `settings.dt` in `settings.substeps` substeps of
    /// `settings.iterations` sweeps each. Allocates nothing itself; on more than one
    /// thread each substep's sweeps are one `rayon::broadcast`, which allocates its
    /// small per-thread job list.
    ///
    /// Errors: [`Error::Unstable`] when the state is no longer finite.
    pub fn step(&mut self) -> Result<()> {
        let h = self.settings.h();
        for _ in 0..self.settings.substeps {
            self.substep(h as f32);
            self.state.resolve_contacts();
            self.time += h;
        }
        self.steps += 1;
        if !self.state.is_finite() {
            return Err(Error::Unstable {
                integrator: "xpbd-f32",
                step: self.steps,
                time: self.time,
                dt: h,
                dt_critical: f64::INFINITY,
                reason: "the state is no longer finite",
            });
        }
        Ok(())
    }

    fn substep(&mut self, h: f32) {
        let env = self.state.env;
        let s = &mut self.state;
        self.prev.copy_from_slice(&s.pos);
        for_each_particle(&mut s.pos, &mut s.vel, &s.inv_mass, |_, x, v, w| {
            if w > 0.0 {
                *v += h * (env.gravity - env.drag * w * (*v - env.wind));
            }
            *x += h * *v;
        });
        self.lambda.fill([0.0; LANES]);
        self.sweeps();
        let inv_h = 1.0 / h;
        let prev = &self.prev;
        let s = &mut self.state;
        for_each_particle(&mut s.pos, &mut s.vel, &s.inv_mass, |i, x, v, _| {
            *v = (*x - prev[i]) * inv_h;
        });
    }

    /// `settings.iterations` Gauss-Seidel sweeps over the colours.
    ///
    /// Large systems run every sweep of the substep in one [`lockstep`] job: each
    /// thread projects its share of a colour, then waits at the barrier before the next
    /// colour (a colour's constraints share no particle, so the shares are independent;
    /// the next colour reads what this one wrote). Colours too small to be worth
    /// splitting are projected by the first thread alone.
    fn sweeps(&mut self) {
        let iterations = self.settings.iterations;
        let prev = &self.prev;
        let offsets = &self.colour_offsets;
        let lens = &self.colour_lens;
        let blocks = &self.blocks[..];
        let colours = lens.len();
        // Valid lanes of the last block of colour `c`.
        let tail = |c: usize| lens[c] - (offsets[c + 1] - offsets[c] - 1) * LANES;
        let threads = rayon::current_num_threads();
        if threads < 2 || blocks.len() * LANES < 2 * CONSTRAINTS_PER_TASK {
            let mut pos = &mut self.state.pos[..];
            for _ in 0..iterations {
                for c in (0..colours).filter(|&c| lens[c] > 0) {
                    let range = offsets[c]..offsets[c + 1];
                    let lambda = &mut self.lambda[range.clone()];
                    project(&blocks[range], lambda, tail(c), &mut pos, prev);
                }
            }
            return;
        }
        let pos = ColourPositions(SharedSlice::new(&mut self.state.pos));
        let lambda = SharedSlice::new(&mut self.lambda);
        lockstep(|thread, threads, barrier| {
            let mut pos = pos;
            for _ in 0..iterations {
                for c in 0..colours {
                    let colour = offsets[c]..offsets[c + 1];
                    let mine = if lens[c] >= CONSTRAINTS_PER_TASK * threads {
                        share(colour.clone(), thread, threads)
                    } else if thread == 0 {
                        colour.clone()
                    } else {
                        0..0
                    };
                    if !mine.is_empty() {
                        let last = if mine.end == colour.end {
                            tail(c)
                        } else {
                            LANES
                        };
                        // SAFETY: the shares of one colour are disjoint, and every thread
                        // waits at the barrier before touching the next colour's.
                        let lambda = unsafe { lambda.part(mine.clone()) };
                        project(&blocks[mine], lambda, last, &mut pos, prev);
                    }
                    barrier.wait();
                }
            }
        });
    }
}

/// Read and write access to the positions during one colour's projections.
trait Positions {
    fn get(&self, i: usize) -> Vec3A;
    fn set(&mut self, i: usize, value: Vec3A);
}

impl Positions for &mut [Vec3A] {
    #[inline(always)]
    fn get(&self, i: usize) -> Vec3A {
        self[i]
    }
    #[inline(always)]
    fn set(&mut self, i: usize, value: Vec3A) {
        self[i] = value;
    }
}

/// The positions as the threads of one colour's projections share them: the colour's
/// constraints touch pairwise distinct particles (checked in `XpbdF32::new`), so no two
/// threads read or write the same element, and the next colour starts only after every
/// thread has passed the barrier. Handed out only inside [`XpbdF32::sweeps`], while
/// the positions are borrowed mutably.
#[derive(Clone, Copy)]
struct ColourPositions(SharedSlice<Vec3A>);

impl Positions for ColourPositions {
    #[inline(always)]
    fn get(&self, i: usize) -> Vec3A {
        // SAFETY: element `i` belongs to one constraint of the running colour, whose
        // thread alone touches it (see the type's documentation).
        unsafe { self.0.read(i) }
    }
    #[inline(always)]
    fn set(&mut self, i: usize, value: Vec3A) {
        // SAFETY: as for `get`.
        unsafe { self.0.write(i, value) }
    }
}

/// The XPBD projections of consecutive blocks of one colour, of which the last holds
/// `last` valid lanes: eight constraints at a time in AVX2 when the CPU has it (chosen
/// at run time), else one lane at a time. Both give the same bits (the same operations
/// in the same order, no fused multiply-adds).
fn project(
    blocks: &[ConstraintBlock],
    lambda: &mut [[f32; LANES]],
    last: usize,
    pos: &mut impl Positions,
    prev: &[Vec3A],
) {
    #[cfg(target_arch = "x86_64")]
    if crate::rig::simd::available() {
        // SAFETY: the CPU has AVX2 (checked above).
        return unsafe { project_blocks_avx2(blocks, lambda, last, pos, prev) };
    }
    project_blocks(blocks, lambda, last, pos, prev)
}

/// [`project`] one lane at a time (the portable path and the reference of the SIMD
/// one).
fn project_blocks(
    blocks: &[ConstraintBlock],
    lambda: &mut [[f32; LANES]],
    last: usize,
    pos: &mut impl Positions,
    prev: &[Vec3A],
) {
    let count = blocks.len();
    for (b, (block, l)) in blocks.iter().zip(lambda).enumerate() {
        let lanes = if b + 1 == count { last } else { LANES };
        for lane in 0..lanes {
            project_lane(block, lane, &mut l[lane], pos, prev);
        }
    }
}

/// One XPBD projection (module documentation); `dlambda = 0` for coincident ends.
/// Written component by component, in the operation order of the SIMD kernel.
#[inline(always)]
fn project_lane(
    block: &ConstraintBlock,
    lane: usize,
    l: &mut f32,
    pos: &mut impl Positions,
    prev: &[Vec3A],
) {
    let (i, j) = (block.i[lane] as usize, block.j[lane] as usize);
    let (a, b) = (pos.get(i), pos.get(j));
    let d = a - b;
    let len = ((d.x * d.x + d.y * d.y) + d.z * d.z).sqrt();
    let inv = if len > 0.0 { 1.0 / len } else { 0.0 };
    let n = d * inv;
    let rel = (a - prev[i]) - (b - prev[j]);
    let damp = block.gamma[lane] * ((n.x * rel.x + n.y * rel.y) + n.z * rel.z);
    let dl = ((block.rest[lane] - len) - block.alpha_tilde[lane] * *l - damp)
        * block.inv_denominator[lane];
    let dl = if len > 0.0 { dl } else { 0.0 };
    *l += dl;
    pos.set(i, a + n * (block.wi[lane] * dl));
    pos.set(j, b - n * (block.wj[lane] * dl));
}

/// [`project_blocks`] eight lanes at a time.
///
/// Per block: the sixteen end positions and their sixteen previous positions are
/// loaded as rows and transposed into `x`, `y`, `z` registers (two rows per 256-bit
/// register, then a 4 x 4 transpose in each 128-bit half), the projection runs on the
/// eight lanes, and the new rows are transposed back and stored, the valid lanes only.
/// The lanes of a block touch distinct particles (one colour), so all loads may come
/// before all stores.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn project_blocks_avx2(
    blocks: &[ConstraintBlock],
    lambda: &mut [[f32; LANES]],
    last: usize,
    pos: &mut impl Positions,
    prev: &[Vec3A],
) {
    use rows::{transpose_in, transpose_out};
    use std::arch::x86_64::*;

    let count = blocks.len();
    for (b, (block, l)) in blocks.iter().zip(lambda.iter_mut()).enumerate() {
        let lanes = if b + 1 == count { last } else { LANES };
        let (ii, jj) = (&block.i, &block.j);
        let [ax, ay, az] = transpose_in(std::array::from_fn(|k| pos.get(ii[k] as usize).into()));
        let [bx, by, bz] = transpose_in(std::array::from_fn(|k| pos.get(jj[k] as usize).into()));
        let [pix, piy, piz] = transpose_in(std::array::from_fn(|k| prev[ii[k] as usize].into()));
        let [pjx, pjy, pjz] = transpose_in(std::array::from_fn(|k| prev[jj[k] as usize].into()));
        // SAFETY: register arithmetic and loads from the block's aligned arrays and
        // the lane's multipliers (eight floats each).
        let (new_a, new_b) = unsafe {
            let load = |v: &[f32; LANES]| _mm256_loadu_ps(v.as_ptr());
            let zero = _mm256_setzero_ps();
            let one = _mm256_set1_ps(1.0);
            let (dx, dy, dz) = (
                _mm256_sub_ps(ax, bx),
                _mm256_sub_ps(ay, by),
                _mm256_sub_ps(az, bz),
            );
            let len2 = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                _mm256_mul_ps(dz, dz),
            );
            let len = _mm256_sqrt_ps(len2);
            let positive = _mm256_cmp_ps::<_CMP_GT_OQ>(len, zero);
            let inv = _mm256_and_ps(_mm256_div_ps(one, len), positive);
            let (nx, ny, nz) = (
                _mm256_mul_ps(dx, inv),
                _mm256_mul_ps(dy, inv),
                _mm256_mul_ps(dz, inv),
            );
            let relx = _mm256_sub_ps(_mm256_sub_ps(ax, pix), _mm256_sub_ps(bx, pjx));
            let rely = _mm256_sub_ps(_mm256_sub_ps(ay, piy), _mm256_sub_ps(by, pjy));
            let relz = _mm256_sub_ps(_mm256_sub_ps(az, piz), _mm256_sub_ps(bz, pjz));
            let along = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(nx, relx), _mm256_mul_ps(ny, rely)),
                _mm256_mul_ps(nz, relz),
            );
            let damp = _mm256_mul_ps(load(&block.gamma), along);
            let lam = load(l);
            let dl = _mm256_mul_ps(
                _mm256_sub_ps(
                    _mm256_sub_ps(
                        _mm256_sub_ps(load(&block.rest), len),
                        _mm256_mul_ps(load(&block.alpha_tilde), lam),
                    ),
                    damp,
                ),
                load(&block.inv_denominator),
            );
            let dl = _mm256_and_ps(dl, positive);
            _mm256_storeu_ps(l.as_mut_ptr(), _mm256_add_ps(lam, dl));
            let si = _mm256_mul_ps(load(&block.wi), dl);
            let sj = _mm256_mul_ps(load(&block.wj), dl);
            let new_a = [
                _mm256_add_ps(ax, _mm256_mul_ps(nx, si)),
                _mm256_add_ps(ay, _mm256_mul_ps(ny, si)),
                _mm256_add_ps(az, _mm256_mul_ps(nz, si)),
            ];
            let new_b = [
                _mm256_sub_ps(bx, _mm256_mul_ps(nx, sj)),
                _mm256_sub_ps(by, _mm256_mul_ps(ny, sj)),
                _mm256_sub_ps(bz, _mm256_mul_ps(nz, sj)),
            ];
            (transpose_out(new_a), transpose_out(new_b))
        };
        for k in 0..lanes {
            pos.set(ii[k] as usize, Vec3A::from(new_a[k]));
            pos.set(jj[k] as usize, Vec3A::from(new_b[k]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::test_cloth::hanging;
    use crate::sim::{MassSpringIntegrator, MassSpringSimulation, Shape};

    fn max_deviation(a: &[Vec3A], b: &[DVec3]) -> f64 {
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
    const RELATIVE: f64 = 1e-4;

    fn settings(dt: f64, substeps: usize, iterations: usize) -> MassSpringStepOptions {
        MassSpringStepOptions {
            dt,
            substeps,
            iterations,
            ..Default::default()
        }
    }

    /// Symplectic Euler in f32 follows the f64 integrator over 0.4 s of a swinging,
    /// hanging cloth (2,000 substeps): positions to 1e-4 of the extent, energy to 1e-4
    /// of the energy scale, the pins bit for bit; and the cloth really moved.
    #[test]
    fn explicit_f32_follows_the_f64_symplectic_euler() {
        let cloth = hanging(12);
        let start: Vec<DVec3> = cloth.particles.pos.clone();
        let s = settings(0.004, 20, 1);
        let mut fast = ExplicitClothF32::new(&cloth, s).unwrap();
        let mut reference =
            MassSpringSimulation::new(cloth, MassSpringIntegrator::SymplecticEuler, s).unwrap();
        let scale = {
            let e = reference.system.energy();
            e.kinetic.abs() + e.potential.abs() + 0.01 * 144.0 * 9.81
        };
        for _ in 0..100 {
            fast.step().unwrap();
            let report = reference.step().unwrap();
            let de = (fast.energy().total - report.energy.total).abs();
            assert!(de <= RELATIVE * scale, "energy differs by {de:e} J");
        }
        let dev = max_deviation(fast.positions(), &reference.system.particles.pos);
        assert!(dev <= RELATIVE, "f32 and f64 differ by {dev:e} m");
        let moved = max_deviation(fast.positions(), &start);
        // The stiff cloth sags by a few centimetres: 100 times the tolerance, so the
        // comparison above is not between two clothes that stayed put.
        assert!(
            moved > 0.01,
            "the cloth should have sagged, moved {moved} m"
        );
        for p in [0, 11] {
            assert_eq!(fast.positions()[p], start[p].as_vec3a());
        }
        assert!((fast.time() - reference.time()).abs() < 1e-12);
    }

    /// The same with the springs split over several force runs (a cloth large enough for
    /// the parallel scatter), against f64.
    #[test]
    fn explicit_f32_parallel_runs_follow_the_f64_path() {
        let cloth = hanging(80);
        let s = settings(0.002, 10, 1);
        let mut fast = ExplicitClothF32::new(&cloth, s).unwrap();
        if rayon::current_num_threads() > 1 {
            assert!(fast.runs.len() > 1);
        }
        let mut reference =
            MassSpringSimulation::new(cloth, MassSpringIntegrator::SymplecticEuler, s).unwrap();
        for _ in 0..20 {
            fast.step().unwrap();
            reference.step().unwrap();
        }
        let dev = max_deviation(fast.positions(), &reference.system.particles.pos);
        assert!(dev <= RELATIVE, "f32 and f64 differ by {dev:e} m");
    }

    /// XPBD in f32 follows the f64 XPBD in the same Gauss-Seidel order (0.5 s, 5 substeps
    /// of 4 sweeps per frame).
    #[test]
    fn xpbd_f32_follows_the_f64_xpbd() {
        let cloth = hanging(12);
        let start = cloth.particles.pos.clone();
        let s = settings(1.0 / 60.0, 5, 4);
        let mut fast = XpbdF32::new(&cloth, s).unwrap();
        let mut reference =
            MassSpringSimulation::new(cloth, MassSpringIntegrator::Xpbd, s).unwrap();
        for _ in 0..30 {
            fast.step().unwrap();
            reference.step().unwrap();
        }
        let dev = max_deviation(fast.positions(), &reference.system.particles.pos);
        assert!(dev <= RELATIVE, "f32 and f64 differ by {dev:e} m");
        let vdev = max_deviation(fast.velocities(), &reference.system.particles.vel);
        // Velocities are position differences over h = 1/300 s: their rounding is the
        // position rounding times 300.
        assert!(
            vdev <= RELATIVE * 300.0,
            "velocities differ by {vdev:e} m/s"
        );
        assert!(max_deviation(fast.positions(), &start) > 0.01);
        let de = (fast.energy().total - reference.system.energy().total).abs();
        assert!(
            de <= RELATIVE * 0.01 * 144.0 * 9.81 * 2.0,
            "energy differs by {de:e}"
        );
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

    /// The parallel sweep of large colours equals a serial sweep bit for bit (the
    /// projections of one colour commute).
    #[test]
    fn parallel_sweep_equals_serial_sweep() {
        let mut cloth = hanging(128);
        for (k, p) in cloth.particles.pos.iter_mut().enumerate() {
            p.z = 0.01 * ((k * 7919) % 13) as f64;
        }
        let mut fast = XpbdF32::new(&cloth, settings(1.0 / 60.0, 1, 1)).unwrap();
        assert!(
            fast.colour_lens
                .iter()
                .any(|&len| len >= 2 * CONSTRAINTS_PER_TASK)
        );
        for p in fast.prev.iter_mut() {
            *p -= Vec3A::new(0.0, 0.001, 0.0);
        }
        let start = fast.state.pos.clone();
        let mut serial = start.clone();
        let mut lambda = vec![[0.0f32; LANES]; fast.blocks.len()];
        for c in 0..fast.colour_count() {
            let r = fast.colour_offsets[c]..fast.colour_offsets[c + 1];
            let tail = fast.colour_lens[c] - (r.len() - 1) * LANES;
            let mut target = &mut serial[..];
            project(
                &fast.blocks[r.clone()],
                &mut lambda[r],
                tail,
                &mut target,
                &fast.prev,
            );
        }
        fast.lambda.fill([0.0; LANES]);
        fast.sweeps();
        assert_eq!(fast.state.pos, serial);
        assert_eq!(fast.lambda, lambda);
        assert!(fast.state.pos != start);
    }

    /// The eight-lane AVX2 projections give the bits of the one-lane ones (same
    /// operations, same order), padding lanes untouched, across a whole sweep of a
    /// cloth whose colours end in partial blocks.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn simd_projections_equal_lane_projections() {
        if !crate::rig::simd::available() {
            eprintln!("skipped: this CPU has no AVX2");
            return;
        }
        let mut cloth = hanging(37);
        for (k, p) in cloth.particles.pos.iter_mut().enumerate() {
            p.z = 0.01 * ((k * 7919) % 13) as f64;
        }
        let fast = XpbdF32::new(&cloth, settings(1.0 / 60.0, 1, 1)).unwrap();
        assert!(fast.colour_lens.iter().any(|&len| len % LANES != 0));
        let prev: Vec<Vec3A> = fast
            .prev
            .iter()
            .enumerate()
            .map(|(k, p)| *p - Vec3A::new(0.0, 0.001 * (k % 5) as f32, 0.0))
            .collect();
        let mut lanes = fast.state.pos.clone();
        let mut simd = lanes.clone();
        let mut lambda_lanes = vec![[0.0f32; LANES]; fast.blocks.len()];
        let mut lambda_simd = lambda_lanes.clone();
        for _ in 0..3 {
            for c in 0..fast.colour_count() {
                let r = fast.colour_offsets[c]..fast.colour_offsets[c + 1];
                let tail = fast.colour_lens[c] - (r.len() - 1) * LANES;
                let blocks = &fast.blocks[r.clone()];
                project_blocks(
                    blocks,
                    &mut lambda_lanes[r.clone()],
                    tail,
                    &mut &mut lanes[..],
                    &prev,
                );
                // SAFETY: AVX2 is available (checked above).
                unsafe {
                    project_blocks_avx2(
                        blocks,
                        &mut lambda_simd[r],
                        tail,
                        &mut &mut simd[..],
                        &prev,
                    )
                };
            }
        }
        let bits = |v: &[Vec3A]| {
            v.iter()
                .flat_map(|p| p.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&simd), bits(&lanes));
        assert_eq!(lambda_simd, lambda_lanes);
        assert!(lanes != fast.state.pos);
    }

    /// The eight-spring AVX2 forces give the bits of the one-spring ones, on every run
    /// of a perturbed, moving cloth (runs whose lengths are not multiples of eight).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn simd_spring_forces_equal_one_at_a_time() {
        if !crate::rig::simd::available() {
            eprintln!("skipped: this CPU has no AVX2");
            return;
        }
        let mut cloth = hanging(70);
        for (k, p) in cloth.particles.pos.iter_mut().enumerate() {
            p.z = 0.01 * ((k * 7919) % 13) as f64;
        }
        for (k, v) in cloth.particles.vel.iter_mut().enumerate() {
            v.x = 0.1 * ((k * 104_729) % 7) as f64 - 0.3;
        }
        let fast = ExplicitClothF32::new(&cloth, settings(1.0 / 60.0, 4, 1)).unwrap();
        assert!(fast.runs.len() > 1);
        assert!(fast.runs.iter().any(|r| (r.last - r.first) % LANES != 0));
        let (pos, vel) = (&fast.state.pos, &fast.state.vel);
        for run in &fast.runs {
            let springs = &fast.springs[run.first..run.last];
            let mut one = vec![Vec3A::ZERO; run.hi - run.lo];
            let mut eight = one.clone();
            spring_forces_one_at_a_time(springs, pos, vel, run.lo, &mut one);
            // SAFETY: AVX2 is available (checked above); the springs end in the sentinel.
            unsafe { spring_forces_avx2(springs, pos, vel, run.lo, &mut eight) };
            let bits = |v: &[Vec3A]| {
                v.iter()
                    .flat_map(|p| p.to_array().map(f32::to_bits))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&eight), bits(&one));
            assert!(one.iter().any(|f| f.length() > 0.0));
        }
    }

    /// The spring force of the kernel is `-dE/dx_i` of `1/2 k (l - L)^2` (a central
    /// difference in f64) plus the damping `-c (v . d) d`.
    #[test]
    fn spring_force_is_the_energy_gradient_plus_damping() {
        let (xi, xj) = (Vec3A::new(0.3, 0.1, -0.2), Vec3A::new(-0.4, 0.5, 0.25));
        let (vi, vj) = (Vec3A::new(0.2, -0.1, 0.4), Vec3A::new(-0.3, 0.0, 0.1));
        let spring = SpringF32 {
            i: 0,
            j: 1,
            rest: 0.5,
            k: 40.0,
            c: 0.7,
        };
        let mut f = vec![Vec3A::ZERO; 2];
        spring_forces(&[spring], &[xi, xj], &[vi, vj], 0, &mut f);
        let energy = |x: DVec3| 0.5 * 40.0 * (x.distance(xj.as_dvec3()) - 0.5).powi(2);
        let e = 1e-6;
        let x = xi.as_dvec3();
        let grad = DVec3::new(
            energy(x + DVec3::X * e) - energy(x - DVec3::X * e),
            energy(x + DVec3::Y * e) - energy(x - DVec3::Y * e),
            energy(x + DVec3::Z * e) - energy(x - DVec3::Z * e),
        ) / (2.0 * e);
        let d = (x - xj.as_dvec3()).normalize();
        let damping = -0.7 * (vi - vj).as_dvec3().dot(d) * d;
        let expected = -grad + damping;
        assert!((f[0].as_dvec3() - expected).length() < 1e-5 * expected.length());
        assert_eq!(f[1], -f[0]);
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

    /// A time step far above the critical one blows the explicit path up, and the error
    /// says so.
    #[test]
    fn explicit_f32_reports_blow_up() {
        let cloth = hanging(8);
        let dt = 50.0 * cloth.critical_time_step();
        let mut fast = ExplicitClothF32::new(&cloth, settings(dt, 1, 1)).unwrap();
        let err = (0..500).find_map(|_| fast.step().err());
        assert!(matches!(err, Some(Error::Unstable { .. })), "{err:?}");
    }
}
