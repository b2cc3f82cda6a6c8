//! GA and PSO reach the optimum of sphere and Rastrigin, deterministically and independently of the
//! number of rayon threads.

use rl_core::search::{GaConfig, Param, PsoConfig, SearchError, SearchResult, ga_minimize, pso_minimize};

fn sphere(x: &[f64], _seed: u64) -> f64 {
    x.iter().map(|v| (v - 1.0) * (v - 1.0)).sum()
}

fn rastrigin(x: &[f64], _seed: u64) -> f64 {
    10.0 * x.len() as f64 + x.iter().map(|v| v * v - 10.0 * (std::f64::consts::TAU * v).cos()).sum::<f64>()
}

fn space_sphere() -> Vec<Param> {
    vec![
        Param::int("episodes", -20, 20),
        Param::real("a", -5.12, 5.12),
        Param::real("b", -5.12, 5.12),
        Param::real("c", -3.0, 7.0),
    ]
}

fn space_rastrigin() -> Vec<Param> {
    vec![Param::real("x", -5.12, 5.12), Param::real("y", -5.12, 5.12), Param::int("k", -5, 5)]
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

fn assert_optimum(r: &SearchResult, want: &[f64], tol: f64, label: &str) {
    for (k, (b, w)) in r.best.iter().zip(want).enumerate() {
        assert!((b - w).abs() <= tol, "{label}: param {k} = {b}, want {w} ± {tol}: {:?}", r.best);
    }
    assert!(r.history.windows(2).all(|w| w[1] <= w[0]), "{label}: best-so-far must not rise");
}

#[test]
fn ga_sphere_and_rastrigin() {
    let cfg = GaConfig { population: 50, generations: 200, seed: 11, ..GaConfig::default() };
    let r = ga_minimize(&space_sphere(), &cfg, sphere).unwrap();
    assert_optimum(&r, &[1.0, 1.0, 1.0, 1.0], 2e-3, "ga sphere");
    assert_eq!(r.best[0], 1.0, "integer parameter exact");
    assert!(r.best_fitness < 1e-5, "{}", r.best_fitness);
    assert_eq!(r.evaluations, 50 * 201);

    let r = ga_minimize(&space_rastrigin(), &cfg, rastrigin).unwrap();
    assert_optimum(&r, &[0.0, 0.0, 0.0], 2e-3, "ga rastrigin");
    assert!(r.best_fitness < 1e-3, "{}", r.best_fitness);
}

#[test]
fn pso_sphere_and_rastrigin() {
    let cfg = PsoConfig { iterations: 300, seed: 5, ..PsoConfig::default() };
    let r = pso_minimize(&space_sphere(), &cfg, sphere).unwrap();
    assert_optimum(&r, &[1.0, 1.0, 1.0, 1.0], 1e-6, "pso sphere");
    assert!(r.best_fitness < 1e-10, "{}", r.best_fitness);
    let r = pso_minimize(&space_rastrigin(), &cfg, rastrigin).unwrap();
    assert_optimum(&r, &[0.0, 0.0, 0.0], 1e-6, "pso rastrigin");
    assert!(r.best_fitness < 1e-9, "{}", r.best_fitness);
}

#[test]
fn same_result_whatever_the_thread_count() {
    // A stochastic fitness: it uses its evaluation seed, so order of evaluation must not matter.
    let noisy = |x: &[f64], seed: u64| rastrigin(x, 0) + (seed % 1000) as f64 * 1e-9;
    let ga = GaConfig { generations: 30, seed: 1, ..GaConfig::default() };
    let pso = PsoConfig { iterations: 30, seed: 1, ..PsoConfig::default() };
    let a = in_pool(1, || ga_minimize(&space_rastrigin(), &ga, noisy).unwrap());
    let b = in_pool(4, || ga_minimize(&space_rastrigin(), &ga, noisy).unwrap());
    assert_eq!(a, b);
    let a = in_pool(1, || pso_minimize(&space_rastrigin(), &pso, noisy).unwrap());
    let b = in_pool(3, || pso_minimize(&space_rastrigin(), &pso, noisy).unwrap());
    assert_eq!(a, b);
    let c = pso_minimize(&space_rastrigin(), &PsoConfig { seed: 2, ..pso.clone() }, noisy).unwrap();
    assert_ne!(a.history, c.history);
}

#[test]
fn bad_boxes_are_refused() {
    let e = ga_minimize(&[Param::real("lr", 1.0, 0.0)], &GaConfig::default(), sphere).unwrap_err();
    assert_eq!(e, SearchError::Bounds { name: "lr".into(), low: 1.0, high: 0.0 });
    assert!(e.to_string().contains("`lr`"));
    assert_eq!(pso_minimize(&[], &PsoConfig::default(), sphere).unwrap_err(), SearchError::Empty);
}
