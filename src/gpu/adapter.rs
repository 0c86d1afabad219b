//! Adapter and device choice: a real GPU when present, else lavapipe; the adapter's own limits.

use crate::error::{Error, Result};

/// Environment variable that picks an adapter by a substring of its name.
pub const ADAPTER_ENV: &str = "ROPE_GPU_ADAPTER";

/// What the engine learned about the device it runs on.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub features: wgpu::Features,
    /// Subgroup size when it is fixed (min == max) and subgroups are enabled.
    pub subgroup_size: Option<u32>,
}

impl DeviceInfo {
    /// Whether this is Mesa's CPU Vulkan driver (llvmpipe behind lavapipe).
    pub fn is_cpu(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }
}

fn rank(info: &wgpu::AdapterInfo) -> u8 {
    use wgpu::DeviceType::*;
    match info.device_type {
        DiscreteGpu => 0,
        IntegratedGpu => 1,
        VirtualGpu => 2,
        Cpu => 3,
        Other => 4,
    }
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend)
}

/// Picks the adapter: `ROPE_GPU_ADAPTER` substring if set, else the best device type.
fn choose_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter> {
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
    if adapters.is_empty() {
        return Err(Error::NoAdapter("no Vulkan adapter was found".into()));
    }
    if let Ok(wanted) = std::env::var(ADAPTER_ENV) {
        let needle = wanted.to_lowercase();
        let names: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
        return adapters
            .into_iter()
            .find(|a| a.get_info().name.to_lowercase().contains(&needle))
            .ok_or_else(|| {
                Error::NoAdapter(format!(
                    "{ADAPTER_ENV}={wanted} matches none of: {}",
                    names.join("; ")
                ))
            });
    }
    Ok(adapters
        .into_iter()
        .min_by_key(|a| rank(&a.get_info()))
        .expect("adapters is not empty"))
}

/// Opens the device with the adapter's real limits and the optional features it has.
pub fn open_device() -> Result<(wgpu::Device, wgpu::Queue, DeviceInfo)> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::VULKAN;
    let instance = wgpu::Instance::new(desc);
    let adapter = choose_adapter(&instance)?;
    let info = adapter.get_info();
    let limits = adapter.limits();
    let wanted = wgpu::Features::SUBGROUP | wgpu::Features::TIMESTAMP_QUERY;
    let features = adapter.features() & wanted;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("rope-gpu"),
        required_features: features,
        required_limits: limits.clone(),
        ..Default::default()
    }))
    .map_err(|e| Error::Device {
        adapter: describe(&info),
        reason: e.to_string(),
    })?;
    let subgroup_size = (features.contains(wgpu::Features::SUBGROUP)
        && info.subgroup_min_size == info.subgroup_max_size)
        .then_some(info.subgroup_min_size);
    Ok((
        device,
        queue,
        DeviceInfo {
            info,
            limits,
            features,
            subgroup_size,
        },
    ))
}
