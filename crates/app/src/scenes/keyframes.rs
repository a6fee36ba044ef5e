//! "Keyframe curve editor": a float curve with an interpolation mode per key, drawn in
//! the viewport on the `x = time, y = value` plane; drag the keys (squares), pick a
//! key's mode in the side panel. A ball follows the curve's value at the timeline time.
//!
//! The mode of key `k` governs the segment from key `k` to key `k + 1` (as in most
//! animation packages). Each mode's whole-curve [`Track`] is built over all keys (so
//! Catmull-Rom tangents see the neighbours) and the segment samples its key's track.

use glam::Vec3;
use sinew_geometry::TriMesh;
use sinew_geometry::curve::{EaseFamily, EaseMode, Easing, Interpolation, Track};
use sinew_geometry::generate::uv_sphere;

use super::{Overlay, ScalarField, Scene};

/// World metres per second of curve time along x.
const TIME_SCALE: f32 = 1.0;

/// The per-key modes of the editor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyMode {
    /// Hold the key's value until the next key.
    Step,
    /// Straight line to the next key.
    Linear,
    /// Catmull-Rom spline through the keys.
    Smooth,
    /// Sine ease-in-out to the next key.
    EaseInOut,
    /// Bounce into the next key.
    Bounce,
}

impl KeyMode {
    /// Every mode, in the order of the selector.
    pub const ALL: [KeyMode; 5] = [
        KeyMode::Step,
        KeyMode::Linear,
        KeyMode::Smooth,
        KeyMode::EaseInOut,
        KeyMode::Bounce,
    ];

    /// The selector's label.
    pub fn label(self) -> &'static str {
        match self {
            KeyMode::Step => "Step",
            KeyMode::Linear => "Linear",
            KeyMode::Smooth => "Smooth (Catmull-Rom)",
            KeyMode::EaseInOut => "Ease in-out",
            KeyMode::Bounce => "Bounce",
        }
    }

    fn interpolation(self) -> Interpolation {
        match self {
            KeyMode::Step => Interpolation::Step,
            KeyMode::Linear => Interpolation::Linear,
            KeyMode::Smooth => Interpolation::CatmullRom,
            KeyMode::EaseInOut => {
                Interpolation::Eased(Easing::Penner(EaseFamily::Sine, EaseMode::InOut))
            }
            KeyMode::Bounce => {
                Interpolation::Eased(Easing::Penner(EaseFamily::Bounce, EaseMode::Out))
            }
        }
    }
}

/// A curve with a mode per key.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyedCurve {
    times: Vec<f32>,
    values: Vec<f32>,
    modes: Vec<KeyMode>,
    /// One track per [`KeyMode::ALL`] entry, rebuilt when a key changes.
    tracks: Vec<Track<f32>>,
}

impl KeyedCurve {
    /// A curve through `keys` (`(time, value, mode)`, times strictly increasing).
    pub fn new(keys: &[(f32, f32, KeyMode)]) -> Result<Self, String> {
        let mut curve = KeyedCurve {
            times: keys.iter().map(|k| k.0).collect(),
            values: keys.iter().map(|k| k.1).collect(),
            modes: keys.iter().map(|k| k.2).collect(),
            tracks: Vec::new(),
        };
        curve.rebuild()?;
        Ok(curve)
    }

    fn rebuild(&mut self) -> Result<(), String> {
        self.tracks = KeyMode::ALL
            .iter()
            .map(|mode| {
                Track::new(
                    self.times.clone(),
                    self.values.clone(),
                    mode.interpolation(),
                )
                .map_err(|e| e.to_string())
            })
            .collect::<Result<_, _>>()?;
        Ok(())
    }

    /// Number of keys.
    pub fn key_count(&self) -> usize {
        self.times.len()
    }

    /// Key `k` as `(time, value, mode)`.
    pub fn key(&self, k: usize) -> Option<(f32, f32, KeyMode)> {
        Some((*self.times.get(k)?, self.values[k], self.modes[k]))
    }

    /// First and last key times.
    pub fn range(&self) -> (f32, f32) {
        (
            self.times.first().copied().unwrap_or(0.0),
            self.times.last().copied().unwrap_or(0.0),
        )
    }

    /// The value at time `t` (held outside the key range).
    pub fn sample(&self, t: f32) -> f32 {
        let segment = self.times.partition_point(|&k| k <= t).saturating_sub(1);
        let mode = self.modes.get(segment).copied().unwrap_or(KeyMode::Linear);
        let index = KeyMode::ALL.iter().position(|&m| m == mode).unwrap_or(0);
        self.tracks.get(index).map_or(0.0, |track| track.sample(t))
    }

    /// Moves key `k` to `(time, value)`, keeping the keys in order (the time is clamped
    /// between the neighbours, a hundredth of a second away).
    pub fn move_key(&mut self, k: usize, time: f32, value: f32) {
        if k >= self.times.len() || !time.is_finite() || !value.is_finite() {
            return;
        }
        let lo = if k > 0 {
            self.times[k - 1] + 0.01
        } else {
            f32::MIN
        };
        let hi = if k + 1 < self.times.len() {
            self.times[k + 1] - 0.01
        } else {
            f32::MAX
        };
        self.times[k] = time.clamp(lo, hi.max(lo));
        self.values[k] = value;
        let _ = self.rebuild();
    }

    /// Sets the mode of key `k`.
    pub fn set_mode(&mut self, k: usize, mode: KeyMode) {
        if let Some(m) = self.modes.get_mut(k) {
            *m = mode;
        }
    }

    /// Inserts a key at time `t` on the curve (its current value), with the mode of the
    /// segment it splits. Returns its index, or `None` when a key is already there.
    pub fn insert_key(&mut self, t: f32) -> Option<usize> {
        if !t.is_finite() || self.times.iter().any(|&k| (k - t).abs() < 0.01) {
            return None;
        }
        let value = self.sample(t);
        let index = self.times.partition_point(|&k| k < t);
        let mode = self
            .modes
            .get(index.saturating_sub(1))
            .copied()
            .unwrap_or(KeyMode::Smooth);
        self.times.insert(index, t);
        self.values.insert(index, value);
        self.modes.insert(index, mode);
        self.rebuild().ok()?;
        Some(index)
    }

    /// Removes key `k` (a curve keeps at least two keys).
    pub fn remove_key(&mut self, k: usize) {
        if self.times.len() > 2 && k < self.times.len() {
            self.times.remove(k);
            self.values.remove(k);
            self.modes.remove(k);
            let _ = self.rebuild();
        }
    }
}

/// The scene.
pub struct KeyframeScene {
    curve: KeyedCurve,
    selected: usize,
    time: f32,
    ball: TriMesh,
    /// The drawn mesh: a ribbon from the time axis up to the curve, and the ball.
    mesh: TriMesh,
    field: ScalarField,
    revision: u64,
    error: Option<String>,
}

impl Default for KeyframeScene {
    fn default() -> Self {
        Self::new()
    }
}

impl KeyframeScene {
    /// The scene's name.
    pub const NAME: &'static str = "Keyframe curve editor";

    /// Five keys with different modes.
    pub fn new() -> Self {
        let keys = [
            (0.0, 0.2, KeyMode::Smooth),
            (1.0, 1.2, KeyMode::EaseInOut),
            (2.0, 0.4, KeyMode::Step),
            (3.0, 1.0, KeyMode::Bounce),
            (4.0, 0.2, KeyMode::Linear),
        ];
        let (curve, error) = match KeyedCurve::new(&keys) {
            Ok(curve) => (curve, None),
            Err(error) => (
                KeyedCurve {
                    times: Vec::new(),
                    values: Vec::new(),
                    modes: Vec::new(),
                    tracks: Vec::new(),
                },
                Some(error),
            ),
        };
        let mut scene = KeyframeScene {
            curve,
            selected: 1,
            time: 0.0,
            ball: uv_sphere(0.09, 20, 10).unwrap_or_default(),
            mesh: TriMesh::default(),
            field: ScalarField::auto_range("value", Vec::new()),
            revision: 0,
            error,
        };
        scene.rebuild_mesh();
        scene
    }

    /// Rebuilds the ribbon under the curve (coloured by value) and places the ball.
    fn rebuild_mesh(&mut self) {
        let (start, end) = self.curve.range();
        let samples = 240;
        let mut positions = Vec::with_capacity(2 * (samples + 1));
        let mut values = Vec::with_capacity(2 * (samples + 1));
        for i in 0..=samples {
            let t = start + (end - start) * i as f32 / samples as f32;
            let v = self.curve.sample(t);
            let x = f64::from(t * TIME_SCALE);
            positions.push(glam::DVec3::new(x, 0.0, -0.01));
            positions.push(glam::DVec3::new(x, f64::from(v), -0.01));
            values.extend([v, v]);
        }
        let mut triangles = Vec::with_capacity(2 * samples);
        for i in 0..samples as u32 {
            let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
            triangles.push([a, c, d]);
            triangles.push([a, d, b]);
        }
        let value = self.curve.sample(self.time);
        let centre = glam::DVec3::new(f64::from(self.time * TIME_SCALE), f64::from(value), 0.0);
        let offset = positions.len() as u32;
        positions.extend(self.ball.positions().iter().map(|p| *p + centre));
        values.extend(std::iter::repeat_n(value, self.ball.vertex_count()));
        triangles.extend(self.ball.triangles().iter().map(|t| t.map(|i| i + offset)));
        if let Ok(mesh) = TriMesh::new(positions, triangles) {
            self.mesh = mesh;
        }
        self.field = ScalarField::auto_range("value", values);
        self.revision += 1;
    }

    /// The curve.
    pub fn curve(&self) -> &KeyedCurve {
        &self.curve
    }
}

impl Scene for KeyframeScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label("Drag the keys (squares) in the viewport; the ball shows the value.");
        let count = self.curve.key_count();
        ui.horizontal(|ui| {
            ui.label("Key");
            for k in 0..count {
                ui.selectable_value(&mut self.selected, k, k.to_string());
            }
        });
        if let Some((time, value, mode)) = self.curve.key(self.selected) {
            ui.label(format!("t = {time:.2} s, value = {value:.3}"));
            let mut chosen = mode;
            egui::ComboBox::from_label("Interpolation to the next key")
                .selected_text(mode.label())
                .show_ui(ui, |ui| {
                    for m in KeyMode::ALL {
                        ui.selectable_value(&mut chosen, m, m.label());
                    }
                });
            if chosen != mode {
                self.curve.set_mode(self.selected, chosen);
            }
        }
        ui.horizontal(|ui| {
            if ui.button("Add key at the current time").clicked()
                && let Some(k) = self.curve.insert_key(self.time)
            {
                self.selected = k;
            }
            if ui.button("Delete key").clicked() {
                self.curve.remove_key(self.selected);
                self.selected = self.selected.min(self.curve.key_count().saturating_sub(1));
            }
        });
        ui.label(format!(
            "value({:.2} s) = {:.3}",
            self.time,
            self.curve.sample(self.time)
        ));
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, _dt: f32) {}

    fn duration(&self) -> Option<f32> {
        let (start, end) = self.curve.range();
        Some((end - start).max(0.1) + start.max(0.0))
    }

    fn seek(&mut self, time: f32) {
        if time != self.time {
            self.time = time;
            self.rebuild_mesh();
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn scalar_field(&self) -> Option<&ScalarField> {
        Some(&self.field)
    }

    fn focus(&self) -> Option<(Vec3, f32)> {
        let (start, end) = self.curve.range();
        let middle = 0.5 * (start + end) * TIME_SCALE;
        Some((
            Vec3::new(middle, 0.7, 0.0),
            0.6 * (end - start).max(1.0) * TIME_SCALE,
        ))
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let (start, end) = self.curve.range();
        let samples = 400;
        let color = Vec3::new(1.0, 0.75, 0.25);
        let mut previous: Option<Vec3> = None;
        for i in 0..=samples {
            let t = start + (end - start) * i as f32 / samples as f32;
            let p = Vec3::new(t * TIME_SCALE, self.curve.sample(t), 0.0);
            if let Some(q) = previous {
                overlay.line_on_top(q, p, color);
            }
            previous = Some(p);
        }
        // Time axis and the current time.
        let axis = Vec3::splat(0.6);
        overlay.line_on_top(
            Vec3::new(start * TIME_SCALE, 0.0, 0.0),
            Vec3::new(end * TIME_SCALE, 0.0, 0.0),
            axis,
        );
        let x = self.time * TIME_SCALE;
        overlay.line_on_top(
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(x, 1.4, 0.0),
            Vec3::new(0.4, 0.8, 1.0),
        );
        if let Some((t, v, _)) = self.curve.key(self.selected) {
            overlay.point(
                Vec3::new(t * TIME_SCALE, v, 0.0),
                Vec3::new(1.0, 1.0, 1.0),
                16.0,
            );
        }
    }

    fn handles(&self, out: &mut Vec<Vec3>) {
        for k in 0..self.curve.key_count() {
            if let Some((t, v, _)) = self.curve.key(k) {
                out.push(Vec3::new(t * TIME_SCALE, v, 0.0));
            }
        }
    }

    fn begin_drag(&mut self, handle: usize) {
        self.selected = handle;
    }

    fn drag_to(&mut self, handle: usize, world: Vec3) {
        self.curve.move_key(handle, world.x / TIME_SCALE, world.y);
        self.rebuild_mesh();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_segment_follows_its_keys_mode() {
        let scene = KeyframeScene::new();
        let curve = scene.curve();
        // Keys are met.
        for k in 0..curve.key_count() {
            let (t, v, _) = curve.key(k).expect("key");
            assert!((curve.sample(t) - v).abs() < 1e-5, "key {k}");
        }
        // Step (key 2, t in [2, 3)): holds 0.4.
        assert!((curve.sample(2.5) - 0.4).abs() < 1e-6);
        assert!((curve.sample(2.99) - 0.4).abs() < 1e-6);
        // Linear (key 4 is last; key 3 bounces): check the ease-in-out segment [1, 2]
        // at its middle, where sine in-out gives exactly one half.
        assert!(
            (curve.sample(1.5) - 0.8).abs() < 1e-5,
            "{}",
            curve.sample(1.5)
        );
        // Ease in-out starts flat: a quarter of the way in it has moved less than linear.
        let eased = curve.sample(1.25);
        let linear = 1.2 + 0.25 * (0.4 - 1.2);
        assert!(eased > linear, "ease {eased} vs linear {linear}");
    }

    #[test]
    fn moving_inserting_and_removing_keys_keeps_the_order() {
        let mut scene = KeyframeScene::new();
        scene.curve.move_key(1, 5.0, 0.9);
        let (t, v, _) = scene.curve.key(1).expect("key");
        assert!(t < 2.0 && v == 0.9, "clamped before key 2: {t}");
        let k = scene.curve.insert_key(0.5).expect("new key");
        assert_eq!(k, 1);
        assert_eq!(scene.curve.key_count(), 6);
        scene.curve.remove_key(k);
        assert_eq!(scene.curve.key_count(), 5);
        assert!(
            scene.curve.insert_key(0.0).is_none(),
            "a key is already there"
        );
    }
}
