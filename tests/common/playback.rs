//! Leaving a file for the three.js playback check in CI (`tools/gltf-reference/playback.mjs`):
//! when `SINEW_GLTF_OUT` is set, the file goes to `$SINEW_GLTF_OUT/playback/NAME.glb`
//! with `NAME.expected.json`, the positions it must play at each time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use sinew::geometry::glam::Vec3;

/// The playback folder, when `SINEW_GLTF_OUT` is set.
pub fn playback_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os("SINEW_GLTF_OUT")?).join("playback");
    std::fs::create_dir_all(&dir).unwrap();
    Some(dir)
}

/// Copies `file` (a GLB whose node 0 draws one primitive) as `NAME.glb` and writes the
/// expected world positions of that primitive at `times` of clip 0: `frames[k]` at
/// `times[k]`. Does nothing when `SINEW_GLTF_OUT` is unset.
pub fn leave_for_playback(name: &str, file: &Path, times: &[f32], frames: &[Vec<Vec3>]) {
    let frames: Vec<Vec<(usize, usize, &[Vec3])>> =
        frames.iter().map(|f| vec![(0, 0, f.as_slice())]).collect();
    leave_primitives_for_playback(name, file, times, &frames);
}

/// [`leave_for_playback`] for several primitives: `frames[k]` lists, at `times[k]`, the
/// expected world positions of primitive `p` drawn by node `n` as `(n, p, positions)`.
pub fn leave_primitives_for_playback(
    name: &str,
    file: &Path,
    times: &[f32],
    frames: &[Vec<(usize, usize, &[Vec3])>],
) {
    let Some(dir) = playback_dir() else {
        return;
    };
    assert_eq!(times.len(), frames.len());
    let glb = format!("{name}.glb");
    std::fs::copy(file, dir.join(&glb)).unwrap();
    let mut json = format!(
        "{{\"file\":\"{glb}\",\"generator\":\"tests/common/playback.rs\",\"clip\":0,\"times\":[{}],\"frames\":[",
        times
            .iter()
            .map(|t| format!("{}", f64::from(*t)))
            .collect::<Vec<_>>()
            .join(",")
    );
    for (k, frame) in frames.iter().enumerate() {
        json.push_str(if k == 0 { "[" } else { ",[" });
        for (i, (node, primitive, positions)) in frame.iter().enumerate() {
            write!(
                json,
                "{}{{\"node\":{node},\"primitive\":{primitive},\"positions\":[",
                if i == 0 { "" } else { "," }
            )
            .unwrap();
            for (v, p) in positions.iter().enumerate() {
                assert!(
                    p.is_finite(),
                    "{name}: vertex {v} at {} is not finite",
                    times[k]
                );
                write!(
                    json,
                    "{}{},{},{}",
                    if v == 0 { "" } else { "," },
                    p.x,
                    p.y,
                    p.z
                )
                .unwrap();
            }
            json.push_str("]}");
        }
        json.push(']');
    }
    json.push_str("]}\n");
    std::fs::write(dir.join(format!("{name}.expected.json")), json).unwrap();
}

/// The key frames `a` and `b` blended halfway, as a LINEAR weights channel plays them.
pub fn halfway(a: &[Vec3], b: &[Vec3]) -> Vec<Vec3> {
    a.iter().zip(b).map(|(p, q)| 0.5 * (*p + *q)).collect()
}
