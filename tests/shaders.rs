//! Every WGSL module and variant parses and validates with naga, on any machine (no adapter),
//! and the constants and layouts shared by Rust and WGSL agree. Until this test, only
//! comments kept them in step.

use swarmcover::gpu::shader::{self, ShaderModule};
use wgpu::naga;

fn parse(m: &ShaderModule) -> naga::Module {
    naga::front::wgsl::parse_str(&m.source()).unwrap_or_else(|e| {
        panic!(
            "{} ({}): {}",
            m.label,
            m.file,
            e.emit_to_string(&m.source())
        )
    })
}

fn validate(m: &ShaderModule, module: &naga::Module) {
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(module)
    .unwrap_or_else(|e| {
        panic!(
            "{} ({}) fails validation: {}",
            m.label,
            m.file,
            e.emit_to_string(&m.source())
        )
    });
}

/// The value of the scalar `const NAME` of `module`, as u64.
fn const_u64(module: &naga::Module, name: &str) -> Option<u64> {
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))?;
    match module.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::U32(v)) => Some(v as u64),
        naga::Expression::Literal(naga::Literal::I32(v)) => Some(v as u64),
        naga::Expression::Literal(naga::Literal::AbstractInt(v)) => Some(v as u64),
        ref other => panic!("const {name} is not an integer literal: {other:?}"),
    }
}

fn module_named(label: &str) -> (ShaderModule, naga::Module) {
    let m = *shader::ALL
        .iter()
        .find(|m| m.label == label)
        .unwrap_or_else(|| panic!("no shader module {label}"));
    let parsed = parse(&m);
    (m, parsed)
}

#[test]
fn every_module_and_variant_parses_and_validates() {
    assert!(shader::ALL.len() >= 8, "modules: {}", shader::ALL.len());
    for m in shader::ALL {
        let module = parse(m);
        validate(m, &module);
        for entry in m.entries {
            let ep = module
                .entry_points
                .iter()
                .find(|ep| ep.name == *entry)
                .unwrap_or_else(|| panic!("{}: no entry point {entry}", m.label));
            assert_eq!(ep.stage, naga::ShaderStage::Compute, "{}::{entry}", m.label);
        }
    }
}

#[test]
fn every_shader_file_is_declared() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        // common.wgsl is every stage's prelude; wide.wgsl and moments.wgsl are part of the certify
        // and integrals modules.
        if name == "common.wgsl"
            || name == "wide.wgsl"
            || name == "moments.wgsl"
            || !name.ends_with(".wgsl")
        {
            continue;
        }
        // A file may also be part of another module's body (finalise.wgsl of integrals).
        let text = std::fs::read_to_string(dir.join(&name)).unwrap();
        assert!(
            shader::ALL
                .iter()
                .any(|m| m.file == name || m.body.contains(text.as_str())),
            "shaders/{name} is not declared in src/gpu/shader.rs, so nothing validates it"
        );
    }
}

#[test]
fn a_broken_module_is_caught() {
    // The checks above must be able to fail: an undefined identifier is a parse error and a
    // type mismatch a validation error.
    let broken = ShaderModule {
        body: "@compute @workgroup_size(1) fn main() { let x: u32 = undefined_name; }",
        ..shader::BINS
    };
    assert!(naga::front::wgsl::parse_str(&broken.source()).is_err());
    let mismatched = ShaderModule {
        body: "@compute @workgroup_size(1) fn main() { var x: u32 = 1u; x = 1.5; }",
        ..shader::BINS
    };
    let parsed = naga::front::wgsl::parse_str(&mismatched.source());
    assert!(
        parsed.is_err()
            || naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty()
            )
            .validate(&parsed.unwrap())
            .is_err()
    );
}

#[test]
fn shared_constants_agree() {
    let (_, integrals) = module_named("integrals");
    assert_eq!(
        const_u64(&integrals, "RUN"),
        Some(swarmcover::integrals::gpu::RUN as u64),
        "RUN"
    );
    assert_eq!(
        const_u64(&integrals, "WORDS"),
        Some(swarmcover::integrals::fixed_twin::WORDS_PER_AGENT as u64),
        "WORDS / WORDS_PER_AGENT"
    );
    for m in shader::ALL.iter().filter(|m| m.common) {
        assert_eq!(
            const_u64(&parse(m), "NO_LABEL"),
            Some(swarmcover::labels::NO_LABEL as u64),
            "NO_LABEL in {}",
            m.label
        );
    }
}

#[test]
fn workgroup_sizes_agree_with_the_dispatches() {
    for m in shader::ALL {
        let module = parse(m);
        for ep in &module.entry_points {
            if !m.entries.contains(&ep.name.as_str()) {
                continue;
            }
            let expected = match (m.label, ep.name.as_str()) {
                ("bins", _) => [shader::BINS_WORKGROUP, 1, 1],
                ("integrals", "finalise") => [shader::FINALISE_WORKGROUP, 1, 1],
                ("integrals", _) => [shader::INTEGRALS_WORKGROUP, 1, 1],
                // One invocation writing indirect dispatch arguments.
                ("certify", "exact_args" | "overflow_args" | "queued_args") => [1, 1, 1],
                ("certify", "exact_query") => [shader::EXACT_QUERY_WORKGROUP, 1, 1],
                ("certify", "overflow") => [shader::OVERFLOW_WORKGROUP, 1, 1],
                ("certify", "queued_moments") => [shader::QUEUED_MOMENTS_WORKGROUP, 1, 1],
                ("geodesic", "seed" | "mark" | "mark_frontier" | "relax" | "apply") => {
                    [shader::GEODESIC_LIST_WORKGROUP, 1, 1]
                }
                ("geodesic", "work_size" | "changed_size") => [1, 1, 1],
                _ => [shader::TILE_2D, shader::TILE_2D, 1],
            };
            assert_eq!(ep.workgroup_size, expected, "{}::{}", m.label, ep.name);
        }
    }
}

#[test]
fn the_params_block_has_one_layout_in_rust_and_wgsl() {
    use swarmcover::gpu::params::{Params, PARAMS_FIELDS};
    let (_, density) = module_named("density");
    let (_, ty) = density
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("Params"))
        .expect("struct Params in common.wgsl");
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        panic!("Params is not a struct");
    };
    assert_eq!(
        *span as usize,
        std::mem::size_of::<Params>(),
        "size of Params"
    );
    let named: Vec<(&str, usize)> = members
        .iter()
        .filter_map(|m| m.name.as_deref().map(|n| (n, m.offset as usize)))
        .filter(|(n, _)| !n.starts_with("_pad"))
        .collect();
    assert_eq!(
        named,
        PARAMS_FIELDS.to_vec(),
        "fields and offsets of Params"
    );
}

/// The storage buffers entry point `entry` of `m` uses (what its automatic layout binds).
fn storage_buffers(m: &ShaderModule, entry: &str) -> u32 {
    let module = parse(m);
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .unwrap();
    let at = module
        .entry_points
        .iter()
        .position(|ep| ep.name == entry)
        .unwrap_or_else(|| panic!("{}: no entry point {entry}", m.label));
    let uses = info.get_entry_point(at);
    module
        .global_variables
        .iter()
        .filter(|(h, g)| {
            matches!(g.space, naga::AddressSpace::Storage { .. }) && !uses[*h].is_empty()
        })
        .count() as u32
}

#[test]
fn the_fused_passes_bind_the_storage_buffers_the_device_checks_for() {
    for (entry, count) in [
        ("certify_fused", shader::CERTIFY_FUSED_STORAGE_BUFFERS),
        (
            "certify_fused_density",
            shader::CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS,
        ),
        (
            "brute_fused_density",
            shader::BRUTE_FUSED_DENSITY_STORAGE_BUFFERS,
        ),
    ] {
        assert_eq!(storage_buffers(&shader::CERTIFY, entry), count, "{entry}");
    }
    // Every other certify entry point fits wgpu's default limit, which the stages assume.
    let default = wgpu::Limits::default().max_storage_buffers_per_shader_stage;
    for entry in shader::CERTIFY.entries {
        if !entry.starts_with("certify_fused") {
            let used = storage_buffers(&shader::CERTIFY, entry);
            assert!(used <= default, "{entry}: {used} storage buffers");
        }
    }
}
