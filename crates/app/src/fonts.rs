//! Fonts, registered by hand: eframe is built without its default features, so egui
//! starts with no fonts at all and every label would be blank.

use std::sync::Arc;

use egui::{FontData, FontDefinitions, FontFamily, FontTweak};

/// The fonts epaint would install by default: Ubuntu Light for text, Hack for monospace,
/// egui's icon font as the last fallback of both.
pub fn default_font_definitions() -> FontDefinitions {
    let mut fonts = FontDefinitions::empty();
    fonts.font_data.insert(
        "Ubuntu-Light".to_owned(),
        Arc::new(FontData::from_static(epaint_default_fonts::UBUNTU_LIGHT)),
    );
    fonts.font_data.insert(
        "Hack".to_owned(),
        Arc::new(FontData::from_static(epaint_default_fonts::HACK_REGULAR)),
    );
    fonts.font_data.insert(
        "egui-icons".to_owned(),
        Arc::new(
            FontData::from_static(epaint_default_fonts::EGUI_ICONS).tweak(FontTweak {
                scale: 0.9,
                ..Default::default()
            }),
        ),
    );
    let family = |names: &[&str]| -> Vec<String> {
        names
            .iter()
            .chain(&["egui-icons"])
            .map(|name| (*name).to_owned())
            .collect()
    };
    fonts
        .families
        .insert(FontFamily::Proportional, family(&["Ubuntu-Light"]));
    fonts
        .families
        .insert(FontFamily::Monospace, family(&["Hack", "Ubuntu-Light"]));
    fonts
}

/// Installs [`default_font_definitions`] into `ctx`.
pub fn install_fonts(ctx: &egui::Context) {
    ctx.set_fonts(default_font_definitions());
}
