//! Times forward + backward of the RL-Zoo CartPole DQN net (4→256→256→2, batch 64) with a share of
//! hidden units switched off as in a trained net (layer 1: 25 %, layer 2: 73 %); run with and
//! without `NETS_NO_SKIP=1` to compare.
use nets::{LayerSpec, Mode, Sequential, Tensor};
use std::time::Instant;
fn main() {
    let mut net = Sequential::new(&LayerSpec::mlp(&[4, 256, 256, 2]), 7).expect("spec");
    let mut params = net.params().to_vec();
    for info in net.param_infos().to_vec() {
        let dead: Box<dyn Fn(usize) -> bool> = match info.name.as_str() {
            "0.bias" => Box::new(|u| u % 4 == 1),
            "2.bias" => Box::new(|u| u % 4 != 0 && u % 16 != 1),
            _ => continue,
        };
        for u in 0..info.len {
            if dead(u) {
                params[info.offset + u] = -50.0;
            }
        }
    }
    net.params_mut().copy_from_slice(&params);
    let x = Tensor::new(vec![64, 4], (0..256).map(|v| ((v * 37 % 101) as f32 / 50.0) - 1.0).collect())
        .expect("x");
    let x256 = Tensor::new(vec![256, 4], (0..1024).map(|v| ((v * 37 % 101) as f32 / 50.0) - 1.0).collect())
        .expect("x");
    let gy = Tensor::new(vec![64, 2], (0..128).map(|v| ((v * 53 % 97) as f32 / 48.0) - 1.0).collect())
        .expect("gy");
    let (mut tf, mut tb, mut tt) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..3000 {
        let t = Instant::now();
        std::hint::black_box(net.forward_ref(&x, Mode::Train).expect("f").data()[0]);
        tf.push(t.elapsed().as_secs_f64() * 1e6);
        let t = Instant::now();
        net.backward_params_replace(&gy).expect("b");
        tb.push(t.elapsed().as_secs_f64() * 1e6);
        let t = Instant::now();
        std::hint::black_box(net.forward_ref(&x256, Mode::Eval).expect("f").data()[0]);
        tt.push(t.elapsed().as_secs_f64() * 1e6 / 4.0);
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "forward64 {:.1} us, backward {:.1} us, forward256 per 64 rows {:.1} us",
        med(tf),
        med(tb),
        med(tt)
    );
}
