//! Runs one perf workload in a loop for profiling (`perf record`, callgrind):
//! `cargo run --release -p bench --example hot -- <workload> [seconds]`, workloads:
//! `env640` (`env/miro-room-stereo-640x360`), `env320`, `render640` (one thread),
//! `depth84`, `simnav-cnn` (`nets/train_step/cnn_simnav_4x84x84`), `bm640`; `bm-levels [seconds [ND
//! BLOCK]]` compares BM at every SIMD level in one process (alternated windows).

use anyhow::{Result, bail};
use bench::perf::work;
use std::hint::black_box;
use std::time::Instant;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let what = args.first().map(String::as_str).unwrap_or("env640");
    let secs: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    pool.install(|| -> Result<()> {
        let mut step: Box<dyn FnMut() -> Result<()>> = match what {
            "env640" | "env320" => {
                let (w, h) = if what == "env640" { (640, 360) } else { (320, 180) };
                let mut m = work::MiroSteps::new(sim_worlds::ObsMode::Stereo, w, h)?;
                Box::new(move || {
                    black_box(m.step()?);
                    Ok(())
                })
            }
            "render640" => {
                let rw = Box::leak(Box::new(work::RenderWork::new()?));
                let mut sr = rw.stereo(640, 360, false);
                Box::new(move || {
                    black_box(sr.render());
                    Ok(())
                })
            }
            "depth84" => {
                let rw = Box::leak(Box::new(work::RenderWork::new()?));
                let mut d = rw.depth84();
                Box::new(move || {
                    black_box(d.one());
                    Ok(())
                })
            }
            "simnav-cnn" => {
                let shapes = work::net_shapes();
                let Some(sh) = shapes.iter().find(|s| s.name == "cnn_simnav_4x84x84") else {
                    bail!("no simnav CNN shape")
                };
                let mut st = work::NetStep::new(sh)?;
                Box::new(move || {
                    black_box(st.step()?);
                    Ok(())
                })
            }
            "bm-levels" => {
                // BM on the 640 × 360 pair at each SIMD level this CPU runs, alternated in windows
                // of 4 calls in one process (wall time; the thread CPU time of schedstat moves by
                // whole scheduler ticks on some VMs), so that a noisy machine's phases
                // fall on both alike: the median ratio of each level's window to the AVX2 one.
                let nd: i32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(64);
                let block: i32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(15);
                let sw = work::StereoWork::new(640, 360);
                let bm = stereo_vision::bm::StereoBm::new(stereo_vision::bm::StereoBmParams {
                    num_disparities: nd,
                    block_size: block,
                    threads: 1,
                    ..Default::default()
                });
                let levels = simd::levels();
                let base = bm.compute_at(simd::Level::Avx2, &sw.left, &sw.right)?;
                for &lv in &levels {
                    anyhow::ensure!(
                        bm.compute_at(lv, &sw.left, &sw.right)? == base,
                        "{} differs from avx2",
                        lv.as_str()
                    );
                }
                let a2 = levels.iter().position(|l| *l == simd::Level::Avx2).unwrap_or(0);
                let mut ratios: Vec<Vec<f64>> = vec![Vec::new(); levels.len()];
                let t0 = Instant::now();
                while t0.elapsed().as_secs_f64() < secs {
                    let mut w = Vec::new();
                    for &lv in &levels {
                        let c = Instant::now();
                        for _ in 0..4 {
                            black_box(bm.compute_at(lv, &sw.left, &sw.right)?);
                        }
                        w.push(c.elapsed().as_secs_f64());
                    }
                    for (k, x) in w.iter().enumerate() {
                        ratios[k].push(x / w[a2]);
                    }
                }
                for (lv, mut r) in levels.iter().zip(ratios) {
                    r.sort_by(f64::total_cmp);
                    println!(
                        "nd {nd} block {block}: {} / avx2 median {:.3} (quartiles {:.3}–{:.3}, {} windows)",
                        lv.as_str(),
                        r[r.len() / 2],
                        r[r.len() / 4],
                        r[3 * r.len() / 4],
                        r.len()
                    );
                }
                return Ok(());
            }
            "bm640" => {
                let sw = work::StereoWork::new(640, 360);
                Box::new(move || {
                    black_box(sw.bm()?);
                    Ok(())
                })
            }
            "parts640" => {
                // the stages of one 640 × 360 stereo observation, timed separately
                let cfg = sim_worlds::MiroConfig {
                    width: 640,
                    height: 360,
                    parallel_render: false,
                    record: false,
                    ..sim_worlds::MiroConfig::room(sim_worlds::ObsMode::Stereo)
                };
                let mut env = sim_worlds::MiroEnv::new(cfg, 1)?;
                rl_core::Env::reset(&mut env, Some(1))?;
                let st = env.stereo();
                let rig = st.rig();
                let (m, _) = rig.maps();
                println!(
                    "eye {}x{}, matched {}x{}, bm block {} ndisp {}, cells columns {:?} rows {:?}",
                    rig.left.width,
                    rig.left.height,
                    m.width,
                    m.height,
                    st.bm().params.block_size,
                    st.bm().params.num_disparities,
                    st.columns(),
                    st.rows()
                );
                let mut t = [0f64; 4];
                let mut n = 0;
                let t0 = Instant::now();
                while t0.elapsed().as_secs_f64() < secs {
                    let a = Instant::now();
                    let (l, r) = env.render_eyes(n);
                    let b = Instant::now();
                    let rect = rig.rectify(&l, &r)?;
                    let c = Instant::now();
                    let d = rect.disparity_bm(st.bm())?;
                    let e = Instant::now();
                    black_box(rig.depth(&d));
                    let f = Instant::now();
                    for (k, (x, y)) in [(a, b), (b, c), (c, e), (e, f)].into_iter().enumerate() {
                        t[k] += (y - x).as_secs_f64();
                    }
                    n += 1;
                }
                let ms = |x: f64| 1e3 * x / n as f64;
                println!(
                    "render both eyes {:.2} ms, rectify {:.2} ms, bm {:.2} ms, depth {:.2} ms ({n} frames)",
                    ms(t[0]),
                    ms(t[1]),
                    ms(t[2]),
                    ms(t[3])
                );
                return Ok(());
            }
            other => bail!("unknown workload `{other}`"),
        };
        let t = Instant::now();
        let mut n = 0u64;
        while t.elapsed().as_secs_f64() < secs {
            step()?;
            n += 1;
        }
        let s = t.elapsed().as_secs_f64();
        println!("{what}: {n} calls in {s:.2} s = {:.4} ms per call", 1e3 * s / n as f64);
        Ok(())
    })
}
