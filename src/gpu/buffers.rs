//! Device buffers that grow on demand, bind-group helpers, and read-back with a timeout.

use super::GpuContext;
use crate::error::{Error, Result};

/// Live bytes per buffer label on one device, kept by [`GrowBuffer`]: what
/// [`GpuContext::device_bytes`] reports, so that memory figures come from the buffers
/// themselves rather than from arithmetic beside them.
#[derive(Clone, Default)]
pub struct Ledger(std::sync::Arc<std::sync::Mutex<std::collections::BTreeMap<&'static str, u64>>>);

impl Ledger {
    fn change(&self, label: &'static str, add: u64, remove: u64) {
        let mut map = self.0.lock().unwrap_or_else(|p| p.into_inner());
        let entry = map.entry(label).or_default();
        *entry = (*entry + add).saturating_sub(remove);
        if *entry == 0 {
            map.remove(label);
        }
    }

    /// Every label with live bytes, sorted by label.
    pub fn snapshot(&self) -> Vec<(&'static str, u64)> {
        let map = self.0.lock().unwrap_or_else(|p| p.into_inner());
        map.iter().map(|(&k, &v)| (k, v)).collect()
    }
}

/// A storage buffer that is reallocated only when a larger size is asked for.
pub struct GrowBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
    capacity: u64,
    ledger: Ledger,
}

impl Drop for GrowBuffer {
    fn drop(&mut self) {
        self.ledger.change(self.label, 0, self.capacity);
    }
}

impl GrowBuffer {
    /// A buffer of at least `bytes` (minimum 16) with `usage`.
    pub fn new(
        ctx: &GpuContext,
        label: &'static str,
        bytes: u64,
        usage: wgpu::BufferUsages,
    ) -> Result<GrowBuffer> {
        let capacity = bytes.max(16).next_multiple_of(16);
        ctx.check_storage_size(label, capacity)?;
        ctx.ledger.change(label, capacity, 0);
        Ok(GrowBuffer {
            label,
            usage,
            buffer: create(ctx, label, capacity, usage),
            capacity,
            ledger: ctx.ledger.clone(),
        })
    }

    /// A read-write storage buffer that can be copied from, cleared and written.
    pub fn storage(ctx: &GpuContext, label: &'static str, bytes: u64) -> Result<GrowBuffer> {
        GrowBuffer::new(
            ctx,
            label,
            bytes,
            wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        )
    }

    /// Makes room for `bytes`; returns whether the buffer was replaced (bind groups that
    /// use it must then be rebuilt). Grows by at least 1.5x to avoid repeated reallocation.
    pub fn ensure(&mut self, ctx: &GpuContext, bytes: u64) -> Result<bool> {
        if bytes <= self.capacity {
            return Ok(false);
        }
        check(ctx, self.label, bytes, self.usage)?;
        let storage_cap = if self.usage.contains(wgpu::BufferUsages::STORAGE) {
            ctx.limits.max_storage_buffer_binding_size
        } else {
            u64::MAX
        };
        let grown = bytes
            .max(self.capacity + self.capacity / 2)
            .min(storage_cap)
            .min(ctx.limits.max_buffer_size)
            .next_multiple_of(16)
            .max(bytes.next_multiple_of(16));
        self.buffer.destroy();
        self.buffer = create(ctx, self.label, grown, self.usage);
        self.ledger.change(self.label, grown, self.capacity);
        self.capacity = grown;
        Ok(true)
    }

    /// The current buffer.
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }

    /// Its size in bytes.
    pub fn capacity(&self) -> u64 {
        self.capacity
    }
}

/// Storage buffers must fit a binding; others (staging) only the buffer size limit.
fn check(ctx: &GpuContext, label: &str, bytes: u64, usage: wgpu::BufferUsages) -> Result<()> {
    if usage.contains(wgpu::BufferUsages::STORAGE) {
        ctx.check_storage_size(label, bytes)
    } else if bytes > ctx.limits.max_buffer_size {
        Err(Error::LimitExceeded {
            what: label.to_string(),
            needed: bytes,
            limit: "max_buffer_size",
            available: ctx.limits.max_buffer_size,
        })
    } else {
        Ok(())
    }
}

fn create(ctx: &GpuContext, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// Builds a bind group for group 0 of `pipeline` from `(binding, buffer)` pairs.
pub fn bind_group(
    ctx: &GpuContext,
    pipeline: &wgpu::ComputePipeline,
    entries: &[(u32, wgpu::BindingResource<'_>)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'_>> = entries
        .iter()
        .map(|(binding, resource)| wgpu::BindGroupEntry {
            binding: *binding,
            resource: resource.clone(),
        })
        .collect();
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

/// Records one dispatch of `pipeline` with `group` into `pass`.
pub fn dispatch(
    pass: &mut wgpu::ComputePass<'_>,
    pipeline: &wgpu::ComputePipeline,
    group: &wgpu::BindGroup,
    counts: (u32, u32),
) {
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, group, &[]);
    pass.dispatch_workgroups(counts.0, counts.1, 1);
}

/// A host-visible buffer that copies of device results land in.
pub struct Staging {
    buffer: GrowBuffer,
}

impl Staging {
    /// An empty staging buffer.
    pub fn new(ctx: &GpuContext, label: &'static str) -> Result<Staging> {
        Ok(Staging {
            buffer: GrowBuffer::new(
                ctx,
                label,
                256,
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            )?,
        })
    }

    /// Makes room for `bytes`.
    pub fn ensure(&mut self, ctx: &GpuContext, bytes: u64) -> Result<()> {
        self.buffer.ensure(ctx, bytes).map(|_| ())
    }

    /// The buffer to copy into.
    pub fn buffer(&self) -> &wgpu::Buffer {
        self.buffer.buffer()
    }

    /// Maps the first `bytes`, waiting at most [`super::WAIT_TIMEOUT`], and copies them out.
    pub fn read(&self, ctx: &GpuContext, bytes: u64) -> Result<Vec<u8>> {
        if bytes == 0 {
            return Ok(Vec::new());
        }
        let slice = self.buffer().slice(..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        ctx.wait()?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(Error::Gpu(format!("mapping results: {e}"))),
            Err(_) => return Err(Error::Gpu("results were not mapped in time".into())),
        }
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::Gpu(format!("reading mapped results: {e}")))?
            .to_vec();
        self.buffer().unmap();
        Ok(data)
    }
}

/// Bind groups keyed by the input buffer they read, for stages whose input alternates
/// between buffers (the flood leaves its labels in either ping-pong buffer).
#[derive(Default)]
pub struct BindCache {
    entries: Vec<(wgpu::Buffer, wgpu::BindGroup)>,
}

impl BindCache {
    /// The group for `input`, built by `make` the first time.
    pub fn get(
        &mut self,
        input: &wgpu::Buffer,
        make: impl FnOnce() -> wgpu::BindGroup,
    ) -> &wgpu::BindGroup {
        let at = match self.entries.iter().position(|(b, _)| b == input) {
            Some(at) => at,
            None => {
                self.entries.push((input.clone(), make()));
                self.entries.len() - 1
            }
        };
        &self.entries[at].1
    }

    /// Forgets every group (a buffer they bind was replaced).
    pub fn clear(&mut self) {
        self.entries.clear();
    }
}
