//! Matrix multiply with optional transposes and bias (the linear layer), and a
//! batched 2-D transpose.

use crate::error::{shape_err, Result};
use crate::ops::matmul_subgroup;
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    m: u32,
    n: u32,
    k: u32,
    // matmul: bias present; transpose: batch count
    extra: u32,
}

const BLOCK: usize = 4;
const WORKGROUP: usize = 64;

fn matrix_dims(op: &'static str, t: &Tensor) -> Result<(usize, usize)> {
    t.expect_dtype(op, DType::F32)?;
    match t.shape() {
        [r, c] => Ok((*r, *c)),
        s => shape_err(op, format!("expected a matrix, got {s:?}")),
    }
}

/// [..., m, n] -> [..., n, m] over the last two dims.
pub fn transpose(x: &Tensor) -> Result<Tensor> {
    let op = "transpose";
    let s = x.shape();
    if s.len() < 2 {
        return shape_err(op, format!("needs at least 2 dims, got {s:?}"));
    }
    let (m, n) = (s[s.len() - 2], s[s.len() - 1]);
    let batch = x.numel() / (m * n);
    let mut shape = s.to_vec();
    shape.swap(s.len() - 2, s.len() - 1);
    let out = Tensor::empty(x.gpu(), op, &shape, DType::F32)?;
    let params = Params {
        m: dim(op, m)?,
        n: dim(op, n)?,
        k: 0,
        extra: dim(op, batch)?,
    };
    launch(
        x.gpu(),
        &shaders::MATMUL,
        op,
        &params,
        &[x, x, x, &out],
        per_element(x.gpu(), x.numel())?,
    )?;
    Ok(out)
}

/// op(a) op(b) + bias, where op transposes when asked; a, b are matrices.
pub fn matmul(
    a: &Tensor,
    b: &Tensor,
    transpose_a: bool,
    transpose_b: bool,
    bias: Option<&Tensor>,
) -> Result<Tensor> {
    let op = "matmul";
    let (ar, ac) = matrix_dims(op, a)?;
    let (br, bc) = matrix_dims(op, b)?;
    let (m, k) = if transpose_a { (ac, ar) } else { (ar, ac) };
    let (kb, n) = if transpose_b { (bc, br) } else { (br, bc) };
    if k != kb {
        return shape_err(
            op,
            format!(
                "{:?}{} x {:?}{}: inner dims {k} and {kb} differ",
                a.shape(),
                if transpose_a { "^T" } else { "" },
                b.shape(),
                if transpose_b { "^T" } else { "" }
            ),
        );
    }
    if let Some(bias) = bias {
        if bias.shape() != [n] {
            return shape_err(op, format!("bias {:?} should be [{n}]", bias.shape()));
        }
    }
    if a.gpu().subgroup8() {
        return matmul_subgroup::matmul(a, b, [transpose_a, transpose_b], [m, k, n], bias);
    }
    let a = if transpose_a {
        transpose(a)?
    } else {
        a.clone()
    };
    let b = if transpose_b {
        transpose(b)?
    } else {
        b.clone()
    };
    let gpu = a.gpu();
    gpu.count_flops(2 * (m * n * k) as u64);
    let out = Tensor::empty(gpu, op, &[m, n], DType::F32)?;
    let params = Params {
        m: dim(op, m)?,
        n: dim(op, n)?,
        k: dim(op, k)?,
        extra: bias.is_some() as u32,
    };
    let blocks = m.div_ceil(BLOCK) * n.div_ceil(BLOCK);
    let groups = gpu.grid(blocks.div_ceil(WORKGROUP) as u64, 1)?;
    launch(
        gpu,
        &shaders::MATMUL,
        op,
        &params,
        &[&a, &b, bias.unwrap_or(&b), &out],
        groups,
    )?;
    Ok(out)
}
