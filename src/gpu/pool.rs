//! Size-class buffer pool: buffers return on drop and are handed out again, so a
//! training step at steady state creates no new GPU buffers.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Storage buffers hold tensors; staging buffers carry readbacks to the host.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BufferKind {
    Storage,
    Staging,
}

impl BufferKind {
    fn usage(self) -> wgpu::BufferUsages {
        use wgpu::BufferUsages as U;
        match self {
            BufferKind::Storage => U::STORAGE | U::COPY_SRC | U::COPY_DST,
            BufferKind::Staging => U::MAP_READ | U::COPY_DST,
        }
    }
}

/// Rounds up to one of four classes per power of two (at most 25% slack), 256 B minimum.
pub fn size_class(bytes: u64) -> u64 {
    let bytes = bytes.max(256);
    let pow = 63 - (bytes - 1).leading_zeros() as u64; // 2^pow < bytes <= 2^(pow+1)
    let quarter = (1u64 << pow) / 4;
    bytes.div_ceil(quarter) * quarter
}

#[derive(Default)]
struct Free {
    buffers: HashMap<(BufferKind, u64), Vec<wgpu::Buffer>>,
    created: u64,
    created_bytes: u64,
}

/// Shared pool of free buffers.
#[derive(Clone, Default)]
pub struct BufferPool {
    free: Arc<Mutex<Free>>,
}

/// A buffer on loan from the pool; it goes back when dropped.
pub struct PooledBuffer {
    buffer: Option<wgpu::Buffer>,
    kind: BufferKind,
    pool: BufferPool,
}

impl PooledBuffer {
    pub fn buffer(&self) -> &wgpu::Buffer {
        self.buffer.as_ref().expect("present until drop")
    }
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        if let Some(buffer) = self.buffer.take() {
            let mut free = self.pool.free.lock().unwrap();
            free.buffers
                .entry((self.kind, buffer.size()))
                .or_default()
                .push(buffer);
        }
    }
}

impl BufferPool {
    /// A buffer of at least `bytes` bytes, reused when one is free.
    pub fn take(&self, device: &wgpu::Device, kind: BufferKind, bytes: u64) -> PooledBuffer {
        let class = size_class(bytes);
        let mut free = self.free.lock().unwrap();
        let reused = free.buffers.get_mut(&(kind, class)).and_then(|v| v.pop());
        let buffer = reused.unwrap_or_else(|| {
            free.created += 1;
            free.created_bytes += class;
            device.create_buffer(&wgpu::BufferDescriptor {
                label: None,
                size: class,
                usage: kind.usage(),
                mapped_at_creation: false,
            })
        });
        PooledBuffer {
            buffer: Some(buffer),
            kind,
            pool: self.clone(),
        }
    }

    /// How many buffers the pool has created so far (a steady state stops growing it).
    pub fn created(&self) -> u64 {
        self.free.lock().unwrap().created
    }

    /// Their bytes: the device memory the pool holds (it never frees).
    pub fn created_bytes(&self) -> u64 {
        self.free.lock().unwrap().created_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::size_class;

    #[test]
    fn classes_cover_the_request_with_bounded_slack() {
        for bytes in [
            1u64,
            255,
            256,
            257,
            1000,
            4096,
            4097,
            1 << 20,
            (1 << 20) + 1,
            123_456_789,
        ] {
            let c = size_class(bytes);
            assert!(c >= bytes && c >= 256, "{bytes} -> {c}");
            assert!(
                bytes <= 256 || c as f64 <= bytes as f64 * 1.25 + 1.0,
                "{bytes} -> {c}"
            );
            assert_eq!(size_class(c), c, "a class is its own class");
        }
    }
}
