//! The command recorder: ops append dispatches to one open compute pass, and the
//! work is submitted only when a value is read back, a copy needs the encoder, or
//! the uniform arena is full. Each dispatch's parameters live at an aligned slot
//! of one uniform buffer that is uploaded once per submission.

/// Bytes of per-submission uniform parameters (4096 dispatches at 256 B alignment).
const ARENA_BYTES: u64 = 1 << 20;

pub struct Recorder {
    encoder: Option<wgpu::CommandEncoder>,
    pass: Option<wgpu::ComputePass<'static>>,
    arena: wgpu::Buffer,
    staged: Vec<u8>,
    align: u64,
    dispatches: u64,
    submissions: u64,
}

impl Recorder {
    pub fn new(device: &wgpu::Device, align: u32) -> Self {
        let arena = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uniform arena"),
            size: ARENA_BYTES,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Recorder {
            encoder: None,
            pass: None,
            arena,
            staged: Vec::new(),
            align: align as u64,
            dispatches: 0,
            submissions: 0,
        }
    }

    /// Reserves a parameter slot; submits first when the arena is full.
    pub fn stage_params(&mut self, queue: &wgpu::Queue, bytes: &[u8]) -> (u64, u64) {
        let size = (bytes.len() as u64).max(16).next_multiple_of(16);
        let mut offset = (self.staged.len() as u64).next_multiple_of(self.align);
        if offset + size > ARENA_BYTES {
            self.submit(queue);
            offset = 0;
        }
        self.staged.resize(offset as usize, 0);
        self.staged.extend_from_slice(bytes);
        self.staged.resize((offset + size) as usize, 0);
        (offset, size)
    }

    pub fn arena(&self) -> &wgpu::Buffer {
        &self.arena
    }

    fn encoder(&mut self, device: &wgpu::Device) -> &mut wgpu::CommandEncoder {
        self.encoder
            .get_or_insert_with(|| device.create_command_encoder(&Default::default()))
    }

    /// The open compute pass (opened on first use).
    pub fn pass(&mut self, device: &wgpu::Device) -> &mut wgpu::ComputePass<'static> {
        if self.pass.is_none() {
            let pass = self
                .encoder(device)
                .begin_compute_pass(&wgpu::ComputePassDescriptor::default())
                .forget_lifetime();
            self.pass = Some(pass);
        }
        self.dispatches += 1;
        self.pass.as_mut().expect("just opened")
    }

    /// The encoder with no pass open, for copies.
    pub fn copy_encoder(&mut self, device: &wgpu::Device) -> &mut wgpu::CommandEncoder {
        self.pass = None;
        self.encoder(device)
    }

    /// Submits everything recorded; returns the submission to wait on, if any.
    pub fn submit(&mut self, queue: &wgpu::Queue) -> Option<wgpu::SubmissionIndex> {
        self.pass = None;
        let encoder = self.encoder.take()?;
        if !self.staged.is_empty() {
            queue.write_buffer(&self.arena, 0, &self.staged);
            self.staged.clear();
        }
        self.submissions += 1;
        Some(queue.submit([encoder.finish()]))
    }

    /// (dispatches recorded, submissions made) since the device was opened.
    pub fn counts(&self) -> (u64, u64) {
        (self.dispatches, self.submissions)
    }
}
