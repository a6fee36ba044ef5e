//! A wgpu device and queue for compute, headless or borrowed from the app.

use crate::error::{Error, Result};

/// A device and queue for compute kernels.
#[derive(Clone, Debug)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter says of itself (name, backend, driver).
    pub adapter_info: wgpu::AdapterInfo,
}

impl GpuContext {
    /// Wraps a device that already exists (the app's).
    pub fn from_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter_info: wgpu::AdapterInfo,
    ) -> Self {
        GpuContext {
            device,
            queue,
            adapter_info,
        }
    }

    /// Creates a device without a window on any adapter wgpu finds (the software Vulkan
    /// driver counts). `WGPU_BACKEND` and `WGPU_ADAPTER_NAME` are honoured.
    pub async fn headless_async() -> Result<Self> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = wgpu::util::initialize_adapter_from_env_or_default(&instance, None)
            .await
            .map_err(|e| Error::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let limits = adapter.limits();
        if limits.max_compute_invocations_per_workgroup == 0 {
            return Err(Error::NoAdapter(format!(
                "adapter {} has no compute shaders",
                adapter_info.name
            )));
        }
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("sinew headless compute"),
                required_features: wgpu::Features::empty(),
                // Ask for everything the adapter offers: large meshes need large storage buffers.
                required_limits: limits,
                ..Default::default()
            })
            .await
            .map_err(|e| Error::Gpu(e.to_string()))?;
        Ok(GpuContext {
            device,
            queue,
            adapter_info,
        })
    }

    /// Blocking form of [`GpuContext::headless_async`] (native only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn headless() -> Result<Self> {
        pollster::block_on(Self::headless_async())
    }

    /// Whether the device can run compute shaders (false on WebGL2).
    pub fn supports_compute(&self) -> bool {
        self.device.limits().max_compute_invocations_per_workgroup > 0
    }

    /// Copies `count` elements of `source` back to the CPU (blocking; native only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn read_buffer<T: bytemuck::Pod>(
        &self,
        source: &wgpu::Buffer,
        count: usize,
    ) -> Result<Vec<T>> {
        let size = (count * std::mem::size_of::<T>()) as wgpu::BufferAddress;
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sinew readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sinew readback"),
            });
        encoder.copy_buffer_to_buffer(source, 0, &staging, 0, size);
        self.queue.submit([encoder.finish()]);
        let (sender, receiver) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |result| {
            let _ = sender.send(result);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu(e.to_string()))?;
        receiver
            .recv()
            .map_err(|e| Error::Gpu(e.to_string()))?
            .map_err(|e| Error::Gpu(e.to_string()))?;
        let data = {
            let view = staging
                .get_mapped_range(..)
                .map_err(|e| Error::Gpu(e.to_string()))?;
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        staging.unmap();
        Ok(data)
    }
}
