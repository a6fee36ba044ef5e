//! XPBD distance constraints in f32: [`XpbdF32`], its constraint blocks in colour
//! order, the parallel sweeps, and the one-lane and eight-lane projections, both of which
//! evaluate [`distance::project`] (see the parent module's documentation).

use glam::Vec3A;

use super::LANES;
use super::state::{StateF32, for_each_particle, to_f32};
use crate::error::{Error, Result};
use crate::parallel::{ColourScatter, ColourScatterBuilder, ColourShare, ItemMut, PartitionedMut};
use crate::sim::contact::Collider;
use crate::sim::integrators::MassSpringStepOptions;
use crate::sim::model::distance::{self, Distance};
use crate::sim::system::{Energy, MassSpringSystem};
use crate::sim::xpbd::Xpbd;

/// Constraints per parallel task inside one XPBD colour; smaller colours run on one
/// thread.
const CONSTRAINTS_PER_TASK: usize = 2048;

/// [`CONSTRAINTS_PER_TASK`] in constraint blocks: a colour of at least this many blocks
/// per thread is split between the threads, and the largest colour caps the threads.
const BLOCKS_PER_TASK: usize = CONSTRAINTS_PER_TASK / LANES;

/// Particle slots of a constraint block: the ends `i, j` of each lane, interleaved
/// (`i` of lane `k` in slot `2k`, `j` in slot `2k + 1`).
const ENDS: usize = 2 * LANES;

/// Eight distance constraints of one colour, field by field (32 bytes a constraint),
/// with the per-substep constants of the projection precomputed (the substep `h` is
/// fixed by the settings): `alpha~ = alpha / h^2`, `gamma = alpha c / h` and the
/// reciprocal of the denominator `(1 + gamma)(w_i + w_j) + alpha~`, so a projection
/// costs one division (the normalization) instead of two. The ends are the item's slots
/// in the colouring ([`ColourScatter`]); the fields of eight constraints load as eight
/// registers. The last block of a colour may hold fewer: its padding lanes join the
/// block's first particle to itself with zero weights (a projection of coincident ends
/// moves nothing), and are never stored.
type ConstraintBlock = crate::parallel::ScatterItem<BlockConstants, ENDS>;

/// The per-lane constants of a [`ConstraintBlock`] (its data beside the ends).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
struct BlockConstants {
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

impl BlockConstants {
    /// Packs up to [`LANES`] constraints: their ends, interleaved, into `ends`
    /// (`2 constraints.len()` slots), their constants into the block.
    fn pack(constraints: &[ConstraintF32], ends: &mut [u32; ENDS]) -> Self {
        debug_assert!(constraints.len() <= LANES);
        let mut block = BlockConstants::default();
        for (lane, c) in constraints.iter().enumerate() {
            ends[2 * lane] = c.i;
            ends[2 * lane + 1] = c.j;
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
    /// The constraints in blocks of [`LANES`], colour by colour (a block is one item of
    /// the colouring).
    blocks: ColourScatter<BlockConstants, ENDS>,
    /// Colour `c` owns `blocks[colour_offsets[c]..colour_offsets[c + 1]]`.
    colour_offsets: Vec<usize>,
    /// Constraints of colour `c` (its last block holds the remainder modulo [`LANES`]).
    colour_lens: Vec<usize>,
    /// Lagrange multipliers, per block and lane.
    lambda: Vec<[f32; LANES]>,
    /// The threads the shares below were cut for (0: not yet).
    share_threads: usize,
    /// The blocks of every colour's thread shares ([`ColourScatter::share_bounds`]),
    /// which cut `lambda` in the same groups.
    share_bounds: Vec<usize>,
    /// The thread that owns each share (share `c threads + t`: thread `t`).
    share_owner: Vec<u32>,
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
        // The invariant the parallel and SIMD sweeps rely on, checked by the colouring
        // rather than assumed: no two constraints of a colour share a particle.
        let mut blocks = ColourScatterBuilder::new(state.pos.len());
        let mut colour_offsets = vec![0];
        let mut colour_lens = Vec::with_capacity(xpbd.colour_count());
        let mut colour = Vec::new();
        for c in 0..xpbd.colour_count() {
            colour.clear();
            for &k in &order[offsets[c]..offsets[c + 1]] {
                let [i, j] = s.ends[k];
                let (wi, wj) = (w[i as usize], w[j as usize]);
                let stiffness = s.stiffness[k];
                if wi + wj == 0.0 || stiffness == 0.0 {
                    continue;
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
            for chunk in colour.chunks(LANES) {
                let mut ends = [0; ENDS];
                let constants = BlockConstants::pack(chunk, &mut ends);
                blocks
                    .push(&ends[..2 * chunk.len()], constants)
                    .map_err(|e| Error::LinearAlgebra(format!("XPBD {e}")))?;
            }
            blocks.end_colour();
            colour_offsets.push(colour_offsets[c] + colour.len().div_ceil(LANES));
            colour_lens.push(colour.len());
        }
        let blocks = blocks.finish();
        debug_assert_eq!(blocks.colours(), colour_lens.len());
        let springs = (0..s.len())
            .map(|k| (s.ends[k][0], s.ends[k][1], s.rest[k], s.stiffness[k]))
            .collect();
        Ok(XpbdF32 {
            prev: state.pos.clone(),
            lambda: vec![[0.0; LANES]; blocks.len()],
            share_threads: 0,
            share_bounds: Vec::new(),
            share_owner: Vec::new(),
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

    /// Inverse masses (`0`: pinned).
    pub fn inverse_masses(&self) -> &[f32] {
        &self.state.inv_mass
    }

    /// The colliders, to move between steps (a body's capsules follow its bones). Their
    /// count is the system's; the shapes are not re-checked, so keep radii positive.
    pub fn colliders_mut(&mut self) -> &mut [Collider] {
        &mut self.state.colliders
    }

    /// Drives pinned particle `i`: it is put at `position` now and moves with `velocity`
    /// through the coming substeps (a pinned particle is advanced by `x += h v` and
    /// never projected), which is how an animated attachment is followed between steps.
    ///
    /// Errors: `i` out of range or not pinned, non-finite values.
    pub fn set_pinned(&mut self, i: usize, position: Vec3A, velocity: Vec3A) -> Result<()> {
        match self.state.inv_mass.get(i) {
            None => Err(Error::invalid_parameter(
                "particle",
                format!("particle {i} does not exist ({} particles)", self.len()),
            )),
            Some(&w) if w != 0.0 => Err(Error::invalid_parameter(
                "particle",
                format!("particle {i} is not pinned; only pinned particles are driven"),
            )),
            _ if !(position.is_finite() && velocity.is_finite()) => Err(Error::invalid_parameter(
                "particle",
                format!("particle {i}: target not finite"),
            )),
            _ => {
                self.state.pos[i] = position;
                self.state.vel[i] = velocity;
                Ok(())
            }
        }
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
    /// Every sweep of the substep runs in one lock-step job ([`ColourScatter::sweeps`]):
    /// each thread projects its share of a colour, then waits at the barrier before the
    /// next colour (a colour's constraints share no particle, so the shares are
    /// independent; the next colour reads what this one wrote). Colours too small to be
    /// worth splitting are projected by the first thread alone, and the job has no more
    /// threads than the largest colour has tasks ([`BLOCKS_PER_TASK`]), so a small
    /// system runs on the calling thread, without barriers. The multipliers are cut
    /// like the shares, one [`PartitionedMut`] group per share.
    fn sweeps(&mut self) {
        let threads = self.blocks.sweep_threads(BLOCKS_PER_TASK);
        if threads != self.share_threads {
            // Only when the pool changes: no allocation in the steady state.
            self.blocks
                .share_bounds(threads, BLOCKS_PER_TASK, &mut self.share_bounds);
            self.share_owner.clear();
            let shares = self.blocks.colours() * threads;
            self.share_owner
                .extend((0..shares).map(|g| (g % threads) as u32));
            self.share_threads = threads;
        }
        let lambda = PartitionedMut::owned_groups(
            &mut self.lambda,
            &self.share_bounds,
            1,
            &self.share_owner,
            threads,
        );
        let prev = &self.prev;
        let offsets = &self.colour_offsets;
        let lens = &self.colour_lens;
        self.blocks.sweeps(
            &mut self.state.pos,
            self.settings.iterations,
            threads,
            BLOCKS_PER_TASK,
            |thread, _| lambda.claim(thread),
            |lambda, mut share| {
                let c = share.colour();
                let mine = share.range();
                // Valid lanes of the share's last block: all, unless it is the colour's
                // last block.
                let last = if mine.end == offsets[c + 1] {
                    lens[c] - (offsets[c + 1] - offsets[c] - 1) * LANES
                } else {
                    LANES
                };
                let blocks = share.items();
                let lambda = lambda.group(share.index());
                project(blocks, lambda, last, &mut share, prev);
            },
        );
    }
}

/// Read and write access to the positions of the ends of the blocks being projected:
/// the whole position slice (serial sweeps and the tests), or a thread's share of a
/// colour ([`ColourShare`]).
trait Positions {
    /// The ends of one block.
    type Ends<'a>: EndPositions
    where
        Self: 'a;

    /// The ends of `block`, the `b`-th of the blocks being projected.
    fn ends<'a>(&'a mut self, b: usize, block: &'a ConstraintBlock) -> Self::Ends<'a>;
}

/// The positions of one block's ends, by slot (`i` of lane `k` in slot `2k`, `j` in
/// slot `2k + 1`).
trait EndPositions {
    /// The particle of slot `slot`.
    fn index(&self, slot: usize) -> usize;
    /// Its position.
    fn get(&self, slot: usize) -> Vec3A;
    /// Writes its position.
    fn set(&mut self, slot: usize, value: Vec3A);
}

impl Positions for &mut [Vec3A] {
    type Ends<'a>
        = SliceEnds<'a>
    where
        Self: 'a;

    #[inline(always)]
    fn ends<'a>(&'a mut self, _: usize, block: &'a ConstraintBlock) -> SliceEnds<'a> {
        SliceEnds {
            pos: self,
            ends: block.ends(),
        }
    }
}

/// One block's ends in the whole position slice (indexing checks the bounds).
struct SliceEnds<'a> {
    pos: &'a mut [Vec3A],
    ends: &'a [u32; ENDS],
}

impl EndPositions for SliceEnds<'_> {
    #[inline(always)]
    fn index(&self, slot: usize) -> usize {
        self.ends[slot] as usize
    }
    #[inline(always)]
    fn get(&self, slot: usize) -> Vec3A {
        self.pos[self.index(slot)]
    }
    #[inline(always)]
    fn set(&mut self, slot: usize, value: Vec3A) {
        let i = self.index(slot);
        self.pos[i] = value;
    }
}

/// A thread's share of a colour: the blocks being projected must be its
/// [`ColourShare::items`] (block `b` is item `b`; the ends come from the colouring).
impl Positions for &mut ColourShare<'_, BlockConstants, Vec3A, ENDS> {
    type Ends<'a>
        = ItemMut<'a, Vec3A, ENDS>
    where
        Self: 'a;

    #[inline(always)]
    fn ends<'a>(&'a mut self, b: usize, _: &'a ConstraintBlock) -> ItemMut<'a, Vec3A, ENDS> {
        self.item(b)
    }
}

impl EndPositions for ItemMut<'_, Vec3A, ENDS> {
    #[inline(always)]
    fn index(&self, slot: usize) -> usize {
        ItemMut::index(self, slot)
    }
    #[inline(always)]
    fn get(&self, slot: usize) -> Vec3A {
        ItemMut::get(self, slot)
    }
    #[inline(always)]
    fn set(&mut self, slot: usize, value: Vec3A) {
        ItemMut::set(self, slot, value)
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
        let mut ends = pos.ends(b, block);
        for lane in 0..lanes {
            project_lane(block, lane, &mut l[lane], &mut ends, prev);
        }
    }
}

/// One XPBD projection ([`distance::project`]); `dlambda = 0` for coincident ends.
#[inline(always)]
fn project_lane(
    block: &ConstraintBlock,
    lane: usize,
    l: &mut f32,
    ends: &mut impl EndPositions,
    prev: &[Vec3A],
) {
    let (si, sj) = (2 * lane, 2 * lane + 1);
    let (i, j) = (ends.index(si), ends.index(sj));
    let constants = Distance {
        rest: block.rest[lane],
        alpha_tilde: block.alpha_tilde[lane],
        gamma: block.gamma[lane],
        inv_denominator: block.inv_denominator[lane],
    };
    let (wi, wj) = (block.wi[lane], block.wj[lane]);
    let (a, b) = (ends.get(si), ends.get(sj));
    let (a, b, dl) = distance::project(a, b, prev[i], prev[j], wi, wj, *l, &constants);
    *l += dl;
    ends.set(si, a);
    ends.set(sj, b);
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
        let mut ends = pos.ends(k, block);
        let a = lanes_of(std::array::from_fn(|k| ends.get(2 * k)));
        let b = lanes_of(std::array::from_fn(|k| ends.get(2 * k + 1)));
        let pi = lanes_of(std::array::from_fn(|k| prev[ends.index(2 * k)]));
        let pj = lanes_of(std::array::from_fn(|k| prev[ends.index(2 * k + 1)]));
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
            ends.set(2 * k, Vec3A::from(new_a[k]));
            ends.set(2 * k + 1, Vec3A::from(new_b[k]));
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

    /// A constraint block is 256 bytes (its ends, then its constants, 32-byte aligned);
    /// the colours of the colouring are the blocks' colours; the padding lanes of a
    /// colour's last block join its first particle to itself with zero weights, and
    /// every valid lane joins two distinct particles.
    #[test]
    fn blocks_are_the_colourings_items() {
        assert_eq!(std::mem::size_of::<ConstraintBlock>(), 256);
        assert_eq!(std::mem::align_of::<ConstraintBlock>(), 32);
        let fast = XpbdF32::new(&hanging(37), settings(1.0 / 60.0, 1, 1)).unwrap();
        assert_eq!(fast.blocks.colours(), fast.colour_count());
        let mut padded = 0;
        for c in 0..fast.colour_count() {
            let r = fast.colour_offsets[c]..fast.colour_offsets[c + 1];
            assert_eq!(fast.blocks.colour(c), r);
            for b in r.clone() {
                let block = &fast.blocks[b];
                let ends = block.ends();
                let lanes = if b + 1 == r.end {
                    fast.colour_lens[c] - (r.len() - 1) * LANES
                } else {
                    LANES
                };
                for k in 0..LANES {
                    if k < lanes {
                        assert_ne!(ends[2 * k], ends[2 * k + 1]);
                        assert!(block.wi[k] + block.wj[k] > 0.0);
                    } else {
                        assert_eq!([ends[2 * k], ends[2 * k + 1]], [ends[0]; 2]);
                        assert_eq!((block.wi[k], block.wj[k]), (0.0, 0.0));
                        padded += 1;
                    }
                }
            }
        }
        assert!(padded > 0);
    }
}
