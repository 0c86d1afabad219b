//! The GPU runtime: device choice, pipeline cache, buffer pool and the recorder
//! that batches dispatches into few submissions.

mod adapter;
mod pipelines;
mod pool;
mod profile;
mod recorder;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

pub use adapter::{DeviceInfo, ADAPTER_ENV};
pub use pipelines::{reflect, Constants};
pub use pool::{size_class, BufferKind, PooledBuffer};
pub use profile::{format_profile, ProfileRow, PROFILE_ENV};

use crate::error::{Error, Result};
use crate::shaders::{self, Shader};
use pipelines::PipelineCache;
use pool::BufferPool;
use profile::Profile;
use recorder::Recorder;

/// Workgroup size of the element-wise kernels (a multiple of lavapipe's 8 SIMD lanes).
pub const WORKGROUP: u32 = 256;

/// A handle to the device; cheap to clone, shared by every tensor made on it.
#[derive(Clone)]
pub struct Gpu(Arc<Inner>);

struct Inner {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: DeviceInfo,
    pipelines: Mutex<PipelineCache>,
    pool: BufferPool,
    recorder: Mutex<Recorder>,
    poison: AtomicBool,
    flops: AtomicU64,
    portable_only: bool,
    constants: Mutex<HashMap<String, Arc<PooledBuffer>>>,
    /// Per-kernel times when `ROPE_PROFILE` is set.
    profile: Option<Mutex<Profile>>,
}

/// How to open a device.
#[derive(Clone, Copy, Debug, Default)]
pub struct GpuOptions {
    /// Use only the portable kernels, even where adapter-specific ones exist
    /// (the test suite checks both kinds on one machine this way).
    pub portable_only: bool,
}

/// A buffer range bound to one binding of a dispatch.
#[derive(Clone, Copy)]
pub struct Binding<'a> {
    pub buffer: &'a wgpu::Buffer,
    pub bytes: u64,
}

/// One dispatch: which kernel, its override constants, parameters, buffers and grid.
pub struct Dispatch<'a> {
    pub shader: &'static Shader,
    pub entry: &'static str,
    pub constants: Constants,
    /// The bytes of the `Params` uniform at binding 0.
    pub params: &'a [u8],
    /// Bindings 1, 2, ... in order; the ones the entry point does not use are skipped.
    pub buffers: &'a [Binding<'a>],
    pub groups: [u32; 3],
}

impl Gpu {
    /// Opens the best adapter (or the one `ROPE_GPU_ADAPTER` names).
    pub fn new() -> Result<Gpu> {
        Self::with_options(GpuOptions::default())
    }

    /// Opens the best adapter with the given options.
    pub fn with_options(options: GpuOptions) -> Result<Gpu> {
        let (device, queue, info) = adapter::open_device()?;
        let align = info.limits.min_uniform_buffer_offset_alignment;
        let recorder = Mutex::new(Recorder::new(&device, align));
        Ok(Gpu(Arc::new(Inner {
            device,
            queue,
            info,
            pipelines: Mutex::default(),
            pool: BufferPool::default(),
            recorder,
            poison: AtomicBool::new(false),
            flops: AtomicU64::new(0),
            portable_only: options.portable_only,
            constants: Mutex::default(),
            profile: std::env::var_os(PROFILE_ENV).map(|_| Mutex::default()),
        })))
    }

    /// The process-wide device, opened on first use.
    pub fn shared() -> Result<Gpu> {
        static SHARED: OnceLock<std::result::Result<Gpu, String>> = OnceLock::new();
        SHARED
            .get_or_init(|| Gpu::new().map_err(|e| e.to_string()))
            .clone()
            .map_err(Error::Unavailable)
    }

    pub fn info(&self) -> &DeviceInfo {
        &self.0.info
    }

    /// Whether the kernels written for 8-lane subgroups (lavapipe) are used.
    pub fn subgroup8(&self) -> bool {
        !self.0.portable_only && self.0.info.subgroup_size == Some(8)
    }

    /// A read-only buffer of constants (tables that depend only on shapes),
    /// made by `make` the first time `key` is asked for and kept after.
    pub fn constant(
        &self,
        key: String,
        make: impl FnOnce() -> Vec<u8>,
    ) -> Result<Arc<PooledBuffer>> {
        if let Some(b) = self.0.constants.lock().unwrap().get(&key) {
            return Ok(b.clone());
        }
        let buffer = Arc::new(self.upload("constant", &make())?);
        self.0.constants.lock().unwrap().insert(key, buffer.clone());
        Ok(buffer)
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.0.queue
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.0.device
    }

    /// Largest tensor in bytes that one binding can hold.
    pub fn max_binding_bytes(&self) -> u64 {
        self.0.info.limits.max_storage_buffer_binding_size
    }

    /// When on, every buffer handed out is first filled with NaN, so a kernel
    /// that leaves an output element unwritten is caught by the tests.
    pub fn set_poison(&self, on: bool) {
        self.0.poison.store(on, Ordering::Relaxed);
    }

    /// A storage buffer of at least `bytes` bytes from the pool.
    pub fn alloc(&self, op: &'static str, bytes: u64) -> Result<PooledBuffer> {
        if bytes > self.max_binding_bytes() {
            return Err(Error::TooLarge {
                op,
                bytes,
                limit: self.max_binding_bytes(),
            });
        }
        let buffer = self.0.pool.take(&self.0.device, BufferKind::Storage, bytes);
        if self.0.poison.load(Ordering::Relaxed) {
            self.fill_words(buffer.buffer(), bytes / 4, 0x7fc0_0000)?;
        }
        Ok(buffer)
    }

    /// Buffers the pool has created so far.
    pub fn buffers_created(&self) -> u64 {
        self.0.pool.created()
    }

    /// Floating-point operations (2 per multiply-add) of the GEMM-shaped
    /// kernels (convolutions, transposed convolutions, matmul, all passes)
    /// recorded so far: what benches divide by time.
    pub fn flops(&self) -> u64 {
        self.0.flops.load(Ordering::Relaxed)
    }

    pub(crate) fn count_flops(&self, flops: u64) {
        self.0.flops.fetch_add(flops, Ordering::Relaxed);
    }

    /// Bytes of device memory the buffer pool holds.
    pub fn pool_bytes(&self) -> u64 {
        self.0.pool.created_bytes()
    }

    /// (dispatches recorded, submissions made) so far.
    pub fn dispatch_counts(&self) -> (u64, u64) {
        self.0.recorder.lock().unwrap().counts()
    }

    /// Writes `value` into the first `words` 32-bit words of `buffer`.
    pub fn fill_words(&self, buffer: &wgpu::Buffer, words: u64, value: u32) -> Result<()> {
        if words == 0 {
            return Ok(());
        }
        let params = [words as u32, value, 0, 0];
        self.dispatch(&Dispatch {
            shader: &shaders::FILL,
            entry: "fill",
            constants: &[],
            params: bytemuck::cast_slice(&params),
            buffers: &[Binding {
                buffer,
                bytes: words * 4,
            }],
            groups: self.grid(words.div_ceil(WORKGROUP as u64), 1)?,
        })
    }

    /// Folds a linear workgroup count into a 2-D grid (x, y) of at most the
    /// adapter's per-dimension limit, with `z` as given. Shaders recover the
    /// linear id as `wg.x + wg.y * num_workgroups.x`.
    pub fn grid(&self, linear: u64, z: u32) -> Result<[u32; 3]> {
        let max = self.0.info.limits.max_compute_workgroups_per_dimension as u64;
        let y = linear.div_ceil(max).max(1);
        if y > max || z as u64 > max {
            return Err(Error::Shape {
                op: "dispatch",
                msg: format!("{linear} x {z} workgroups exceed the adapter's grid"),
            });
        }
        Ok([linear.div_ceil(y) as u32, y as u32, z.max(1)])
    }

    /// Records one dispatch into the open pass (and, when profiling, runs it
    /// alone and times it).
    pub fn dispatch(&self, d: &Dispatch) -> Result<()> {
        let Some(profile) = &self.0.profile else {
            return self.record(d);
        };
        self.synchronize()?;
        let start = std::time::Instant::now();
        self.record(d)?;
        self.synchronize()?;
        profile
            .lock()
            .unwrap()
            .record(d.shader.name, d.entry, start.elapsed());
        Ok(())
    }

    /// Per-kernel times since the last call, by descending time; empty unless
    /// `ROPE_PROFILE` was set when the device was opened.
    pub fn take_profile(&self) -> Vec<ProfileRow> {
        self.0.profile.as_ref().map_or_else(Vec::new, |p| {
            let mut p = p.lock().unwrap();
            let rows = p.rows();
            p.clear();
            rows
        })
    }

    fn record(&self, d: &Dispatch) -> Result<()> {
        let inner = &*self.0;
        let pipeline =
            inner
                .pipelines
                .lock()
                .unwrap()
                .get(&inner.device, d.shader, d.entry, d.constants)?;
        let mut rec = inner.recorder.lock().unwrap();
        let (offset, size) = rec.stage_params(&inner.queue, d.params);
        let mut entries = Vec::with_capacity(pipeline.used_bindings.len());
        for &binding in &pipeline.used_bindings {
            let resource = if binding == 0 {
                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: rec.arena(),
                    offset,
                    size: std::num::NonZeroU64::new(size),
                })
            } else {
                let b = d
                    .buffers
                    .get(binding as usize - 1)
                    .ok_or_else(|| Error::Shader {
                        shader: d.shader.name,
                        msg: format!("{}: binding {binding} was not given", d.entry),
                    })?;
                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: b.buffer,
                    offset: 0,
                    size: std::num::NonZeroU64::new(b.bytes.max(4)),
                })
            };
            entries.push(wgpu::BindGroupEntry { binding, resource });
        }
        let group = inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.layout,
            entries: &entries,
        });
        let pass = rec.pass(&inner.device);
        pass.set_pipeline(&pipeline.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
        Ok(())
    }

    /// Records a buffer-to-buffer copy (closes the open pass).
    pub fn copy(
        &self,
        src: &wgpu::Buffer,
        src_offset: u64,
        dst: &wgpu::Buffer,
        dst_offset: u64,
        bytes: u64,
    ) {
        if bytes == 0 {
            return;
        }
        let mut rec = self.0.recorder.lock().unwrap();
        rec.copy_encoder(&self.0.device)
            .copy_buffer_to_buffer(src, src_offset, dst, dst_offset, bytes);
    }

    /// Submits what is recorded without waiting.
    pub fn flush(&self) {
        self.0.recorder.lock().unwrap().submit(&self.0.queue);
    }

    /// Waits until the device has finished all submitted work.
    pub fn synchronize(&self) -> Result<()> {
        let index = self.0.recorder.lock().unwrap().submit(&self.0.queue);
        self.wait(index)
    }

    fn wait(&self, index: Option<wgpu::SubmissionIndex>) -> Result<()> {
        self.0
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: index,
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| Error::Readback(e.to_string()))
    }

    /// Copies `bytes` bytes of `buffer` to the host (submits and waits).
    pub fn read(&self, buffer: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>> {
        let padded = bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        let staging = self
            .0
            .pool
            .take(&self.0.device, BufferKind::Staging, padded);
        let index = {
            let mut rec = self.0.recorder.lock().unwrap();
            rec.copy_encoder(&self.0.device).copy_buffer_to_buffer(
                buffer,
                0,
                staging.buffer(),
                0,
                padded,
            );
            rec.submit(&self.0.queue)
        };
        let slice = staging.buffer().slice(..padded);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait(index)?;
        rx.recv()
            .map_err(|e| Error::Readback(e.to_string()))?
            .map_err(|e| Error::Readback(e.to_string()))?;
        let data = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Readback(e.to_string()))?;
            view[..bytes as usize].to_vec()
        };
        staging.buffer().unmap();
        Ok(data)
    }

    /// Uploads host bytes into a new pooled buffer, in stream order.
    pub fn upload(&self, op: &'static str, bytes: &[u8]) -> Result<PooledBuffer> {
        let buffer = self.alloc(op, bytes.len() as u64)?;
        self.write(buffer.buffer(), bytes);
        Ok(buffer)
    }

    /// Overwrites the start of `buffer` with host bytes, in stream order.
    pub fn write(&self, buffer: &wgpu::Buffer, bytes: &[u8]) {
        // write_buffer lands before the next submission's commands, and the
        // buffer may still be used by recorded work: submit that work first.
        self.flush();
        let mut data = bytes.to_vec();
        data.resize(data.len().next_multiple_of(4), 0);
        self.0.queue.write_buffer(buffer, 0, &data);
    }

    /// A multi-line description for `rope-gpu info`.
    pub fn describe(&self) -> String {
        let DeviceInfo {
            info,
            limits,
            features,
            subgroup_size,
        } = self.info();
        let mib = |b: u64| b as f64 / (1 << 20) as f64;
        format!(
            "adapter:   {}\ntype:      {:?}\nbackend:   {:?}\ndriver:    {} ({})\n\
             subgroups: {}\ntimestamps: {}\n\
             limits:    storage binding {:.0} MiB, buffer {:.0} MiB, workgroup memory {} KiB,\n           \
             {} invocations per workgroup, workgroup size ({}, {}, {}), {} workgroups per dimension,\n           \
             {} storage buffers per stage, uniform offset alignment {} B",
            info.name,
            info.device_type,
            info.backend,
            info.driver,
            info.driver_info,
            match subgroup_size {
                Some(n) => format!("{n} lanes"),
                None if features.contains(wgpu::Features::SUBGROUP) => format!(
                    "{}..{} lanes (varying; subgroup kernels off)",
                    info.subgroup_min_size, info.subgroup_max_size
                ),
                None => "not supported".into(),
            },
            features.contains(wgpu::Features::TIMESTAMP_QUERY),
            mib(limits.max_storage_buffer_binding_size),
            mib(limits.max_buffer_size),
            limits.max_compute_workgroup_storage_size / 1024,
            limits.max_compute_invocations_per_workgroup,
            limits.max_compute_workgroup_size_x,
            limits.max_compute_workgroup_size_y,
            limits.max_compute_workgroup_size_z,
            limits.max_compute_workgroups_per_dimension,
            limits.max_storage_buffers_per_shader_stage,
            limits.min_uniform_buffer_offset_alignment,
        )
    }
}
