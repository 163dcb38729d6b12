//! Adapter and device: Vulkan only (the station's and CI's backend), software adapters
//! (lavapipe) allowed, so the same code runs on an H100 and on a 2-core CI machine.

use std::time::Duration;

/// Storage buffers the render kernel binds (model, outputs, ray state, deformation, counter,
/// ray jobs); every desktop Vulkan driver and lavapipe allow far more than WebGPU's
/// default of 8.
pub const STORAGE_BUFFERS: u32 = 11;

/// Why the GPU path is unavailable or failed.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No Vulkan adapter at all.
    #[error(
        "no Vulkan adapter found ({0}); install a driver — on Debian `apt-get install mesa-vulkan-drivers libvulkan1` \
         gives the lavapipe software adapter"
    )]
    NoAdapter(String),
    /// The adapter refused the device.
    #[error("{adapter}: could not open a device: {message}")]
    Device {
        /// The adapter.
        adapter: String,
        /// What wgpu said.
        message: String,
    },
    /// The model does not fit the shader's fixed widths or the adapter's limits.
    #[error("model does not fit the GPU renderer: {0}")]
    Model(String),
    /// A GPU operation failed (validation, out of memory, lost device, timeout).
    #[error("GPU: {0}")]
    Operation(String),
}

/// What adapter the context runs on, for logs and benchmark tables.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct AdapterSummary {
    /// Adapter name (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)", "NVIDIA H100").
    pub name: String,
    /// Driver name and version.
    pub driver: String,
    /// Whether it is a software rasteriser (lavapipe).
    pub software: bool,
}

/// A device and queue on one adapter.
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Limits granted.
    pub limits: wgpu::Limits,
    /// The instance (windows make their surfaces from it).
    pub instance: wgpu::Instance,
    /// The adapter (surfaces are configured for it).
    pub adapter: wgpu::Adapter,
    summary: AdapterSummary,
}

/// Longest wait for the GPU to finish a frame before it counts as hung.
pub(crate) const POLL_TIMEOUT: Duration = Duration::from_secs(120);

impl GpuContext {
    /// Opens the first Vulkan adapter (hardware preferred, lavapipe accepted).
    pub fn new() -> Result<Self, GpuError> {
        pollster::block_on(Self::open())
    }

    async fn open() -> Result<Self, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            // lavapipe reports Vulkan conformance 0; wgpu hides such adapters without this.
            flags: wgpu::InstanceFlags::default() | wgpu::InstanceFlags::ALLOW_UNDERLYING_NONCOMPLIANT_ADAPTER,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let summary = AdapterSummary {
            name: info.name.clone(),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
            software: info.device_type == wgpu::DeviceType::Cpu,
        };
        let supported = adapter.limits();
        if supported.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS {
            return Err(GpuError::Device {
                adapter: info.name.clone(),
                message: format!(
                    "it allows {} storage buffers per shader stage; the renderer binds {STORAGE_BUFFERS}",
                    supported.max_storage_buffers_per_shader_stage
                ),
            });
        }
        let limits = wgpu::Limits {
            max_storage_buffers_per_shader_stage: STORAGE_BUFFERS,
            max_storage_buffer_binding_size: supported.max_storage_buffer_binding_size,
            max_buffer_size: supported.max_buffer_size,
            ..wgpu::Limits::downlevel_defaults()
        }
        .using_resolution(supported.clone());
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("selvedge"),
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::Device { adapter: summary.name.clone(), message: e.to_string() })?;
        Ok(Self { device, queue, limits, instance, adapter, summary })
    }

    /// The adapter this context runs on.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.summary
    }

    /// Waits for all submitted work, failing after [`POLL_TIMEOUT`].
    pub fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(POLL_TIMEOUT) })
            .map(|_| ())
            .map_err(|e| GpuError::Operation(format!("waiting for the GPU: {e}")))
    }
}
