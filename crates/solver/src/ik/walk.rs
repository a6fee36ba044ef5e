//! A procedural walk cycle: joint-angle curves, a moving pelvis, feet planted by IK.
//!
//! The gait is a periodic function of the phase `phi = t / T` (mod 1) of each leg, the
//! right leg half a cycle behind the left. One cycle (a stride, two steps) lasts
//! `T = 120 / cadence` seconds for a cadence in steps per minute, and the pelvis moves
//! forward (+z) at `v = stride_length / T`.
//!
//! **Curves.** Hip flexion, knee flexion and ankle dorsiflexion are periodic cubic Hermite
//! curves through keys of normal level walking (shapes after D. A. Winter, "The
//! Biomechanics and Motor Control of Human Gait", 1991, and J. Perry, "Gait Analysis",
//! 1992: hip about +25 deg at heel strike extending to -10 deg at terminal stance, knee
//! with a loading-response peak near 18 deg and a swing peak near 60 deg, ankle
//! plantarflexing to about -18 deg at toe-off), with periodic Catmull-Rom tangents
//! `m_i = (v_{i+1} - v_{i-1}) / (t_{i+1} - t_{i-1})`. Forward kinematics of these angles
//! gives each ankle's path relative to its hip.
//!
//! **Stance** (`phi` in `[0, s)`, `s` the stance fraction) rolls the foot over three
//! rockers (Perry 1992) around a footprint the hip passes over at phase `c`,
//! `z = (k + c) L` for stride `k` (half a stride later for the right foot): the heel
//! stays put while the foot pitches down from its heel-strike pitch to level
//! (`phi < 0.08`), the whole foot stays flat (`phi < 0.40`), then the toe stays put while
//! the heel rises to the toe-off pitch. Both pitches are the curves' own foot pitch,
//! `knee - hip - ankle` (about -22 deg, toe up, at heel strike and +58 deg at toe-off),
//! eased in and out with `S(x) = 3x^2 - 2x^3`. The pivot fixes the ankle position;
//! two-bone IK (hip ball joint, knee hinge; [`super::two_bone`]) puts the ankle there
//! with the knee bending forward, and the ankle hinge sets the pitch.
//!
//! **Swing** (`u = (phi - s) / (1 - s)` in `[0, 1)`) carries the ankle from its toe-off
//! position `A_0` to the next heel-strike position `A_1` as
//!
//! ```text
//! target(u) = A_0 + S(u) (A_1 - A_0) + sin^2(pi u) (F(u) - F(0) - S(u) (F(1) - F(0)))
//!             + sin^2(pi u) h_lift y
//! ```
//!
//! where `F(u)` is the ankle path the curves give (hip position plus the forward
//! kinematics of the hip and knee curves): the curves shape the swing, a displacement map
//! in the sense of Witkin and Popovic ("Motion warping", 1995) pins its ends, and
//! `h_lift` adds clearance: `foot_lift` plus the smallest extra lift that keeps heel and
//! toe off the ground over the swing (zero for the default gait; found by bisection). The foot pitch is warped the same way from the curves' pitch.
//! Velocities vanish at both ends, so feet are C1 across toe-off and heel strike.
//!
//! **Pelvis height** bobs twice a cycle by `pelvis_bob`,
//! `y = y_low + bob (1 - cos(4 pi (phi - phi_ds))) / 2`, highest at mid-stance, lowest in
//! double support. `y_low` is the largest value that keeps every stance ankle within 99%
//! of the leg's length (bisection when the walk is built), capped so the mid-stance
//! height does not exceed the one the curves give; the footprint phase `c` is the one
//! that lets `y_low` be highest (golden-section search: a larger `c` puts the heel strike
//! further ahead of the hip and the toe-off less far behind).
//!
//! The biped is a geometry-crate [`Skeleton`] and poses are its local transforms; each leg
//! is a [`Chain`] built from the skeleton path hip to ankle. The joint curves are
//! geometry-crate cubic Hermite [`Track`]s ([`PeriodicCurve`]).

use glam::{DQuat, DVec3, Quat, Vec3};
use sinew_geometry::curve::{Extrapolation, Track};
use sinew_geometry::{Skeleton, Transform};

use super::chain::{Chain, JointKind, Limit};
use super::two_bone::TwoBoneIk;
use super::{IkParams, IkStatus};
use crate::error::{Error, Result};

/// Proportions of the generated biped (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BipedParams {
    /// Distance between the hip joints.
    pub hip_width: f64,
    /// Hip to knee.
    pub thigh: f64,
    /// Knee to ankle.
    pub shin: f64,
    /// Ankle joint above the sole.
    pub ankle_height: f64,
    /// Ankle to toe tip, forward.
    pub foot_length: f64,
    /// Pelvis to the top of the head.
    pub torso: f64,
}

impl Default for BipedParams {
    fn default() -> Self {
        BipedParams {
            hip_width: 0.2,
            thigh: 0.45,
            shin: 0.43,
            ankle_height: 0.08,
            foot_length: 0.18,
            torso: 0.75,
        }
    }
}

/// Skeleton joints of one leg.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LegJoints {
    /// Hip (ball joint).
    pub hip: usize,
    /// Knee (hinge about x, positive flexion).
    pub knee: usize,
    /// Ankle (hinge about -x, positive dorsiflexion).
    pub ankle: usize,
    /// Toe tip (an end site on the sole).
    pub toe: usize,
}

/// A generated biped: pelvis (root), spine, chest, head, and two legs, facing +z with +y
/// up, the left leg on +x, in its rest pose standing on the ground (y = 0).
#[derive(Clone, Debug)]
pub struct Biped {
    /// The joint hierarchy.
    pub skeleton: Skeleton,
    /// Its proportions.
    pub params: BipedParams,
    /// Pelvis (root) joint.
    pub pelvis: usize,
    /// Left and right legs.
    pub legs: [LegJoints; 2],
}

impl Biped {
    /// Builds the biped; every length must be positive and finite.
    pub fn new(params: BipedParams) -> Result<Biped> {
        let p = params;
        for (name, v) in [
            ("hip_width", p.hip_width),
            ("thigh", p.thigh),
            ("shin", p.shin),
            ("ankle_height", p.ankle_height),
            ("foot_length", p.foot_length),
            ("torso", p.torso),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Error::invalid_parameter(
                    name,
                    format!("must be positive and finite (got {v})"),
                ));
            }
        }
        let hip_drop = 0.05;
        let pelvis_height = p.thigh + p.shin + p.ankle_height + hip_drop;
        let v = |x: f64, y: f64, z: f64| Vec3::new(x as f32, y as f32, z as f32);
        let mut names = Vec::new();
        let mut parents = Vec::new();
        let mut rest = Vec::new();
        let mut add = |name: &str, parent: Option<usize>, t: Vec3| {
            names.push(name.to_string());
            parents.push(parent);
            rest.push(Transform::from_translation(t));
            names.len() - 1
        };
        let pelvis = add("pelvis", None, v(0.0, pelvis_height, 0.0));
        let spine = add("spine", Some(pelvis), v(0.0, 0.3 * p.torso, 0.0));
        let chest = add("chest", Some(spine), v(0.0, 0.35 * p.torso, 0.0));
        add("head", Some(chest), v(0.0, 0.35 * p.torso, 0.0));
        let mut legs = [LegJoints {
            hip: 0,
            knee: 0,
            ankle: 0,
            toe: 0,
        }; 2];
        for (side, x) in [(0, 0.5 * p.hip_width), (1, -0.5 * p.hip_width)] {
            let prefix = if side == 0 { "l" } else { "r" };
            let hip = add(&format!("{prefix}_hip"), Some(pelvis), v(x, -hip_drop, 0.0));
            let knee = add(&format!("{prefix}_knee"), Some(hip), v(0.0, -p.thigh, 0.0));
            let ankle = add(&format!("{prefix}_ankle"), Some(knee), v(0.0, -p.shin, 0.0));
            let toe = add(
                &format!("{prefix}_toe"),
                Some(ankle),
                v(0.0, -p.ankle_height, p.foot_length),
            );
            legs[side] = LegJoints {
                hip,
                knee,
                ankle,
                toe,
            };
        }
        let skeleton = Skeleton::new(names, parents, rest)?;
        Ok(Biped {
            skeleton,
            params,
            pelvis,
            legs,
        })
    }
}

impl Biped {
    /// The biped's skeleton with the CMU motion-capture names
    /// ([`crate::motion::NamingScheme::Cmu`]): `Hips`, `Spine`, `Spine1` (the chest),
    /// `Head`, and `LeftUpLeg`, `LeftLeg`, `LeftFoot`, `LeftToeBase` and the right side,
    /// so that its walk can be retargeted onto humanoids without a joint map.
    pub fn cmu_skeleton(&self) -> Result<Skeleton> {
        let rename = |name: &str| -> String {
            let (side, part) = match name.split_once('_') {
                Some(("l", part)) => ("Left", part),
                Some(("r", part)) => ("Right", part),
                _ => ("", name),
            };
            let base = match part {
                "pelvis" => "Hips",
                "spine" => "Spine",
                "chest" => "Spine1",
                "head" => "Head",
                "hip" => "UpLeg",
                "knee" => "Leg",
                "ankle" => "Foot",
                "toe" => "ToeBase",
                other => other,
            };
            format!("{side}{base}")
        };
        let s = &self.skeleton;
        Skeleton::new(
            s.names().iter().map(|n| rename(n)).collect(),
            s.parents().to_vec(),
            s.rest_local().to_vec(),
        )
        .map_err(Into::into)
    }
}

/// A periodic scalar curve over the phase `[0, 1)`: a geometry-crate cubic Hermite
/// [`Track`] through the keys and a copy of the first key at phase 1, with periodic
/// Catmull-Rom tangents `m_i = (v_{i+1} - v_{i-1}) / (t_{i+1} - t_{i-1})` (neighbours
/// taken across the wrap, so the curve is C1 at phase 0) and cyclic extrapolation.
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicCurve {
    track: Track<f32>,
}

impl PeriodicCurve {
    /// A curve through `(phase, value)` keys; at least two keys, phases strictly
    /// increasing in `[0, 1)`, values finite.
    pub fn new(keys: Vec<(f64, f64)>) -> Result<Self> {
        let n = keys.len();
        if n < 2 {
            return Err(Error::invalid_parameter(
                "keys",
                "a periodic curve needs at least two keys",
            ));
        }
        for (i, &(t, v)) in keys.iter().enumerate() {
            let ordered = i == 0 || t > keys[i - 1].0;
            if !(t.is_finite() && v.is_finite() && (0.0..1.0).contains(&t) && ordered) {
                return Err(Error::invalid_parameter(
                    "keys",
                    format!(
                        "key {i} ({t}, {v}): phases must increase within [0, 1), values be finite"
                    ),
                ));
            }
        }
        // Key i of the periodic extension, for any integer i.
        let key = |i: isize| {
            let wraps = i.div_euclid(n as isize) as f64;
            let (t, v) = keys[i.rem_euclid(n as isize) as usize];
            (t + wraps, v)
        };
        let tangent = |i: isize| {
            let ((t0, v0), (t1, v1)) = (key(i - 1), key(i + 1));
            (v1 - v0) / (t1 - t0)
        };
        let (t0, v0) = keys[0];
        let mut times: Vec<f32> = keys.iter().map(|k| k.0 as f32).collect();
        let mut values: Vec<f32> = keys.iter().map(|k| k.1 as f32).collect();
        let mut tangents: Vec<f32> = (0..n as isize).map(|i| tangent(i) as f32).collect();
        times.push((t0 + 1.0) as f32);
        values.push(v0 as f32);
        tangents.push(tangents[0]);
        let track = Track::hermite(times, values, tangents.clone(), tangents)?
            .with_extrapolation(Extrapolation::Cycle, Extrapolation::Cycle);
        Ok(PeriodicCurve { track })
    }

    /// The value at `phase` (any real; the curve has period 1).
    pub fn sample(&self, phase: f64) -> f64 {
        let start = self.track.start() as f64;
        let x = start + (phase - start).rem_euclid(1.0);
        self.track.sample(x as f32) as f64
    }
}

/// Gait parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WalkParams {
    /// Distance covered in one cycle (two steps), metres.
    pub stride_length: f64,
    /// Steps per minute.
    pub cadence: f64,
    /// Extra ankle clearance at mid-swing, metres (>= 0).
    pub foot_lift: f64,
    /// Vertical travel of the pelvis, metres (>= 0).
    pub pelvis_bob: f64,
    /// Fraction of the cycle a foot is on the ground, in (0.5, 1) (walking has double
    /// support).
    pub stance_fraction: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        WalkParams {
            stride_length: 1.3,
            cadence: 110.0,
            foot_lift: 0.03,
            pelvis_bob: 0.04,
            stance_fraction: 0.6,
        }
    }
}

/// Which part of the gait a foot is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FootContact {
    /// Heel on the ground, the foot pitching down to level.
    Heel,
    /// The whole sole on the ground.
    Flat,
    /// Toe on the ground, the heel rising.
    Toe,
    /// In the air.
    Swing,
}

/// One foot in a [`WalkFrame`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootFrame {
    /// The leg's phase in `[0, 1)` (0 = heel strike).
    pub phase: f64,
    /// Contact state.
    pub contact: FootContact,
    /// Where the IK put (or tried to put) the ankle.
    pub ankle_target: DVec3,
    /// Foot pitch (radians about +x, toe down positive).
    pub pitch: f64,
    /// The two-bone solve.
    pub status: IkStatus,
}

/// What [`WalkCycle::pose`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WalkFrame {
    /// Pelvis position.
    pub pelvis: DVec3,
    /// Left and right feet.
    pub feet: [FootFrame; 2],
}

#[derive(Clone, Debug)]
struct LegIk {
    chain: Chain,
    ik: TwoBoneIk,
}

/// End of the heel rocker (phase).
const FOOT_FLAT: f64 = 0.08;
/// Start of the toe rocker (phase).
const HEEL_OFF: f64 = 0.40;
/// Largest hip-to-ankle distance of a planted foot, as a fraction of the leg's length:
/// the margin keeps the knee off full extension (about 16 deg of flexion at the limit) and
/// lets the hip keep moving for a moment after toe-off and before heel strike, while the
/// foot's velocity ramps up from and back down to zero.
const STANCE_REACH: f64 = 0.99;

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The walk cycle on a [`Biped`] (see the module documentation).
#[derive(Clone, Debug)]
pub struct WalkCycle {
    biped: Biped,
    params: WalkParams,
    hip: PeriodicCurve,
    knee: PeriodicCurve,
    ankle: PeriodicCurve,
    period: f64,
    speed: f64,
    pelvis_low: f64,
    /// Hip positions relative to the pelvis, left and right.
    hip_offset: [DVec3; 2],
    /// Foot pitch at heel strike and at toe-off (radians).
    strike_pitch: f64,
    toe_off_pitch: f64,
    /// Smallest swing lift that keeps heel and toe off the ground (metres).
    base_lift: f64,
    /// Phase at which the hip passes over the flat footprint.
    footprint_phase: f64,
    legs: [LegIk; 2],
}

impl WalkCycle {
    /// The lecture curves (degrees; see the module documentation).
    pub fn default_curves() -> Result<[PeriodicCurve; 3]> {
        let hip = vec![
            (0.0, 25.0),
            (0.10, 22.0),
            (0.30, 5.0),
            (0.50, -10.0),
            (0.60, -2.0),
            (0.75, 22.0),
            (0.87, 28.0),
        ];
        let knee = vec![
            (0.0, 3.0),
            (0.15, 18.0),
            (0.40, 3.0),
            (0.60, 38.0),
            (0.72, 62.0),
            (0.85, 35.0),
            (0.97, 2.0),
        ];
        let ankle = vec![
            (0.0, 0.0),
            (0.08, -6.0),
            (0.45, 10.0),
            (0.62, -18.0),
            (0.75, -2.0),
            (0.90, 1.0),
        ];
        Ok([
            PeriodicCurve::new(hip)?,
            PeriodicCurve::new(knee)?,
            PeriodicCurve::new(ankle)?,
        ])
    }

    /// A walk on `biped` with the default curves.
    pub fn new(biped: Biped, params: WalkParams) -> Result<Self> {
        let [hip, knee, ankle] = Self::default_curves()?;
        Self::with_curves(biped, params, hip, knee, ankle)
    }

    /// A walk with given hip flexion, knee flexion and ankle dorsiflexion curves (degrees).
    /// Fails when a parameter is out of range or the stride is too long for the legs.
    pub fn with_curves(
        biped: Biped,
        params: WalkParams,
        hip: PeriodicCurve,
        knee: PeriodicCurve,
        ankle: PeriodicCurve,
    ) -> Result<Self> {
        let positive = |v: f64| v > 0.0 && v.is_finite();
        let non_negative = |v: f64| v >= 0.0 && v.is_finite();
        if !positive(params.stride_length) {
            return Err(Error::invalid_parameter(
                "stride_length",
                "must be positive and finite",
            ));
        }
        if !positive(params.cadence) {
            return Err(Error::invalid_parameter(
                "cadence",
                "must be positive and finite",
            ));
        }
        if !non_negative(params.foot_lift) {
            return Err(Error::invalid_parameter(
                "foot_lift",
                "must be non-negative and finite",
            ));
        }
        if !non_negative(params.pelvis_bob) {
            return Err(Error::invalid_parameter(
                "pelvis_bob",
                "must be non-negative and finite",
            ));
        }
        if !(params.stance_fraction > 0.5 && params.stance_fraction < 1.0) {
            return Err(Error::invalid_parameter(
                "stance_fraction",
                "must lie in (0.5, 1): walking has a double-support phase",
            ));
        }
        let skeleton = &biped.skeleton;
        let rest = skeleton.rest_local();
        let mut hip_offset = [DVec3::ZERO; 2];
        let legs = [0, 1].map(|side| -> Result<LegIk> {
            let leg = biped.legs[side];
            hip_offset[side] = rest[leg.hip].translation.as_dvec3();
            let chain = Chain::from_skeleton(skeleton, leg.hip, leg.ankle, |j, _| {
                if j == leg.knee {
                    JointKind::Hinge {
                        axis: DVec3::X,
                        limit: Limit {
                            min: 0.0,
                            max: 150f64.to_radians(),
                        },
                    }
                } else if j == leg.ankle {
                    JointKind::Hinge {
                        axis: -DVec3::X,
                        limit: Limit {
                            min: (-80f64).to_radians(),
                            max: 45f64.to_radians(),
                        },
                    }
                } else {
                    JointKind::ball()
                }
            })?;
            let ik = TwoBoneIk::new(
                &chain,
                0,
                1,
                0,
                IkParams {
                    tolerance: 1e-6,
                    max_iterations: 1,
                },
            )?;
            Ok(LegIk { chain, ik })
        });
        let [left, right] = legs;
        let legs = [left?, right?];
        let period = 120.0 / params.cadence;
        let mut walk = WalkCycle {
            speed: params.stride_length / period,
            period,
            biped,
            params,
            hip,
            knee,
            ankle,
            pelvis_low: 0.0,
            hip_offset,
            strike_pitch: 0.0,
            toe_off_pitch: 0.0,
            base_lift: 0.0,
            footprint_phase: 0.5 * params.stance_fraction,
            legs,
        };
        walk.strike_pitch = walk.curve_pitch(0.0);
        walk.toe_off_pitch = walk.curve_pitch(params.stance_fraction);
        walk.fit_pelvis_height()?;
        walk.fit_base_lift();
        Ok(walk)
    }

    /// The biped.
    pub fn biped(&self) -> &Biped {
        &self.biped
    }

    /// The gait parameters.
    pub fn params(&self) -> WalkParams {
        self.params
    }

    /// Seconds per cycle (two steps).
    pub fn period(&self) -> f64 {
        self.period
    }

    /// Forward speed of the pelvis (m/s).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Lowest and highest pelvis heights (metres).
    pub fn pelvis_range(&self) -> (f64, f64) {
        (self.pelvis_low, self.pelvis_low + self.params.pelvis_bob)
    }

    /// Leg length hip to ankle.
    fn leg_length(&self) -> f64 {
        self.biped.params.thigh + self.biped.params.shin
    }

    /// Ankle relative to the hip from the curves at `phase` (forward kinematics of hip
    /// flexion and knee flexion about x).
    pub fn curve_ankle_offset(&self, phase: f64) -> DVec3 {
        let p = &self.biped.params;
        let h = DQuat::from_rotation_x(-self.hip.sample(phase).to_radians());
        let k = DQuat::from_rotation_x(self.knee.sample(phase).to_radians());
        h * (DVec3::new(0.0, -p.thigh, 0.0) + k * DVec3::new(0.0, -p.shin, 0.0))
    }

    /// Foot pitch the curves give at `phase`: `knee - hip - ankle` (radians, toe down
    /// positive), the angle of `R_x(-hip) R_x(knee) R_x(-ankle)`.
    pub fn curve_pitch(&self, phase: f64) -> f64 {
        (self.knee.sample(phase) - self.hip.sample(phase) - self.ankle.sample(phase)).to_radians()
    }

    fn bob(&self, phase: f64) -> f64 {
        let s = self.params.stance_fraction;
        let ds = 0.5 * (s - 0.5);
        0.5 * (1.0 - (4.0 * std::f64::consts::PI * (phase - ds)).cos())
    }

    /// Pelvis height at the left leg's phase.
    pub fn pelvis_height(&self, phase: f64) -> f64 {
        self.pelvis_low + self.params.pelvis_bob * self.bob(phase)
    }

    /// Pelvis position at `time`.
    pub fn pelvis_position(&self, time: f64) -> DVec3 {
        let cycle = time / self.period;
        DVec3::new(
            0.0,
            self.pelvis_height(cycle - cycle.floor()),
            self.speed * time,
        )
    }

    /// The largest `y_low` keeping every stance ankle within reach for footprints under
    /// the hip at phase `c`, capped by the curves' mid-stance height, to `2^-iterations`
    /// of the range, checked at `samples` times per cycle; `None` when even a pelvis at
    /// half the leg's length over-stretches a stance leg.
    fn highest_pelvis(&mut self, c: f64, samples: usize, iterations: usize) -> Option<f64> {
        self.footprint_phase = c;
        let s = self.params.stance_fraction;
        let bob = self.params.pelvis_bob;
        let ankle_h = self.biped.params.ankle_height;
        let hip_drop = -self.hip_offset[0].y;
        let reach = STANCE_REACH * self.leg_length();
        let cap = ankle_h + hip_drop - self.curve_ankle_offset(0.5 * s).y - bob;
        let feasible = |walk: &mut WalkCycle, low: f64| {
            walk.pelvis_low = low;
            (0..samples).all(|i| {
                let time = walk.period * i as f64 / samples as f64;
                let pelvis = walk.pelvis_position(time);
                (0..2).all(|leg| {
                    let (k, phase) = walk.leg_phase(leg, time);
                    let (target, _, contact) = walk.ankle_target(leg, k, phase);
                    contact == FootContact::Swing
                        || (target - pelvis - walk.hip_offset[leg]).length() <= reach
                })
            })
        };
        let floor = ankle_h + hip_drop + 0.5 * self.leg_length();
        if cap < floor || !feasible(self, floor) {
            return None;
        }
        let (mut lo, mut hi) = (floor, cap);
        if feasible(self, hi) {
            return Some(hi);
        }
        for _ in 0..iterations {
            let m = 0.5 * (lo + hi);
            if feasible(self, m) {
                lo = m;
            } else {
                hi = m;
            }
        }
        Some(lo)
    }

    /// Places the footprints and fits the pelvis height (see the module documentation):
    /// golden-section search over the footprint phase `c` in `[0, s]` for the highest
    /// feasible `y_low` (raising `c` moves the heel strike further ahead of the hip and
    /// the toe-off less far behind), then the final bisection.
    fn fit_pelvis_height(&mut self) -> Result<()> {
        let s = self.params.stance_fraction;
        let score = |walk: &mut WalkCycle, c: f64| {
            walk.highest_pelvis(c, 256, 40).unwrap_or(f64::NEG_INFINITY)
        };
        let ratio = 0.5 * (5f64.sqrt() - 1.0);
        let (mut a, mut b) = (0.0, s);
        let mut x1 = b - ratio * (b - a);
        let mut x2 = a + ratio * (b - a);
        let (mut f1, mut f2) = (score(self, x1), score(self, x2));
        for _ in 0..30 {
            if f1 >= f2 {
                b = x2;
                x2 = x1;
                f2 = f1;
                x1 = b - ratio * (b - a);
                f1 = score(self, x1);
            } else {
                a = x1;
                x1 = x2;
                f1 = f2;
                x2 = a + ratio * (b - a);
                f2 = score(self, x2);
            }
        }
        let c = 0.5 * (a + b);
        match self.highest_pelvis(c, 512, 60) {
            Some(low) => {
                self.pelvis_low = low;
                Ok(())
            }
            None => Err(Error::invalid_parameter(
                "stride_length",
                format!(
                    "a stride of {} m with stance fraction {s} and pelvis bob {} m over-stretches legs of {} m",
                    self.params.stride_length,
                    self.params.pelvis_bob,
                    self.leg_length()
                ),
            )),
        }
    }

    /// The smallest lift (bisection, to 1e-9 m) for which the swing targets keep the heel
    /// and toe at or above the ground at 512 samples of the swing (see the module docs).
    fn fit_base_lift(&mut self) {
        let (heel, toe) = self.heel_toe();
        let s = self.params.stance_fraction;
        let samples = 512;
        let clear = |walk: &mut WalkCycle, lift: f64| {
            walk.base_lift = lift;
            (1..samples).all(|i| {
                let phase = s + (1.0 - s) * i as f64 / samples as f64;
                let (ankle, pitch, _) = walk.ankle_target(0, 0.0, phase);
                let r = DQuat::from_rotation_x(pitch);
                (ankle + r * heel).y >= 0.0 && (ankle + r * toe).y >= 0.0
            })
        };
        let (mut lo, mut hi) = (0.0, 0.5);
        if clear(self, lo) {
            hi = lo;
        }
        while hi - lo > 1e-9 {
            let m = 0.5 * (lo + hi);
            if clear(self, m) {
                hi = m;
            } else {
                lo = m;
            }
        }
        self.base_lift = hi;
    }

    /// Extra lift the walk adds under `foot_lift` so the swing foot clears the ground
    /// (metres; 0 for the default gait).
    pub fn base_lift(&self) -> f64 {
        self.base_lift
    }

    /// Phase of the stride at which the hip passes over the flat footprint (fitted when
    /// the walk is built).
    pub fn footprint_phase(&self) -> f64 {
        self.footprint_phase
    }

    /// Stride index and phase in `[0, 1)` of `leg` (0 left, 1 right) at `time`.
    pub fn leg_phase(&self, leg: usize, time: f64) -> (f64, f64) {
        let offset = if leg == 0 { 0.0 } else { 0.5 };
        let c = time / self.period - offset;
        let k = c.floor();
        (k, c - k)
    }

    /// The flat footprint (ankle position with the sole level on the ground) of `leg`
    /// (0 left, 1 right) in stride `k`: under the hip at phase [`WalkCycle::footprint_phase`]
    /// of that stride.
    pub fn footprint(&self, leg: usize, k: f64) -> DVec3 {
        let offset = if leg == 0 { 0.0 } else { 0.5 };
        DVec3::new(
            self.hip_offset[leg].x,
            self.biped.params.ankle_height,
            (k + offset + self.footprint_phase) * self.params.stride_length,
        )
    }

    /// Heel and toe points of the foot, relative to the ankle, in the foot's own frame.
    fn heel_toe(&self) -> (DVec3, DVec3) {
        let p = &self.biped.params;
        (
            DVec3::new(0.0, -p.ankle_height, 0.0),
            DVec3::new(0.0, -p.ankle_height, p.foot_length),
        )
    }

    /// Ankle position when the foot, planted at footprint `f`, pivots on the heel (or
    /// the toe) to `pitch`.
    fn rocker(&self, footprint: DVec3, on_toe: bool, pitch: f64) -> DVec3 {
        let (heel, toe) = self.heel_toe();
        let pivot = if on_toe { toe } else { heel };
        footprint + pivot - DQuat::from_rotation_x(pitch) * pivot
    }

    /// The curves' ankle path in world space for `leg` in stride `k`, at swing
    /// parameter `u`.
    fn curve_path(&self, leg: usize, k: f64, u: f64) -> DVec3 {
        let s = self.params.stance_fraction;
        let offset = if leg == 0 { 0.0 } else { 0.5 };
        let phase = s + u * (1.0 - s);
        let time = (k + offset + phase) * self.period;
        self.pelvis_position(time) + self.hip_offset[leg] + self.curve_ankle_offset(phase)
    }

    /// Ankle target, foot pitch and contact of `leg` in stride `k` at `phase`.
    fn ankle_target(&self, leg: usize, k: f64, phase: f64) -> (DVec3, f64, FootContact) {
        let s = self.params.stance_fraction;
        let here = self.footprint(leg, k);
        if phase < FOOT_FLAT {
            let pitch = self.strike_pitch * (1.0 - smoothstep(phase / FOOT_FLAT));
            return (self.rocker(here, false, pitch), pitch, FootContact::Heel);
        }
        if phase < HEEL_OFF {
            return (here, 0.0, FootContact::Flat);
        }
        if phase < s {
            let pitch = self.toe_off_pitch * smoothstep((phase - HEEL_OFF) / (s - HEEL_OFF));
            return (self.rocker(here, true, pitch), pitch, FootContact::Toe);
        }
        let u = (phase - s) / (1.0 - s);
        let blend = smoothstep(u);
        let window = (std::f64::consts::PI * u).sin().powi(2);
        let start = self.rocker(here, true, self.toe_off_pitch);
        let end = self.rocker(self.footprint(leg, k + 1.0), false, self.strike_pitch);
        let (f0, f1, fu) = (
            self.curve_path(leg, k, 0.0),
            self.curve_path(leg, k, 1.0),
            self.curve_path(leg, k, u),
        );
        let shape = fu - f0 - blend * (f1 - f0);
        let lift = DVec3::Y * (self.params.foot_lift + self.base_lift) * window;
        let target = start + blend * (end - start) + window * shape + lift;
        let (c0, c1, cu) = (
            self.curve_pitch(s),
            self.curve_pitch(1.0),
            self.curve_pitch(phase),
        );
        let pitch = self.toe_off_pitch
            + blend * (self.strike_pitch - self.toe_off_pitch)
            + window * (cu - c0 - blend * (c1 - c0));
        (target, pitch, FootContact::Swing)
    }

    /// Writes the pose at `time` (seconds) into `local` (one transform per skeleton
    /// joint) and reports the feet. Allocation-free.
    pub fn pose(&mut self, time: f64, local: &mut [Transform]) -> Result<WalkFrame> {
        if !time.is_finite() {
            return Err(Error::NonFinite {
                what: "time",
                index: 0,
            });
        }
        let skeleton = &self.biped.skeleton;
        if local.len() != skeleton.joint_count() {
            return Err(Error::DimensionMismatch {
                what: "pose",
                expected: skeleton.joint_count(),
                got: local.len(),
            });
        }
        local.copy_from_slice(skeleton.rest_local());
        let pelvis = self.pelvis_position(time);
        local[self.biped.pelvis].translation = pelvis.as_vec3();
        let mut feet = [FootFrame {
            phase: 0.0,
            contact: FootContact::Flat,
            ankle_target: DVec3::ZERO,
            pitch: 0.0,
            status: IkStatus::Converged {
                iterations: 0,
                residual: 0.0,
            },
        }; 2];
        let leg_length = self.leg_length();
        for leg in 0..2 {
            let (k, phase) = self.leg_phase(leg, time);
            let joints = self.biped.legs[leg];
            // The curves' pose first: the IK starts from it (and keeps its hip twist).
            let rot = |deg: f64| Quat::from_rotation_x(deg.to_radians() as f32);
            local[joints.hip].rotation = rot(-self.hip.sample(phase));
            local[joints.knee].rotation = rot(self.knee.sample(phase));
            local[joints.ankle].rotation = rot(-self.ankle.sample(phase));
            let (target, pitch, contact) = self.ankle_target(leg, k, phase);
            let ik = &mut self.legs[leg];
            ik.chain.read_skeleton_pose(&self.biped.skeleton, local)?;
            let hip = ik.chain.joint_position(0);
            let pole = 0.5 * (hip + target) + DVec3::Z * leg_length;
            let status = ik.ik.solve(&mut ik.chain, target, pole)?;
            // Ankle hinge: the foot's world rotation is the pelvis frame pitched by `pitch`.
            let foot = ik.chain.base().rotation * DQuat::from_rotation_x(pitch);
            ik.chain.set_world_rotation(2, foot);
            ik.chain.update();
            ik.chain.write_skeleton_pose(&self.biped.skeleton, local)?;
            feet[leg] = FootFrame {
                phase,
                contact,
                ankle_target: target,
                pitch,
                status,
            };
        }
        Ok(WalkFrame { pelvis, feet })
    }
}
