//! Keyframe tracks: scalars, vectors and rotations over time, with step, linear, eased,
//! Catmull-Rom and cubic Hermite interpolation, and constant, linear or cyclic
//! extrapolation.
//!
//! A [`Track<T>`] holds strictly increasing key times `t_0 < ... < t_{n-1}` (seconds) and
//! one value `v_k` per key; cubic tracks also hold an in-tangent `a_k` and an out-tangent
//! `b_k` per key (derivatives per second). At time `t` in `[t_k, t_{k+1})`, with
//! `t_d = t_{k+1} - t_k` and `u = (t - t_k) / t_d`:
//!
//! - [`Interpolation::Step`]: `v_k` (glTF STEP: the previous key holds until the next).
//! - [`Interpolation::Linear`]: `(1 - u) v_k + u v_{k+1}`; for rotations the spherical
//!   linear interpolation of Shoemake (1985), see [`slerp`].
//! - [`Interpolation::Eased`]: the linear (or spherical) interpolation at `u' = e(u)` with
//!   an easing curve `e` ([`Easing`]: Penner's families, or a cubic Bezier timing curve).
//! - [`Interpolation::CubicHermite`] (also glTF CUBICSPLINE) and
//!   [`Interpolation::CatmullRom`]: the cubic Hermite spline
//!
//!   ```text
//!   p(u) = (2u^3 - 3u^2 + 1) v_k + t_d (u^3 - 2u^2 + u) b_k
//!        + (-2u^3 + 3u^2) v_{k+1} + t_d (u^3 - u^2) a_{k+1}
//!   ```
//!
//!   (glTF 2.0 specification, Appendix C, "Cubic Spline Interpolation"). Catmull-Rom
//!   tracks take `a_k = b_k = (v_{k+1} - v_{k-1}) / (t_{k+1} - t_{k-1})` (one-sided
//!   differences at the ends), which for uniformly spaced keys is the Catmull-Rom spline
//!   (Catmull and Rom 1974). Cubic rotations are evaluated on the quaternion's four
//!   components and normalised, as glTF specifies ("normalised cubic" interpolation).
//!   [`Track::bezier`] takes Bezier control values instead of tangents: a segment with
//!   control values `v_k, c_k^+, c_{k+1}^-, v_{k+1}` is the Hermite segment with
//!   `b_k = 3 (c_k^+ - v_k) / t_d` and `a_{k+1} = 3 (v_{k+1} - c_{k+1}^-) / t_d`.
//!
//! Rotation keys are normalised when a track is built and their hemisphere is fixed: key
//! `k` (with its tangents) is negated when `q_{k-1} . q_k < 0`, so that every segment
//! takes the short arc; [`slerp`] also checks the sign itself.
//!
//! Outside `[t_0, t_{n-1}]` the [`Extrapolation`] of each end applies:
//! [`Extrapolation::Constant`] holds the end key; [`Extrapolation::Linear`] continues
//! with the end's slope (the end tangent of a cubic track, else the end segment's slope;
//! rotations continue the end segment's rotation rate along its great circle; a step
//! track, whose slope is zero, holds the end key);
//! [`Extrapolation::Cycle`] repeats the key range with period `t_{n-1} - t_0`.
//!
//! Sampling ([`Track::sample`]) is a binary search and a few flops: no allocation.

use std::f32::consts::PI;

use glam::{Quat, Vec3};

use crate::error::{Error, Result};

/// How values between two keys are computed (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Interpolation {
    /// Hold the previous key.
    Step,
    /// Linear interpolation; spherical linear interpolation for rotations.
    Linear,
    /// Linear (spherical) interpolation at an eased parameter `e(u)`.
    Eased(Easing),
    /// Cubic Hermite with Catmull-Rom tangents computed from the keys.
    CatmullRom,
    /// Cubic Hermite with explicit in- and out-tangents (glTF CUBICSPLINE).
    CubicHermite,
}

/// What a track gives outside its key range.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Extrapolation {
    /// Hold the end key's value.
    #[default]
    Constant,
    /// Continue with the end's slope.
    Linear,
    /// Repeat the key range periodically.
    Cycle,
}

/// Penner's easing families (Penner 2002, "Robert Penner's Programming Macromedia Flash
/// MX", ch. 7, "Motion, Tweening, and Easing"). The `In` forms, for `u` in `[0, 1]`:
///
/// | family | `in(u)` |
/// |---|---|
/// | Sine | `1 - cos(u pi / 2)` |
/// | Quad, Cubic, Quart, Quint | `u^2`, `u^3`, `u^4`, `u^5` |
/// | Expo | `2^(10 u - 10)` (0 at `u = 0`) |
/// | Circ | `1 - sqrt(1 - u^2)` |
/// | Back | `(c + 1) u^3 - c u^2`, `c = 1.70158` (10 % overshoot) |
/// | Elastic | `-2^(10 u - 10) sin((10 u - 10.75) 2 pi / 3)` (0 and 1 at the ends) |
/// | Bounce | `1 - bounce_out(1 - u)`, `bounce_out` four parabolic arcs |
///
/// `Out` is the point reflection `out(u) = 1 - in(1 - u)`; `InOut` joins both halves:
/// `in(2u) / 2` for `u < 1/2`, `1 - in(2 - 2u) / 2` after.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EaseFamily {
    /// Quarter sine wave.
    Sine,
    /// Power 2.
    Quad,
    /// Power 3.
    Cubic,
    /// Power 4.
    Quart,
    /// Power 5.
    Quint,
    /// Exponential, base 2.
    Expo,
    /// Quarter circle.
    Circ,
    /// Overshooting cubic.
    Back,
    /// Damped sine.
    Elastic,
    /// Bouncing parabolas.
    Bounce,
}

/// Which end of the segment an easing acts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EaseMode {
    /// Slow start.
    In,
    /// Slow end.
    Out,
    /// Slow start and end.
    InOut,
}

/// A timing curve `e: [0, 1] -> R` with `e(0) = 0` and `e(1) = 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Easing {
    /// `e(u) = u`.
    Linear,
    /// One of Penner's easings (see [`EaseFamily`]).
    Penner(EaseFamily, EaseMode),
    /// The cubic Bezier timing curve through `(0, 0), (x1, y1), (x2, y2), (1, 1)` (the
    /// CSS `cubic-bezier` timing function): `e(u) = y(s)` where `x(s) = u`, solved by
    /// Newton's method with a bisection fallback. `x1` and `x2` are clamped to `[0, 1]` so
    /// that `x(s)` is monotone.
    CubicBezier {
        /// First control point, x.
        x1: f32,
        /// First control point, y.
        y1: f32,
        /// Second control point, x.
        x2: f32,
        /// Second control point, y.
        y2: f32,
    },
}

/// Penner's `bounce_out`: four parabolic arcs of decreasing height.
fn bounce_out(u: f32) -> f32 {
    const N: f32 = 7.5625;
    const D: f32 = 2.75;
    if u < 1.0 / D {
        N * u * u
    } else if u < 2.0 / D {
        let v = u - 1.5 / D;
        N * v * v + 0.75
    } else if u < 2.5 / D {
        let v = u - 2.25 / D;
        N * v * v + 0.9375
    } else {
        let v = u - 2.625 / D;
        N * v * v + 0.984375
    }
}

impl EaseFamily {
    /// The `In` form of the family (see the table on [`EaseFamily`]).
    pub fn ease_in(self, u: f32) -> f32 {
        const BACK: f32 = 1.70158;
        match self {
            EaseFamily::Sine => 1.0 - (u * PI / 2.0).cos(),
            EaseFamily::Quad => u * u,
            EaseFamily::Cubic => u * u * u,
            EaseFamily::Quart => u * u * u * u,
            EaseFamily::Quint => u * u * u * u * u,
            EaseFamily::Expo => {
                if u <= 0.0 {
                    0.0
                } else {
                    (10.0 * u - 10.0).exp2()
                }
            }
            EaseFamily::Circ => 1.0 - (1.0 - u * u).max(0.0).sqrt(),
            EaseFamily::Back => (BACK + 1.0) * u * u * u - BACK * u * u,
            EaseFamily::Elastic => {
                if u <= 0.0 {
                    0.0
                } else if u >= 1.0 {
                    1.0
                } else {
                    -(10.0 * u - 10.0).exp2() * ((10.0 * u - 10.75) * (2.0 * PI / 3.0)).sin()
                }
            }
            EaseFamily::Bounce => 1.0 - bounce_out(1.0 - u),
        }
    }
}

impl Easing {
    /// `e(u)` for `u` in `[0, 1]` (values outside are clamped).
    pub fn apply(&self, u: f32) -> f32 {
        let u = u.clamp(0.0, 1.0);
        match *self {
            Easing::Linear => u,
            Easing::Penner(family, mode) => match mode {
                EaseMode::In => family.ease_in(u),
                EaseMode::Out => 1.0 - family.ease_in(1.0 - u),
                EaseMode::InOut => {
                    if u < 0.5 {
                        family.ease_in(2.0 * u) / 2.0
                    } else {
                        1.0 - family.ease_in(2.0 - 2.0 * u) / 2.0
                    }
                }
            },
            Easing::CubicBezier { x1, y1, x2, y2 } => {
                cubic_bezier_timing(x1.clamp(0.0, 1.0), y1, x2.clamp(0.0, 1.0), y2, u)
            }
        }
    }
}

/// `B(s) = 3 (1-s)^2 s p1 + 3 (1-s) s^2 p2 + s^3` (the end points are 0 and 1).
fn bezier01(p1: f32, p2: f32, s: f32) -> f32 {
    let r = 1.0 - s;
    3.0 * r * r * s * p1 + 3.0 * r * s * s * p2 + s * s * s
}

/// `dB/ds`.
fn bezier01_derivative(p1: f32, p2: f32, s: f32) -> f32 {
    let r = 1.0 - s;
    3.0 * r * r * p1 + 6.0 * r * s * (p2 - p1) + 3.0 * s * s * (1.0 - p2)
}

fn cubic_bezier_timing(x1: f32, y1: f32, x2: f32, y2: f32, u: f32) -> f32 {
    // Newton from s = u; fall back to bisection (x(s) is monotone for x1, x2 in [0, 1]).
    let mut s = u;
    for _ in 0..8 {
        let err = bezier01(x1, x2, s) - u;
        if err.abs() < 1e-7 {
            return bezier01(y1, y2, s);
        }
        let d = bezier01_derivative(x1, x2, s);
        if d.abs() < 1e-6 {
            break;
        }
        s = (s - err / d).clamp(0.0, 1.0);
    }
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if bezier01(x1, x2, mid) < u {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    bezier01(y1, y2, 0.5 * (lo + hi))
}

/// Spherical linear interpolation (Shoemake 1985, "Animating rotation with quaternion
/// curves", SIGGRAPH) along the short arc:
///
/// ```text
/// slerp(a, b, u) = (sin((1 - u) theta) a + sin(u theta) s b) / sin(theta),
/// cos(theta) = |a . b|,  s = sign(a . b)
/// ```
///
/// the form of the glTF 2.0 specification, Appendix C. Near `theta = 0` it falls back to
/// normalised linear interpolation. `u` outside `[0, 1]` continues along the great circle.
/// The inputs should be unit quaternions; the result is normalised.
pub fn slerp(a: Quat, b: Quat, u: f32) -> Quat {
    let d = a.dot(b);
    let (b, d) = if d < 0.0 { (-b, -d) } else { (b, d) };
    if d > 0.9995 {
        let v = a * (1.0 - u) + b * u;
        return v.normalize();
    }
    let theta = d.min(1.0).acos();
    let s = theta.sin();
    let wa = ((1.0 - u) * theta).sin() / s;
    let wb = (u * theta).sin() / s;
    (a * wa + b * wb).normalize()
}

/// Normalised linear interpolation along the short arc: `normalize((1 - u) a + u s b)`,
/// `s = sign(a . b)`. Cheaper than [`slerp`], with a non-uniform angular rate.
pub fn nlerp(a: Quat, b: Quat, u: f32) -> Quat {
    let b = if a.dot(b) < 0.0 { -b } else { b };
    (a * (1.0 - u) + b * u).normalize()
}

/// A value type that tracks can hold: `f32`, [`Vec3`] and [`Quat`].
pub trait Animatable: Copy + PartialEq + std::fmt::Debug {
    /// The name of the type for error messages.
    const NAME: &'static str;
    /// Linear interpolation (spherical for rotations), also for `u` outside `[0, 1]`.
    fn interpolate(a: Self, b: Self, u: f32) -> Self;
    /// `self + other`, componentwise (quaternions as 4-vectors).
    fn add(self, other: Self) -> Self;
    /// `self * s`, componentwise.
    fn scale(self, s: f32) -> Self;
    /// Maps a componentwise cubic result to a valid value (rotations are normalised).
    fn finish_cubic(self) -> Self {
        self
    }
    /// Whether every component is finite.
    fn is_finite_value(&self) -> bool;
    /// Whether linear extrapolation continues along the end tangent (vectors) rather than
    /// along the end segment (rotations).
    const EXTRAPOLATE_ALONG_TANGENT: bool = true;
    /// Normalises keys and fixes their hemisphere (rotations); `Err(k)` names a key that
    /// cannot be normalised. Tangent `k` is negated with value `k`.
    fn prepare_keys(
        _values: &mut [Self],
        _in_tangents: &mut [Self],
        _out_tangents: &mut [Self],
    ) -> std::result::Result<(), usize> {
        Ok(())
    }
}

/// Scalars and vectors interpolate linearly: `a + (b - a) u`.
macro_rules! linear_animatable {
    ($type:ty, $name:literal) => {
        impl Animatable for $type {
            const NAME: &'static str = $name;
            fn interpolate(a: Self, b: Self, u: f32) -> Self {
                a + (b - a) * u
            }
            fn add(self, other: Self) -> Self {
                self + other
            }
            fn scale(self, s: f32) -> Self {
                self * s
            }
            fn is_finite_value(&self) -> bool {
                self.is_finite()
            }
        }
    };
}

linear_animatable!(f32, "scalar");
linear_animatable!(Vec3, "vector");

impl Animatable for Quat {
    const NAME: &'static str = "rotation";
    const EXTRAPOLATE_ALONG_TANGENT: bool = false;
    fn interpolate(a: Self, b: Self, u: f32) -> Self {
        slerp(a, b, u)
    }
    fn add(self, other: Self) -> Self {
        self + other
    }
    fn scale(self, s: f32) -> Self {
        self * s
    }
    fn finish_cubic(self) -> Self {
        let len = self.length();
        if len > 1e-12 {
            self / len
        } else {
            Quat::IDENTITY
        }
    }
    fn is_finite_value(&self) -> bool {
        self.is_finite()
    }
    fn prepare_keys(
        values: &mut [Self],
        in_tangents: &mut [Self],
        out_tangents: &mut [Self],
    ) -> std::result::Result<(), usize> {
        for k in 0..values.len() {
            let len = values[k].length();
            if !(len > 1e-12 && len.is_finite()) {
                return Err(k);
            }
            values[k] /= len;
            if k > 0 && values[k - 1].dot(values[k]) < 0.0 {
                values[k] = -values[k];
                if let Some(a) = in_tangents.get_mut(k) {
                    *a = -*a;
                }
                if let Some(b) = out_tangents.get_mut(k) {
                    *b = -*b;
                }
            }
        }
        Ok(())
    }
}

/// Keys of one animated value over time (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Track<T> {
    times: Vec<f32>,
    values: Vec<T>,
    in_tangents: Vec<T>,
    out_tangents: Vec<T>,
    interpolation: Interpolation,
    /// Extrapolation before the first key.
    pub pre: Extrapolation,
    /// Extrapolation after the last key.
    pub post: Extrapolation,
}

fn track_error(message: String) -> Error {
    Error::invalid_parameter("track", message)
}

/// Checks key times: at least one, finite, strictly increasing.
fn check_times(times: &[f32]) -> Result<()> {
    if times.is_empty() {
        return Err(track_error("a track needs at least one key".into()));
    }
    if let Some(k) = times.iter().position(|t| !t.is_finite()) {
        return Err(track_error(format!("key {k} has a non-finite time")));
    }
    if let Some(k) = times.windows(2).position(|w| w[1] <= w[0]) {
        return Err(track_error(format!(
            "key times must increase strictly, but key {} is at {} and key {} at {}",
            k,
            times[k],
            k + 1,
            times[k + 1]
        )));
    }
    Ok(())
}

impl<T: Animatable> Track<T> {
    fn build(
        times: Vec<f32>,
        mut values: Vec<T>,
        mut in_tangents: Vec<T>,
        mut out_tangents: Vec<T>,
        interpolation: Interpolation,
    ) -> Result<Self> {
        check_times(&times)?;
        if values.len() != times.len() {
            return Err(track_error(format!(
                "{} key times but {} {} values",
                times.len(),
                values.len(),
                T::NAME
            )));
        }
        for (name, list) in [("value", &values), ("in-tangent", &in_tangents)]
            .into_iter()
            .chain([("out-tangent", &out_tangents)])
        {
            if let Some(k) = list.iter().position(|v| !v.is_finite_value()) {
                return Err(track_error(format!("the {name} of key {k} is not finite")));
            }
        }
        T::prepare_keys(&mut values, &mut in_tangents, &mut out_tangents)
            .map_err(|k| track_error(format!("the rotation of key {k} is zero or not finite")))?;
        let mut track = Track {
            times,
            values,
            in_tangents,
            out_tangents,
            interpolation,
            pre: Extrapolation::Constant,
            post: Extrapolation::Constant,
        };
        if interpolation == Interpolation::CatmullRom {
            track.set_catmull_rom_tangents();
        }
        Ok(track)
    }

    /// A track with [`Interpolation::Step`], [`Interpolation::Linear`],
    /// [`Interpolation::Eased`] or [`Interpolation::CatmullRom`] (whose tangents are
    /// computed from the keys). [`Interpolation::CubicHermite`] needs tangents: use
    /// [`Track::hermite`]. Times must be finite and strictly increasing, one value per
    /// time, at least one key.
    pub fn new(times: Vec<f32>, values: Vec<T>, interpolation: Interpolation) -> Result<Self> {
        if interpolation == Interpolation::CubicHermite {
            return Err(track_error(
                "cubic Hermite tracks need tangents (use Track::hermite)".into(),
            ));
        }
        Self::build(times, values, Vec::new(), Vec::new(), interpolation)
    }

    /// A constant track: one key at time 0.
    pub fn constant(value: T) -> Result<Self> {
        Self::new(vec![0.0], vec![value], Interpolation::Step)
    }

    /// A cubic Hermite track with explicit in- and out-tangents per key (derivatives per
    /// second; glTF CUBICSPLINE's `a_k` and `b_k`).
    pub fn hermite(
        times: Vec<f32>,
        values: Vec<T>,
        in_tangents: Vec<T>,
        out_tangents: Vec<T>,
    ) -> Result<Self> {
        if in_tangents.len() != times.len() || out_tangents.len() != times.len() {
            return Err(track_error(format!(
                "{} key times but {} in-tangents and {} out-tangents",
                times.len(),
                in_tangents.len(),
                out_tangents.len()
            )));
        }
        Self::build(
            times,
            values,
            in_tangents,
            out_tangents,
            Interpolation::CubicHermite,
        )
    }

    /// A glTF CUBICSPLINE track: `triplets` holds `(a_k, v_k, b_k)` for each key, in that
    /// order (in-tangent, value, out-tangent), so `3 * times.len()` entries.
    pub fn cubic_spline(times: Vec<f32>, triplets: &[T]) -> Result<Self> {
        if triplets.len() != 3 * times.len() {
            return Err(track_error(format!(
                "a cubic spline with {} keys needs {} values (in-tangent, value, out-tangent per key), found {}",
                times.len(),
                3 * times.len(),
                triplets.len()
            )));
        }
        let pick = |o: usize| triplets.iter().skip(o).step_by(3).copied().collect();
        Self::hermite(times, pick(1), pick(0), pick(2))
    }

    /// A cubic Bezier track: key `k` has the control value `in_controls[k]` before it and
    /// `out_controls[k]` after it (see the module documentation for the conversion to
    /// Hermite tangents; the first in-control and the last out-control only shape the
    /// linear extrapolation).
    pub fn bezier(
        times: Vec<f32>,
        values: Vec<T>,
        in_controls: Vec<T>,
        out_controls: Vec<T>,
    ) -> Result<Self> {
        check_times(&times)?;
        let n = times.len();
        if values.len() != n || in_controls.len() != n || out_controls.len() != n {
            return Err(track_error(format!(
                "{n} key times but {} values, {} in-controls and {} out-controls",
                values.len(),
                in_controls.len(),
                out_controls.len()
            )));
        }
        let interval = |k: usize| {
            if n == 1 {
                1.0
            } else if k + 1 < n {
                times[k + 1] - times[k]
            } else {
                times[k] - times[k - 1]
            }
        };
        let mut a = Vec::with_capacity(n);
        let mut b = Vec::with_capacity(n);
        for k in 0..n {
            // Out-tangent over the following segment, in-tangent over the preceding one.
            let after = interval(k);
            let before = if k == 0 { interval(0) } else { interval(k - 1) };
            b.push(
                out_controls[k]
                    .add(values[k].scale(-1.0))
                    .scale(3.0 / after),
            );
            a.push(
                values[k]
                    .add(in_controls[k].scale(-1.0))
                    .scale(3.0 / before),
            );
        }
        Self::hermite(times, values, a, b)
    }

    /// Sets the extrapolation of both ends.
    pub fn with_extrapolation(mut self, pre: Extrapolation, post: Extrapolation) -> Self {
        self.pre = pre;
        self.post = post;
        self
    }

    fn set_catmull_rom_tangents(&mut self) {
        let n = self.times.len();
        let mut m = Vec::with_capacity(n);
        for k in 0..n {
            let (i, j) = (k.saturating_sub(1), (k + 1).min(n - 1));
            m.push(if i == j {
                self.values[k].scale(0.0)
            } else {
                self.values[j]
                    .add(self.values[i].scale(-1.0))
                    .scale(1.0 / (self.times[j] - self.times[i]))
            });
        }
        self.in_tangents = m.clone();
        self.out_tangents = m;
    }

    /// Key times (seconds), strictly increasing.
    pub fn times(&self) -> &[f32] {
        &self.times
    }

    /// Key values (rotations normalised and hemisphere-fixed).
    pub fn values(&self) -> &[T] {
        &self.values
    }

    /// In-tangents (empty unless cubic).
    pub fn in_tangents(&self) -> &[T] {
        &self.in_tangents
    }

    /// Out-tangents (empty unless cubic).
    pub fn out_tangents(&self) -> &[T] {
        &self.out_tangents
    }

    /// The interpolation between keys.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// Number of keys.
    pub fn key_count(&self) -> usize {
        self.times.len()
    }

    /// Time of the first key.
    pub fn start(&self) -> f32 {
        self.times[0]
    }

    /// Time of the last key.
    pub fn end(&self) -> f32 {
        self.times[self.times.len() - 1]
    }

    /// `end - start`.
    pub fn duration(&self) -> f32 {
        self.end() - self.start()
    }

    fn cubic(&self) -> bool {
        !self.out_tangents.is_empty()
    }

    /// The value on segment `k` (from key `k` to key `k + 1`) at `u` in `[0, 1]`.
    fn segment(&self, k: usize, u: f32) -> T {
        let (v0, v1) = (self.values[k], self.values[k + 1]);
        match self.interpolation {
            Interpolation::Step => v0,
            Interpolation::Linear => T::interpolate(v0, v1, u),
            Interpolation::Eased(e) => T::interpolate(v0, v1, e.apply(u)),
            Interpolation::CatmullRom | Interpolation::CubicHermite => {
                let td = self.times[k + 1] - self.times[k];
                let (u2, u3) = (u * u, u * u * u);
                let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
                let h10 = u3 - 2.0 * u2 + u;
                let h01 = -2.0 * u3 + 3.0 * u2;
                let h11 = u3 - u2;
                v0.scale(h00)
                    .add(self.out_tangents[k].scale(td * h10))
                    .add(v1.scale(h01))
                    .add(self.in_tangents[k + 1].scale(td * h11))
                    .finish_cubic()
            }
        }
    }

    /// The value `dist >= 0` seconds beyond one end: `end`/`next` are the end key and its
    /// neighbour, `tangent` the derivative pointing outwards.
    fn extend(&self, end: usize, next: usize, tangent: Option<T>, dist: f32) -> T {
        let v = self.values[end];
        let gap = (self.times[end] - self.times[next]).abs();
        match tangent {
            Some(m) if T::EXTRAPOLATE_ALONG_TANGENT => v.add(m.scale(dist)),
            _ => T::interpolate(self.values[next], v, 1.0 + dist / gap),
        }
    }

    /// The value at time `t` (see the module documentation). Allocation-free.
    pub fn sample(&self, t: f32) -> T {
        let n = self.times.len();
        let (t0, t1) = (self.times[0], self.times[n - 1]);
        if n == 1 || !t.is_finite() {
            return self.values[if t.is_finite() || t < 0.0 { 0 } else { n - 1 }];
        }
        let mut t = t;
        if t < t0 {
            match self.pre {
                Extrapolation::Constant => return self.values[0],
                Extrapolation::Linear if self.interpolation == Interpolation::Step => {
                    return self.values[0];
                }
                Extrapolation::Linear => {
                    let tangent = self.cubic().then(|| self.in_tangents[0].scale(-1.0));
                    return self.extend(0, 1, tangent, t0 - t);
                }
                Extrapolation::Cycle => t = t0 + (t - t0).rem_euclid(t1 - t0),
            }
        } else if t > t1 {
            match self.post {
                Extrapolation::Constant => return self.values[n - 1],
                Extrapolation::Linear if self.interpolation == Interpolation::Step => {
                    return self.values[n - 1];
                }
                Extrapolation::Linear => {
                    let tangent = self.cubic().then(|| self.out_tangents[n - 1]);
                    return self.extend(n - 1, n - 2, tangent, t - t1);
                }
                Extrapolation::Cycle => t = t0 + (t - t0).rem_euclid(t1 - t0),
            }
        }
        // Segment k with times[k] <= t < times[k + 1]; t == t1 is the last key.
        let k = self.times.partition_point(|&x| x <= t);
        if k >= n {
            return self.values[n - 1];
        }
        let k = k.max(1) - 1;
        let u = ((t - self.times[k]) / (self.times[k + 1] - self.times[k])).clamp(0.0, 1.0);
        self.segment(k, u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn easings_start_at_0_and_end_at_1() {
        use EaseFamily::*;
        for family in [
            Sine, Quad, Cubic, Quart, Quint, Expo, Circ, Back, Elastic, Bounce,
        ] {
            for mode in [EaseMode::In, EaseMode::Out, EaseMode::InOut] {
                let e = Easing::Penner(family, mode);
                assert!(e.apply(0.0).abs() < 1e-6, "{e:?} at 0: {}", e.apply(0.0));
                assert!((e.apply(1.0) - 1.0).abs() < 1e-6, "{e:?} at 1");
            }
        }
    }
}
