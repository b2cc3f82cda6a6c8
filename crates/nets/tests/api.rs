//! Behaviour of the public API: dropout, target updates, parameter access, safetensors round trips
//! and refusals, optimiser checkpoints, gradient clipping, GEMM backends, error reporting.

use nets::gemm::{Backend, gemm_checked};
use nets::{
    Adam, AdamConfig, AnyOptimizer, LayerSpec, Mode, NetError, NetState, Optimizer, OptimizerConfig,
    RmsPropConfig, Sequential, SgdConfig, Tensor,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rand_tensor(seed: u64, shape: &[usize]) -> Tensor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = shape.iter().product();
    Tensor::new(shape.to_vec(), (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()).expect("shape")
}

fn dropout_net(seed: u64) -> Sequential {
    Sequential::new(&[LayerSpec::Dropout { p: 0.25 }], seed).expect("spec")
}

#[test]
fn dropout_is_identity_in_eval() {
    let x = rand_tensor(1, &[16, 32]);
    let mut net = dropout_net(3);
    let y = net.forward(&x, Mode::Eval).expect("forward");
    assert_eq!(y, x);
    let g = rand_tensor(2, &[16, 32]);
    assert_eq!(net.backward(&g).expect("backward"), g);
}

#[test]
fn dropout_is_seeded_in_train() {
    let x = Tensor::full(&[100, 100], 1.0);
    let a = dropout_net(3).forward(&x, Mode::Train).expect("forward");
    let b = dropout_net(3).forward(&x, Mode::Train).expect("forward");
    let c = dropout_net(4).forward(&x, Mode::Train).expect("forward");
    assert_eq!(a, b, "same seed, same mask");
    assert_ne!(a, c, "different seed, different mask");
    let kept = a.data.iter().filter(|&&v| v != 0.0).count();
    // 10 000 Bernoulli(0.75): mean 7500, sd 43
    assert!((7300..7700).contains(&kept), "kept {kept}");
    assert!(a.data.iter().all(|&v| v == 0.0 || (v - 1.0 / 0.75).abs() < 1e-6));
    // consecutive training passes draw new masks
    let mut net = dropout_net(3);
    let m1 = net.forward(&x, Mode::Train).expect("forward");
    let m2 = net.forward(&x, Mode::Train).expect("forward");
    assert_ne!(m1, m2);
    // the backward pass uses the forward's mask
    let g = net.backward(&Tensor::full(&[100, 100], 1.0)).expect("backward");
    assert_eq!(g, m2);
}

#[test]
fn parameter_names_follow_pytorch() {
    let specs = [
        LayerSpec::conv2d(4, 8, [3, 3], [1, 1], [0, 0]),
        LayerSpec::Relu,
        LayerSpec::Flatten,
        LayerSpec::Dueling { inputs: 8, actions: 3 },
        LayerSpec::LstmLast { input_size: 2, hidden_size: 5 },
    ];
    let net = Sequential::new(&specs, 0).expect("spec");
    let names: Vec<(&str, Vec<usize>)> =
        net.param_infos().iter().map(|i| (i.name.as_str(), i.shape.clone())).collect();
    assert_eq!(
        names,
        vec![
            ("0.weight", vec![8, 4, 3, 3]),
            ("0.bias", vec![8]),
            ("3.value.weight", vec![1, 8]),
            ("3.value.bias", vec![1]),
            ("3.advantage.weight", vec![3, 8]),
            ("3.advantage.bias", vec![3]),
            ("4.lstm.weight_ih_l0", vec![20, 2]),
            ("4.lstm.weight_hh_l0", vec![20, 5]),
            ("4.lstm.bias_ih_l0", vec![20]),
            ("4.lstm.bias_hh_l0", vec![20]),
        ]
    );
    assert_eq!(net.param_count(), 8 * 36 + 8 + 8 + 1 + 24 + 3 + 40 + 100 + 20 + 20);
}

#[test]
fn init_follows_pytorch_bounds() {
    let net = Sequential::new(&LayerSpec::mlp(&[100, 50]), 9).expect("spec");
    let w = net.param("0.weight").expect("weight");
    let bound = 0.1f32;
    assert!(w.data.iter().all(|v| v.abs() <= bound));
    let max = w.data.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(max > 0.99 * bound, "uniform over the whole range, max {max}");
    let mean = w.data.iter().sum::<f32>() / w.data.len() as f32;
    assert!(mean.abs() < 0.005, "mean {mean}");
    // deterministic per seed
    let again = Sequential::new(&LayerSpec::mlp(&[100, 50]), 9).expect("spec");
    assert_eq!(net.params(), again.params());
    let other = Sequential::new(&LayerSpec::mlp(&[100, 50]), 10).expect("spec");
    assert_ne!(net.params(), other.params());
}

#[test]
fn target_updates() {
    let specs = LayerSpec::mlp(&[4, 8, 2]);
    let online = Sequential::new(&specs, 1).expect("spec");
    let mut target = Sequential::new(&specs, 2).expect("spec");
    let before = target.params().to_vec();
    target.soft_update(&online, 0.1).expect("same layout");
    for ((t, b), o) in target.params().iter().zip(&before).zip(online.params()) {
        assert!((t - (0.1 * o + 0.9 * b)).abs() < 1e-7);
    }
    target.copy_from(&online).expect("same layout");
    assert_eq!(target.params(), online.params());
    let mut other = Sequential::new(&LayerSpec::mlp(&[4, 9, 2]), 1).expect("spec");
    assert!(matches!(other.copy_from(&online), Err(NetError::LayoutMismatch(_))));
    assert!(target.soft_update(&online, 1.5).is_err());
    // clones are independent
    let mut c = online.clone();
    c.params_mut()[0] += 1.0;
    assert_ne!(c.params()[0], online.params()[0]);
}

#[test]
fn safetensors_round_trip_and_refusals() {
    let dir = std::env::temp_dir().join(format!("nets-api-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let specs = [LayerSpec::linear(3, 4), LayerSpec::Tanh, LayerSpec::Dueling { inputs: 4, actions: 2 }];
    let net = Sequential::new(&specs, 5).expect("spec");
    let path = dir.join("w.safetensors");
    net.save_safetensors(&path).expect("save");
    let mut loaded = Sequential::new(&specs, 6).expect("spec");
    loaded.load_safetensors(&path).expect("load");
    assert_eq!(loaded.params(), net.params());
    // the file carries its layer spec: the network is rebuilt from the file alone
    let rebuilt = Sequential::from_safetensors(&path).expect("rebuild from the file");
    assert_eq!(rebuilt.specs(), &specs[..]);
    assert_eq!(rebuilt.params(), net.params());
    // a file without the spec says so, naming the file
    let bare = dir.join("bare.safetensors");
    let data: Vec<u8> = [1.0f32, 2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2], &data).expect("view");
    std::fs::write(&bare, safetensors::serialize([("0.bias", view)], None).expect("serialise"))
        .expect("write");
    let err = Sequential::from_safetensors(&bare).expect_err("no spec").to_string();
    assert!(err.contains("bare.safetensors") && err.contains("layers"), "{err}");

    // a different shape is refused, naming the tensor and both shapes
    let mut wrong = Sequential::new(
        &[LayerSpec::linear(3, 5), LayerSpec::Tanh, LayerSpec::Dueling { inputs: 5, actions: 2 }],
        0,
    )
    .expect("spec");
    let before = wrong.params().to_vec();
    let err = wrong.load_safetensors(&path).expect_err("shape mismatch");
    let msg = err.to_string();
    assert!(msg.contains("0.weight") && msg.contains("[5, 3]") && msg.contains("[4, 3]"), "{msg}");
    assert_eq!(wrong.params(), &before[..], "nothing changed on error");
    // missing and extra names are refused
    let mut bigger = Sequential::new(
        &[
            LayerSpec::linear(3, 4),
            LayerSpec::Tanh,
            LayerSpec::Dueling { inputs: 4, actions: 2 },
            LayerSpec::linear(2, 2),
        ],
        0,
    )
    .expect("spec");
    assert!(
        matches!(bigger.load_safetensors(&path), Err(NetError::Format { path: p, msg }) if msg.contains("tensor '3.weight'") && msg.contains("missing") && p == path.display().to_string())
    );
    let mut smaller = Sequential::new(&[LayerSpec::linear(3, 4)], 0).expect("spec");
    assert!(
        matches!(smaller.load_safetensors(&path), Err(NetError::Format { msg, .. }) if msg.contains("is not a parameter"))
    );
    // garbage and missing files
    assert!(matches!(loaded.load_safetensors_bytes(b"not a file", "junk"), Err(NetError::Format { .. })));
    assert!(matches!(loaded.load_safetensors(&dir.join("none.safetensors")), Err(NetError::Io { .. })));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn net_state_serde_round_trip() {
    let net = Sequential::new(&LayerSpec::mlp(&[2, 3, 1]), 4).expect("spec");
    let json = serde_json::to_string(&net.state()).expect("serialise");
    let state: NetState = serde_json::from_str(&json).expect("parse");
    let back = Sequential::from_state(&state, 0).expect("rebuild");
    assert_eq!(back.params(), net.params());
    assert_eq!(back.specs(), net.specs());
}

fn train_steps(net: &mut Sequential, opt: &mut AnyOptimizer, steps: usize, seed: u64) {
    for s in 0..steps {
        let x = rand_tensor(seed + s as u64, &[8, 3]);
        let y = net.forward_ref(&x, Mode::Train).expect("forward").clone();
        let t: Vec<f32> = y.data.iter().map(|v| v * 0.5 + 0.1).collect();
        let (_, g) = nets::mse(&y, &Tensor::new(y.shape.clone(), t).expect("shape")).expect("loss");
        net.zero_grad();
        net.backward_params(&g).expect("backward");
        opt.step(net).expect("step");
    }
}

#[test]
fn optimiser_checkpoint_resumes_exactly() {
    let configs = [
        OptimizerConfig::Adam(AdamConfig { lr: 0.01, weight_decay: 1e-4, ..AdamConfig::default() }),
        OptimizerConfig::RmsProp(RmsPropConfig { momentum: 0.5, centered: true, ..RmsPropConfig::default() }),
        OptimizerConfig::Sgd(SgdConfig { lr: 0.05, momentum: 0.9, nesterov: true, ..SgdConfig::default() }),
    ];
    for config in configs {
        let specs = LayerSpec::mlp(&[3, 6, 2]);
        let mut a = Sequential::new(&specs, 1).expect("spec");
        let mut oa = AnyOptimizer::new(&config);
        train_steps(&mut a, &mut oa, 5, 100);
        // checkpoint
        let net_json = serde_json::to_string(&a.state()).expect("net");
        let opt_json = serde_json::to_string(&oa).expect("opt");
        train_steps(&mut a, &mut oa, 5, 200);
        // resume
        let mut b = Sequential::from_state(&serde_json::from_str(&net_json).expect("net"), 1).expect("net");
        let mut ob: AnyOptimizer = serde_json::from_str(&opt_json).expect("opt");
        train_steps(&mut b, &mut ob, 5, 200);
        assert_eq!(a.params(), b.params(), "{config:?}");
    }
    // state of a different length is refused
    let mut adam = Adam::new(AdamConfig::default());
    adam.step_slices(&mut [1.0, 2.0], &[0.1, 0.1]).expect("step");
    assert!(adam.step_slices(&mut [1.0, 2.0, 3.0], &[0.1, 0.1, 0.1]).is_err());
}

#[test]
fn optimizer_config_from_json() {
    let c: OptimizerConfig = serde_json::from_str(r#"{"type": "rmsprop", "lr": 0.01}"#).expect("parse");
    assert_eq!(c, OptimizerConfig::RmsProp(RmsPropConfig { lr: 0.01, ..RmsPropConfig::default() }));
    let c: OptimizerConfig = serde_json::from_str(r#"{"type": "adam"}"#).expect("parse");
    assert_eq!(c, OptimizerConfig::Adam(AdamConfig::default()));
}

#[test]
fn clip_grad_norm_scales_to_max() {
    let mut net = Sequential::new(&LayerSpec::mlp(&[2, 2]), 0).expect("spec");
    net.grads_mut().copy_from_slice(&[3.0, 0.0, 0.0, 4.0, 0.0, 0.0]);
    let n = nets::clip_grad_norm(&mut net, 1.0);
    assert!((n - 5.0).abs() < 1e-6);
    let after: f32 = net.grads().iter().map(|g| g * g).sum::<f32>().sqrt();
    assert!((after - 1.0).abs() < 1e-5, "{after}");
    // below the limit: unchanged
    let n = nets::clip_grad_norm(&mut net, 10.0);
    assert!((n - after).abs() < 1e-6);
    assert!((net.grads()[0] - 0.6).abs() < 1e-5);
}

#[test]
fn gemm_backends_agree() {
    for &(m, n, k) in &[(1, 1, 1), (5, 17, 3), (33, 16, 7), (4, 40, 65), (70, 65, 66)] {
        for ta in [false, true] {
            for tb in [false, true] {
                let a = rand_tensor(1, &[m * k]).data;
                let b = rand_tensor(2, &[k * n]).data;
                let c0 = rand_tensor(3, &[m * n]).data;
                // f64 reference
                let mut want = vec![0.0f64; m * n];
                for i in 0..m {
                    for j in 0..n {
                        let mut s = c0[i * n + j] as f64;
                        for p in 0..k {
                            let av = if ta { a[p * m + i] } else { a[i * k + p] };
                            let bv = if tb { b[j * k + p] } else { b[p * n + j] };
                            s += av as f64 * bv as f64;
                        }
                        want[i * n + j] = s;
                    }
                }
                for backend in [Backend::Loops, Backend::Faer, Backend::Auto] {
                    let mut c = c0.clone();
                    gemm_checked(backend, m, n, k, &a, ta, &b, tb, &mut c, true).expect("sizes");
                    for (x, y) in c.iter().zip(&want) {
                        assert!(
                            (*x as f64 - y).abs() < 1e-5 * (k as f64).sqrt() * 4.0,
                            "{backend:?} {m}x{n}x{k} {ta} {tb}"
                        );
                    }
                    let mut c = c0.clone();
                    gemm_checked(backend, m, n, k, &a, ta, &b, tb, &mut c, false).expect("sizes");
                    for (i, x) in c.iter().enumerate() {
                        let y = want[i] - c0[i] as f64;
                        assert!((*x as f64 - y).abs() < 2e-5 * (k as f64).sqrt() * 4.0);
                    }
                }
            }
        }
    }
    assert!(
        gemm_checked(Backend::Auto, 2, 2, 2, &[0.0; 3], false, &[0.0; 4], false, &mut [0.0; 4], false)
            .is_err()
    );
}

#[test]
fn errors_name_the_problem() {
    let mut net = Sequential::new(&LayerSpec::mlp(&[3, 4, 2]), 0).expect("spec");
    let err = net.forward(&Tensor::zeros(&[2, 5]), Mode::Eval).expect_err("bad input");
    assert!(err.to_string().contains("layer 0 (linear)"), "{err}");
    assert!(matches!(net.backward(&Tensor::zeros(&[2, 2])), Err(NetError::NoForward)));
    net.forward(&Tensor::zeros(&[2, 3]), Mode::Eval).expect("forward");
    assert!(matches!(net.backward(&Tensor::zeros(&[2, 3])), Err(NetError::ShapeMismatch { .. })));
    let bad = Tensor { shape: vec![2, 3], data: vec![0.0; 5] };
    assert!(matches!(net.forward(&bad, Mode::Eval), Err(NetError::DataLength { .. })));
    assert!(Sequential::new(&[LayerSpec::Dropout { p: 1.0 }], 0).is_err());
    assert!(Sequential::new(&[LayerSpec::linear(0, 3)], 0).is_err());
    assert!(nets::q_mse(&Tensor::zeros(&[2, 3]), &[0, 3], &[0.0, 0.0]).is_err());
    let spec: Result<Vec<LayerSpec>, _> = serde_json::from_str(r#"[{"type": "linear", "in": 3}]"#);
    assert!(spec.is_err());
    let spec: Vec<LayerSpec> = serde_json::from_str(
        r#"[{"type": "conv2d", "in_channels": 1, "out_channels": 2, "kernel": [3, 3]}]"#,
    )
    .expect("stride and padding default");
    assert_eq!(spec[0], LayerSpec::conv2d(1, 2, [3, 3], [1, 1], [0, 0]));
    assert_eq!(net.output_shape(&[7, 3]).expect("shape"), vec![7, 2]);
}

/// `backward_params_replace` gives the bits of `zero_grad` + `backward_params`, for every layer kind
/// (Linear stores its gradients; the others are zeroed first), with stale gradients left from an
/// earlier batch.
#[test]
fn backward_replace_equals_zero_then_accumulate() {
    let nets: Vec<(Vec<LayerSpec>, Vec<usize>)> = vec![
        (LayerSpec::mlp(&[4, 256, 256, 2]), vec![64, 4]),
        (
            vec![
                LayerSpec::conv2d(2, 3, [3, 3], [1, 1], [1, 1]),
                LayerSpec::Relu,
                LayerSpec::Flatten,
                LayerSpec::Dropout { p: 0.25 },
                LayerSpec::Dueling { inputs: 3 * 5 * 5, actions: 3 },
            ],
            vec![7, 2, 5, 5],
        ),
        (
            vec![
                LayerSpec::LstmLast { input_size: 3, hidden_size: 6 },
                LayerSpec::Tanh,
                LayerSpec::linear(6, 2),
            ],
            vec![5, 4, 3],
        ),
    ];
    for (k, (specs, shape)) in nets.into_iter().enumerate() {
        let mut a = Sequential::new(&specs, 3).expect("spec");
        let mut b = Sequential::new(&specs, 3).expect("spec");
        for (step, seed) in [(0u64, 10u64), (1, 11)] {
            let x = rand_tensor(seed, &shape);
            let ya = a.forward(&x, Mode::Train).expect("forward");
            let yb = b.forward(&x, Mode::Train).expect("forward");
            assert_eq!(ya.data, yb.data);
            let gy = rand_tensor(seed + 100, &ya.shape);
            a.zero_grad();
            a.backward_params(&gy).expect("backward");
            b.backward_params_replace(&gy).expect("backward");
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(a.grads()), bits(b.grads()), "net {k} step {step}");
            assert!(a.grads().iter().any(|&g| g != 0.0), "net {k}: gradients are not all zero");
        }
    }
}
