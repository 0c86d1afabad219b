//! Reverse-mode differentiation: a topological walk from the output back to
//! the leaves, adding each op's input gradients into its parents'.

use std::collections::{HashMap, HashSet};

use crate::autograd::var::Var;
use crate::error::{Error, Result};
use crate::ops::elementwise::add;
use crate::tensor::Tensor;

/// Nodes that need a gradient, parents before children.
fn topological_order(root: &Var) -> Vec<Var> {
    let mut order = Vec::new();
    let mut seen = HashSet::new();
    // iterative post-order DFS: (node, children pushed yet?)
    let mut stack = vec![(root.clone(), false)];
    while let Some((var, expanded)) = stack.pop() {
        if expanded {
            order.push(var);
            continue;
        }
        if !var.requires_grad() || !seen.insert(var.0.id) {
            continue;
        }
        stack.push((var.clone(), true));
        for p in var.0.parents.iter().rev() {
            if p.requires_grad() && !seen.contains(&p.0.id) {
                stack.push((p.clone(), false));
            }
        }
    }
    order
}

fn sum_into(slot: &mut Option<Tensor>, g: Tensor) -> Result<()> {
    // Never in place: a gradient may be shared by several parents.
    *slot = Some(match slot.take() {
        Some(old) => add(&old, &g)?,
        None => g,
    });
    Ok(())
}

impl Var {
    /// Back-propagates from this one-element value (d self / d self = 1).
    pub fn backward(&self) -> Result<()> {
        if self.value().numel() != 1 {
            return Err(Error::Autograd(format!(
                "backward() needs a one-element value, got {:?}; use backward_with",
                self.shape()
            )));
        }
        let seed = Tensor::full(self.value().gpu(), self.shape(), 1.0)?;
        self.backward_with(seed)
    }

    /// Back-propagates `grad` (of this value's shape) through the graph.
    /// Intermediate gradients are released as soon as their op has consumed
    /// them; leaves that require a gradient accumulate theirs.
    pub fn backward_with(&self, grad: Tensor) -> Result<()> {
        if grad.shape() != self.shape() {
            return Err(Error::Autograd(format!(
                "gradient {:?} for a value of shape {:?}",
                grad.shape(),
                self.shape()
            )));
        }
        let mut pending: HashMap<u64, Tensor> = HashMap::from([(self.0.id, grad)]);
        for var in topological_order(self).iter().rev() {
            let Some(g) = pending.remove(&var.0.id) else {
                continue;
            };
            let node = &var.0;
            let Some(rule) = &node.rule else {
                sum_into(&mut node.grad.borrow_mut(), g)?;
                continue;
            };
            let grads = rule.backward(&g, &node.parents, &node.value)?;
            drop(g);
            for (parent, pg) in node.parents.iter().zip(grads) {
                let Some(pg) = pg else { continue };
                if !parent.requires_grad() {
                    continue;
                }
                if pg.shape() != parent.shape() {
                    return Err(Error::Autograd(format!(
                        "{} produced a gradient {:?} for an input {:?}",
                        rule.name(),
                        pg.shape(),
                        parent.shape()
                    )));
                }
                let mut slot = pending.remove(&parent.0.id);
                sum_into(&mut slot, pg)?;
                pending.insert(parent.0.id, slot.expect("just filled"));
            }
        }
        Ok(())
    }
}
