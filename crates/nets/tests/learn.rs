//! Networks learn: XOR with each optimiser, a small regression, and a CNN and an LSTM fitting
//! simple targets, each to a low loss within a fixed number of steps.

use nets::{
    AdamConfig, AnyOptimizer, LayerSpec, Mode, Optimizer, OptimizerConfig, RmsPropConfig, Sequential,
    SgdConfig, Tensor,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fit(specs: &[LayerSpec], config: &OptimizerConfig, x: &Tensor, y: &Tensor, steps: usize) -> (f32, f32) {
    let mut net = Sequential::new(specs, 42).expect("spec");
    let mut opt = AnyOptimizer::new(config);
    let mut grad = Tensor::default();
    let mut first = f32::NAN;
    let mut last = f32::NAN;
    for s in 0..steps {
        let out = net.forward_ref(x, Mode::Train).expect("forward");
        last = nets::mse_into(out, y, &mut grad).expect("loss");
        if s == 0 {
            first = last;
        }
        net.zero_grad();
        net.backward_params(&grad).expect("backward");
        opt.step(&mut net).expect("step");
    }
    (first, last)
}

fn xor() -> (Tensor, Tensor) {
    let x = Tensor::new(vec![4, 2], vec![0., 0., 0., 1., 1., 0., 1., 1.]).expect("shape");
    let y = Tensor::new(vec![4, 1], vec![0., 1., 1., 0.]).expect("shape");
    (x, y)
}

#[test]
fn xor_with_each_optimiser() {
    let (x, y) = xor();
    let specs = [LayerSpec::linear(2, 8), LayerSpec::Tanh, LayerSpec::linear(8, 1)];
    let configs = [
        OptimizerConfig::Adam(AdamConfig { lr: 0.03, ..AdamConfig::default() }),
        OptimizerConfig::RmsProp(RmsPropConfig { lr: 0.01, ..RmsPropConfig::default() }),
        OptimizerConfig::Sgd(SgdConfig { lr: 0.1, momentum: 0.9, ..SgdConfig::default() }),
    ];
    for c in &configs {
        let (first, last) = fit(&specs, c, &x, &y, 600);
        assert!(last < 1e-3, "{c:?}: loss {first} -> {last}");
    }
}

#[test]
fn regression_with_dropout_and_relu() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 64;
    let xs: Vec<f32> = (0..n * 5).map(|_| rng.random_range(-1.0..1.0)).collect();
    let ys: Vec<f32> =
        xs.chunks(5).flat_map(|r| [r[0] - 2.0 * r[1] + 0.5 * r[2] * r[3], r[4].abs()]).collect();
    let x = Tensor::new(vec![n, 5], xs).expect("shape");
    let y = Tensor::new(vec![n, 2], ys).expect("shape");
    let specs =
        [LayerSpec::linear(5, 64), LayerSpec::Relu, LayerSpec::Dropout { p: 0.1 }, LayerSpec::linear(64, 2)];
    let (first, last) =
        fit(&specs, &OptimizerConfig::Adam(AdamConfig { lr: 0.01, ..AdamConfig::default() }), &x, &y, 400);
    assert!(last < 0.05 * first, "loss {first} -> {last}");
}

#[test]
fn cnn_and_lstm_fit() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    // CNN: predict the mean brightness of the left and right halves of 12x12 images
    let n = 16;
    let xs: Vec<f32> = (0..n * 144).map(|_| rng.random_range(0.0..1.0)).collect();
    let ys: Vec<f32> = xs
        .chunks(144)
        .flat_map(|im| {
            let l: f32 = (0..144).filter(|i| i % 12 < 6).map(|i| im[i]).sum::<f32>() / 72.0;
            let r: f32 = (0..144).filter(|i| i % 12 >= 6).map(|i| im[i]).sum::<f32>() / 72.0;
            [l * 4.0 - 2.0, r * 4.0 - 2.0]
        })
        .collect();
    let x = Tensor::new(vec![n, 1, 12, 12], xs).expect("shape");
    let y = Tensor::new(vec![n, 2], ys).expect("shape");
    let specs = [
        LayerSpec::conv2d(1, 4, [4, 4], [2, 2], [1, 1]),
        LayerSpec::Relu,
        LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 2] },
        LayerSpec::Flatten,
        LayerSpec::linear(36, 16),
        LayerSpec::Relu,
        LayerSpec::linear(16, 2),
    ];
    let (first, last) =
        fit(&specs, &OptimizerConfig::Adam(AdamConfig { lr: 0.01, ..AdamConfig::default() }), &x, &y, 300);
    assert!(last < 0.05 * first, "cnn loss {first} -> {last}");

    // LSTM: output the sum and the last element of a sequence
    let (b, t) = (16, 6);
    let xs: Vec<f32> = (0..b * t).map(|_| rng.random_range(-0.5..0.5)).collect();
    let ys: Vec<f32> = xs.chunks(t).flat_map(|s| [s.iter().sum::<f32>(), s[t - 1]]).collect();
    let x = Tensor::new(vec![b, t, 1], xs).expect("shape");
    let y = Tensor::new(vec![b, 2], ys).expect("shape");
    let specs = [LayerSpec::LstmLast { input_size: 1, hidden_size: 12 }, LayerSpec::linear(12, 2)];
    let (first, last) =
        fit(&specs, &OptimizerConfig::Adam(AdamConfig { lr: 0.02, ..AdamConfig::default() }), &x, &y, 400);
    assert!(last < 0.05 * first, "lstm loss {first} -> {last}");
}
