//! Projective dynamics for mass-spring systems: the local-global solver of Liu, Bargteil,
//! O'Brien and Kavan 2013 ("Fast simulation of mass-spring systems"), the spring case of
//! Bouaziz, Martin, Liu, Kavan and Pauly 2014 ("Projective dynamics").
//!
//! Backward Euler's positions minimize the incremental potential
//!
//! ```text
//! 1/(2 h^2) |x - y|_M^2 + sum_s 1/2 k_s |x_i - x_j - d_s|^2
//!                       + sum_s c_s/(2h) |(x_i - x_j) - (x^n_i - x^n_j)|^2,
//! y = x^n + h v^n + h^2 M^-1 F_ext,
//! ```
//!
//! over the positions `x` and the auxiliary spring vectors `d_s` with `|d_s| = L_s`
//! (minimizing over `d_s` first gives back the spring energy `1/2 k (l - L)^2`). The last
//! term is the damping: it resists the relative velocity of the ends (in all directions,
//! unlike the spring-axis damping of the explicit schemes) and keeps the matrix constant.
//! Alternate:
//!
//! - **local**: `d_s = L_s (x_i - x_j) / |x_i - x_j|`, per spring;
//! - **global**: `(M/h^2 + sum_s (k_s + c_s/h) A_s A_s^T) x = M y/h^2
//!   + sum_s A_s (k_s d_s + c_s/h (x^n_i - x^n_j))`, with `A_s = e_i - e_j`.
//!
//! The global matrix depends only on the topology, masses and `h`: it is factorized once
//! (pinned particles eliminated as known values, [`crate::linalg::FixedSolver`]) and each
//! iteration is one pair of triangular sweeps over the three coordinates at once.
//!
//! The global step is taken as a correction, `x += A^-1 (b - A x)`, with the residual
//! `b - A x` in f64 and the sweeps in f32 ([`crate::linalg::FixedSolver::solve_vec3_f32_sweeps`]):
//! mixed-precision iterative refinement. In exact arithmetic this is `x = A^-1 b`, the
//! same iterate; in floating point the f32 sweeps err by f32 rounding times the
//! condition number *relative to the correction*, which shrinks as the local-global
//! iteration converges, while the fixed point (`b(x) = A x`, checked in f64) is the f64
//! one. The sweeps then read half the bytes (the factor of an 81 x 81 cloth, 547k values,
//! fits a 4 MiB L2 cache in f32 and not in f64) and update a row with one SIMD operation.
//!
//! Each substep runs on two threads: the caller's and a helper that spins for the whole
//! substep (`with_pair` in the crate's parallel module), taking half of the spring
//! pass, half of the per-particle gather and one of the two subtrees of each triangular
//! sweep (the supernodal split of [`crate::linalg::SparseCholesky::solve_vec3`]). Forty
//! short parallel sections a frame are too short to wake a sleeping rayon worker for
//! each.

use glam::DVec3;
use nalgebra_sparse::{CooMatrix, CsrMatrix};

use super::integrators::MassSpringStepOptions;
use super::system::MassSpringSystem;
use crate::error::Result;
use crate::linalg::{CholeskyOptions, FixedSolver, NullSpace};
use crate::parallel::{Join, with_pair_if};

/// The prefactored global step and work arrays.
#[derive(Debug)]
pub struct Projective {
    solver: FixedSolver,
    /// `m_i / h^2` per particle (0 for pinned ones), for the residual.
    mass_over_h2: Vec<f64>,
    /// Whether the global step's sweeps run in f32 (the default; see the module
    /// documentation); tests compare against the f64 sweeps.
    single_precision_sweeps: bool,
    h: f64,
    /// Zero corrections of the pinned particles (their positions are set from the
    /// prediction before the first iteration and never change).
    zero_corrections: Vec<DVec3>,
    y: Vec<DVec3>,
    /// The residual `b - A x` of the current iteration.
    rhs: Vec<DVec3>,
    /// The correction `A^-1 (b - A x)`.
    correction: Vec<DVec3>,
    x: Vec<DVec3>,
    /// The springs' ends, `k_s L_s` and `c_s / h`, packed in one array (the local step
    /// streams it once per iteration).
    packed: Vec<PackedSpring>,
    /// The constant part of the right-hand side over a substep, per particle:
    /// `M y / h^2 + sum_s +-c_s/h (x^n_i - x^n_j)`.
    inertia: Vec<DVec3>,
    /// Per-spring `k_s d_s` of the current iteration (the damping terms of the
    /// substep first).
    terms: Vec<DVec3>,
}

/// One spring as the local step reads it.
#[derive(Clone, Copy, Debug)]
struct PackedSpring {
    ends: [u32; 2],
    /// `k_s L_s`: the local step's `k_s d_s` is this times the unit spring direction.
    stiffness_times_rest: f64,
    /// `c_s / h`.
    damping_over_h: f64,
    /// `w_s = k_s + c_s / h`, the spring's weight in the global matrix.
    weight: f64,
}

/// The local step and the matrix product of each spring in `springs`:
/// `out[s] = e_s (k_s L_s / |e_s| - w_s)` with `e_s = x_i - x_j` (no projection for
/// `|e_s| = 0`). Four springs at a time: the squared lengths are computed per spring and
/// the square roots and divisions, the expensive part, run as one four-lane instruction
/// each on CPUs with AVX2 (chosen at run time). Both are correctly rounded, so the
/// results are the bits of the one-spring formula on every path.
fn spring_terms(springs: &[PackedSpring], x: &[DVec3], out: &mut [DVec3]) {
    #[cfg(target_arch = "x86_64")]
    if crate::rig::simd::available() {
        // SAFETY: the CPU has AVX2 (checked above).
        return unsafe { spring_terms_avx2(springs, x, out) };
    }
    spring_terms_one_at_a_time(springs, x, out);
}

/// [`spring_terms`] for one spring.
#[inline(always)]
fn spring_term(spring: &PackedSpring, x: &[DVec3]) -> DVec3 {
    let [i, j] = spring.ends;
    let e = x[i as usize] - x[j as usize];
    let l = e.length_squared().sqrt();
    let projected = if l > 0.0 {
        spring.stiffness_times_rest / l
    } else {
        0.0
    };
    e * (projected - spring.weight)
}

/// [`spring_terms`] one spring at a time (the portable path).
fn spring_terms_one_at_a_time(springs: &[PackedSpring], x: &[DVec3], out: &mut [DVec3]) {
    for (o, spring) in out.iter_mut().zip(springs) {
        *o = spring_term(spring, x);
    }
}

/// [`spring_terms`] with four-lane square roots and divisions.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn spring_terms_avx2(springs: &[PackedSpring], x: &[DVec3], out: &mut [DVec3]) {
    use std::arch::x86_64::*;
    let len = out.len().min(springs.len());
    let (out, springs) = (&mut out[..len], &springs[..len]);
    let mut outs = out.chunks_exact_mut(4);
    let mut four = springs.chunks_exact(4);
    for (o, s) in (&mut outs).zip(&mut four) {
        let e: [DVec3; 4] =
            std::array::from_fn(|k| x[s[k].ends[0] as usize] - x[s[k].ends[1] as usize]);
        let mut factor = [0.0f64; 4];
        // SAFETY: register arithmetic and a store of four doubles into `factor`.
        unsafe {
            let l2 = _mm256_setr_pd(
                e[0].length_squared(),
                e[1].length_squared(),
                e[2].length_squared(),
                e[3].length_squared(),
            );
            let kl = _mm256_setr_pd(
                s[0].stiffness_times_rest,
                s[1].stiffness_times_rest,
                s[2].stiffness_times_rest,
                s[3].stiffness_times_rest,
            );
            let w = _mm256_setr_pd(s[0].weight, s[1].weight, s[2].weight, s[3].weight);
            let l = _mm256_sqrt_pd(l2);
            let positive = _mm256_cmp_pd::<_CMP_GT_OQ>(l, _mm256_setzero_pd());
            let projected = _mm256_and_pd(_mm256_div_pd(kl, l), positive);
            _mm256_storeu_pd(factor.as_mut_ptr(), _mm256_sub_pd(projected, w));
        }
        for k in 0..4 {
            o[k] = e[k] * factor[k];
        }
    }
    spring_terms_one_at_a_time(four.remainder(), x, outs.into_remainder());
}

/// Particles below which the whole iteration runs on one thread: its sweeps are then a
/// few microseconds, too short for a split to pay.
const PARTICLES_TO_PAIR: usize = 256;

/// Items below which a pass of the iteration runs on one thread.
const ITEMS_PER_SPLIT: usize = 4096;

/// `kernel(first, part)` on the two halves of `out` (`first` the index of `part[0]`), on
/// the two threads of `pair` for long arrays, else on the whole of it.
fn split_halves<T: Send>(pair: &impl Join, out: &mut [T], kernel: impl Fn(usize, &mut [T]) + Sync) {
    if out.len() >= ITEMS_PER_SPLIT {
        let half = out.len() / 2;
        let (first, second) = out.split_at_mut(half);
        let kernel = &kernel;
        pair.join(|| kernel(0, first), || kernel(half, second));
    } else {
        kernel(0, out);
    }
}

/// `out[k] = value(k)`, split as [`split_halves`].
fn fill_split(pair: &impl Join, out: &mut [DVec3], value: impl Fn(usize) -> DVec3 + Sync) {
    split_halves(pair, out, |first, part| {
        for (k, o) in part.iter_mut().enumerate() {
            *o = value(first + k);
        }
    });
}

impl Projective {
    /// Assembles and factorizes the global matrix of `system` for substeps of `h`.
    pub fn new(system: &MassSpringSystem, h: f64) -> Result<Self> {
        let n = system.len();
        let w = &system.particles.inv_mass;
        let springs = &system.springs;
        let mut coo = CooMatrix::new(n, n);
        let mass_over_h2: Vec<f64> = (0..n)
            .map(|i| {
                if w[i] > 0.0 {
                    1.0 / (w[i] * h * h)
                } else {
                    0.0
                }
            })
            .collect();
        let packed: Vec<PackedSpring> = (0..springs.len())
            .map(|s| PackedSpring {
                ends: springs.ends[s],
                stiffness_times_rest: springs.stiffness[s] * springs.rest[s],
                damping_over_h: springs.damping[s] / h,
                weight: springs.stiffness[s] + springs.damping[s] / h,
            })
            .collect();
        // Pinned rows get a unit diagonal; they are eliminated as known values anyway.
        for (i, &m) in mass_over_h2.iter().enumerate() {
            coo.push(i, i, if m > 0.0 { m } else { 1.0 });
        }
        for spring in &packed {
            let [i, j] = spring.ends;
            let (i, j) = (i as usize, j as usize);
            let k = spring.weight;
            coo.push(i, i, k);
            coo.push(j, j, k);
            coo.push(i, j, -k);
            coo.push(j, i, -k);
        }
        let a = CsrMatrix::from(&coo);
        let pinned: Vec<usize> = (0..n).filter(|&i| w[i] == 0.0).collect();
        let solver = FixedSolver::with_options(
            &a,
            &pinned,
            NullSpace::Definite,
            // Two-thread sweeps where the elimination tree forks, through the substep's
            // spinning helper thread (`with_pair`).
            &CholeskyOptions::default(),
        )?;
        let zeros = vec![DVec3::ZERO; n];
        Ok(Projective {
            packed,
            solver,
            mass_over_h2,
            single_precision_sweeps: true,
            h,
            zero_corrections: vec![DVec3::ZERO; pinned.len()],
            y: zeros.clone(),
            rhs: zeros.clone(),
            correction: zeros.clone(),
            inertia: zeros.clone(),
            terms: vec![DVec3::ZERO; springs.len()],
            x: zeros,
        })
    }

    /// Nonzeros of the Cholesky factor of the global matrix.
    pub fn factor_nnz(&self) -> usize {
        self.solver.cholesky().factor_nnz()
    }

    /// The substep the matrix was factorized for.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// One projective-dynamics substep with `settings.iterations` local-global
    /// iterations.
    pub(crate) fn substep(
        &mut self,
        system: &mut MassSpringSystem,
        h: f64,
        settings: &MassSpringStepOptions,
    ) -> Result<()> {
        debug_assert!((h - self.h).abs() <= 1e-12 * self.h);
        let env = system.environment;
        let p = &system.particles;
        let n = p.len();
        for i in 0..n {
            let w = p.inv_mass[i];
            let a = if w > 0.0 {
                env.gravity - env.drag * w * (p.vel[i] - env.wind)
            } else {
                DVec3::ZERO
            };
            self.y[i] = p.pos[i] + h * p.vel[i] + h * h * a;
        }
        // Pinned particles take their prediction here and receive zero corrections.
        self.x.copy_from_slice(&self.y);
        let springs = &system.springs;
        let p = &system.particles;
        // The iteration alternates short passes with the sweeps: one helper thread
        // spins for the whole substep and takes half of each split (none for a system
        // too small to split: there every join runs inline).
        let split = self.x.len() >= PARTICLES_TO_PAIR;
        with_pair_if(split, |pair| -> Result<()> {
            // The damping terms depend on the substep's start only: gathered once into
            // the constant part of the right-hand side.
            let packed = &self.packed;
            fill_split(pair, &mut self.terms, |s| {
                let spring = packed[s];
                let [i, j] = spring.ends;
                spring.damping_over_h * (p.pos[i as usize] - p.pos[j as usize])
            });
            for (i, m) in self.inertia.iter_mut().enumerate() {
                // `m_i / h^2` is 0 for pinned particles.
                let mut constant = self.mass_over_h2[i] * self.y[i];
                for &(s, sign) in springs.incident(i) {
                    constant += sign * self.terms[s as usize];
                }
                *m = constant;
            }
            for _ in 0..settings.iterations {
                // The residual b - A x of the global system. With e_s = x_i - x_j and
                // A = M/h^2 + sum_s w_s A_s A_s^T, it is, per particle,
                // r_i = m_i/h^2 (y_i - x_i) + sum_s +-(k_s d_s + c_s/h x^n_ij - w_s e_s):
                // the local step's k_s d_s = k_s L_s e_s / |e_s| and the matrix product
                // share one pass over the springs, then each particle gathers its springs.
                let x = &self.x;
                split_halves(pair, &mut self.terms, |first, part| {
                    spring_terms(&packed[first..first + part.len()], x, part)
                });
                let terms = &self.terms;
                let inertia = &self.inertia;
                let mass_over_h2 = &self.mass_over_h2;
                fill_split(pair, &mut self.rhs, |i| {
                    let mut sum = inertia[i] - mass_over_h2[i] * x[i];
                    for &(s, sign) in springs.incident(i) {
                        sum += sign * terms[s as usize];
                    }
                    sum
                });
                if self.single_precision_sweeps {
                    self.solver.solve_vec3_f32_sweeps_joined(
                        Some(&self.rhs),
                        &self.zero_corrections,
                        &mut self.correction,
                        pair,
                    )?;
                } else {
                    self.solver.solve_vec3(
                        Some(&self.rhs),
                        &self.zero_corrections,
                        &mut self.correction,
                    )?;
                }
                for (x, d) in self.x.iter_mut().zip(&self.correction) {
                    *x += *d;
                }
            }
            Ok(())
        })?;
        let p = &mut system.particles;
        for i in 0..n {
            p.vel[i] = (self.x[i] - p.pos[i]) / h;
            p.pos[i] = self.x[i];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::test_cloth::hanging;

    /// The four-lane spring terms give the bits of the one-spring formula, zero-length
    /// springs included.
    #[test]
    fn spring_terms_paths_agree_bit_for_bit() {
        let x: Vec<DVec3> = (0..40)
            .map(|k| {
                let k = k as f64;
                DVec3::new((k * 0.37).sin(), (k * 0.91).cos(), 0.1 * k)
            })
            .collect();
        let springs: Vec<PackedSpring> = (0..37u32)
            .map(|s| PackedSpring {
                // Spring 5 joins a particle to itself (zero length).
                ends: if s == 5 {
                    [3, 3]
                } else {
                    [s, (s * 7 + 3) % 40]
                },
                stiffness_times_rest: 10.0 + f64::from(s),
                damping_over_h: 0.0,
                weight: 100.0 + f64::from(s),
            })
            .collect();
        let mut expected = vec![DVec3::ZERO; springs.len()];
        for (e, s) in expected.iter_mut().zip(&springs) {
            let [i, j] = s.ends;
            let d = x[i as usize] - x[j as usize];
            let l = d.length();
            let projected = if l > 0.0 {
                s.stiffness_times_rest / l
            } else {
                0.0
            };
            *e = d * (projected - s.weight);
        }
        let mut dispatched = vec![DVec3::NAN; springs.len()];
        spring_terms(&springs, &x, &mut dispatched);
        let mut one = vec![DVec3::NAN; springs.len()];
        spring_terms_one_at_a_time(&springs, &x, &mut one);
        let bits = |v: &[DVec3]| {
            v.iter()
                .flat_map(|p| p.to_array().map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&dispatched), bits(&expected));
        assert_eq!(bits(&one), bits(&expected));
        assert_eq!(expected[5], DVec3::ZERO);
    }

    /// The f32 sweeps of the corrections follow the f64 sweeps: a 21 x 21 cloth pinned
    /// at two corners, 60 substeps of 1/30 s with 10 iterations each, falling and
    /// swinging (corrections of centimetres per iteration at first). The positions
    /// agree to 1e-6 m: f32 rounding (6e-8) times the condition number of `A` (about
    /// 2e3 here: masses of 0.01 kg over h^2 against stiffnesses of 1000 N/m) times
    /// corrections of at most a centimetre, accumulated over the run (measured: 2e-9 m).
    #[test]
    fn f32_sweeps_follow_the_f64_sweeps() {
        let make = || hanging(21);
        let settings = MassSpringStepOptions {
            dt: 1.0 / 30.0,
            iterations: 10,
            ..MassSpringStepOptions::default()
        };
        let h = settings.h();
        let mut single = make();
        let mut double = make();
        let mut single_solver = Projective::new(&single, h).unwrap();
        let mut double_solver = Projective::new(&double, h).unwrap();
        double_solver.single_precision_sweeps = false;
        let mut largest = 0.0f64;
        for _ in 0..60 {
            single_solver.substep(&mut single, h, &settings).unwrap();
            double_solver.substep(&mut double, h, &settings).unwrap();
            for (p, q) in single.particles.pos.iter().zip(&double.particles.pos) {
                largest = largest.max(p.distance(*q));
            }
        }
        eprintln!("f32 vs f64 sweeps: largest position difference {largest:e} m");
        let fallen = double.particles.pos[220].y - (-0.5);
        assert!(fallen < 0.0, "the cloth's middle fell: {fallen}");
        assert!(largest < 1e-6, "f32 and f64 sweeps differ by {largest:e} m");
    }
}
