//! The timeline shared by every scene: play, pause, scrub and speed.
//!
//! Scenes with a clip ([`crate::scenes::Scene::duration`]) are shown at the timeline's
//! time, which wraps (or stops) at the clip's end; scenes without one (simulations,
//! interactive solvers) get the scaled wall-clock step while playing and none while
//! paused.

/// Play state and time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timeline {
    /// Current time, seconds.
    pub time: f32,
    /// Whether time advances.
    pub playing: bool,
    /// Playback speed, a multiple of real time.
    pub speed: f32,
    /// Wrap around at the end of a clip (else stop there).
    pub looping: bool,
}

impl Default for Timeline {
    fn default() -> Self {
        Timeline {
            time: 0.0,
            playing: true,
            speed: 1.0,
            looping: true,
        }
    }
}

impl Timeline {
    /// Advances by `dt` seconds of wall-clock time and returns the scene step, `dt`
    /// times the speed while playing, 0 while paused. With a clip of `duration` seconds
    /// the time wraps (looping) or stops at the end (pausing).
    pub fn advance(&mut self, dt: f32, duration: Option<f32>) -> f32 {
        let step = if self.playing && dt.is_finite() {
            dt.max(0.0) * self.speed
        } else {
            0.0
        };
        self.time += step;
        if let Some(duration) = duration.filter(|d| d.is_finite() && *d > 0.0) {
            if self.time > duration {
                if self.looping {
                    self.time = self.time.rem_euclid(duration);
                } else {
                    self.time = duration;
                    self.playing = false;
                }
            }
            self.time = self.time.clamp(0.0, duration);
        }
        step
    }

    /// Back to time 0 (a new scene).
    pub fn rewind(&mut self) {
        self.time = 0.0;
    }

    /// Draws the controls: play/pause, a scrub slider (with a clip), speed and loop.
    /// Returns true when the user scrubbed.
    pub fn ui(&mut self, ui: &mut egui::Ui, duration: Option<f32>) -> bool {
        let mut scrubbed = false;
        ui.horizontal(|ui| {
            let label = if self.playing { "Pause" } else { "Play" };
            if ui.button(label).clicked() {
                self.playing = !self.playing;
            }
            if ui.button("|<").on_hover_text("Rewind").clicked() {
                self.time = 0.0;
                scrubbed = true;
            }
            match duration.filter(|d| d.is_finite() && *d > 0.0) {
                Some(duration) => {
                    let slider = egui::Slider::new(&mut self.time, 0.0..=duration)
                        .text("s")
                        .fixed_decimals(2);
                    scrubbed |= ui.add(slider).changed();
                    ui.checkbox(&mut self.looping, "Loop");
                }
                None => {
                    ui.label(format!("t = {:.2} s", self.time));
                }
            }
            ui.separator();
            ui.add(
                egui::Slider::new(&mut self.speed, 0.05..=4.0)
                    .logarithmic(true)
                    .text("speed"),
            );
        });
        scrubbed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn playing_advances_by_the_scaled_step_and_pausing_stops_time() {
        let mut timeline = Timeline {
            speed: 2.0,
            ..Timeline::default()
        };
        assert_eq!(timeline.advance(0.25, None), 0.5);
        assert_eq!(timeline.time, 0.5);
        timeline.playing = false;
        assert_eq!(timeline.advance(0.25, None), 0.0);
        assert_eq!(timeline.time, 0.5);
        assert_eq!(timeline.advance(f32::NAN, None), 0.0);
    }

    #[test]
    fn a_clip_wraps_when_looping_and_stops_at_its_end_otherwise() {
        let mut timeline = Timeline {
            time: 0.9,
            ..Timeline::default()
        };
        timeline.advance(0.3, Some(1.0));
        assert!((timeline.time - 0.2).abs() < 1e-6);
        timeline.looping = false;
        timeline.time = 0.9;
        timeline.advance(0.3, Some(1.0));
        assert_eq!(timeline.time, 1.0);
        assert!(!timeline.playing);
    }
}
