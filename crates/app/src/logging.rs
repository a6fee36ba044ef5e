//! A minimal stderr logger for the native app, so it needs no logging crate.

use log::{LevelFilter, Log, Metadata, Record};

/// Writes `LEVEL target: message` lines to stderr.
struct StderrLogger;

impl Log for StderrLogger {
    fn enabled(&self, metadata: &Metadata<'_>) -> bool {
        metadata.level() <= log::max_level()
    }

    fn log(&self, record: &Record<'_>) {
        if self.enabled(record.metadata()) {
            eprintln!(
                "{:<5} {}: {}",
                record.level(),
                record.target(),
                record.args()
            );
        }
    }

    fn flush(&self) {}
}

static LOGGER: StderrLogger = StderrLogger;

/// The level named by `text` (`off`, `error`, `warn`, `info`, `debug`, `trace`).
pub fn parse_level(text: &str) -> Option<LevelFilter> {
    text.trim().parse().ok()
}

/// Installs the stderr logger at the level in `SINEW_LOG` (default `warn`). Does nothing
/// if another logger is already installed.
pub fn init_stderr_logger() {
    let level = std::env::var("SINEW_LOG")
        .ok()
        .and_then(|text| parse_level(&text))
        .unwrap_or(LevelFilter::Warn);
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(level);
    }
}
