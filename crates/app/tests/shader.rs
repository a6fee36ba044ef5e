//! The viewport's WGSL parses and validates with naga, and has the entry points the
//! pipelines name (and no compute entry point: the app draws only).

use sinew_app::render::viewport::RENDER_MESH_WGSL;

#[test]
fn render_mesh_wgsl_is_valid_with_the_expected_entry_points() {
    let module = naga::front::wgsl::parse_str(RENDER_MESH_WGSL)
        .unwrap_or_else(|error| panic!("{}", error.emit_to_string(RENDER_MESH_WGSL)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|error| panic!("{}", error.emit_to_string(RENDER_MESH_WGSL)));
    let mut entry_points: Vec<(&str, naga::ShaderStage)> = module
        .entry_points
        .iter()
        .map(|entry| (entry.name.as_str(), entry.stage))
        .collect();
    entry_points.sort_by_key(|(name, _)| *name);
    assert_eq!(
        entry_points,
        vec![
            ("fs_surface", naga::ShaderStage::Fragment),
            ("fs_wireframe", naga::ShaderStage::Fragment),
            ("vs_surface", naga::ShaderStage::Vertex),
            ("vs_wireframe", naga::ShaderStage::Vertex),
        ]
    );
}
