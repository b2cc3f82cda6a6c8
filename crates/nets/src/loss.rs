//! Losses returning the loss value and its gradient with respect to the network output.
//!
//! All are means (PyTorch `reduction="mean"`); sums are accumulated in f64. The `_into` forms write the
//! gradient into a caller-owned tensor (resized as needed) to avoid allocation in training loops.

use crate::{NetError, Tensor};

fn check_same(what: &str, pred: &Tensor, target: &Tensor) -> Result<(), NetError> {
    pred.validate()?;
    target.validate()?;
    if pred.shape != target.shape {
        return Err(NetError::ShapeMismatch {
            what: format!("{what}: target"),
            got: target.shape.clone(),
            expected: pred.shape.clone(),
        });
    }
    if pred.data.is_empty() {
        return Err(NetError::InvalidArgument(format!("{what}: empty prediction")));
    }
    Ok(())
}

/// Smooth-L1 (Huber, beta 1) of a difference: value and derivative.
#[inline]
fn smooth_l1(d: f64) -> (f64, f64) {
    if d.abs() < 1.0 { (0.5 * d * d, d) } else { (d.abs() - 0.5, d.signum()) }
}

/// Mean squared error over all elements: `mean((pred − target)²)`.
pub fn mse(pred: &Tensor, target: &Tensor) -> Result<(f32, Tensor), NetError> {
    let mut g = Tensor::default();
    let l = mse_into(pred, target, &mut g)?;
    Ok((l, g))
}

/// [`mse`] writing the gradient into `grad`.
pub fn mse_into(pred: &Tensor, target: &Tensor, grad: &mut Tensor) -> Result<f32, NetError> {
    check_same("mse", pred, target)?;
    grad.set_shape(&pred.shape);
    let n = pred.data.len();
    let scale = (2.0 / n as f64) as f32;
    // Eight f64 lanes keep the sum accurate and let the loop vectorise.
    let mut lanes = [0.0f64; 8];
    let mut chunks =
        grad.data.chunks_exact_mut(8).zip(pred.data.chunks_exact(8).zip(target.data.chunks_exact(8)));
    for (g, (p, t)) in &mut chunks {
        for k in 0..8 {
            let d = p[k] - t[k];
            lanes[k] += (d * d) as f64;
            g[k] = d * scale;
        }
    }
    let tail = n / 8 * 8;
    for i in tail..n {
        let d = pred.data[i] - target.data[i];
        lanes[0] += (d * d) as f64;
        grad.data[i] = d * scale;
    }
    Ok((lanes.iter().sum::<f64>() / n as f64) as f32)
}

/// Huber / smooth-L1 loss with beta 1 over all elements.
pub fn huber(pred: &Tensor, target: &Tensor) -> Result<(f32, Tensor), NetError> {
    let mut g = Tensor::default();
    let l = huber_into(pred, target, &mut g)?;
    Ok((l, g))
}

/// [`huber`] writing the gradient into `grad`.
pub fn huber_into(pred: &Tensor, target: &Tensor, grad: &mut Tensor) -> Result<f32, NetError> {
    check_same("huber", pred, target)?;
    grad.set_shape(&pred.shape);
    let n = pred.data.len();
    let inv_n = (1.0 / n as f64) as f32;
    let mut lanes = [0.0f64; 8];
    for (i, (g, (&p, &t))) in grad.data.iter_mut().zip(pred.data.iter().zip(&target.data)).enumerate() {
        let d = p - t;
        let (l, dl) = if d.abs() < 1.0 { (0.5 * d * d, d) } else { (d.abs() - 0.5, d.signum()) };
        lanes[i % 8] += l as f64;
        *g = dl * inv_n;
    }
    Ok((lanes.iter().sum::<f64>() / n as f64) as f32)
}

fn check_q(what: &str, q: &Tensor, actions: &[usize], targets: &[f32]) -> Result<(usize, usize), NetError> {
    q.validate()?;
    if q.shape.len() != 2 || q.shape[0] == 0 || q.shape[1] == 0 {
        return Err(NetError::InvalidArgument(format!(
            "{what}: q has shape {:?}, expected [batch, actions]",
            q.shape
        )));
    }
    let (b, a) = (q.shape[0], q.shape[1]);
    if actions.len() != b || targets.len() != b {
        return Err(NetError::InvalidArgument(format!(
            "{what}: batch {b}, but {} actions and {} targets",
            actions.len(),
            targets.len()
        )));
    }
    if let Some((i, &act)) = actions.iter().enumerate().find(|(_, a_)| **a_ >= a) {
        return Err(NetError::InvalidArgument(format!("{what}: actions[{i}] = {act}, expected < {a}")));
    }
    Ok((b, a))
}

fn q_loss_into(
    what: &str,
    q: &Tensor,
    actions: &[usize],
    targets: &[f32],
    grad: &mut Tensor,
    f: impl Fn(f64) -> (f64, f64),
) -> Result<f32, NetError> {
    let (b, a) = check_q(what, q, actions, targets)?;
    grad.set_shape(&q.shape);
    grad.data.fill(0.0);
    let mut sum = 0.0f64;
    for (i, (&act, &t)) in actions.iter().zip(targets).enumerate() {
        let (l, d) = f(q.data[i * a + act] as f64 - t as f64);
        sum += l;
        grad.data[i * a + act] = (d / b as f64) as f32;
    }
    Ok((sum / b as f64) as f32)
}

/// Q-learning MSE: `mean_i (Q[i, actions[i]] − targets[i])²`; only the taken actions get gradient.
/// `q` is `[batch, actions]`.
pub fn q_mse(q: &Tensor, actions: &[usize], targets: &[f32]) -> Result<(f32, Tensor), NetError> {
    let mut g = Tensor::default();
    let l = q_mse_into(q, actions, targets, &mut g)?;
    Ok((l, g))
}

/// [`q_mse`] writing the gradient into `grad`.
pub fn q_mse_into(
    q: &Tensor,
    actions: &[usize],
    targets: &[f32],
    grad: &mut Tensor,
) -> Result<f32, NetError> {
    q_loss_into("q_mse", q, actions, targets, grad, |d| (d * d, 2.0 * d))
}

/// Q-learning Huber (smooth L1, beta 1) on `Q[i, actions[i]] − targets[i]`, mean over the batch.
pub fn q_huber(q: &Tensor, actions: &[usize], targets: &[f32]) -> Result<(f32, Tensor), NetError> {
    let mut g = Tensor::default();
    let l = q_huber_into(q, actions, targets, &mut g)?;
    Ok((l, g))
}

/// [`q_huber`] writing the gradient into `grad`.
pub fn q_huber_into(
    q: &Tensor,
    actions: &[usize],
    targets: &[f32],
    grad: &mut Tensor,
) -> Result<f32, NetError> {
    q_loss_into("q_huber", q, actions, targets, grad, smooth_l1)
}
