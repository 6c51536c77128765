//! `swarmcover info`: the adapters found, which one `auto` takes and why, and their limits.

use crate::error::Result;
use crate::gpu::{self, AdapterSummary};
use std::io::Write;

/// Arguments of `swarmcover info` (none).
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Examples:\n  swarmcover info\n  WGPU_BACKEND=gl swarmcover info\n  WGPU_ADAPTER_NAME=llvmpipe swarmcover info"
)]
pub struct InfoArgs {}

fn why(a: &AdapterSummary) -> &'static str {
    match (a.software, a.backend.as_str()) {
        (false, _) => "a hardware GPU",
        (true, "Vulkan") => {
            "picked by WGPU_BACKEND/WGPU_ADAPTER_NAME; lavapipe is the fastest software adapter"
        }
        (true, _) => "picked by WGPU_BACKEND/WGPU_ADAPTER_NAME; GL (llvmpipe)",
    }
}

/// Prints the report to `out`.
pub fn run(_: &InfoArgs, out: &mut dyn Write) -> Result<()> {
    let adapters = gpu::list_adapters();
    let mut text = String::new();
    for var in ["WGPU_BACKEND", "WGPU_ADAPTER_NAME"] {
        if let Ok(v) = std::env::var(var) {
            text.push_str(&format!("{var}={v}\n"));
        }
    }
    if adapters.is_empty() {
        text.push_str(
            "no GPU adapter found: `--backend auto` uses the CPU backend.\n\
             For a software GPU adapter: apt-get install -y mesa-vulkan-drivers\n",
        );
    }
    for (k, a) in adapters.iter().enumerate() {
        text.push_str(&format!(
            "[{k}] {a}\n    driver: {}\n    max_storage_buffer_binding_size: {} MiB, max_buffer_size: {} MiB, \
             max_compute_workgroups_per_dimension: {}\n    max_storage_buffers_per_shader_stage: {} \
             (the tree query fuses the reduction in with {}, the density too with {})\n    \
             largest square grid: {}^2 cells\n",
            a.driver,
            a.max_storage_buffer_binding_size >> 20,
            a.max_buffer_size >> 20,
            a.max_compute_workgroups_per_dimension,
            a.max_storage_buffers_per_shader_stage,
            gpu::shader::CERTIFY_FUSED_STORAGE_BUFFERS,
            gpu::shader::CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS,
            (((a.max_storage_buffer_binding_size.min(a.max_buffer_size)) / 4) as f64).sqrt() as u64,
        ));
    }
    match adapters.iter().find(|a| !a.software || gpu::adapter_chosen_by_env()) {
        Some(best) => text.push_str(&format!("`--backend auto` takes {best}: {}\n", why(best))),
        None => text.push_str(
            "`--backend auto` takes the CPU backend: there is no hardware GPU, and the CPU backend \
             measured faster than the software adapters (`--backend gpu` uses them)\n",
        ),
    }
    out.write_all(text.as_bytes())
        .map_err(|e| crate::Error::Io {
            path: "stdout".into(),
            source: e,
        })
}
