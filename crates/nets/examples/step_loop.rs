//! Runs many training steps (forward + MSE + backward + Adam) of one benchmark shape, for profilers
//! (`perf record`, `valgrind --tool=callgrind`): `cargo run --release -p nets --example step_loop -- lstm 2000`
//! (shapes: `mlp_small`, `mlp256`, `cnn` (the UAV study's DQN network, as perf's `cnn_uav_81x80`),
//! `simnav`, else the LSTM).

use nets::{Adam, AdamConfig, LayerSpec, Mode, Optimizer, Sequential, Tensor};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("lstm");
    let steps: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1000);
    let (specs, shape) = match which {
        "mlp_small" => (LayerSpec::mlp(&[3, 10, 3]), vec![32, 3]),
        "mlp256" => (LayerSpec::mlp(&[4, 256, 256, 2]), vec![64, 4]),
        "cnn" => (
            vec![
                LayerSpec::conv2d(1, 32, [8, 8], [4, 4], [2, 2]),
                LayerSpec::Relu,
                LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 2] },
                LayerSpec::conv2d(32, 64, [4, 4], [2, 2], [1, 1]),
                LayerSpec::Relu,
                LayerSpec::conv2d(64, 64, [3, 3], [1, 1], [1, 1]),
                LayerSpec::Relu,
                LayerSpec::Flatten,
                LayerSpec::linear(64 * 5 * 5, 512),
                LayerSpec::Relu,
                LayerSpec::linear(512, 9),
            ],
            vec![32, 1, 81, 80],
        ),
        "simnav" => (
            vec![
                LayerSpec::conv2d(4, 16, [8, 8], [4, 4], [0, 0]),
                LayerSpec::Relu,
                LayerSpec::conv2d(16, 32, [4, 4], [2, 2], [0, 0]),
                LayerSpec::Relu,
                LayerSpec::Flatten,
                LayerSpec::linear(32 * 9 * 9, 256),
                LayerSpec::Relu,
                LayerSpec::Dropout { p: 0.2 },
                LayerSpec::Dueling { inputs: 256, actions: 10 },
            ],
            vec![32, 4, 84, 84],
        ),
        _ => (
            vec![LayerSpec::LstmLast { input_size: 1, hidden_size: 24 }, LayerSpec::linear(24, 4)],
            vec![64, 8, 1],
        ),
    };
    let mut net = Sequential::new(&specs, 0)?;
    let n: usize = shape.iter().product();
    let x = Tensor::new(shape.clone(), (0..n).map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0).collect())?;
    let oshape = net.output_shape(&shape)?;
    let m: usize = oshape.iter().product();
    let target = Tensor::new(oshape, (0..m).map(|i| ((i * 104_729) % 200) as f32 / 100.0 - 1.0).collect())?;
    let mut opt = Adam::new(AdamConfig::default());
    let mut grad = Tensor::default();
    let mut loss = 0.0;
    // Median and minimum over windows of 10 steps: the minimum is the least disturbed by other jobs.
    let mut windows = Vec::new();
    let t0 = std::time::Instant::now();
    for _ in 0..steps.div_ceil(10) {
        let w0 = std::time::Instant::now();
        for _ in 0..10 {
            let y = net.forward_ref(&x, Mode::Train)?;
            loss = nets::mse_into(y, &target, &mut grad)?;
            net.backward_params_replace(&grad)?; // as perf's train step and the DQN's
            opt.step(&mut net)?;
        }
        windows.push(w0.elapsed().as_secs_f64() / 10.0 * 1e6);
    }
    let mean = t0.elapsed().as_secs_f64() / (windows.len() * 10) as f64 * 1e6;
    windows.sort_by(f64::total_cmp);
    // FNV-1a over the parameters' and gradients' bits: equal hashes show a change kept the bits.
    let hash = |v: &[f32]| {
        v.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, x| {
            (h ^ u64::from(x.to_bits())).wrapping_mul(0x100_0000_01b3)
        })
    };
    println!(
        "{which}: {} steps, µs/step min {:.2} median {:.2} mean {mean:.2}, final loss {loss}, params {:016x} grads {:016x}",
        windows.len() * 10,
        windows[0],
        windows[windows.len() / 2],
        hash(net.params()),
        hash(net.grads())
    );
    Ok(())
}
