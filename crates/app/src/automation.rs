//! Scripted runs (native): render a number of frames, optionally export the scene's
//! result as glTF and save a screenshot of the window as a PNG, then close. Used by
//! `--frames N [--export OUT.glb] [--screenshot OUT.png]`.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

/// How long to wait for a requested screenshot before giving up, in frames.
const SCREENSHOT_TIMEOUT_FRAMES: u32 = 600;

/// The result of a scripted run, shared between the app and `main`: `None` while it runs
/// (or if the window was closed early), then `Ok` or the error to report.
pub type AutomationOutcome = Arc<Mutex<Option<Result<(), String>>>>;

/// Where the screenshot callback leaves the image for the next frame.
type ScreenshotSlot = Arc<Mutex<Option<Arc<egui::ColorImage>>>>;

/// Counts frames and drives the screenshot and the exit.
pub struct Automation {
    frames_before_capture: u32,
    screenshot_path: Option<PathBuf>,
    export_path: Option<PathBuf>,
    frames_seen: u32,
    pending_screenshot: Option<ScreenshotSlot>,
    outcome: AutomationOutcome,
    finished: bool,
}

impl Automation {
    /// Renders `frames` frames, then saves `screenshot_path` (if any) and closes the
    /// window, reporting into `outcome`.
    pub fn new(frames: u32, screenshot_path: Option<PathBuf>, outcome: AutomationOutcome) -> Self {
        Automation {
            frames_before_capture: frames.max(1),
            screenshot_path,
            export_path: None,
            frames_seen: 0,
            pending_screenshot: None,
            outcome,
            finished: false,
        }
    }

    /// Also exports the scene's result as glTF to `path`: recording scenes start
    /// recording at the first frame, and the export is written at the last frame, before
    /// the screenshot.
    pub fn with_export(mut self, path: Option<PathBuf>) -> Self {
        self.export_path = path;
        self
    }

    /// Where the export goes, when one is asked for.
    pub fn export_path(&self) -> Option<&Path> {
        self.export_path.as_deref()
    }

    /// Whether the coming frame is the run's first.
    pub fn is_first_frame(&self) -> bool {
        self.frames_seen == 0
    }

    /// Whether the coming frame is the last before the screenshot (or the exit).
    pub fn is_last_frame(&self) -> bool {
        self.frames_seen + 1 == self.frames_before_capture
    }

    /// Ends the run with `message` as its error.
    pub fn fail(&mut self, ctx: &egui::Context, message: String) {
        if !self.finished {
            self.finish(ctx, Err(message));
        }
    }

    /// Call once per frame, from `App::ui`.
    pub fn on_frame(&mut self, ctx: &egui::Context) {
        if self.finished {
            return;
        }
        self.frames_seen += 1;
        ctx.request_repaint();
        if let Some(slot) = &self.pending_screenshot {
            let image = slot.lock().unwrap_or_else(PoisonError::into_inner).take();
            if let Some(image) = image {
                let path = self.screenshot_path.clone().unwrap_or_default();
                let result = write_png(&path, &image).map_err(|error| {
                    format!("could not write the screenshot {}: {error}", path.display())
                });
                if result.is_ok() {
                    log::info!(
                        "wrote {} ({}x{})",
                        path.display(),
                        image.width(),
                        image.height()
                    );
                }
                self.finish(ctx, result);
            } else if self.frames_seen > self.frames_before_capture + SCREENSHOT_TIMEOUT_FRAMES {
                self.finish(ctx, Err("the screenshot never arrived".to_owned()));
            }
            return;
        }
        if self.frames_seen < self.frames_before_capture {
            return;
        }
        if self.screenshot_path.is_some() {
            let slot: ScreenshotSlot = Arc::default();
            let callback_slot = Arc::clone(&slot);
            let callback_ctx = ctx.clone();
            ctx.request_screenshot(move |image| {
                *callback_slot.lock().unwrap_or_else(PoisonError::into_inner) = Some(image);
                callback_ctx.request_repaint();
            });
            self.pending_screenshot = Some(slot);
        } else {
            self.finish(ctx, Ok(()));
        }
    }

    fn finish(&mut self, ctx: &egui::Context, result: Result<(), String>) {
        *self.outcome.lock().unwrap_or_else(PoisonError::into_inner) = Some(result);
        self.finished = true;
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }
}

/// Writes `image` as an 8-bit RGBA PNG.
pub fn write_png(path: &Path, image: &egui::ColorImage) -> Result<(), String> {
    let width = u32::try_from(image.width()).map_err(|_| "image too wide".to_owned())?;
    let height = u32::try_from(image.height()).map_err(|_| "image too tall".to_owned())?;
    let rgba: Vec<u8> = image
        .pixels()
        .iter()
        .flat_map(|pixel| pixel.to_srgba_unmultiplied())
        .collect();
    let file = std::fs::File::create(path).map_err(|error| error.to_string())?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|error| error.to_string())?;
    writer
        .write_image_data(&rgba)
        .map_err(|error| error.to_string())?;
    writer.finish().map_err(|error| error.to_string())
}
