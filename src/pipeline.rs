//! placeholder
use crate::error::Result;
use crate::gpu::{AdapterSummary, GpuContext};
use crate::world::Frame;
pub(crate) struct GpuPipeline {
    ctx: GpuContext,
}
impl GpuPipeline {
    pub fn new(ctx: GpuContext, _frame: Frame) -> Result<Self> {
        Ok(Self { ctx })
    }
    pub fn adapter(&self) -> &AdapterSummary {
        &self.ctx.adapter
    }
    pub fn integrate(
        &mut self,
        _c: &crate::EngineConfig,
        _d: &crate::density::ResolvedDensity<'_>,
        _p: &[glam::DVec2],
    ) -> Result<crate::CellStats> {
        todo!()
    }
}
