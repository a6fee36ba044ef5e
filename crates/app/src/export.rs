//! "Export glTF": what a scene hands over ([`GltfExport`]), the recorder that keeps a
//! simulation's frames until they are exported ([`Recorder`]), and where the bytes go: a
//! file natively ([`save`]), a download in the browser (`download`).
//!
//! The libraries build the documents (`sinew_geometry::io::gltf_write` and
//! `sinew_geometry::io::gltf_bake`); this module only collects what the scenes show.

use glam::Vec3;
use sinew_geometry::TriMesh;
use sinew_geometry::io::gltf_bake;
use sinew_geometry::io::gltf_write::GltfDocument;

/// A scene's result, ready to be written as GLB.
#[derive(Clone, Debug)]
pub struct GltfExport {
    /// The document.
    pub document: GltfDocument,
    /// The file name it is offered under, without the extension (`"cloth-recording"`).
    pub file_stem: String,
    /// What it holds, for the panel (`"cloth: 120 frames, 4.0 s"`).
    pub summary: String,
}

/// GLB bytes of an export, with the writer's warnings (weights it normalized, normals
/// that were not unit vectors).
#[derive(Clone, Debug)]
pub struct EncodedExport {
    /// The file name offered, with the `.glb` extension.
    pub file_name: String,
    /// The GLB.
    pub bytes: Vec<u8>,
    /// The writer's warnings.
    pub warnings: Vec<String>,
    /// What it holds.
    pub summary: String,
}

impl GltfExport {
    /// The GLB of the document.
    pub fn encode(&self) -> Result<EncodedExport, String> {
        let (bytes, warnings) = self
            .document
            .to_glb()
            .map_err(|error| format!("could not write glTF: {error}"))?;
        // A file name without spaces or separators: "built-in walk" gives "built-in-walk".
        let stem: String = self
            .file_stem
            .chars()
            .map(|c| {
                if c.is_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '-'
                }
            })
            .collect();
        Ok(EncodedExport {
            file_name: format!("{stem}.glb"),
            bytes,
            warnings,
            summary: self.summary.clone(),
        })
    }
}

/// A static mesh (the deformed result of an editing or cage scene) as a document of one
/// node with the mesh, its area-weighted normals included.
pub fn mesh_export(mesh: &TriMesh, name: &str, summary: String) -> Result<GltfExport, String> {
    let document = GltfDocument::from_tri_mesh(mesh, name)
        .map_err(|error| format!("could not export {name}: {error}"))?;
    Ok(GltfExport {
        document,
        file_stem: name.to_owned(),
        summary,
    })
}

/// Frames of a mesh whose vertices move (cloth, rope, an FEM body, a skinned
/// character), kept in one buffer reserved when recording starts, so that capturing a
/// frame does not allocate. Exported as a vertex animation
/// ([`gltf_bake::vertex_animation_document`]): the first frame is the mesh, each later
/// frame a morph target, blended linearly between the recorded times.
#[derive(Clone, Debug)]
pub struct Recorder {
    /// Frames to record when the user presses "Record".
    pub frames_wanted: usize,
    recording: bool,
    vertex_count: usize,
    /// Every frame's positions, frame after frame.
    positions: Vec<Vec3>,
    /// The time of each frame, seconds from the first.
    times: Vec<f32>,
    /// The scene's clock at the first frame.
    start_time: f64,
}

impl Default for Recorder {
    fn default() -> Self {
        Recorder::new(120)
    }
}

impl Recorder {
    /// A recorder that records `frames_wanted` frames when started.
    pub fn new(frames_wanted: usize) -> Self {
        Recorder {
            frames_wanted,
            recording: false,
            vertex_count: 0,
            positions: Vec::new(),
            times: Vec::new(),
            start_time: 0.0,
        }
    }

    /// Whether frames are being captured.
    pub fn is_recording(&self) -> bool {
        self.recording
    }

    /// Frames recorded so far.
    pub fn frame_count(&self) -> usize {
        self.times.len()
    }

    /// Seconds from the first recorded frame to the last.
    pub fn duration(&self) -> f32 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// Drops what was recorded and starts again from `first`, the frame at `time` on
    /// the scene's clock (seconds), reserving room for [`Recorder::frames_wanted`]
    /// frames.
    pub fn start(&mut self, time: f64, first: impl ExactSizeIterator<Item = Vec3>) {
        let frames = self.frames_wanted.max(2);
        self.vertex_count = first.len();
        self.positions.clear();
        self.times.clear();
        self.positions.reserve(frames * self.vertex_count);
        self.times.reserve(frames);
        self.positions.extend(first);
        self.times.push(0.0);
        self.start_time = time;
        self.recording = true;
    }

    /// Stops capturing; what was recorded stays for the export.
    pub fn stop(&mut self) {
        self.recording = false;
    }

    /// Forgets the recording (the model changed, so the frames no longer fit it).
    pub fn clear(&mut self) {
        self.recording = false;
        self.positions.clear();
        self.times.clear();
        self.vertex_count = 0;
    }

    /// Captures the frame at `time` on the scene's clock, while recording; a time not
    /// after the previous frame's is skipped (key times must increase). A frame with
    /// another vertex count than the first drops the recording (the model was rebuilt);
    /// recording stops once [`Recorder::frames_wanted`] frames are in.
    pub fn capture(&mut self, time: f64, frame: impl ExactSizeIterator<Item = Vec3>) {
        let t = (time - self.start_time) as f32;
        if !self.recording || t.partial_cmp(&self.duration()) != Some(std::cmp::Ordering::Greater) {
            return;
        }
        if frame.len() != self.vertex_count {
            self.clear();
            return;
        }
        self.positions.extend(frame);
        self.times.push(t);
        if self.times.len() >= self.frames_wanted.max(2) {
            self.recording = false;
        }
    }

    /// The recording as a vertex animation of a mesh with `triangles` (indices into
    /// the recorded vertices), called `name`.
    pub fn export(&self, triangles: &[[u32; 3]], name: &str) -> Result<GltfExport, String> {
        if self.times.len() < 2 {
            return Err("record at least two frames first (Record, then let it run)".into());
        }
        let frames: Vec<&[Vec3]> = self.positions.chunks_exact(self.vertex_count).collect();
        let document = gltf_bake::vertex_animation_document(name, &frames, triangles, &self.times)
            .map_err(|error| format!("could not export the recording: {error}"))?;
        Ok(GltfExport {
            document,
            file_stem: format!("{name}-recording"),
            summary: format!(
                "{name}: {} frames, {:.2} s, {} vertices",
                self.times.len(),
                self.duration(),
                self.vertex_count
            ),
        })
    }

    /// The recorder's controls: the frame count, Record / Stop, and what is recorded.
    /// Returns true when the user pressed Record (the scene then calls
    /// [`Recorder::start`] with its current frame).
    pub fn ui(&mut self, ui: &mut egui::Ui) -> bool {
        let mut start = false;
        ui.horizontal(|ui| {
            if self.recording {
                if ui.button("Stop recording").clicked() {
                    self.stop();
                }
            } else {
                start = ui.button("Record").clicked();
            }
            ui.add(
                egui::DragValue::new(&mut self.frames_wanted)
                    .range(2..=10_000)
                    .suffix(" frames"),
            );
        });
        if self.frame_count() > 0 {
            ui.small(format!(
                "{}{} frames recorded ({:.2} s)",
                if self.recording { "recording: " } else { "" },
                self.frame_count(),
                self.duration()
            ));
        }
        start
    }
}

/// Writes the export to `path` (native).
#[cfg(not(target_arch = "wasm32"))]
pub fn save(export: &EncodedExport, path: &std::path::Path) -> Result<String, String> {
    std::fs::write(path, &export.bytes)
        .map_err(|error| format!("could not write {}: {error}", path.display()))?;
    Ok(format!(
        "wrote {} ({} bytes): {}",
        path.display(),
        export.bytes.len(),
        export.summary
    ))
}

/// Offers the export as a download (browser): a `Blob` behind an object URL, clicked
/// through a temporary `<a download>` element.
#[cfg(target_arch = "wasm32")]
pub fn download(export: &EncodedExport) -> Result<String, String> {
    use wasm_bindgen::JsCast;
    let fail = |what: &str| format!("could not offer the download: {what}");
    let document = web_sys::window()
        .and_then(|window| window.document())
        .ok_or_else(|| fail("no document"))?;
    let array = js_sys::Uint8Array::from(export.bytes.as_slice());
    let parts = js_sys::Array::of1(&array);
    let options = web_sys::BlobPropertyBag::new();
    options.set_type("model/gltf-binary");
    let blob = web_sys::Blob::new_with_u8_array_sequence_and_options(&parts, &options)
        .map_err(|_| fail("the browser refused the Blob"))?;
    let url =
        web_sys::Url::create_object_url_with_blob(&blob).map_err(|_| fail("no object URL"))?;
    let anchor = document
        .create_element("a")
        .map_err(|_| fail("no <a> element"))?
        .dyn_into::<web_sys::HtmlAnchorElement>()
        .map_err(|_| fail("not an anchor"))?;
    anchor.set_href(&url);
    anchor.set_download(&export.file_name);
    anchor.click();
    let _ = web_sys::Url::revoke_object_url(&url);
    Ok(format!(
        "downloaded {} ({} bytes): {}",
        export.file_name,
        export.bytes.len(),
        export.summary
    ))
}

/// What the scenes' export tests share: reading an export back through the project's
/// glTF reader, and leaving it for the validator.
#[cfg(test)]
pub(crate) mod testing {
    use glam::Vec3;
    use sinew_geometry::io::gltf_skin;
    use sinew_solver::rig::{GltfCharacter, SkinningMethod};

    use super::GltfExport;

    /// The export as GLB, read back as a character; the file is also written into
    /// `SINEW_GLTF_OUT` when that is set (the validator checks every file there).
    pub fn round_trip(export: GltfExport) -> GltfCharacter {
        let encoded = export.encode().expect("encodes");
        assert_eq!(&encoded.bytes[..4], b"glTF");
        if let Some(dir) = std::env::var_os("SINEW_GLTF_OUT") {
            let dir = std::path::PathBuf::from(dir);
            std::fs::create_dir_all(&dir).expect("the output folder");
            std::fs::write(
                dir.join(format!("app-{}", encoded.file_name)),
                &encoded.bytes,
            )
            .expect("writes");
        }
        let scene = gltf_skin::parse(&encoded.bytes).expect("reads back");
        GltfCharacter::new(scene).expect("a character")
    }

    /// World positions of every primitive, in order, at `time` of clip `clip`.
    pub fn positions_at(
        character: &mut GltfCharacter,
        clip: Option<usize>,
        time: f32,
    ) -> Vec<Vec3> {
        character
            .evaluate(clip, time, SkinningMethod::Linear)
            .expect("evaluates");
        character
            .primitives()
            .iter()
            .flat_map(|p| p.positions.iter().copied())
            .collect()
    }

    /// The largest distance between matching points.
    pub fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f32::max)
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::testing::{max_distance, positions_at, round_trip};
    use super::*;

    fn frame(k: usize) -> Vec<Vec3> {
        (0..4)
            .map(|i| Vec3::new(i as f32, (k * k) as f32 * 0.1, 0.5 * k as f32))
            .collect()
    }

    #[test]
    fn a_recording_plays_back_at_its_times_and_blends_between() {
        let mut recorder = Recorder::new(4);
        recorder.start(10.0, frame(0).into_iter());
        // A repeated time is skipped: key times must increase.
        recorder.capture(10.0, frame(9).into_iter());
        recorder.capture(10.25, frame(1).into_iter());
        recorder.capture(10.5, frame(2).into_iter());
        recorder.capture(11.0, frame(3).into_iter());
        assert!(!recorder.is_recording(), "stops at the frames wanted");
        recorder.capture(12.0, frame(4).into_iter());
        assert_eq!(recorder.frame_count(), 4);
        assert_eq!(recorder.duration(), 1.0);
        let triangles = [[0, 1, 2], [0, 2, 3]];
        let mut character = round_trip(recorder.export(&triangles, "quad").unwrap());
        for (k, t) in [0.0, 0.25, 0.5, 1.0].into_iter().enumerate() {
            let got = positions_at(&mut character, Some(0), t);
            assert!(max_distance(&got, &frame(k)) < 1e-6, "key {k}");
        }
        // Halfway between keys 2 and 3 the player blends linearly.
        let mid: Vec<Vec3> = frame(2)
            .iter()
            .zip(frame(3))
            .map(|(a, b)| 0.5 * (*a + b))
            .collect();
        let got = positions_at(&mut character, Some(0), 0.75);
        assert!(max_distance(&got, &mid) < 1e-6);
    }

    #[test]
    fn a_recording_needs_two_frames_and_one_vertex_count() {
        let mut recorder = Recorder::new(10);
        assert!(recorder.export(&[[0, 1, 2]], "x").is_err());
        recorder.start(0.0, frame(0).into_iter());
        let err = recorder.export(&[[0, 1, 2]], "x").unwrap_err();
        assert!(err.contains("two frames"), "{err}");
        // The model changed under the recorder: the recording is dropped.
        recorder.capture(1.0, frame(1)[..3].iter().copied());
        assert_eq!(recorder.frame_count(), 0);
        assert!(!recorder.is_recording());
    }
}
