//! XPBD distance constraints in f32: [`XpbdF32`], its constraint blocks in colour
//! order, the parallel sweeps, and the one-lane and eight-lane projections, both of which
//! evaluate [`distance::project`] (see the parent module's documentation).

use glam::Vec3A;

use super::LANES;
use super::state::{StateF32, for_each_particle, to_f32};
use crate::error::{Error, Result};
use crate::parallel::{SharedSlice, lockstep, share};
use crate::sim::integrators::MassSpringStepOptions;
use crate::sim::model::distance::{self, Distance};
use crate::sim::system::{Energy, MassSpringSystem};
use crate::sim::xpbd::Xpbd;

/// Constraints per parallel task inside one XPBD colour; smaller colours run serially.
const CONSTRAINTS_PER_TASK: usize = 2048;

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
    /// Errors: as [`ExplicitClothF32::new`](super::ExplicitClothF32::new).
    pub fn new(system: &MassSpringSystem, settings: MassSpringStepOptions) -> Result<Self> {
        settings.validate()?;
        let state = StateF32::from_system(system)?;
        let xpbd = Xpbd::new(system)?;
        let s = &system.springs;
        let w = &state.inv_mass;
        let order: Vec<usize> = xpbd.sweep_order().collect();
        let offsets = xpbd.colour_offsets();
        let inv_h = 1.0 / settings.h();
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
                // The constants in f64 (those of the f64 path), then rounded once.
                let constants = Distance::new(
                    s.rest[k],
                    1.0 / stiffness,
                    s.damping[k],
                    f64::from(wi) + f64::from(wj),
                    inv_h,
                    inv_h * inv_h,
                );
                colour.push(ConstraintF32 {
                    i,
                    j,
                    wi,
                    wj,
                    rest: to_f32("rest lengths", k, constants.rest)?,
                    alpha_tilde: to_f32("stiffness", k, constants.alpha_tilde)?,
                    gamma: to_f32("damping", k, constants.gamma)?,
                    inv_denominator: to_f32("stiffness", k, constants.inv_denominator)?,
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

    /// The step options.
    pub fn options(&self) -> &MassSpringStepOptions {
        &self.settings
    }

    /// The step options.
    #[deprecated(since = "0.2.0", note = "renamed to `options`")]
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

/// One XPBD projection ([`distance::project`]); `dlambda = 0` for coincident ends.
#[inline(always)]
fn project_lane(
    block: &ConstraintBlock,
    lane: usize,
    l: &mut f32,
    pos: &mut impl Positions,
    prev: &[Vec3A],
) {
    let (i, j) = (block.i[lane] as usize, block.j[lane] as usize);
    let constants = Distance {
        rest: block.rest[lane],
        alpha_tilde: block.alpha_tilde[lane],
        gamma: block.gamma[lane],
        inv_denominator: block.inv_denominator[lane],
    };
    let (wi, wj) = (block.wi[lane], block.wj[lane]);
    let (a, b) = (pos.get(i), pos.get(j));
    let (a, b, dl) = distance::project(a, b, prev[i], prev[j], wi, wj, *l, &constants);
    *l += dl;
    pos.set(i, a);
    pos.set(j, b);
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
    use super::lanes::{F32x8, Vec3x8};
    use std::arch::x86_64::__m128;

    let lanes_of = |rows: [Vec3A; LANES]| Vec3x8::from_rows(rows.map(__m128::from));
    let count = blocks.len();
    for (k, (block, l)) in blocks.iter().zip(lambda.iter_mut()).enumerate() {
        let lanes = if k + 1 == count { last } else { LANES };
        let (ii, jj) = (&block.i, &block.j);
        let a = lanes_of(std::array::from_fn(|k| pos.get(ii[k] as usize)));
        let b = lanes_of(std::array::from_fn(|k| pos.get(jj[k] as usize)));
        let pi = lanes_of(std::array::from_fn(|k| prev[ii[k] as usize]));
        let pj = lanes_of(std::array::from_fn(|k| prev[jj[k] as usize]));
        let constants = Distance {
            rest: F32x8::load(&block.rest),
            alpha_tilde: F32x8::load(&block.alpha_tilde),
            gamma: F32x8::load(&block.gamma),
            inv_denominator: F32x8::load(&block.inv_denominator),
        };
        let (wi, wj) = (F32x8::load(&block.wi), F32x8::load(&block.wj));
        let lam = F32x8::load(l);
        let (new_a, new_b, dl) = distance::project(a, b, pi, pj, wi, wj, lam, &constants);
        (lam + dl).store(l);
        let (new_a, new_b) = (new_a.to_rows(), new_b.to_rows());
        for k in 0..lanes {
            pos.set(ii[k] as usize, Vec3A::from(new_a[k]));
            pos.set(jj[k] as usize, Vec3A::from(new_b[k]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{RELATIVE, max_deviation, settings};
    use super::*;
    use crate::sim::test_cloth::hanging;
    use crate::sim::{MassSpringIntegrator, MassSpringSimulation};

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
}
