//! Reading GPU buffers back without blocking, natively and in the browser.
//!
//! A browser cannot wait for the GPU inside a frame, and a native app should not. An
//! [`AsyncReadback`] owns one staging buffer (`MAP_READ | COPY_DST`) and goes round a
//! small cycle: [`AsyncReadback::record`] records copies of device buffers into the
//! staging buffer into the caller's encoder; after the caller submits that encoder,
//! [`AsyncReadback::submitted`] asks wgpu to map the staging buffer (`map_async`); each
//! frame [`AsyncReadback::poll`] checks, without waiting, whether the map has completed
//! (natively it gives wgpu one non-blocking `device.poll(PollType::Poll)`; in the browser
//! the event loop completes the map by itself) and, once it has, copies the bytes out and
//! unmaps. The data are therefore one or more frames old; while a readback is in flight,
//! `record` refuses new copies, so at most one is outstanding and nothing waits.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};

use super::GpuContext;
use crate::error::{Error, Result};

/// Map state shared with the `map_async` callback.
const MAP_PENDING: u8 = 0;
const MAP_DONE: u8 = 1;
const MAP_FAILED: u8 = 2;

/// Where an [`AsyncReadback`] is in its cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadbackPhase {
    /// Free: [`AsyncReadback::record`] may record copies.
    Idle,
    /// Copies recorded; waiting for [`AsyncReadback::submitted`].
    Recorded,
    /// The map was requested; [`AsyncReadback::poll`] delivers the data when it is done.
    Mapping,
}

/// One staging buffer read back asynchronously (see the module documentation).
#[derive(Debug)]
pub struct AsyncReadback {
    staging: wgpu::Buffer,
    size: u64,
    phase: ReadbackPhase,
    map_state: Arc<AtomicU8>,
}

impl AsyncReadback {
    /// A staging buffer of `size` bytes.
    ///
    /// Errors: [`Error::InvalidParameter`] for a size of 0 or not a multiple of 4 (wgpu's
    /// copy alignment).
    pub fn new(ctx: &GpuContext, label: &str, size: u64) -> Result<Self> {
        if size == 0 || !size.is_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT) {
            return Err(Error::invalid_parameter(
                "size",
                format!("must be a positive multiple of 4 bytes, got {size}"),
            ));
        }
        let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(AsyncReadback {
            staging,
            size,
            phase: ReadbackPhase::Idle,
            map_state: Arc::new(AtomicU8::new(MAP_PENDING)),
        })
    }

    /// Size of the staging buffer in bytes.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// Where the readback is in its cycle.
    pub fn phase(&self) -> ReadbackPhase {
        self.phase
    }

    /// Records, when idle, copies of the first `bytes` of each `(buffer, bytes)` into the
    /// staging buffer, back to back, and returns true; returns false and records nothing
    /// while a readback is in flight.
    ///
    /// Errors: [`Error::InvalidParameter`] when the copies overrun the staging buffer or a
    /// source, or a length is not a multiple of 4; nothing is recorded then.
    pub fn record(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        copies: &[(&wgpu::Buffer, u64)],
    ) -> Result<bool> {
        if self.phase != ReadbackPhase::Idle {
            return Ok(false);
        }
        let mut total = 0u64;
        for &(buffer, bytes) in copies {
            if !bytes.is_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT) || bytes > buffer.size() {
                return Err(Error::invalid_parameter(
                    "copies",
                    format!(
                        "a copy of {bytes} bytes from a buffer of {} bytes",
                        buffer.size()
                    ),
                ));
            }
            total += bytes;
        }
        if total > self.size {
            return Err(Error::invalid_parameter(
                "copies",
                format!(
                    "{total} bytes do not fit the {} byte staging buffer",
                    self.size
                ),
            ));
        }
        let mut at = 0;
        for &(buffer, bytes) in copies {
            encoder.copy_buffer_to_buffer(buffer, 0, &self.staging, at, bytes);
            at += bytes;
        }
        self.phase = ReadbackPhase::Recorded;
        Ok(true)
    }

    /// Call after submitting the encoder given to a successful [`AsyncReadback::record`]:
    /// requests the map (it completes later, without blocking). Does nothing in any
    /// other phase.
    pub fn submitted(&mut self) {
        if self.phase != ReadbackPhase::Recorded {
            return;
        }
        self.map_state.store(MAP_PENDING, Ordering::Release);
        let state = Arc::clone(&self.map_state);
        self.staging
            .map_async(wgpu::MapMode::Read, .., move |result| {
                let value = if result.is_ok() { MAP_DONE } else { MAP_FAILED };
                state.store(value, Ordering::Release);
            });
        self.phase = ReadbackPhase::Mapping;
    }

    /// Checks, without blocking, whether the requested map has completed; if it has,
    /// copies the first `out.len()` bytes of the staging buffer into `out`, unmaps, goes
    /// back to idle and returns true. Returns false while nothing is ready.
    ///
    /// Errors: [`Error::Gpu`] when the map or the device poll failed (the readback is
    /// idle again then); [`Error::InvalidParameter`] when `out` is longer than the
    /// staging buffer.
    pub fn poll(&mut self, ctx: &GpuContext, out: &mut [u8]) -> Result<bool> {
        if out.len() as u64 > self.size {
            return Err(Error::invalid_parameter(
                "out",
                format!(
                    "{} bytes asked of a {} byte staging buffer",
                    out.len(),
                    self.size
                ),
            ));
        }
        if self.phase != ReadbackPhase::Mapping {
            return Ok(false);
        }
        // Natively this runs the map callback if the copy has finished; in the browser it
        // does nothing and the event loop has already run it.
        ctx.device
            .poll(wgpu::PollType::Poll)
            .map_err(|e| Error::Gpu(e.to_string()))?;
        match self.map_state.load(Ordering::Acquire) {
            MAP_PENDING => Ok(false),
            MAP_FAILED => {
                self.phase = ReadbackPhase::Idle;
                Err(Error::Gpu("mapping the readback buffer failed".into()))
            }
            _ => {
                {
                    let view = self
                        .staging
                        .get_mapped_range(..)
                        .map_err(|e| Error::Gpu(e.to_string()))?;
                    out.copy_from_slice(&view[..out.len()]);
                }
                self.staging.unmap();
                self.phase = ReadbackPhase::Idle;
                Ok(true)
            }
        }
    }
}
