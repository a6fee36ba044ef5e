//! Hooke springs with damping along the spring: the spring sets of a mass-spring system,
//! their per-particle force gathering, energy and Jacobians.
//!
//! The spring model itself (force `F_i = -k (l - L) d - c (v_ij . d) d`, energy
//! `1/2 k (l - L)^2`, the Jacobians of Baraff and Witkin 1998 and the definite variant
//! of Choi and Ko 2002) is defined once in [`super::model::spring`]; this module applies
//! it to every spring of a set.
//!
//! Forces are gathered per particle from a CSR incidence list (each particle lists its
//! springs and on which end it sits), so the accumulation needs neither atomics nor
//! locks and parallelizes over particles: one pass computes the force of every spring
//! into a buffer, a second sums each particle's incident springs.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::model::spring;

use crate::error::{Error, Result};

/// What a spring models (its stiffness comes from the matching material parameter).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpringKind {
    /// Along a mesh edge or grid line: resists stretching.
    Structural,
    /// Across a grid cell's diagonal: resists shearing.
    Shear,
    /// Across two cells or across a triangle hinge: resists bending.
    Bend,
}

/// A set of springs over `n` particles with its per-particle incidence.
#[derive(Clone, Debug, Default)]
pub struct Springs {
    /// End particles `[i, j]` of each spring.
    pub ends: Vec<[u32; 2]>,
    /// Rest lengths (m).
    pub rest: Vec<f64>,
    /// Stiffnesses (N/m).
    pub stiffness: Vec<f64>,
    /// Damping coefficients along the spring (N s/m).
    pub damping: Vec<f64>,
    /// Kind of each spring.
    pub kind: Vec<SpringKind>,
    /// CSR offsets of the incidence: particle `p` owns `incident[offsets[p]..offsets[p+1]]`.
    offsets: Vec<u32>,
    /// Incident springs `(s, sign)`: `+1` if the particle is end `i` of `s`, `-1` for end `j`.
    incident: Vec<(u32, f64)>,
    /// Per-spring force on end `i` (the work buffer of [`Springs::accumulate_forces`]).
    spring_force: Vec<DVec3>,
}

/// Springs per parallel task in the force passes; below twice this, serial is faster.
const SPRINGS_PER_TASK: usize = 8192;

impl Springs {
    /// Springs between `particle_count` particles. Every spring needs distinct ends in
    /// range, a positive finite rest length and non-negative finite stiffness and damping.
    ///
    /// Errors name the spring: [`Error::InvalidParameter`] with `springs` and the index.
    pub fn new(
        particle_count: usize,
        ends: Vec<[u32; 2]>,
        rest: Vec<f64>,
        stiffness: Vec<f64>,
        damping: Vec<f64>,
        kind: Vec<SpringKind>,
    ) -> Result<Self> {
        let m = ends.len();
        for (what, len) in [
            ("rest lengths", rest.len()),
            ("stiffnesses", stiffness.len()),
            ("damping coefficients", damping.len()),
            ("spring kinds", kind.len()),
        ] {
            if len != m {
                return Err(Error::DimensionMismatch {
                    what,
                    expected: m,
                    got: len,
                });
            }
        }
        for s in 0..m {
            let [i, j] = ends[s];
            if i as usize >= particle_count || j as usize >= particle_count || i == j {
                return Err(Error::invalid_parameter(
                    "springs",
                    format!(
                        "spring {s} joins particles {i} and {j}; they must be distinct and below {particle_count}"
                    ),
                ));
            }
            if !(rest[s].is_finite() && rest[s] > 0.0) {
                return Err(Error::invalid_parameter(
                    "springs",
                    format!("spring {s}: rest length must be positive, got {}", rest[s]),
                ));
            }
            if !(stiffness[s].is_finite() && stiffness[s] >= 0.0) {
                return Err(Error::invalid_parameter(
                    "stiffness",
                    format!(
                        "spring {s}: must be non-negative and finite, got {}",
                        stiffness[s]
                    ),
                ));
            }
            if !(damping[s].is_finite() && damping[s] >= 0.0) {
                return Err(Error::invalid_parameter(
                    "damping",
                    format!(
                        "spring {s}: must be non-negative and finite, got {}",
                        damping[s]
                    ),
                ));
            }
        }
        let mut counts = vec![0u32; particle_count + 1];
        for &[i, j] in &ends {
            counts[i as usize + 1] += 1;
            counts[j as usize + 1] += 1;
        }
        for p in 0..particle_count {
            counts[p + 1] += counts[p];
        }
        let offsets = counts;
        let mut fill = offsets.clone();
        let mut incident = vec![(0u32, 0.0); 2 * m];
        for (s, &[i, j]) in ends.iter().enumerate() {
            incident[fill[i as usize] as usize] = (s as u32, 1.0);
            fill[i as usize] += 1;
            incident[fill[j as usize] as usize] = (s as u32, -1.0);
            fill[j as usize] += 1;
        }
        Ok(Springs {
            spring_force: vec![DVec3::ZERO; m],
            ends,
            rest,
            stiffness,
            damping,
            kind,
            offsets,
            incident,
        })
    }

    /// Springs with rest lengths measured at `positions`.
    pub fn at_rest(
        positions: &[DVec3],
        ends: Vec<[u32; 2]>,
        stiffness: Vec<f64>,
        damping: Vec<f64>,
        kind: Vec<SpringKind>,
    ) -> Result<Self> {
        let rest = ends
            .iter()
            .map(|&[i, j]| {
                let (a, b) = (positions.get(i as usize), positions.get(j as usize));
                match (a, b) {
                    (Some(a), Some(b)) => a.distance(*b),
                    _ => f64::NAN,
                }
            })
            .collect();
        Self::new(positions.len(), ends, rest, stiffness, damping, kind)
    }

    /// Number of springs.
    pub fn len(&self) -> usize {
        self.ends.len()
    }

    /// Whether there are no springs.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }

    /// The springs incident to particle `p`: `(spring, sign)` with sign `+1` at end `i`.
    pub fn incident(&self, p: usize) -> &[(u32, f64)] {
        &self.incident[self.offsets[p] as usize..self.offsets[p + 1] as usize]
    }

    /// Number of particles the incidence was built for.
    pub fn particle_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// The force of spring `s` on its end `i` ([`spring::force`]).
    #[inline]
    pub fn force(&self, s: usize, pos: &[DVec3], vel: &[DVec3]) -> DVec3 {
        let [i, j] = self.ends[s];
        let (i, j) = (i as usize, j as usize);
        spring::force(
            pos[i] - pos[j],
            vel[i] - vel[j],
            self.rest[s],
            self.stiffness[s],
            self.damping[s],
        )
    }

    /// Adds every spring's force to `forces` (one entry per particle), gathering per
    /// particle through the incidence list; parallel for large systems, allocation-free.
    pub fn accumulate_forces(&mut self, pos: &[DVec3], vel: &[DVec3], forces: &mut [DVec3]) {
        self.compute_spring_forces(pos, vel);
        let this = &*self;
        if this.spring_force.len() >= 2 * SPRINGS_PER_TASK {
            forces
                .par_chunks_mut(SPRINGS_PER_TASK)
                .enumerate()
                .for_each(|(c, chunk)| {
                    for (k, f) in chunk.iter_mut().enumerate() {
                        *f += this.gathered(c * SPRINGS_PER_TASK + k);
                    }
                });
        } else {
            for (p, f) in forces.iter_mut().enumerate() {
                *f += this.gathered(p);
            }
        }
    }

    /// First pass of the force accumulation: the force of every spring on its end `i`,
    /// into the internal buffer (parallel over springs for large systems).
    pub(crate) fn compute_spring_forces(&mut self, pos: &[DVec3], vel: &[DVec3]) {
        let mut buffer = std::mem::take(&mut self.spring_force);
        let this = &*self;
        if buffer.len() >= 2 * SPRINGS_PER_TASK {
            buffer
                .par_chunks_mut(SPRINGS_PER_TASK)
                .enumerate()
                .for_each(|(c, chunk)| {
                    this.spring_forces_range(c * SPRINGS_PER_TASK, chunk, pos, vel);
                });
        } else {
            this.spring_forces_range(0, &mut buffer, pos, vel);
        }
        self.spring_force = buffer;
    }

    /// The forces of springs `first..first + out.len()` into `out`: the body of
    /// [`Springs::force`] over zipped per-spring slices, so the per-spring data is read
    /// as straight streams without bounds checks.
    #[inline]
    fn spring_forces_range(&self, first: usize, out: &mut [DVec3], pos: &[DVec3], vel: &[DVec3]) {
        let last = first + out.len();
        let per_spring = self.ends[first..last]
            .iter()
            .zip(&self.rest[first..last])
            .zip(&self.stiffness[first..last])
            .zip(&self.damping[first..last]);
        for (f, (((&[i, j], &rest), &k), &c)) in out.iter_mut().zip(per_spring) {
            let (i, j) = (i as usize, j as usize);
            *f = spring::force(pos[i] - pos[j], vel[i] - vel[j], rest, k, c);
        }
    }

    /// Second pass: the sum of the spring forces on particle `p` computed by the last
    /// [`Springs::compute_spring_forces`].
    #[inline]
    pub(crate) fn gathered(&self, p: usize) -> DVec3 {
        let mut sum = DVec3::ZERO;
        let (a, b) = (self.offsets[p] as usize, self.offsets[p + 1] as usize);
        for &(s, sign) in &self.incident[a..b] {
            sum += sign * self.spring_force[s as usize];
        }
        sum
    }

    /// Elastic energy `sum 1/2 k (l - L)^2` (J).
    pub fn energy(&self, pos: &[DVec3]) -> f64 {
        self.energy_and_max_strain(pos).0
    }

    /// Largest `|l - L| / L` over the structural springs (0 without any): the stretch
    /// of the material. Shear and bending springs are left out, since folding compresses
    /// them by design.
    pub fn max_strain(&self, pos: &[DVec3]) -> f64 {
        self.energy_and_max_strain(pos).1
    }

    /// [`Springs::energy`] and [`Springs::max_strain`] in one pass over the springs (one
    /// length per spring; what a simulation step reports). The lengths are taken four at
    /// a time, so that their square roots, the expensive part, can run as SIMD
    /// instructions.
    pub fn energy_and_max_strain(&self, pos: &[DVec3]) -> (f64, f64) {
        let mut energy = 0.0;
        let mut strain: f64 = 0.0;
        let mut account = |s: usize, length: f64| {
            energy += spring::energy(length, self.rest[s], self.stiffness[s]);
            if self.kind[s] == SpringKind::Structural {
                strain = strain.max(((length - self.rest[s]) / self.rest[s]).abs());
            }
        };
        let squared = |s: usize| {
            let [i, j] = self.ends[s];
            pos[i as usize].distance_squared(pos[j as usize])
        };
        let full = self.len() / 4 * 4;
        for first in (0..full).step_by(4) {
            let lengths = [
                squared(first),
                squared(first + 1),
                squared(first + 2),
                squared(first + 3),
            ]
            .map(f64::sqrt);
            for (k, &length) in lengths.iter().enumerate() {
                account(first + k, length);
            }
        }
        for s in full..self.len() {
            account(s, squared(s).sqrt());
        }
        (energy, strain)
    }

    /// `dF_i/dx_i` of spring `s` (see the module documentation); `dF_i/dx_j` is its
    /// negative, `dF_j/dx_j` equals it.
    pub fn stiffness_block(&self, s: usize, pos: &[DVec3]) -> DMat3 {
        self.stiffness_block_clamped(s, pos, false)
    }

    /// [`Springs::stiffness_block`] with `1 - L/l` clamped at zero, so that `-block` is
    /// positive semi-definite (Choi and Ko 2002).
    pub fn stiffness_block_definite(&self, s: usize, pos: &[DVec3]) -> DMat3 {
        self.stiffness_block_clamped(s, pos, true)
    }

    fn stiffness_block_clamped(&self, s: usize, pos: &[DVec3], definite: bool) -> DMat3 {
        let [i, j] = self.ends[s];
        let x = pos[i as usize] - pos[j as usize];
        spring::stiffness_jacobian(x, self.rest[s], self.stiffness[s], definite)
    }

    /// `dF_i/dv_i = -c d d^T` of spring `s`; `dF_i/dv_j` is its negative.
    pub fn damping_block(&self, s: usize, pos: &[DVec3]) -> DMat3 {
        let [i, j] = self.ends[s];
        spring::damping_jacobian(pos[i as usize] - pos[j as usize], self.damping[s])
    }
}
