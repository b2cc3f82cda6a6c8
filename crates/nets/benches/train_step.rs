//! Criterion benchmark: one training step (forward + MSE loss + backward + Adam) per batch for the
//! five benchmark network shapes (`bench::perf::work::NetShape`), and the GEMM backends (plain loops vs faer) by size.
//!
//! Peer: `crates/nets/tools/torch_train_step.py` times the same five steps with PyTorch on one CPU
//! thread. Run: `cargo bench -p nets --bench train_step`. With `NETS_BENCH_CPU=1` the measurement is
//! the thread's CPU time (Linux `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`) instead of wall time, which is what
//! the peer script's `--cpu` reports: robust on a machine shared with other jobs.
//!
//! Measured 2026-12-13 06:07 (load average ~1.5-4, thread CPU time, medians, torch 2.15 CPU one
//! thread): 3→10→3 1.82 µs; 5→128→3 dropout 27.4 µs; 4→256→256→2 353 µs; UAV CNN 12.9 ms;
//! LSTM 1→24→4 ×8 228 µs. After the feature-major LSTM and the AVX-512 kernels, 07:27-07:29 in one
//! sitting (load average 3.7-4.9; old binary run between the new ones), new vs old: 1.49 / 1.48 µs vs
//! 1.43 µs; 20.1 / 21.6 µs vs 24.8 µs; 284 / 314 µs vs 298 µs; 9.19 / 9.11 ms vs 7.97 ms (that build
//! ran the CNN's 576→512 backward unpacked; back on faer, `step_loop cnn` min 7.10 ms vs 7.23 ms old); LSTM 122.5 / 112.1 µs vs 209.6 µs. Torch (wall, same sitting):
//! 0.30-0.56 ms, 0.44-0.81 ms, 1.27-1.96 ms, 16.1-20.9 ms, 1.31-1.33 ms.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{BenchmarkId, Criterion, Throughput};
use nets::gemm::{Backend, gemm_checked};
use nets::{Adam, AdamConfig, LayerSpec, Mode, Optimizer, Sequential, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn rand_tensor(rng: &mut ChaCha8Rng, shape: &[usize]) -> Tensor {
    let n = shape.iter().product();
    Tensor::new(shape.to_vec(), (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()).expect("shape")
}

/// The five benchmark cases: name, layers, input shape. Mirrored in `tools/torch_train_step.py`.
fn cases() -> Vec<(&'static str, Vec<LayerSpec>, Vec<usize>)> {
    vec![
        ("mlp_3_10_3_b32", LayerSpec::mlp(&[3, 10, 3]), vec![32, 3]),
        (
            "mlp_5_128_3_dropout_b64",
            vec![
                LayerSpec::linear(5, 128),
                LayerSpec::Relu,
                LayerSpec::Dropout { p: 0.2 },
                LayerSpec::linear(128, 3),
            ],
            vec![64, 5],
        ),
        ("mlp_4_256_256_2_b64", LayerSpec::mlp(&[4, 256, 256, 2]), vec![64, 4]),
        (
            "uav_cnn_b32",
            vec![
                LayerSpec::conv2d(1, 32, [8, 8], [4, 4], [0, 0]),
                LayerSpec::Relu,
                LayerSpec::MaxPool2d { kernel: [2, 2], stride: [2, 2] },
                LayerSpec::conv2d(32, 64, [4, 4], [2, 2], [0, 0]),
                LayerSpec::Relu,
                LayerSpec::conv2d(64, 64, [3, 3], [1, 1], [1, 1]),
                LayerSpec::Relu,
                LayerSpec::Flatten,
                LayerSpec::linear(64 * 3 * 3, 512),
                LayerSpec::Relu,
                LayerSpec::linear(512, 9),
            ],
            vec![32, 1, 81, 80],
        ),
        (
            "lstm_1_24_4_t8_b64",
            vec![LayerSpec::LstmLast { input_size: 1, hidden_size: 24 }, LayerSpec::linear(24, 4)],
            vec![64, 8, 1],
        ),
    ]
}

fn train_step<M: Measurement>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("train_step");
    for (name, specs, shape) in cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut net = Sequential::new(&specs, 0).expect("spec");
        let x = rand_tensor(&mut rng, &shape);
        let target = rand_tensor(&mut rng, &net.output_shape(&shape).expect("shape"));
        let mut opt = Adam::new(AdamConfig::default());
        let mut grad = Tensor::default();
        group.bench_function(name, |b| {
            b.iter(|| {
                let y = net.forward_ref(black_box(&x), Mode::Train).expect("forward");
                let loss = nets::mse_into(y, &target, &mut grad).expect("loss");
                net.zero_grad();
                net.backward_params(&grad).expect("backward");
                opt.step(&mut net).expect("step");
                black_box(loss)
            })
        });
    }
    group.finish();
}

fn gemm<M: Measurement>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("gemm");
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // (m, n, k, tb): the products of the benchmark nets plus a size sweep
    let sizes = [
        (32, 10, 3, true),
        (64, 128, 5, true),
        (64, 96, 24, true),
        (16, 16, 16, false),
        (32, 32, 32, false),
        (48, 48, 48, false),
        (64, 64, 64, false),
        (64, 256, 256, true),
        (64, 256, 256, false),
        (96, 24, 512, true),
        (96, 64, 24, false),
        (24, 64, 96, false),
        (256, 256, 64, false),
        (96, 96, 96, false),
        (128, 128, 128, false),
    ];
    for &(m, n, k, tb) in &sizes {
        let a = rand_tensor(&mut rng, &[m * k]).data;
        let bm = rand_tensor(&mut rng, &[k * n]).data;
        let mut out = vec![0.0f32; m * n];
        for backend in [Backend::Faer, Backend::Broadcast, Backend::DotNt, Backend::Packed] {
            let id = BenchmarkId::new(
                format!("{backend:?}"),
                format!("{m}x{n}x{k}{}", if tb { "_nt" } else { "" }),
            );
            group.bench_function(id, |b| {
                b.iter(|| {
                    gemm_checked(backend, m, n, k, black_box(&a), false, &bm, tb, &mut out, false)
                        .expect("sizes");
                    black_box(out[0])
                })
            });
        }
    }
    group.finish();
}

#[cfg(target_os = "linux")]
mod cpu_clock {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;

    /// CPU time of the calling thread in nanoseconds (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`).
    pub fn thread_cpu_ns() -> u64 {
        let mut ts = Timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `ts` is a valid, writable timespec (64-bit Linux layout); the call only writes it.
        let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc != 0 { 0 } else { ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64 }
    }
}

#[cfg(not(target_os = "linux"))]
mod cpu_clock {
    pub fn thread_cpu_ns() -> u64 {
        0
    }
}

use cpu_clock::thread_cpu_ns;

/// Criterion measurement: CPU time of the benchmarking thread.
struct ThreadCpu;

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (f, unit) = if ns < 1e3 {
            (1.0, "ns")
        } else if ns < 1e6 {
            (1e-3, "µs")
        } else if ns < 1e9 {
            (1e-6, "ms")
        } else {
            (1e-9, "s")
        };
        values.iter_mut().for_each(|v| *v *= f);
        unit
    }

    fn scale_throughputs(&self, _typical: f64, _t: &Throughput, _values: &mut [f64]) -> &'static str {
        "(n/a)"
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for ThreadCpu {
    type Intermediate = u64;
    type Value = u64;

    fn start(&self) -> u64 {
        thread_cpu_ns()
    }

    fn end(&self, i: u64) -> u64 {
        thread_cpu_ns().saturating_sub(i)
    }

    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }

    fn zero(&self) -> u64 {
        0
    }

    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

fn main() {
    if std::env::var_os("NETS_BENCH_CPU").is_some() && thread_cpu_ns() > 0 {
        let mut c = Criterion::default().with_measurement(ThreadCpu).configure_from_args();
        train_step(&mut c);
        gemm(&mut c);
        c.final_summary();
    } else {
        let mut c = Criterion::default().with_measurement(WallTime).configure_from_args();
        train_step(&mut c);
        gemm(&mut c);
        c.final_summary();
    }
}
