//! Times one Adam step over the CartPole DQN parameter count; `QUIET=1` makes three quarters
//! of the gradient zero (inactive units), the case the quiet-run shortcut serves.
use nets::{Adam, AdamConfig, Optimizer};
use std::time::Instant;
fn main() {
    let n = 67_330;
    let mut p: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
    let quiet = std::env::var_os("QUIET").is_some();
    let g: Vec<f32> = (0..n)
        .map(|i| if quiet && (i / 256) % 4 != 0 { 0.0 } else { (i as f32 * 0.11).cos() * 1e-2 })
        .collect();
    let mut opt = Adam::new(AdamConfig { lr: 1e-3, ..AdamConfig::default() });
    let mut t = Vec::new();
    for _ in 0..3000 {
        let t0 = Instant::now();
        opt.step_slices(&mut p, &g).unwrap();
        t.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    t.sort_by(f64::total_cmp);
    println!("adam {n}: median {:.2} us, min {:.2} us", t[t.len() / 2], t[0]);
}
