//! The hand-written command line parser.

use std::path::PathBuf;

use sinew_app::cli::{CliCommand, DEFAULT_SCREENSHOT_FRAMES, StartupOptions, parse_args};
use sinew_app::scenes::{SCENES, find_scene};

fn run(args: &[&str]) -> StartupOptions {
    match parse_args(args.iter().copied()) {
        Ok(CliCommand::Run(options)) => options,
        other => panic!("{args:?} parsed as {other:?}"),
    }
}

#[test]
fn no_arguments_open_the_first_scene() {
    assert_eq!(run(&[]), StartupOptions::default());
}

#[test]
fn list_scenes_and_help() {
    assert_eq!(parse_args(["--list-scenes"]), Ok(CliCommand::ListScenes));
    assert_eq!(parse_args(["--help"]), Ok(CliCommand::Help));
    assert_eq!(parse_args(["-h"]), Ok(CliCommand::Help));
}

#[test]
fn scene_frames_and_screenshot() {
    let options = run(&[
        "--scene",
        "lit MESH",
        "--frames",
        "7",
        "--screenshot",
        "out.png",
    ]);
    assert_eq!(options.scene_index, 0);
    assert_eq!(options.frames, Some(7));
    assert_eq!(options.screenshot, Some(PathBuf::from("out.png")));
    let options = run(&["--frames=3", "--scene=Lit mesh"]);
    assert_eq!(options.frames, Some(3));
    assert_eq!(options.screenshot, None);
}

#[test]
fn screenshot_alone_renders_the_default_frame_count() {
    let options = run(&["--screenshot", "a.png"]);
    assert_eq!(options.frames, Some(DEFAULT_SCREENSHOT_FRAMES));
}

#[test]
fn bad_arguments_are_errors_that_say_why() {
    let error = parse_args(["--scene", "nope"]).unwrap_err();
    assert!(
        error.contains("nope") && error.contains(SCENES[0].name),
        "{error}"
    );
    assert!(
        parse_args(["--frames"])
            .unwrap_err()
            .contains("needs a value")
    );
    assert!(
        parse_args(["--frames", "ten"])
            .unwrap_err()
            .contains("whole number")
    );
    assert!(parse_args(["--frames", "0"]).is_err());
    assert!(parse_args(["--bogus"]).unwrap_err().contains("--bogus"));
}

#[test]
fn every_scene_is_found_by_its_name_and_reports_it() {
    for (index, entry) in SCENES.iter().enumerate() {
        assert_eq!(find_scene(entry.name), Some(index));
        assert_eq!((entry.create)().name(), entry.name);
    }
}
