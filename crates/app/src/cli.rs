//! The native command line, parsed by hand (the app does not depend on clap).

use std::path::PathBuf;

use crate::scenes;

/// How the app should start.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StartupOptions {
    /// Index in [`scenes::SCENES`] of the first scene shown.
    pub scene_index: usize,
    /// Render this many frames, then save the screenshot (if any) and exit.
    pub frames: Option<u32>,
    /// Where to write a PNG of the window after `frames` frames.
    pub screenshot: Option<PathBuf>,
    /// Files to open at start, in order (each goes to the current scene when it takes
    /// it, else to the scene its extension chooses).
    pub open: Vec<PathBuf>,
    /// Write the app's status (as the page's `status()` reports it) here as JSON when
    /// the window closes (after `--frames N` in a scripted run).
    pub status: Option<PathBuf>,
    /// Export the scene's result as glTF (GLB) here after `frames` frames; recording
    /// scenes record from the first frame.
    pub export: Option<PathBuf>,
}

/// What the command line asks for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CliCommand {
    /// Open the window.
    Run(StartupOptions),
    /// Print the scene names, one a line, and exit.
    ListScenes,
    /// Print [`USAGE`] and exit.
    Help,
}

/// The `--help` text.
pub const USAGE: &str = "\
sinew-app: the Sinew viewer

USAGE:
    sinew-app [OPTIONS]

OPTIONS:
    --list-scenes          print the scene names, one a line, and exit
    --scene NAME           start with the scene NAME (see --list-scenes)
    --frames N             render N frames, then exit (after --screenshot, if given)
    --screenshot OUT.png   after N frames (default 10) save the window as a PNG and exit
    --open FILE            open FILE at start (.obj .off .mesh .msh .gltf .glb .bvh); may be
                           given more than once (a character and a BVH for the Character lab)
    --status OUT.json      write the app's status (scene, files, errors, timings) as JSON
                           when the window closes
    --export OUT.glb       after N frames (default 10) export the scene's result as glTF
                           (simulations record every frame from the start), then exit
    -h, --help             print this help

ENVIRONMENT:
    WGPU_BACKEND=vulkan|gl  pick the wgpu backend (lavapipe is Vulkan)
    SINEW_LOG=warn          log level on stderr: error, warn, info, debug, trace";

/// Frames rendered before a screenshot when `--screenshot` comes without `--frames`.
pub const DEFAULT_SCREENSHOT_FRAMES: u32 = 10;

/// Parses the arguments after the program name.
pub fn parse_args<I, S>(args: I) -> Result<CliCommand, String>
where
    I: IntoIterator<Item = S>,
    S: Into<String>,
{
    let mut options = StartupOptions::default();
    let mut args = args.into_iter().map(Into::into);
    while let Some(arg) = args.next() {
        let (flag, inline_value) = match arg.split_once('=') {
            Some((flag, value)) if flag.starts_with("--") => {
                (flag.to_owned(), Some(value.to_owned()))
            }
            _ => (arg.clone(), None),
        };
        let mut value = |name: &str| -> Result<String, String> {
            inline_value
                .clone()
                .or_else(|| args.next())
                .ok_or_else(|| format!("{name} needs a value"))
        };
        match flag.as_str() {
            "-h" | "--help" => return Ok(CliCommand::Help),
            "--list-scenes" => return Ok(CliCommand::ListScenes),
            "--scene" => {
                let name = value("--scene")?;
                options.scene_index = scenes::find_scene(&name).ok_or_else(|| {
                    let known: Vec<&str> = scenes::SCENES.iter().map(|s| s.name).collect();
                    format!(
                        "unknown scene {name:?}; the scenes are: {}",
                        known.join(", ")
                    )
                })?;
            }
            "--frames" => {
                let text = value("--frames")?;
                let frames: u32 = text
                    .parse()
                    .map_err(|_| format!("--frames needs a whole number, got {text:?}"))?;
                if frames == 0 {
                    return Err("--frames must be at least 1".to_owned());
                }
                options.frames = Some(frames);
            }
            "--screenshot" => options.screenshot = Some(PathBuf::from(value("--screenshot")?)),
            "--open" => options.open.push(PathBuf::from(value("--open")?)),
            "--status" => options.status = Some(PathBuf::from(value("--status")?)),
            "--export" => options.export = Some(PathBuf::from(value("--export")?)),
            other => return Err(format!("unknown argument {other:?} (try --help)")),
        }
    }
    if (options.screenshot.is_some() || options.export.is_some()) && options.frames.is_none() {
        options.frames = Some(DEFAULT_SCREENSHOT_FRAMES);
    }
    Ok(CliCommand::Run(options))
}
