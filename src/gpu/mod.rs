//! The wgpu device every GPU stage shares: adapter choice, limits, and safe waiting.
//!
//! Adapter order for `Backend::Gpu`: a hardware GPU, else a software Vulkan adapter (Mesa
//! lavapipe), else GL (llvmpipe). GL is searched only when Vulkan, Metal and DX12 find no
//! adapter at all (a GPU that only a GL driver sees needs `WGPU_BACKEND=gl` beside lavapipe).
//! [`crate::Backend::Auto`] takes only a hardware GPU and otherwise the CPU backend, which
//! measured faster than every software adapter (BENCHMARKS.md), unless the environment
//! variables below pick an adapter. `WGPU_BACKEND` (e.g. `vulkan`, `gl`) restricts the
//! backends searched and `WGPU_ADAPTER_NAME` keeps only adapters whose name contains it
//! (case-insensitive). Validation errors and device loss are recorded and surface as
//! [`Error::Gpu`] on the next wait; every wait has a timeout, so a stuck driver is an error,
//! never a hang. The device is opened with the adapter's own limits, not wgpu's defaults, so
//! that the fused passes may bind more storage buffers per stage than the default 8 where the
//! adapter allows (lavapipe and hardware GPUs do).

pub mod buffers;
pub mod params;
pub mod shader;
pub mod traffic;

use crate::error::{Error, Result};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How long one wait for the GPU may take before it counts as a failure.
pub const WAIT_TIMEOUT: Duration = Duration::from_secs(60);

/// A short description of one adapter.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct AdapterSummary {
    /// The driver's name for it, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// `Vulkan`, `Gl`, ...
    pub backend: String,
    /// `DiscreteGpu`, `IntegratedGpu`, `Cpu`, ...
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
    /// Whether it runs on the CPU (lavapipe, llvmpipe, SwiftShader...).
    pub software: bool,
    /// Largest storage buffer binding (bytes).
    pub max_storage_buffer_binding_size: u64,
    /// Largest buffer (bytes).
    pub max_buffer_size: u64,
    /// Largest workgroup count per dispatch dimension.
    pub max_compute_workgroups_per_dimension: u32,
    /// Storage buffers one shader stage may bind: the tree query takes the reduction in with
    /// [`shader::CERTIFY_FUSED_STORAGE_BUFFERS`], and the density too with
    /// [`shader::CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS`].
    pub max_storage_buffers_per_shader_stage: u32,
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {})", self.name, self.backend, self.device_type)
    }
}

fn summarise(adapter: &wgpu::Adapter) -> AdapterSummary {
    let info = adapter.get_info();
    let limits = adapter.limits();
    AdapterSummary {
        software: info.device_type == wgpu::DeviceType::Cpu
            || ["llvmpipe", "lavapipe", "swiftshader", "softpipe"]
                .iter()
                .any(|s| info.name.to_lowercase().contains(s)),
        name: info.name,
        backend: format!("{:?}", info.backend),
        device_type: format!("{:?}", info.device_type),
        driver: format!("{} {}", info.driver, info.driver_info)
            .trim()
            .to_string(),
        max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
        max_buffer_size: limits.max_buffer_size,
        max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
        max_storage_buffers_per_shader_stage: limits.max_storage_buffers_per_shader_stage,
    }
}

/// Whether the user picked adapters through `WGPU_BACKEND` or `WGPU_ADAPTER_NAME`.
pub fn adapter_chosen_by_env() -> bool {
    ["WGPU_BACKEND", "WGPU_ADAPTER_NAME"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

/// Rank for the automatic choice: higher is preferred.
fn rank(s: &AdapterSummary) -> u32 {
    match (s.software, s.backend.as_str()) {
        (false, _) => 3,
        (true, "Vulkan") => 2,
        (true, _) => 1,
    }
}

/// A wgpu instance searching `backends` (and taking `WGPU_*` debugging flags from the
/// environment).
fn instance(backends: wgpu::Backends) -> wgpu::Instance {
    // Mesa's window-system probing prints "XDG_RUNTIME_DIR is invalid" to stderr on headless
    // machines even though compute never touches a display; give it a private directory.
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            let dir = std::env::temp_dir().join(format!("swarmcover-xdg-{}", std::process::id()));
            if std::fs::create_dir_all(&dir).is_ok() {
                std::env::set_var("XDG_RUNTIME_DIR", dir);
            }
        }
    });
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle().with_env();
    desc.backends = backends;
    wgpu::Instance::new(desc)
}

/// The backends searched, in order: those `WGPU_BACKEND` names, else the primary ones
/// (Vulkan, Metal, DX12) and then GL only when they find no adapter. GL is the last resort
/// (its software adapter, llvmpipe, is the slowest) and is not even loaded beside a working
/// Vulkan driver: EGL's per-thread state, created in every thread that opens an instance
/// with GL and freed when the thread exits, is a known source of rare heap corruption in
/// multi-threaded processes (wgpu issue 4285), which this crate's parallel GPU tests hit at
/// exit on lavapipe machines.
fn backend_tiers() -> Vec<wgpu::Backends> {
    match wgpu::Backends::from_env() {
        Some(chosen) => vec![chosen],
        None => vec![
            wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12,
            wgpu::Backends::GL,
        ],
    }
}

fn name_filter() -> Option<String> {
    std::env::var("WGPU_ADAPTER_NAME")
        .ok()
        .filter(|s| !s.is_empty())
        .map(|s| s.to_lowercase())
}

/// Every adapter wgpu finds (after `WGPU_BACKEND` and `WGPU_ADAPTER_NAME`), best first.
pub fn list_adapters() -> Vec<AdapterSummary> {
    let mut found = candidates().into_iter().map(|(_, s)| s).collect::<Vec<_>>();
    found.dedup();
    found
}

/// The adapters of the first backend tier ([`backend_tiers`]) that has any (after
/// `WGPU_ADAPTER_NAME`), best first.
fn candidates() -> Vec<(wgpu::Adapter, AdapterSummary)> {
    let filter = name_filter();
    for backends in backend_tiers() {
        let inst = instance(backends);
        let mut found: Vec<(wgpu::Adapter, AdapterSummary)> =
            pollster::block_on(inst.enumerate_adapters(backends))
                .into_iter()
                .map(|a| {
                    let s = summarise(&a);
                    (a, s)
                })
                .filter(|(_, s)| {
                    filter
                        .as_ref()
                        .is_none_or(|f| s.name.to_lowercase().contains(f))
                })
                .collect();
        if !found.is_empty() {
            // Stable sort keeps wgpu's order among equals.
            found.sort_by_key(|(_, s)| std::cmp::Reverse(rank(s)));
            return found;
        }
    }
    Vec::new()
}

/// The opened device and queue, with error capture.
///
/// Cloning gives another handle to the same device, queue and error record (wgpu's
/// `Device` and `Queue` are reference-counted handles): the frame renderer draws on the
/// engine's device this way. An error either records is reported by whichever checks first.
#[derive(Clone)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter it was opened on.
    pub adapter: AdapterSummary,
    /// The limits the device was opened with: the adapter's own (wgpu's defaults only for
    /// [`GpuContext::with_default_limits`]). Stages that bind more than the defaults allow
    /// check them and keep their unfused passes where the device allows fewer.
    pub limits: wgpu::Limits,
    failure: Arc<Mutex<Option<String>>>,
    /// Pipelines built so far, by (label, entry): engines sharing a device (a batch of
    /// worlds) share their pipelines instead of compiling each once per world.
    pipelines: Arc<Mutex<PipelineCache>>,
    /// Bytes of every live [`buffers::GrowBuffer`] on this device, by label
    /// ([`GpuContext::device_bytes`]).
    ledger: buffers::Ledger,
    /// Waits for the device's queue to drain when the last handle goes: see [`IdleOnDrop`].
    _idle: Arc<IdleOnDrop>,
}

/// Held by every clone of a [`GpuContext`]; when the last one drops it waits (up to
/// [`WAIT_TIMEOUT`]) for submitted work, so the device is destroyed idle. Software drivers
/// (lavapipe) otherwise may still be running a queue's work while a test process tears down
/// at exit, a rare heap corruption seen once in a few dozen test runs.
struct IdleOnDrop(wgpu::Device);

impl Drop for IdleOnDrop {
    fn drop(&mut self) {
        let _ = self.0.poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(WAIT_TIMEOUT),
        });
    }
}

/// Compiled pipelines keyed by module label and entry point.
type PipelineCache = std::collections::HashMap<(String, String), wgpu::ComputePipeline>;

/// Grids that live on a device: the f32 density and the u32 label of every cell,
/// row-major, row 0 at the bottom (as everywhere in the crate). Each buffer holds at least
/// `cells * 4` bytes and has `STORAGE` usage. The engine hands these out after a step so a
/// frame can be drawn on the same device without copying them to the host.
#[derive(Clone, Copy)]
pub struct GridBuffers<'a> {
    /// The device both buffers belong to.
    pub context: &'a GpuContext,
    /// Density (Psi) per cell, f32, multiplied by `density_scale`.
    pub density: &'a wgpu::Buffer,
    /// The power of two the step multiplied Psi by before evaluating it in f32 (so that any
    /// finite magnitude fits; see [`crate::integrals::fixed_twin::Quantisation`]): the buffer
    /// holds `Psi * density_scale`.
    pub density_scale: f64,
    /// Owning agent per cell, u32.
    pub labels: &'a wgpu::Buffer,
}

impl std::fmt::Debug for GridBuffers<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GridBuffers")
            .field("adapter", &self.context.adapter.name)
            .field("density_bytes", &self.density.size())
            .field("labels_bytes", &self.labels.size())
            .finish()
    }
}

impl GpuContext {
    /// The device memory swarmcover's grid- and agent-sized buffers hold now, by buffer label
    /// (summed over every engine, batch world and renderer sharing this device), sorted by
    /// label. Fixed uniform blocks (under 10 KiB in all) are not counted.
    pub fn device_bytes(&self) -> Vec<(&'static str, u64)> {
        self.ledger.snapshot()
    }

    /// Whether `other` is a handle to the same opened device (a clone of this one). wgpu's
    /// own `Device` equality compares ids, which repeat across instances, so it cannot tell
    /// two devices opened by [`GpuContext::new`] apart.
    pub fn same_device(&self, other: &GpuContext) -> bool {
        Arc::ptr_eq(&self.failure, &other.failure)
    }

    /// Opens the best adapter, or errors with how to get one.
    pub fn new() -> Result<GpuContext> {
        GpuContext::open(false)
    }

    /// Opens the best adapter, or with `hardware_only` the best hardware one
    /// ([`Error::NoAdapter`] when there is none).
    pub fn open(hardware_only: bool) -> Result<GpuContext> {
        let mut last_error = None;
        for (adapter, summary) in candidates() {
            if hardware_only && summary.software {
                continue;
            }
            let limits = adapter.limits();
            match open(&adapter, summary, limits) {
                Ok(ctx) => return Ok(ctx),
                Err(e) => last_error = Some(e),
            }
        }
        if let Some(e) = last_error {
            return Err(e);
        }
        let detail = match name_filter() {
            Some(f) => format!(" matching WGPU_ADAPTER_NAME={f}"),
            None => String::new(),
        };
        Err(Error::NoAdapter { detail })
    }

    /// Opens the best adapter with wgpu's default limits (e.g. 8 storage buffers per shader
    /// stage) instead of the adapter's own: for tests that the stages keep working, by their
    /// unfused passes, where a device allows only the defaults.
    #[doc(hidden)]
    pub fn with_default_limits() -> Result<GpuContext> {
        let (adapter, summary) =
            candidates()
                .into_iter()
                .next()
                .ok_or_else(|| Error::NoAdapter {
                    detail: String::new(),
                })?;
        open(&adapter, summary, wgpu::Limits::default())
    }

    /// Errors recorded by the device since the last check, or device loss.
    pub fn check(&self) -> Result<()> {
        match self.failure.lock().map(|mut f| f.take()) {
            Ok(Some(msg)) => Err(Error::Gpu(msg)),
            Ok(None) => Ok(()),
            Err(_) => Err(Error::Gpu("error state poisoned".into())),
        }
    }

    /// Waits (with [`WAIT_TIMEOUT`]) for all submitted work, then reports recorded errors.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: Some(WAIT_TIMEOUT),
            })
            .map_err(|e| Error::Gpu(format!("waiting for the device: {e}")))?;
        self.check()
    }

    /// Creates a compute pipeline from WGSL source with an automatic layout.
    pub fn pipeline(&self, label: &str, source: &str, entry: &str) -> wgpu::ComputePipeline {
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        self.device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
    }

    /// The compute pipeline of `entry` in a declared module ([`shader::ShaderModule`]),
    /// compiled once per device.
    pub fn stage_pipeline(
        &self,
        module: &shader::ShaderModule,
        entry: &str,
    ) -> wgpu::ComputePipeline {
        debug_assert!(module.entries.contains(&entry), "{}: {entry}", module.label);
        let key = (module.label.to_string(), entry.to_string());
        if let Some(p) = self
            .pipelines
            .lock()
            .ok()
            .and_then(|c| c.get(&key).cloned())
        {
            return p;
        }
        let p = self.pipeline(module.label, &module.source(), entry);
        if let Ok(mut c) = self.pipelines.lock() {
            c.insert(key, p.clone());
        }
        p
    }

    /// Errors with the limit's name if a buffer of `bytes` cannot be bound as storage.
    pub fn check_storage_size(&self, what: &str, bytes: u64) -> Result<()> {
        let max_binding = self.limits.max_storage_buffer_binding_size;
        if bytes > max_binding {
            return Err(Error::LimitExceeded {
                what: what.to_string(),
                needed: bytes,
                limit: "max_storage_buffer_binding_size",
                available: max_binding,
            });
        }
        if bytes > self.limits.max_buffer_size {
            return Err(Error::LimitExceeded {
                what: what.to_string(),
                needed: bytes,
                limit: "max_buffer_size",
                available: self.limits.max_buffer_size,
            });
        }
        Ok(())
    }

    /// Workgroup counts `(x, y)` covering `items` work-items of `group` each, folded into 2-D
    /// so that large grids stay inside `max_compute_workgroups_per_dimension`.
    pub fn dispatch_2d(&self, items: u32, group: u32) -> (u32, u32) {
        let groups = items.div_ceil(group).max(1);
        let max = self.limits.max_compute_workgroups_per_dimension.max(1);
        if groups <= max {
            (groups, 1)
        } else {
            let y = groups.div_ceil(max);
            (groups.div_ceil(y), y)
        }
    }
}

/// Opens `adapter` with `limits` (the adapter's own, so that stages can use more than wgpu's
/// defaults where it allows: e.g. the fused passes' storage buffers, see
/// [`shader::CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS`]).
fn open(
    adapter: &wgpu::Adapter,
    summary: AdapterSummary,
    limits: wgpu::Limits,
) -> Result<GpuContext> {
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("swarmcover"),
        required_features: wgpu::Features::empty(),
        required_limits: limits.clone(),
        experimental_features: Default::default(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: Default::default(),
    }))
    .map_err(|e| Error::Device {
        adapter: summary.name.clone(),
        reason: e.to_string(),
    })?;
    let failure = Arc::new(Mutex::new(None::<String>));
    let on_error = failure.clone();
    device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
        if let Ok(mut f) = on_error.lock() {
            f.get_or_insert_with(|| e.to_string());
        }
    }));
    let on_lost = failure.clone();
    device.set_device_lost_callback(move |reason, msg| {
        if let Ok(mut f) = on_lost.lock() {
            f.get_or_insert_with(|| format!("device lost ({reason:?}): {msg}"));
        }
    });
    Ok(GpuContext {
        _idle: Arc::new(IdleOnDrop(device.clone())),
        device,
        queue,
        adapter: summary,
        limits,
        failure,
        pipelines: Default::default(),
        ledger: Default::default(),
    })
}
