//! Finding an adapter: wgpu's Vulkan instance, the adapters it sees, and the
//! one a job asked for (by name) or prefers (discrete first, a CPU adapter last).

use std::sync::OnceLock;

use super::GpuError;

/// A found adapter, for messages and `trri bench`.
#[derive(Debug, Clone)]
pub struct AdapterSummary {
    pub name: String,
    pub device_type: wgpu::DeviceType,
    pub driver: String,
}

impl AdapterSummary {
    /// A real GPU (not llvmpipe or another CPU implementation).
    pub fn is_hardware(&self) -> bool {
        !matches!(self.device_type, wgpu::DeviceType::Cpu)
    }
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({:?}", self.name, self.device_type)?;
        if !self.driver.is_empty() {
            write!(f, ", {}", self.driver)?;
        }
        write!(f, ")")
    }
}

fn instance() -> &'static wgpu::Instance {
    static INSTANCE: OnceLock<wgpu::Instance> = OnceLock::new();
    INSTANCE.get_or_init(|| {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        wgpu::Instance::new(desc)
    })
}

pub(super) fn summary(a: &wgpu::Adapter) -> AdapterSummary {
    let info = a.get_info();
    AdapterSummary { name: info.name, device_type: info.device_type, driver: info.driver }
}

/// Every adapter wgpu's Vulkan backend sees.
pub fn adapters() -> Vec<AdapterSummary> {
    pollster::block_on(instance().enumerate_adapters(wgpu::Backends::VULKAN)).iter().map(summary).collect()
}

/// Preference among adapters: discrete, integrated, virtual, other, CPU.
fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// The adapter that `wanted` names (a case-insensitive part of its name), or
/// else the preferred one; `hardware_only` leaves CPU adapters out.
pub(super) fn choose(wanted: Option<&str>, hardware_only: bool) -> Result<Option<wgpu::Adapter>, GpuError> {
    let all = pollster::block_on(instance().enumerate_adapters(wgpu::Backends::VULKAN));
    if let Some(w) = wanted {
        let lw = w.to_lowercase();
        let found = all.iter().map(|a| summary(a).to_string()).collect::<Vec<_>>().join("; ");
        return match all.into_iter().find(|a| a.get_info().name.to_lowercase().contains(&lw)) {
            Some(a) => Ok(Some(a)),
            None if found.is_empty() => Err(GpuError::NoAdapter),
            None => Err(GpuError::NoMatch { wanted: w.to_string(), found }),
        };
    }
    let mut all: Vec<wgpu::Adapter> = all.into_iter().filter(|a| !hardware_only || summary(a).is_hardware()).collect();
    all.sort_by_key(|a| rank(a.get_info().device_type));
    Ok(all.into_iter().next())
}
