//! The native entry point of the Sinew app. On wasm32 this binary is empty: the browser
//! entry is `sinew_app::web::start`.

#[cfg(not(target_arch = "wasm32"))]
fn main() -> std::process::ExitCode {
    native::run()
}

#[cfg(target_arch = "wasm32")]
fn main() {}

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::process::ExitCode;
    use std::sync::{Arc, PoisonError};

    use sinew_app::automation::{Automation, AutomationOutcome};
    use sinew_app::cli::{self, CliCommand};
    use sinew_app::render::DEPTH_BUFFER_BITS;
    use sinew_app::{APP_NAME, SinewApp, logging, scenes};

    /// Parses the command line and runs the window; the exit code says how it went.
    pub fn run() -> ExitCode {
        logging::init_stderr_logger();
        let options = match cli::parse_args(std::env::args().skip(1)) {
            Ok(CliCommand::Run(options)) => options,
            Ok(CliCommand::ListScenes) => {
                for entry in scenes::SCENES {
                    println!("{}", entry.name);
                }
                return ExitCode::SUCCESS;
            }
            Ok(CliCommand::Help) => {
                println!("{}", cli::USAGE);
                return ExitCode::SUCCESS;
            }
            Err(message) => {
                eprintln!("sinew-app: {message}");
                return ExitCode::from(2);
            }
        };

        let outcome: AutomationOutcome = Arc::default();
        let automation = options.frames.map(|frames| {
            Automation::new(frames, options.screenshot.clone(), Arc::clone(&outcome))
                .with_export(options.export.clone())
        });
        let native_options = eframe::NativeOptions {
            renderer: eframe::Renderer::Wgpu,
            depth_buffer: DEPTH_BUFFER_BITS,
            viewport: egui::ViewportBuilder::default()
                .with_title(APP_NAME)
                .with_inner_size([1280.0, 800.0])
                .with_min_inner_size([640.0, 400.0]),
            // Scripted runs must not pick up a window size or panel layout saved earlier.
            persist_window: automation.is_none(),
            ..Default::default()
        };
        let scripted = automation.is_some();
        let result = eframe::run_native(
            APP_NAME,
            native_options,
            Box::new(move |cc| {
                let app = SinewApp::new(cc, options);
                Ok(Box::new(match automation {
                    Some(automation) => app.with_automation(automation),
                    None => app,
                }))
            }),
        );
        if let Err(error) = result {
            eprintln!("sinew-app: could not start the window: {error}");
            return ExitCode::FAILURE;
        }
        if scripted {
            return match outcome
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .take()
            {
                Some(Ok(())) => ExitCode::SUCCESS,
                Some(Err(message)) => {
                    eprintln!("sinew-app: {message}");
                    ExitCode::FAILURE
                }
                None => {
                    eprintln!("sinew-app: the window closed before the scripted frames were done");
                    ExitCode::FAILURE
                }
            };
        }
        ExitCode::SUCCESS
    }
}
