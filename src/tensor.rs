//! Tensors: a shape, an element type and a pooled storage buffer, contiguous
//! (NCHW for images). Reshapes are views that share the buffer.

use std::sync::Arc;

use crate::error::{shape_err, Error, Result};
use crate::gpu::{Binding, Gpu, PooledBuffer};

/// Element type. f32 for values; u32 / i32 where ops need indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    F32,
    U32,
    I32,
}

/// A GPU tensor; cloning shares the buffer.
#[derive(Clone)]
pub struct Tensor {
    gpu: Gpu,
    storage: Arc<PooledBuffer>,
    shape: Vec<usize>,
    dtype: DType,
}

impl std::fmt::Debug for Tensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tensor({:?}, {:?})", self.shape, self.dtype)
    }
}

fn checked_numel(op: &'static str, shape: &[usize]) -> Result<usize> {
    if shape.is_empty() || shape.contains(&0) {
        return shape_err(op, format!("shape {shape:?} has no elements"));
    }
    shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| Error::Shape {
            op,
            msg: format!("shape {shape:?} overflows"),
        })
}

impl Tensor {
    /// An uninitialised tensor (every element is written by the op that asked for it).
    pub fn empty(gpu: &Gpu, op: &'static str, shape: &[usize], dtype: DType) -> Result<Tensor> {
        let numel = checked_numel(op, shape)?;
        let storage = Arc::new(gpu.alloc(op, numel as u64 * 4)?);
        Ok(Tensor {
            gpu: gpu.clone(),
            storage,
            shape: shape.to_vec(),
            dtype,
        })
    }

    fn upload(
        gpu: &Gpu,
        op: &'static str,
        bytes: &[u8],
        shape: &[usize],
        dtype: DType,
    ) -> Result<Tensor> {
        let numel = checked_numel(op, shape)?;
        if numel * 4 != bytes.len() {
            return shape_err(
                op,
                format!("{} values do not fill shape {shape:?}", bytes.len() / 4),
            );
        }
        Ok(Tensor {
            gpu: gpu.clone(),
            storage: Arc::new(gpu.upload(op, bytes)?),
            shape: shape.to_vec(),
            dtype,
        })
    }

    /// A cached i32 table (see [`Gpu::constant`]).
    pub fn constant_i32(
        gpu: &Gpu,
        key: String,
        shape: &[usize],
        make: impl FnOnce() -> Vec<i32>,
    ) -> Result<Tensor> {
        let numel = checked_numel("constant", shape)?;
        let storage = gpu.constant(key, || bytemuck::cast_slice(&make()).to_vec())?;
        if storage.buffer().size() < numel as u64 * 4 {
            return shape_err(
                "constant",
                format!("cached table is smaller than {shape:?}"),
            );
        }
        Ok(Tensor {
            gpu: gpu.clone(),
            storage,
            shape: shape.to_vec(),
            dtype: DType::I32,
        })
    }

    /// Uploads f32 values.
    pub fn from_f32(gpu: &Gpu, data: &[f32], shape: &[usize]) -> Result<Tensor> {
        Self::upload(
            gpu,
            "from_f32",
            bytemuck::cast_slice(data),
            shape,
            DType::F32,
        )
    }

    /// Uploads u32 values.
    pub fn from_u32(gpu: &Gpu, data: &[u32], shape: &[usize]) -> Result<Tensor> {
        Self::upload(
            gpu,
            "from_u32",
            bytemuck::cast_slice(data),
            shape,
            DType::U32,
        )
    }

    /// Uploads i32 values.
    pub fn from_i32(gpu: &Gpu, data: &[i32], shape: &[usize]) -> Result<Tensor> {
        Self::upload(
            gpu,
            "from_i32",
            bytemuck::cast_slice(data),
            shape,
            DType::I32,
        )
    }

    /// Overwrites the values in place (every view of the buffer sees them).
    pub fn write_f32(&self, data: &[f32]) -> Result<()> {
        self.expect_dtype("write_f32", DType::F32)?;
        if data.len() != self.numel() {
            return shape_err(
                "write_f32",
                format!("{} values for shape {:?}", data.len(), self.shape),
            );
        }
        self.gpu.write(self.buffer(), bytemuck::cast_slice(data));
        Ok(())
    }

    /// A tensor of one value, filled on the device.
    pub fn full(gpu: &Gpu, shape: &[usize], value: f32) -> Result<Tensor> {
        let t = Self::empty(gpu, "full", shape, DType::F32)?;
        gpu.fill_words(t.buffer(), t.numel() as u64, value.to_bits())?;
        Ok(t)
    }

    pub fn zeros(gpu: &Gpu, shape: &[usize]) -> Result<Tensor> {
        Self::full(gpu, shape, 0.0)
    }

    pub fn zeros_like(&self) -> Result<Tensor> {
        Self::full(&self.gpu, &self.shape, 0.0)
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    pub fn dtype(&self) -> DType {
        self.dtype
    }

    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn buffer(&self) -> &wgpu::Buffer {
        self.storage.buffer()
    }

    /// The buffer range this tensor occupies, for binding to a kernel.
    pub fn binding(&self) -> Binding<'_> {
        Binding {
            buffer: self.buffer(),
            bytes: self.numel() as u64 * 4,
        }
    }

    /// Whether two tensors share a buffer.
    pub fn same_storage(&self, other: &Tensor) -> bool {
        Arc::ptr_eq(&self.storage, &other.storage)
    }

    /// The four dims of an NCHW tensor.
    pub fn dims4(&self, op: &'static str) -> Result<[usize; 4]> {
        match self.shape[..] {
            [n, c, h, w] => Ok([n, c, h, w]),
            _ => shape_err(op, format!("expected an NCHW tensor, got {:?}", self.shape)),
        }
    }

    /// Checks the element type an op needs.
    pub fn expect_dtype(&self, op: &'static str, dtype: DType) -> Result<()> {
        if self.dtype == dtype {
            Ok(())
        } else {
            shape_err(op, format!("expected {dtype:?}, got {:?}", self.dtype))
        }
    }

    /// A view with another shape of the same element count.
    pub fn reshape(&self, shape: &[usize]) -> Result<Tensor> {
        let numel = checked_numel("reshape", shape)?;
        if numel != self.numel() {
            return shape_err(
                "reshape",
                format!("cannot view {:?} as {shape:?}", self.shape),
            );
        }
        Ok(Tensor {
            shape: shape.to_vec(),
            ..self.clone()
        })
    }

    /// A view that merges all dims from `start` on into one.
    pub fn flatten(&self, start: usize) -> Result<Tensor> {
        if start >= self.shape.len() {
            return shape_err(
                "flatten",
                format!("start dim {start} of shape {:?}", self.shape),
            );
        }
        let mut shape = self.shape[..start].to_vec();
        shape.push(self.shape[start..].iter().product());
        self.reshape(&shape)
    }

    fn read(&self) -> Result<Vec<u8>> {
        self.gpu.read(self.buffer(), self.numel() as u64 * 4)
    }

    /// Downloads f32 values (submits recorded work and waits).
    pub fn to_vec(&self) -> Result<Vec<f32>> {
        self.expect_dtype("to_vec", DType::F32)?;
        Ok(bytemuck::pod_collect_to_vec(&self.read()?))
    }

    /// Downloads u32 values.
    pub fn to_vec_u32(&self) -> Result<Vec<u32>> {
        self.expect_dtype("to_vec_u32", DType::U32)?;
        Ok(bytemuck::pod_collect_to_vec(&self.read()?))
    }

    /// Downloads i32 values.
    pub fn to_vec_i32(&self) -> Result<Vec<i32>> {
        self.expect_dtype("to_vec_i32", DType::I32)?;
        Ok(bytemuck::pod_collect_to_vec(&self.read()?))
    }

    /// The single value of a one-element tensor.
    pub fn item(&self) -> Result<f32> {
        if self.numel() != 1 {
            return shape_err("item", format!("shape {:?} is not one element", self.shape));
        }
        Ok(self.to_vec()?[0])
    }
}
