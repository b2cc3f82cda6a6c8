//! Writes safetensors weights plus an input/output pair for `tools/check_safetensors_torch.py`,
//! which loads them into the equivalent PyTorch modules and compares the outputs.
//!
//! Run: `cargo run -p nets --example export_check -- <out_dir>`; then
//! `python crates/nets/tools/check_safetensors_torch.py <out_dir>`.

use anyhow::Context;
use nets::{LayerSpec, Mode, Sequential, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = PathBuf::from(std::env::args().nth(1).context("usage: export_check <out_dir>")?);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let nets: Vec<(&str, Vec<LayerSpec>, Vec<usize>)> = vec![
        (
            "cnn_dueling",
            vec![
                LayerSpec::conv2d(2, 4, [5, 4], [2, 3], [1, 2]),
                LayerSpec::Relu,
                LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 1] },
                LayerSpec::conv2d(4, 3, [3, 3], [1, 1], [0, 0]),
                LayerSpec::Tanh,
                LayerSpec::Flatten,
                LayerSpec::Dropout { p: 0.3 },
                LayerSpec::linear(6, 7), // 3 channels × 1 × 2
                LayerSpec::Relu,
                LayerSpec::Dueling { inputs: 7, actions: 4 },
            ],
            vec![3, 2, 15, 12],
        ),
        (
            "lstm",
            vec![
                LayerSpec::Lstm { input_size: 3, hidden_size: 5 },
                LayerSpec::linear(5, 4),
                LayerSpec::Tanh,
                LayerSpec::LstmLast { input_size: 4, hidden_size: 6 },
                LayerSpec::linear(6, 2),
            ],
            vec![2, 7, 3],
        ),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (name, specs, shape) in nets {
        let mut net = Sequential::new(&specs, 3)?;
        let n = shape.iter().product();
        let x = Tensor::new(shape, (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect())?;
        let y = net.forward(&x, Mode::Eval)?;
        let path = dir.join(format!("{name}.safetensors"));
        net.save_safetensors(&path)?;
        let io = serde_json::json!({ "layers": specs, "input": x, "output": y });
        let json_path = dir.join(format!("{name}.json"));
        let tmp = dir.join(format!("{name}.json.tmp"));
        std::fs::write(&tmp, serde_json::to_vec(&io)?)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &json_path)?;
        println!("wrote {} and {}", path.display(), json_path.display());
    }
    Ok(())
}
