//! Extended position-based dynamics for distance constraints (Macklin, Muller and
//! Chentanez 2016, "XPBD: position-based simulation of compliant constrained dynamics";
//! Macklin, Storey, Lu, Terdiman, Chentanez, Jeschke and Muller 2019, "Small steps in
//! physics simulation").
//!
//! Every spring becomes a distance constraint `C = |p_i - p_j| - L` with compliance
//! `alpha = 1/k` and damping `beta = c`. A substep of `h`:
//!
//! 1. predict: `v += h a_ext` (gravity, drag), `p = x + h v`;
//! 2. `iterations` Gauss-Seidel sweeps over the constraints, each (with
//!    `alpha~ = alpha / h^2`, `gamma = alpha~ beta h^2 / h = alpha beta / h`,
//!    `n = (p_i - p_j)/|p_i - p_j|`, `w` inverse masses) applying
//!
//!    ```text
//!    dlambda = (-C - alpha~ lambda - gamma n.((p_i - x_i) - (p_j - x_j)))
//!              / ((1 + gamma)(w_i + w_j) + alpha~)
//!    lambda += dlambda,  p_i += w_i dlambda n,  p_j -= w_j dlambda n
//!    ```
//!
//!    (Macklin et al. 2016, equations 18 and 26; the projection is defined once in
//!    [`super::model::distance`]);
//! 3. `v = (p - x)/h`, `x = p`.
//!
//! The small-steps recipe is many substeps with one iteration each. The constraints are
//! greedily edge-coloured once so that no two in a colour share a particle; a colour is
//! then a batch whose projections are independent and, when large, run in parallel
//! (Gauss-Seidel between colours, Jacobi-free within).

use glam::DVec3;
use rayon::prelude::*;

use super::integrators::MassSpringStepOptions;
use super::model::distance::{self, Distance};
use super::system::MassSpringSystem;
use crate::error::Result;

/// One distance constraint, laid out for the sweep.
#[derive(Clone, Copy, Debug)]
struct Constraint {
    /// The spring this constraint was made from (its index in `system.springs`).
    spring: u32,
    i: u32,
    j: u32,
    /// Inverse masses of the ends (fixed once the simulator is built).
    wi: f64,
    wj: f64,
    rest: f64,
    compliance: f64,
    damping: f64,
}

/// Constraints per parallel task inside a colour; colours smaller than twice this run
/// serially.
const CONSTRAINTS_PER_TASK: usize = 1024;

/// XPBD's coloured constraints and multipliers.
#[derive(Debug)]
pub struct Xpbd {
    constraints: Vec<Constraint>,
    /// Colour `c` owns `constraints[colour_offsets[c]..colour_offsets[c + 1]]`.
    colour_offsets: Vec<usize>,
    lambda: Vec<f64>,
}

/// A raw pointer to the positions shared by the tasks of one colour, which touch
/// pairwise distinct particles.
#[derive(Clone, Copy)]
struct SharedPositions(*mut DVec3);
// SAFETY: used only inside one colour, whose constraints touch pairwise distinct
// particles, so no two tasks ever access the same element.
unsafe impl Send for SharedPositions {}
unsafe impl Sync for SharedPositions {}

impl Xpbd {
    /// Colours `system`'s springs into independent batches (and records the end masses:
    /// pin particles before building the simulator).
    pub fn new(system: &MassSpringSystem) -> Result<Self> {
        let springs = &system.springs;
        let n = system.len();
        // Greedy edge colouring: each constraint takes the lowest colour free at both ends.
        // `used[p]` is a bit set of the colours at particle p (colours beyond 64 fall back
        // to a linear search in `extra`).
        let mut used = vec![0u64; n];
        let mut extra: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut colour = Vec::with_capacity(springs.len());
        for &[i, j] in &springs.ends {
            let (i, j) = (i as usize, j as usize);
            let taken = used[i] | used[j];
            let c = if taken != u64::MAX {
                (!taken).trailing_zeros() as usize
            } else {
                let mut c = 64;
                while extra[i].contains(&c) || extra[j].contains(&c) {
                    c += 1;
                }
                c
            };
            if c < 64 {
                used[i] |= 1 << c;
                used[j] |= 1 << c;
            } else {
                extra[i].push(c);
                extra[j].push(c);
            }
            colour.push(c);
        }
        let colours = colour.iter().copied().max().map_or(0, |c| c + 1);
        let mut colour_offsets = vec![0usize; colours + 1];
        for &c in &colour {
            colour_offsets[c + 1] += 1;
        }
        for c in 0..colours {
            colour_offsets[c + 1] += colour_offsets[c];
        }
        let mut fill = colour_offsets.clone();
        let mut constraints = vec![
            Constraint {
                spring: 0,
                i: 0,
                j: 0,
                wi: 0.0,
                wj: 0.0,
                rest: 0.0,
                compliance: 0.0,
                damping: 0.0,
            };
            springs.len()
        ];
        for s in 0..springs.len() {
            let [i, j] = springs.ends[s];
            let k = springs.stiffness[s];
            let w = &system.particles.inv_mass;
            constraints[fill[colour[s]]] = Constraint {
                spring: s as u32,
                i,
                j,
                wi: w[i as usize],
                wj: w[j as usize],
                rest: springs.rest[s],
                compliance: if k > 0.0 { 1.0 / k } else { f64::INFINITY },
                damping: springs.damping[s],
            };
            fill[colour[s]] += 1;
        }
        Ok(Xpbd {
            lambda: vec![0.0; constraints.len()],
            constraints,
            colour_offsets,
        })
    }

    /// Number of colours (independent batches).
    pub fn colour_count(&self) -> usize {
        self.colour_offsets.len() - 1
    }

    /// Colour boundaries of the sweep order: colour `c` owns sweep slots
    /// `colour_offsets()[c]..colour_offsets()[c + 1]` (length `colour_count() + 1`).
    pub fn colour_offsets(&self) -> &[usize] {
        &self.colour_offsets
    }

    /// The spring projected at each sweep slot, in sweep order (colour by colour, springs
    /// of a colour in increasing index). A GPU sweep that projects the same springs in
    /// the same colours reproduces this Gauss-Seidel order exactly.
    pub fn sweep_order(&self) -> impl ExactSizeIterator<Item = usize> + '_ {
        self.constraints.iter().map(|c| c.spring as usize)
    }

    /// One XPBD substep of `h` with `settings.iterations` sweeps.
    pub(crate) fn substep(
        &mut self,
        system: &mut MassSpringSystem,
        h: f64,
        settings: &MassSpringStepOptions,
    ) {
        let env = system.environment;
        let p = &mut system.particles;
        for i in 0..p.len() {
            let w = p.inv_mass[i];
            if w > 0.0 {
                let v = p.vel[i];
                p.vel[i] = v + h * (env.gravity - env.drag * w * (v - env.wind));
            }
            p.pos[i] += h * p.vel[i];
        }
        self.lambda.fill(0.0);
        for _ in 0..settings.iterations {
            self.sweep(&mut p.pos, &p.prev_pos, h);
        }
        for i in 0..p.len() {
            p.vel[i] = (p.pos[i] - p.prev_pos[i]) / h;
        }
    }

    /// One Gauss-Seidel sweep over all colours.
    pub(crate) fn sweep(&mut self, pos: &mut [DVec3], prev: &[DVec3], h: f64) {
        let inv_h = 1.0 / h;
        let inv_h2 = inv_h * inv_h;
        for c in 0..self.colour_count() {
            let range = self.colour_offsets[c]..self.colour_offsets[c + 1];
            let constraints = &self.constraints[range.clone()];
            let lambda = &mut self.lambda[range];
            if constraints.len() >= 2 * CONSTRAINTS_PER_TASK {
                let shared = SharedPositions(pos.as_mut_ptr());
                constraints
                    .par_chunks(CONSTRAINTS_PER_TASK)
                    .zip(lambda.par_chunks_mut(CONSTRAINTS_PER_TASK))
                    .for_each(move |(chunk, lambda)| {
                        let shared = shared;
                        for (con, l) in chunk.iter().zip(lambda) {
                            // SAFETY: the constraints of one colour touch pairwise
                            // distinct particles (see `Xpbd::new`), all in range.
                            unsafe {
                                let pi = &mut *shared.0.add(con.i as usize);
                                let pj = &mut *shared.0.add(con.j as usize);
                                project(con, l, pi, pj, prev, inv_h, inv_h2);
                            }
                        }
                    });
            } else {
                for (con, l) in constraints.iter().zip(lambda) {
                    let (i, j) = (con.i as usize, con.j as usize);
                    let (pi, pj) = two_mut(pos, i, j);
                    project(con, l, pi, pj, prev, inv_h, inv_h2);
                }
            }
        }
    }
}

/// Mutable references to two distinct elements.
#[inline]
fn two_mut(pos: &mut [DVec3], i: usize, j: usize) -> (&mut DVec3, &mut DVec3) {
    if i < j {
        let (a, b) = pos.split_at_mut(j);
        (&mut a[i], &mut b[0])
    } else {
        let (a, b) = pos.split_at_mut(i);
        (&mut b[0], &mut a[j])
    }
}

/// The XPBD update of one distance constraint (module documentation, step 2): the
/// projection of [`distance::project`] with this substep's constants.
#[inline]
#[allow(clippy::too_many_arguments)]
fn project(
    con: &Constraint,
    lambda: &mut f64,
    pi: &mut DVec3,
    pj: &mut DVec3,
    prev: &[DVec3],
    inv_h: f64,
    inv_h2: f64,
) {
    let (wi, wj) = (con.wi, con.wj);
    let wsum = wi + wj;
    if wsum == 0.0 || con.compliance.is_infinite() {
        return;
    }
    let constants = Distance::new(con.rest, con.compliance, con.damping, wsum, inv_h, inv_h2);
    let (i, j) = (con.i as usize, con.j as usize);
    let (a, b, dl) = distance::project(*pi, *pj, prev[i], prev[j], wi, wj, *lambda, &constants);
    *lambda += dl;
    *pi = a;
    *pj = b;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ClothParams, cloth_grid};

    /// The safety condition of the parallel sweep: no two constraints of a colour share a
    /// particle; and every spring is in exactly one colour.
    #[test]
    fn colours_are_independent_sets() {
        let cloth = cloth_grid(40, 30, 1.0, 1.0, &ClothParams::default()).unwrap();
        let xpbd = Xpbd::new(&cloth).unwrap();
        assert_eq!(xpbd.constraints.len(), cloth.springs.len());
        for c in 0..xpbd.colour_count() {
            let mut seen = vec![false; cloth.len()];
            for con in &xpbd.constraints[xpbd.colour_offsets[c]..xpbd.colour_offsets[c + 1]] {
                for p in [con.i as usize, con.j as usize] {
                    assert!(!seen[p], "colour {c} touches particle {p} twice");
                    seen[p] = true;
                }
            }
        }
        // A grid cloth with bending springs has degree 12 at interior particles; greedy
        // colouring needs at least that many colours and far fewer than the springs.
        assert!(xpbd.colour_count() >= 12 && xpbd.colour_count() < 40);
    }

    /// The public sweep order names every spring once, each slot's constraint joins that
    /// spring's ends, and the colour offsets bound the slots.
    #[test]
    fn sweep_order_is_a_permutation_of_the_springs() {
        let cloth = cloth_grid(9, 7, 1.0, 1.0, &ClothParams::default()).unwrap();
        let xpbd = Xpbd::new(&cloth).unwrap();
        let order: Vec<usize> = xpbd.sweep_order().collect();
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..cloth.springs.len()).collect::<Vec<_>>());
        for (con, &s) in xpbd.constraints.iter().zip(&order) {
            assert_eq!([con.i, con.j], cloth.springs.ends[s]);
        }
        let offsets = xpbd.colour_offsets();
        assert_eq!(offsets.len(), xpbd.colour_count() + 1);
        assert_eq!((offsets[0], offsets[xpbd.colour_count()]), (0, order.len()));
    }

    /// The parallel sweep of large colours gives exactly the serial Gauss-Seidel result
    /// in the same constraint order (the projections of a colour commute).
    #[test]
    fn parallel_sweep_equals_serial_sweep() {
        let mut cloth = cloth_grid(128, 128, 1.0, 1.0, &ClothParams::default()).unwrap();
        for (k, p) in cloth.particles.pos.iter_mut().enumerate() {
            p.z = 0.01 * ((k * 7919) % 13) as f64;
        }
        let prev = cloth.particles.pos.clone();
        let mut xpbd = Xpbd::new(&cloth).unwrap();
        assert!((0..xpbd.colour_count()).any(|c| xpbd.colour_offsets[c + 1]
            - xpbd.colour_offsets[c]
            >= 2 * CONSTRAINTS_PER_TASK));
        let h = 1.0 / 60.0;
        let mut parallel = cloth.particles.pos.clone();
        xpbd.sweep(&mut parallel, &prev, h);
        let mut serial = cloth.particles.pos.clone();
        let mut lambda = vec![0.0; xpbd.constraints.len()];
        for (con, l) in xpbd.constraints.iter().zip(lambda.iter_mut()) {
            let (pi, pj) = two_mut(&mut serial, con.i as usize, con.j as usize);
            project(con, l, pi, pj, &prev, 1.0 / h, 1.0 / (h * h));
        }
        assert_eq!(parallel, serial);
        assert_eq!(xpbd.lambda, lambda);
        assert!(parallel != cloth.particles.pos);
    }
}
