//! Every WGSL file in `shaders/` parses and validates with naga, and every kernel the
//! solver embeds is one of them.

use std::path::Path;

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

#[test]
fn every_wgsl_file_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<_> = walk(&dir);
    files.sort();
    assert!(!files.is_empty(), "no WGSL files under {}", dir.display());
    let mut failures = Vec::new();
    for path in &files {
        let source = std::fs::read_to_string(path).unwrap();
        let name = path
            .strip_prefix(&dir)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        match validate(&name, &source) {
            Ok(()) => eprintln!("valid: {name}"),
            Err(e) => failures.push(format!("{name}:\n{e}")),
        }
    }
    assert!(
        failures.is_empty(),
        "invalid WGSL:\n{}",
        failures.join("\n")
    );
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
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut failures = Vec::new();
    for path in walk(&dir) {
        let source = std::fs::read_to_string(&path).unwrap();
        let module = naga::front::wgsl::parse_str(&source).unwrap();
        for problem in derivatives_in_branches(&module) {
            failures.push(format!("{}: {problem}", path.display()));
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

#[test]
fn embedded_kernels_are_the_files_on_disk() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for (name, source) in sinew::solver::gpu::SHADERS {
        let on_disk = std::fs::read_to_string(dir.join(name)).unwrap();
        assert_eq!(&on_disk, source, "{name}");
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
