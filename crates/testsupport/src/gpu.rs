//! Shared by the GPU test suites: the adapter rule and naga's view of WGSL layouts.
//!
//! One rule for every GPU suite: without an adapter a GPU test says it was skipped and
//! why, unless `SINEW_REQUIRE_GPU=1` (set by `.ci/run`) makes that a failure.

use sinew_solver::gpu::GpuContext;

/// A GPU context, or `None` (with the reason printed) when no adapter exists and
/// `SINEW_REQUIRE_GPU` is not set; with `SINEW_REQUIRE_GPU=1` a missing adapter fails.
pub fn context() -> Option<GpuContext> {
    match GpuContext::headless() {
        Ok(ctx) => {
            eprintln!(
                "GPU adapter: {} ({:?})",
                ctx.adapter_info.name, ctx.adapter_info.backend
            );
            Some(ctx)
        }
        Err(e) if std::env::var("SINEW_REQUIRE_GPU").is_ok_and(|v| v == "1") => {
            panic!("SINEW_REQUIRE_GPU=1 but no GPU adapter: {e}")
        }
        Err(e) => {
            eprintln!(
                "skipped: no GPU adapter ({e}); set SINEW_REQUIRE_GPU=1 to make this a failure"
            );
            None
        }
    }
}

/// Size and member names/offsets of struct `name` in `source`, as naga lays it out.
pub fn wgsl_struct(source: &str, name: &str) -> (usize, Vec<(String, u32)>) {
    let module = naga::front::wgsl::parse_str(source).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("{name} in the WGSL"));
    let naga::TypeInner::Struct { members, .. } = &ty.inner else {
        panic!("{name} is not a struct");
    };
    let offsets = members
        .iter()
        .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
        .collect();
    (layouter[handle].size as usize, offsets)
}

/// The value of the `WORKGROUP_SIZE` constant in `source`.
pub fn wgsl_workgroup_size(source: &str) -> u32 {
    let module = naga::front::wgsl::parse_str(source).unwrap();
    module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some("WORKGROUP_SIZE"))
        .map(|(_, c)| match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(v)) => v,
            ref other => panic!("WORKGROUP_SIZE is {other:?}"),
        })
        .expect("WORKGROUP_SIZE in the WGSL")
}
