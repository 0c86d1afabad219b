//! Kernel families: each `src/ops/<family>.rs` checks shapes and dispatches the
//! entry points of `shaders/<family>.wgsl`. These are plain tensor functions;
//! `autograd` wraps them into differentiable ones.

pub mod batch_norm;
pub mod bicubic;
pub mod channels;
pub mod conv2d;
mod conv2d_subgroup;
mod conv3x3_rows;
pub mod det_loss;
pub mod elementwise;
pub mod jsd;
pub mod matmul;
mod matmul_subgroup;
pub mod optim;
pub mod reduce;
pub mod resize;
pub mod roi_align;
pub mod soft_argmax;
pub mod softmax;

use crate::error::Result;
use crate::gpu::{Binding, Constants, Dispatch, Gpu, WORKGROUP};
use crate::shaders::Shader;
use crate::tensor::Tensor;

/// Records one dispatch of `entry` with `params` and `tensors` at bindings 1, 2, ...
pub(crate) fn launch<P: bytemuck::Pod>(
    gpu: &Gpu,
    shader: &'static Shader,
    entry: &'static str,
    params: &P,
    tensors: &[&Tensor],
    groups: [u32; 3],
) -> Result<()> {
    launch_specialized(gpu, shader, entry, &[], params, tensors, groups)
}

/// `launch` of the pipeline that fixes the shader's override `constants`.
pub(crate) fn launch_specialized<P: bytemuck::Pod>(
    gpu: &Gpu,
    shader: &'static Shader,
    entry: &'static str,
    constants: Constants,
    params: &P,
    tensors: &[&Tensor],
    groups: [u32; 3],
) -> Result<()> {
    let buffers: Vec<Binding> = tensors.iter().map(|t| t.binding()).collect();
    gpu.dispatch(&Dispatch {
        shader,
        entry,
        constants,
        params: bytemuck::bytes_of(params),
        buffers: &buffers,
        groups,
    })
}

/// Grid for one invocation per element with the element-wise workgroup size.
pub(crate) fn per_element(gpu: &Gpu, count: usize) -> Result<[u32; 3]> {
    gpu.grid((count as u64).div_ceil(WORKGROUP as u64), 1)
}

/// Converts a dimension to the u32 the kernels index with.
pub(crate) fn dim(op: &'static str, value: usize) -> Result<u32> {
    u32::try_from(value).map_err(|_| crate::error::Error::Shape {
        op,
        msg: format!("dimension {value} exceeds u32"),
    })
}
