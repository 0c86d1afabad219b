//! Differentiable values: a tensor, the op that made it and its parents.

use std::cell::{Cell, Ref, RefCell};
use std::rc::Rc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::Result;
use crate::tensor::Tensor;

/// The derivative rule of one op: output gradient in, one gradient per parent
/// out (None where a parent needs none). Saved state lives in the implementor.
pub trait Backward {
    fn name(&self) -> &'static str;
    fn backward(
        &self,
        grad: &Tensor,
        parents: &[Var],
        output: &Tensor,
    ) -> Result<Vec<Option<Tensor>>>;
}

pub(crate) struct Node {
    pub(crate) id: u64,
    pub(crate) value: Tensor,
    pub(crate) rule: Option<Box<dyn Backward>>,
    pub(crate) parents: Vec<Var>,
    pub(crate) requires_grad: bool,
    /// Accumulated gradient of a leaf that requires one (a parameter).
    pub(crate) grad: RefCell<Option<Tensor>>,
}

/// A tensor in the autograd graph; cloning shares the node.
#[derive(Clone)]
pub struct Var(pub(crate) Rc<Node>);

thread_local! {
    static NO_GRAD_DEPTH: Cell<u32> = const { Cell::new(0) };
}

/// Runs `f` without recording the graph: ops save nothing for a backward pass.
pub fn no_grad<R>(f: impl FnOnce() -> R) -> R {
    struct Restore;
    impl Drop for Restore {
        fn drop(&mut self) {
            NO_GRAD_DEPTH.with(|d| d.set(d.get() - 1));
        }
    }
    NO_GRAD_DEPTH.with(|d| d.set(d.get() + 1));
    let _restore = Restore;
    f()
}

/// Whether ops are being recorded for a backward pass.
pub fn grad_enabled() -> bool {
    NO_GRAD_DEPTH.with(|d| d.get() == 0)
}

fn next_id() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl Var {
    fn leaf(value: Tensor, requires_grad: bool) -> Var {
        Var(Rc::new(Node {
            id: next_id(),
            value,
            rule: None,
            parents: Vec::new(),
            requires_grad,
            grad: RefCell::new(None),
        }))
    }

    /// A value no gradient is wanted for (inputs, targets).
    pub fn constant(value: Tensor) -> Var {
        Self::leaf(value, false)
    }

    /// A leaf whose gradient is kept after `backward` (a parameter).
    pub fn param(value: Tensor) -> Var {
        Self::leaf(value, true)
    }

    /// The result of an op. The rule and parents are kept only when a gradient
    /// can flow, so untracked paths and `no_grad` save nothing.
    pub fn from_op(value: Tensor, parents: Vec<Var>, rule: impl Backward + 'static) -> Var {
        let requires_grad = grad_enabled() && parents.iter().any(Var::requires_grad);
        if !requires_grad {
            return Self::constant(value);
        }
        Var(Rc::new(Node {
            id: next_id(),
            value,
            rule: Some(Box::new(rule)),
            parents,
            requires_grad,
            grad: RefCell::new(None),
        }))
    }

    pub fn value(&self) -> &Tensor {
        &self.0.value
    }

    pub fn shape(&self) -> &[usize] {
        self.0.value.shape()
    }

    pub fn requires_grad(&self) -> bool {
        self.0.requires_grad
    }

    /// The gradient accumulated by `backward` (leaves that require one).
    pub fn grad(&self) -> Ref<'_, Option<Tensor>> {
        self.0.grad.borrow()
    }

    /// Takes the accumulated gradient out, leaving none.
    pub fn take_grad(&self) -> Option<Tensor> {
        self.0.grad.borrow_mut().take()
    }

    /// Forgets the accumulated gradient.
    pub fn zero_grad(&self) {
        self.0.grad.replace(None);
    }

    /// The same value cut off from the graph.
    pub fn detach(&self) -> Var {
        Var::constant(self.0.value.clone())
    }

    /// Name of the op that made this value, if it is tracked.
    pub fn op_name(&self) -> Option<&'static str> {
        self.0.rule.as_ref().map(|r| r.name())
    }
}
