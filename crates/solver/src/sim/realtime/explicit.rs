//! Explicit springs in f32 (symplectic Euler): [`ExplicitClothF32`], its packed
//! springs and force runs, and the one-spring and eight-spring force kernels, both of
//! which evaluate [`spring::force_factor`] (see the parent module's documentation).

use glam::Vec3A;
use rayon::prelude::*;

use super::PARTICLES_PER_TASK;
use super::state::{EnvironmentF32, StateF32, for_each_block, resolve_particle_contacts, to_f32};
// The lane width is used by the AVX2 kernel (x86-64 only) and the tests.
#[cfg(any(target_arch = "x86_64", test))]
use super::LANES;
use crate::error::{Error, Result};
use crate::parallel::{PartitionedMut, lockstep_with, participants, share};
use crate::sim::integrators::MassSpringStepOptions;
use crate::sim::model::spring;
use crate::sim::system::{Energy, MassSpringSystem};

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

    /// The step options.
    pub fn options(&self) -> &MassSpringStepOptions {
        &self.settings
    }

    /// The step options.
    #[deprecated(since = "0.2.0", note = "renamed to `options`")]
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
        // One thread a run at most (a run is a block of particles).
        let threads = participants(self.runs.len());
        if threads >= 2 {
            self.substeps_lockstep(h as f32, threads);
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

    /// All substeps of a step in one [`lockstep_with`] job on `threads` threads (at most
    /// one a run): each thread accumulates its share of the spring runs, waits, updates
    /// its share of the particle blocks (and resolves their contacts), waits; the same
    /// arithmetic as [`ExplicitClothF32::substep`] followed by the contact pass, without
    /// a fork-join per pass.
    ///
    /// The runs, positions and velocities are [`PartitionedMut`]s of one part a thread:
    /// thread `t` writes runs `share(0..runs, t, threads)` and the particles of blocks
    /// `share(0..blocks, t, threads)` (the `even` partitions in chunks of one run and of
    /// one block), and views the whole of what it only reads.
    fn substeps_lockstep(&mut self, h: f32, threads: usize) {
        let substeps = self.settings.substeps;
        let springs = &self.springs[..];
        let env = self.state.env;
        let colliders = &self.state.colliders[..];
        let inv_mass = &self.state.inv_mass[..];
        let n = inv_mass.len();
        let blocks = n.div_ceil(PARTICLES_PER_TASK);
        let runs = PartitionedMut::even(&mut self.runs, threads, 1);
        let pos = PartitionedMut::even(&mut self.state.pos, threads, PARTICLES_PER_TASK);
        let vel = PartitionedMut::even(&mut self.state.vel, threads, PARTICLES_PER_TASK);
        lockstep_with(threads, |thread, participants, barrier| {
            assert_eq!(participants, threads, "one part per participant");
            for _ in 0..substeps {
                {
                    let (pos, vel) = (pos.view(), vel.view());
                    let mut mine = runs.claim(thread);
                    for run in mine.slice() {
                        run.accumulate(springs, &pos, &vel);
                    }
                }
                barrier.wait();
                {
                    let runs = runs.view();
                    let (mut xs, mut vs) = (pos.claim(thread), vel.claim(thread));
                    let first = xs.range().start;
                    let (xs, vs) = (xs.slice(), vs.slice());
                    for b in share(0..blocks, thread, threads) {
                        let range = b * PARTICLES_PER_TASK..((b + 1) * PARTICLES_PER_TASK).min(n);
                        let local = range.start - first..range.end - first;
                        let (xs, vs) = (&mut xs[local.clone()], &mut vs[local]);
                        let ws = &inv_mass[range];
                        update_block(&runs, b, xs, vs, ws, &env, h);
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
        let f = spring::force(pos[i] - pos[j], vel[i] - vel[j], s.rest, s.k, s.c);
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
    use super::lanes::Vec3x8;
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
        let xs = Vec3x8::from_rows(x.map(__m128::from));
        let vs = Vec3x8::from_rows(v.map(__m128::from));
        // SAFETY: `rest`, `k`, `c` and the next spring's `i` are 16 contiguous bytes
        // (`repr(C)`), the next spring existing by the caller's contract.
        let params = Vec3x8::from_rows(std::array::from_fn(|s| unsafe {
            _mm_loadu_ps(std::ptr::from_ref(&chunk[s].rest))
        }));
        let (rest, k, c) = (params.x, params.y, params.z);
        let mut scale = [0.0f32; LANES];
        spring::force_factor::<Vec3x8>(xs, vs, rest, k, c).store(&mut scale);
        for s in 0..LANES {
            end.add(&chunk[s], scale[s] * x[s], lo, force);
        }
    }
    for s in chunks.remainder() {
        end.add_spring(s, pos, vel, lo, force);
    }
    end.finish(lo, force);
}

#[cfg(test)]
mod tests {
    use super::super::tests::{RELATIVE, max_deviation, settings};
    use super::*;
    use crate::sim::test_cloth::hanging;
    use crate::sim::{MassSpringIntegrator, MassSpringSimulation};
    use glam::DVec3;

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
