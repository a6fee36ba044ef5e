//! Every WGSL kernel parses and validates with naga as it is compiled (its file composed
//! after the shared modules of `shaders/shared/`, which validate on their own), every
//! compute entry point has the one workgroup size, and every kernel the solver embeds is
//! its file on disk after shared modules.

use std::path::Path;

use sinew::solver::gpu::shaders;

fn validate(name: &str, source: &str) -> Result<(), String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .map_err(|e| e.emit_to_string(source))?;
    if module.entry_points.is_empty() && !name.starts_with("shared") {
        return Err("no entry point".into());
    }
    Ok(())
}

/// The source a file on disk is validated as: a shared module on its own, a kernel as
/// composed in `sinew_shaders::ALL` (a kernel file alone may use what the shared modules
/// define).
fn compiled_source(name: &str) -> Option<&'static str> {
    if name.starts_with("shared") {
        shaders::SHARED
            .iter()
            .find(|(n, _)| *n == name.replace('\\', "/"))
            .map(|(_, s)| *s)
    } else {
        shaders::ALL
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, s)| *s)
    }
}

#[test]
fn every_wgsl_file_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<_> = walk(&dir);
    files.sort();
    assert!(!files.is_empty(), "no WGSL files under {}", dir.display());
    let mut failures = Vec::new();
    let mut names = Vec::new();
    for path in &files {
        let name = path
            .strip_prefix(&dir)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let Some(source) = compiled_source(&name) else {
            failures.push(format!("{name}: not in sinew_shaders::ALL or SHARED"));
            continue;
        };
        // The embedded file is the file on disk.
        let on_disk = std::fs::read_to_string(path).unwrap();
        if !source.ends_with(&on_disk) {
            failures.push(format!(
                "{name}: the embedded source does not end with the file"
            ));
        }
        match validate(&name, source) {
            Ok(()) => eprintln!("valid: {name}"),
            Err(e) => failures.push(format!("{name}:\n{e}")),
        }
        names.push(name.replace('\\', "/"));
    }
    // Every constant of the crate is a file on disk.
    for (name, _) in shaders::ALL.iter().chain(shaders::SHARED) {
        if !names.iter().any(|n| n == name) {
            failures.push(format!("{name}: listed by sinew_shaders but not on disk"));
        }
    }
    assert!(
        failures.is_empty(),
        "invalid WGSL:\n{}",
        failures.join("\n")
    );
}

/// Every compute entry point of every composed kernel runs `sinew_shaders::WORKGROUP_SIZE`
/// invocations per workgroup (the constant the solver's dispatches divide by), declared
/// through the shared `WORKGROUP_SIZE` of `shared/common.wgsl` and not as a literal; only
/// that file defines the constant.
#[test]
fn every_compute_entry_point_has_the_one_workgroup_size() {
    let expected = [shaders::WORKGROUP_SIZE, 1, 1];
    assert_eq!(sinew::solver::gpu::WORKGROUP_SIZE, shaders::WORKGROUP_SIZE);
    let mut compute_kernels = 0;
    let mut failures = Vec::new();
    for (name, source) in shaders::ALL {
        let module = naga::front::wgsl::parse_str(source).unwrap();
        let computes: Vec<_> = module
            .entry_points
            .iter()
            .filter(|e| e.stage == naga::ShaderStage::Compute)
            .collect();
        if computes.is_empty() {
            continue;
        }
        compute_kernels += 1;
        for entry in computes {
            if entry.workgroup_size != expected {
                failures.push(format!(
                    "{name}: {} has workgroup size {:?}",
                    entry.name, entry.workgroup_size
                ));
            }
        }
        let own = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("shaders")
                .join(name),
        )
        .unwrap();
        let declared = own.matches("@workgroup_size(").count();
        let shared = own.matches("@workgroup_size(WORKGROUP_SIZE)").count();
        if declared != shared || declared == 0 {
            failures.push(format!(
                "{name}: {shared} of {declared} workgroup sizes are the shared WORKGROUP_SIZE"
            ));
        }
        if own.contains("const WORKGROUP_SIZE") {
            failures.push(format!("{name}: defines its own WORKGROUP_SIZE"));
        }
    }
    // transform_points, skin_lbs, skin_dqs, blendshape, springs_explicit, xpbd_cloth,
    // particle_surface.
    assert_eq!(compute_kernels, 7);
    assert_eq!(
        shaders::SHARED_COMMON
            .matches("const WORKGROUP_SIZE")
            .count(),
        1
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Derivatives (`dpdx`, `dpdy`, `fwidth`) inside a branch or loop of a fragment entry
/// point: WGSL allows them only in uniform control flow, and Chromium's compiler rejects a
/// branch on a varying, while naga 30 does not check it (its analyzer skips the fragment
/// requirement). This test walks naga's IR and refuses any derivative below an `if`,
/// `switch` or `loop`, which is stricter than WGSL (a branch on a uniform would be fine)
/// but keeps every shader loadable in the browser.
fn derivatives_in_branches(module: &naga::Module) -> Vec<String> {
    use naga::{Block, Expression, Function, Statement};
    fn walk(function: &Function, block: &Block, depth: usize, out: &mut Vec<String>) {
        for statement in block.iter() {
            match statement {
                Statement::Emit(range) if depth > 0 => {
                    for handle in range.clone() {
                        if let Expression::Derivative { axis, .. } = function.expressions[handle] {
                            out.push(format!("{axis:?} derivative inside a branch or loop"));
                        }
                    }
                }
                Statement::Block(inner) => walk(function, inner, depth, out),
                Statement::If { accept, reject, .. } => {
                    walk(function, accept, depth + 1, out);
                    walk(function, reject, depth + 1, out);
                }
                Statement::Switch { cases, .. } => {
                    for case in cases {
                        walk(function, &case.body, depth + 1, out);
                    }
                }
                Statement::Loop {
                    body, continuing, ..
                } => {
                    walk(function, body, depth + 1, out);
                    walk(function, continuing, depth + 1, out);
                }
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    for entry in &module.entry_points {
        if entry.stage == naga::ShaderStage::Fragment {
            let mut found = Vec::new();
            walk(&entry.function, &entry.function.body, 0, &mut found);
            out.extend(found.into_iter().map(|f| format!("{}: {f}", entry.name)));
        }
    }
    out
}

#[test]
fn fragment_derivatives_are_in_uniform_control_flow() {
    let mut failures = Vec::new();
    for (name, source) in shaders::ALL.iter().chain(shaders::SHARED) {
        let module = naga::front::wgsl::parse_str(source).unwrap();
        for problem in derivatives_in_branches(&module) {
            failures.push(format!("{name}: {problem}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));

    // The check itself finds the case Chromium refused.
    let branched = naga::front::wgsl::parse_str(
        "@fragment fn fs(@location(0) a: f32) -> @location(0) vec4<f32> {
            var w = 0.0;
            if a > 0.0 { w = fwidth(a); }
            return vec4<f32>(w);
        }",
    )
    .unwrap();
    assert_eq!(derivatives_in_branches(&branched).len(), 1);
}

/// Every kernel the solver embeds is its file on disk after a sequence of the shared
/// modules on disk.
#[test]
fn embedded_kernels_are_the_files_on_disk() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let shared: Vec<String> = shaders::SHARED
        .iter()
        .map(|(name, _)| std::fs::read_to_string(dir.join(name)).unwrap())
        .collect();
    for (name, source) in sinew::solver::gpu::SHADERS {
        let on_disk = std::fs::read_to_string(dir.join(name)).unwrap();
        let mut prefix = source
            .strip_suffix(on_disk.as_str())
            .unwrap_or_else(|| panic!("{name}: the embedded source does not end with the file"));
        while !prefix.is_empty() {
            let part = shared
                .iter()
                .find(|s| prefix.starts_with(s.as_str()))
                .unwrap_or_else(|| panic!("{name}: the prefix is not made of shared modules"));
            prefix = &prefix[part.len()..];
        }
        assert!(
            source.starts_with(shaders::SHARED_COMMON),
            "{name}: a compute kernel starts with shared/common.wgsl"
        );
    }
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(walk(&path));
        } else if path.extension().is_some_and(|e| e == "wgsl") {
            out.push(path);
        }
    }
    out
}
