//! Finite-difference gradient checks for every layer type and every loss, on small random shapes.
//!
//! The scalar checked is `L = Σ r ⊙ net(x)` for a fixed random `r`, summed in f64; central
//! differences in f32 (step 1e-3 with kinks, 5e-3 for smooth nets) are compared with the analytic gradients at 2e-3 of the
//! gradient's scale (a wrong gradient is off by O(1)).

use nets::{LayerSpec, Mode, Sequential, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Step for layers with kinks (ReLU, max-pool), small so that no kink is crossed.
const EPS: f32 = 1e-3;
/// Step for smooth layers (tanh, LSTM): larger, to keep f32 rounding noise down.
const EPS_SMOOTH: f32 = 5e-3;
const TOL: f64 = 2e-3;

fn rand_tensor(rng: &mut ChaCha8Rng, shape: &[usize], scale: f32) -> Tensor {
    let n = shape.iter().product();
    Tensor::new(shape.to_vec(), (0..n).map(|_| rng.random_range(-scale..scale)).collect()).expect("shape")
}

fn objective(net: &mut Sequential, x: &Tensor, r: &Tensor, mode: Mode, seed: u64) -> f64 {
    net.reseed_dropout(seed);
    let y = net.forward_ref(x, mode).expect("forward");
    y.data.iter().zip(&r.data).map(|(&a, &b)| a as f64 * b as f64).sum()
}

fn check_close(what: &str, analytic: &[f32], numeric: &[f64]) {
    let scale = analytic.iter().fold(1e-3f64, |m, &a| m.max((a as f64).abs()));
    for (i, (&a, &n)) in analytic.iter().zip(numeric).enumerate() {
        let err = (a as f64 - n).abs();
        assert!(err <= TOL * scale, "{what}[{i}]: analytic {a}, numeric {n}, scale {scale}");
    }
}

/// Checks every parameter gradient and every input-gradient entry of `specs` on input shape `shape`.
fn gradcheck(specs: &[LayerSpec], shape: &[usize], mode: Mode, seed: u64) {
    gradcheck_scaled(specs, shape, mode, seed, 1.0, EPS)
}

fn gradcheck_smooth(specs: &[LayerSpec], shape: &[usize], mode: Mode, seed: u64) {
    gradcheck_scaled(specs, shape, mode, seed, 1.0, EPS_SMOOTH)
}

/// As [`gradcheck`] with every initial parameter multiplied by `param_scale` (deeper nets have
/// gradients too small for f32 central differences at PyTorch's default init).
fn gradcheck_scaled(specs: &[LayerSpec], shape: &[usize], mode: Mode, seed: u64, param_scale: f32, eps: f32) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut net = Sequential::new(specs, seed).expect("spec");
    net.params_mut().iter_mut().for_each(|p| *p *= param_scale);
    let x = rand_tensor(&mut rng, shape, 1.0);
    let out_shape = net.output_shape(shape).expect("shape");
    let r = rand_tensor(&mut rng, &out_shape, 1.0);
    net.reseed_dropout(seed);
    net.forward_ref(&x, mode).expect("forward");
    net.zero_grad();
    let gx = net.backward(&r).expect("backward");
    let analytic_p = net.grads().to_vec();
    let analytic_x = gx.data.clone();

    let mut num_p = vec![0.0f64; net.param_count()];
    for (i, np) in num_p.iter_mut().enumerate() {
        let orig = net.params()[i];
        net.params_mut()[i] = orig + eps;
        let lp = objective(&mut net, &x, &r, mode, seed);
        net.params_mut()[i] = orig - eps;
        let lm = objective(&mut net, &x, &r, mode, seed);
        net.params_mut()[i] = orig;
        *np = (lp - lm) / (2.0 * eps as f64);
    }
    let mut num_x = vec![0.0f64; x.data.len()];
    let mut xp = x.clone();
    for (i, nx) in num_x.iter_mut().enumerate() {
        let orig = x.data[i];
        xp.data[i] = orig + eps;
        let lp = objective(&mut net, &xp, &r, mode, seed);
        xp.data[i] = orig - eps;
        let lm = objective(&mut net, &xp, &r, mode, seed);
        xp.data[i] = orig;
        *nx = (lp - lm) / (2.0 * eps as f64);
    }
    for info in net.param_infos() {
        check_close(
            &format!("{} grad", info.name),
            &analytic_p[info.offset..info.offset + info.len],
            &num_p[info.offset..info.offset + info.len],
        );
    }
    check_close("input grad", &analytic_x, &num_x);
}

#[test]
fn linear() {
    gradcheck(&[LayerSpec::linear(4, 3)], &[5, 4], Mode::Train, 1);
    // leading dims beyond the batch
    gradcheck(&[LayerSpec::linear(3, 2)], &[2, 3, 3], Mode::Train, 2);
}

#[test]
fn relu_and_tanh() {
    gradcheck(&[LayerSpec::linear(4, 6), LayerSpec::Relu, LayerSpec::linear(6, 2)], &[5, 4], Mode::Train, 3);
    gradcheck_smooth(
        &[LayerSpec::linear(4, 6), LayerSpec::Tanh, LayerSpec::linear(6, 2)],
        &[5, 4],
        Mode::Train,
        4,
    );
}

#[test]
fn conv2d_flatten() {
    let specs = [
        LayerSpec::conv2d(2, 3, [3, 2], [2, 1], [1, 0]),
        LayerSpec::Tanh,
        LayerSpec::Flatten,
        LayerSpec::linear(3 * 4 * 4, 2),
    ];
    gradcheck_smooth(&specs, &[2, 2, 7, 5], Mode::Train, 5);
}

#[test]
fn maxpool2d() {
    let specs = [
        LayerSpec::conv2d(1, 2, [2, 2], [1, 1], [0, 0]),
        LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 2] },
        LayerSpec::Flatten,
        LayerSpec::linear(2 * 2 * 3, 2),
    ];
    gradcheck(&specs, &[2, 1, 6, 7], Mode::Train, 6);
    // overlapping windows
    gradcheck(&[LayerSpec::MaxPool2d { kernel: [3, 2], stride: [1, 2] }], &[1, 2, 5, 5], Mode::Train, 7);
}

#[test]
fn dropout_train_and_eval() {
    let specs = [LayerSpec::linear(4, 8), LayerSpec::Dropout { p: 0.4 }, LayerSpec::linear(8, 2)];
    gradcheck(&specs, &[6, 4], Mode::Train, 8);
    gradcheck(&specs, &[6, 4], Mode::Eval, 8);
}

#[test]
fn dueling() {
    gradcheck(
        &[LayerSpec::linear(3, 5), LayerSpec::Dueling { inputs: 5, actions: 4 }],
        &[3, 3],
        Mode::Train,
        9,
    );
}

#[test]
fn lstm_last_and_all_steps() {
    gradcheck_smooth(&[LayerSpec::LstmLast { input_size: 3, hidden_size: 4 }], &[2, 5, 3], Mode::Train, 10);
    gradcheck_smooth(
        &[LayerSpec::Lstm { input_size: 2, hidden_size: 3 }, LayerSpec::linear(3, 2)],
        &[3, 4, 2],
        Mode::Train,
        11,
    );
    // a single step
    gradcheck_smooth(&[LayerSpec::LstmLast { input_size: 2, hidden_size: 3 }], &[2, 1, 2], Mode::Train, 12);
}

type LossFn<'a> = &'a dyn Fn(&Tensor) -> Result<(f32, Tensor), nets::NetError>;

fn loss_fd(name: &str, pred: &Tensor, f: LossFn<'_>) {
    let (l0, g) = f(pred).expect("loss");
    assert!(l0.is_finite());
    let mut p = pred.clone();
    let mut num = vec![0.0f64; p.data.len()];
    for (i, n) in num.iter_mut().enumerate() {
        let orig = p.data[i];
        p.data[i] = orig + EPS;
        let lp = f(&p).expect("loss").0 as f64;
        p.data[i] = orig - EPS;
        let lm = f(&p).expect("loss").0 as f64;
        p.data[i] = orig;
        *n = (lp - lm) / (2.0 * EPS as f64);
    }
    check_close(name, &g.data, &num);
}

#[test]
fn losses() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    // values spread over both Huber branches
    let pred = rand_tensor(&mut rng, &[6, 3], 2.5);
    let target = rand_tensor(&mut rng, &[6, 3], 2.5);
    loss_fd("mse", &pred, &|p| nets::mse(p, &target));
    loss_fd("huber", &pred, &|p| nets::huber(p, &target));
    let actions = [0usize, 2, 1, 1, 0, 2];
    let tq: Vec<f32> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
    loss_fd("q_mse", &pred, &|p| nets::q_mse(p, &actions, &tq));
    loss_fd("q_huber", &pred, &|p| nets::q_huber(p, &actions, &tq));
    // untaken actions get no gradient
    let (_, g) = nets::q_mse(&pred, &actions, &tq).expect("loss");
    for (i, &a) in actions.iter().enumerate() {
        for j in 0..3 {
            if j != a {
                assert_eq!(g.data[i * 3 + j], 0.0);
            }
        }
    }
}

#[test]
fn composed_cnn_dueling() {
    let specs = [
        LayerSpec::conv2d(2, 3, [3, 3], [2, 2], [1, 1]),
        LayerSpec::Relu,
        LayerSpec::MaxPool2d { kernel: [2, 2], stride: [1, 1] },
        LayerSpec::Flatten,
        LayerSpec::linear(3 * 3 * 3, 4),
        LayerSpec::Relu,
        LayerSpec::Dueling { inputs: 4, actions: 3 },
    ];
    gradcheck_scaled(&specs, &[2, 2, 8, 8], Mode::Train, 14, 2.5, 2e-3);
}
