//! Hyper-parameter search: a genetic algorithm and a particle swarm over a bounded box of integer and
//! real parameters, minimising a fitness closure.
//!
//! Both are seeded by one `seed`. All random draws happen on the calling thread; a population is
//! evaluated in parallel with rayon (`par_iter().map().collect()` keeps the order), and each
//! evaluation gets its own seed derived from `(seed, generation, index)`, so results do not depend on
//! the number of threads, even for a stochastic fitness such as a training run.
//!
//! Why not `argmin`'s `ParticleSwarm`: it is real-valued only (no integer parameters), needs its
//! `Executor`/`CostFunction`/`argmin-math` machinery for a ten-line update rule, and brings in a
//! second `rand` major version; the GA has no counterpart there at all. The PSO here is the same
//! canonical global-best update (Zambrano-Bigiarini et al. 2013, section II.A) with velocity clamping.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// One searched parameter. Integer parameters are carried as integral `f64` values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Param {
    Int { name: String, low: i64, high: i64 },
    Real { name: String, low: f64, high: f64 },
}

impl Param {
    pub fn int(name: &str, low: i64, high: i64) -> Self {
        Param::Int { name: name.into(), low, high }
    }
    pub fn real(name: &str, low: f64, high: f64) -> Self {
        Param::Real { name: name.into(), low, high }
    }
    pub fn name(&self) -> &str {
        match self {
            Param::Int { name, .. } | Param::Real { name, .. } => name,
        }
    }
    fn bounds(&self) -> (f64, f64) {
        match *self {
            Param::Int { low, high, .. } => (low as f64, high as f64),
            Param::Real { low, high, .. } => (low, high),
        }
    }
    /// Clamp into the bounds, rounding integers.
    fn fix(&self, x: f64) -> f64 {
        let (l, h) = self.bounds();
        let x = if x.is_nan() { l } else { x.clamp(l, h) };
        match self {
            Param::Int { .. } => x.round(),
            Param::Real { .. } => x,
        }
    }
}

/// A box that cannot be searched.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SearchError {
    #[error("the search space has no parameters")]
    Empty,
    #[error("parameter `{name}`: low {low} must be <= high {high} and both finite")]
    Bounds { name: String, low: f64, high: f64 },
    #[error("{field} must be at least {min}, got {value}")]
    Size { field: &'static str, min: usize, value: usize },
}

fn validate(space: &[Param]) -> Result<(), SearchError> {
    if space.is_empty() {
        return Err(SearchError::Empty);
    }
    for p in space {
        let (l, h) = p.bounds();
        if !(l.is_finite() && h.is_finite() && l <= h) {
            return Err(SearchError::Bounds { name: p.name().into(), low: l, high: h });
        }
    }
    Ok(())
}

fn random_point(space: &[Param], rng: &mut ChaCha8Rng) -> Vec<f64> {
    space
        .iter()
        .map(|p| match *p {
            Param::Int { low, high, .. } => rng.random_range(low..=high) as f64,
            Param::Real { low, high, .. } => low + (high - low) * rng.random::<f64>(),
        })
        .collect()
}

/// The seed handed to evaluation `index` of generation `gen`.
pub fn eval_seed(seed: u64, generation: u64, index: u64) -> u64 {
    // SplitMix64 of a combination: cheap, well mixed, and independent of evaluation order.
    let mut z =
        seed ^ generation.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn evaluate<F>(pop: &[Vec<f64>], f: &F, seed: u64, generation: u64) -> Vec<f64>
where
    F: Fn(&[f64], u64) -> f64 + Sync,
{
    pop.par_iter()
        .enumerate()
        .map(|(i, x)| {
            let v = f(x, eval_seed(seed, generation, i as u64));
            if v.is_nan() { f64::INFINITY } else { v }
        })
        .collect()
}

/// The outcome of a search (minimisation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchResult {
    /// The best point found (integers as integral values), in the order of the parameters.
    pub best: Vec<f64>,
    pub best_fitness: f64,
    /// The best fitness so far after each generation / iteration (the initial population first).
    pub history: Vec<f64>,
    pub evaluations: u64,
}

impl SearchResult {
    /// The best point as `(name, value)` pairs.
    pub fn named(&self, space: &[Param]) -> Vec<(String, f64)> {
        space.iter().zip(&self.best).map(|(p, v)| (p.name().to_string(), *v)).collect()
    }
}

/// The genetic algorithm's settings. Defaults: a population of 32 over 100 generations, 2 elites,
/// tournaments of 3 (studies set their own budgets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaConfig {
    pub population: usize,
    pub generations: usize,
    /// Individuals copied unchanged into the next generation (the best ones).
    pub elites: usize,
    /// Tournament size for parent selection.
    pub tournament: usize,
    /// Probability that two parents are recombined (blend crossover, BLX-0.5); else the first is copied.
    pub crossover_rate: f64,
    /// Probability that each gene of a child is mutated.
    pub mutation_rate: f64,
    /// Gaussian mutation σ as a fraction of the parameter's range, at the first generation; it falls
    /// linearly to `mutation_scale_end` at the last.
    pub mutation_scale: f64,
    pub mutation_scale_end: f64,
    pub seed: u64,
}

impl Default for GaConfig {
    fn default() -> Self {
        GaConfig {
            population: 32,
            generations: 100,
            elites: 2,
            tournament: 3,
            crossover_rate: 0.9,
            mutation_rate: 0.2,
            mutation_scale: 0.2,
            mutation_scale_end: 0.001,
            seed: 0,
        }
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller; one value per call keeps the stream simple.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Minimise `f(point, eval_seed)` over `space` with a genetic algorithm.
pub fn ga_minimize<F>(space: &[Param], cfg: &GaConfig, f: F) -> Result<SearchResult, SearchError>
where
    F: Fn(&[f64], u64) -> f64 + Sync,
{
    validate(space)?;
    if cfg.population < 2 {
        return Err(SearchError::Size { field: "population", min: 2, value: cfg.population });
    }
    if cfg.tournament < 1 {
        return Err(SearchError::Size { field: "tournament", min: 1, value: cfg.tournament });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut pop: Vec<Vec<f64>> = (0..cfg.population).map(|_| random_point(space, &mut rng)).collect();
    let mut fit = evaluate(&pop, &f, cfg.seed, 0);
    let mut evaluations = pop.len() as u64;
    let best_of = |fit: &[f64]| (0..fit.len()).fold(0, |b, i| if fit[i] < fit[b] { i } else { b });
    let b = best_of(&fit);
    let (mut best, mut best_fitness) = (pop[b].clone(), fit[b]);
    let mut history = vec![best_fitness];
    for g in 1..=cfg.generations {
        let frac = if cfg.generations > 1 { (g - 1) as f64 / (cfg.generations - 1) as f64 } else { 1.0 };
        let scale = cfg.mutation_scale + (cfg.mutation_scale_end - cfg.mutation_scale) * frac;
        let mut order: Vec<usize> = (0..pop.len()).collect();
        order.sort_by(|&i, &j| fit[i].total_cmp(&fit[j]).then(i.cmp(&j)));
        let mut next: Vec<Vec<f64>> =
            order.iter().take(cfg.elites.min(pop.len())).map(|&i| pop[i].clone()).collect();
        let pick = |rng: &mut ChaCha8Rng| {
            let mut w = rng.random_range(0..pop.len());
            for _ in 1..cfg.tournament {
                let c = rng.random_range(0..pop.len());
                if fit[c] < fit[w] {
                    w = c;
                }
            }
            w
        };
        while next.len() < cfg.population {
            let (p1, p2) = (pick(&mut rng), pick(&mut rng));
            let cross = rng.random::<f64>() < cfg.crossover_rate;
            let mut child: Vec<f64> = Vec::with_capacity(space.len());
            for (k, p) in space.iter().enumerate() {
                let (a, b2) = (pop[p1][k], pop[p2][k]);
                let mut x = if cross {
                    let (lo, hi) = (a.min(b2), a.max(b2));
                    let ext = 0.5 * (hi - lo);
                    (lo - ext) + (hi - lo + 2.0 * ext) * rng.random::<f64>()
                } else {
                    a
                };
                if rng.random::<f64>() < cfg.mutation_rate {
                    let (l, h) = p.bounds();
                    let mut sigma = scale * (h - l);
                    if matches!(p, Param::Int { .. }) {
                        sigma = sigma.max(0.5);
                    }
                    x += sigma * normal(&mut rng);
                }
                child.push(p.fix(x));
            }
            next.push(child);
        }
        pop = next;
        fit = evaluate(&pop, &f, cfg.seed, g as u64);
        evaluations += pop.len() as u64;
        let b = best_of(&fit);
        if fit[b] < best_fitness {
            best_fitness = fit[b];
            best = pop[b].clone();
        }
        history.push(best_fitness);
    }
    Ok(SearchResult { best, best_fitness, history, evaluations })
}

/// The particle swarm's settings. Defaults: a swarm of 30 over 200 iterations, acceleration
/// coefficients 1.49 (MATLAB's `particleswarm` defaults) with Clerc's constant inertia 0.729 that
/// pairs with them (studies set their own budgets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PsoConfig {
    pub swarm: usize,
    pub iterations: usize,
    pub inertia: f64,
    /// Pull towards the particle's own best.
    pub cognitive: f64,
    /// Pull towards the swarm's best.
    pub social: f64,
    /// Velocity limit as a fraction of each parameter's range.
    pub max_velocity: f64,
    pub seed: u64,
}

impl Default for PsoConfig {
    fn default() -> Self {
        PsoConfig {
            swarm: 30,
            iterations: 200,
            inertia: 0.729,
            cognitive: 1.49,
            social: 1.49,
            max_velocity: 0.2,
            seed: 0,
        }
    }
}

/// Minimise `f(point, eval_seed)` over `space` with a global-best particle swarm. Positions move in
/// continuous space; integer parameters are rounded when evaluated.
pub fn pso_minimize<F>(space: &[Param], cfg: &PsoConfig, f: F) -> Result<SearchResult, SearchError>
where
    F: Fn(&[f64], u64) -> f64 + Sync,
{
    validate(space)?;
    if cfg.swarm < 1 {
        return Err(SearchError::Size { field: "swarm", min: 1, value: cfg.swarm });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let d = space.len();
    let ranges: Vec<(f64, f64)> = space.iter().map(Param::bounds).collect();
    let vmax: Vec<f64> = ranges.iter().map(|(l, h)| cfg.max_velocity * (h - l)).collect();
    let mut pos: Vec<Vec<f64>> = (0..cfg.swarm)
        .map(|_| ranges.iter().map(|(l, h)| l + (h - l) * rng.random::<f64>()).collect())
        .collect();
    let mut vel: Vec<Vec<f64>> = (0..cfg.swarm)
        .map(|_| (0..d).map(|k| vmax[k] * (2.0 * rng.random::<f64>() - 1.0)).collect())
        .collect();
    let fixed = |x: &[f64]| -> Vec<f64> { space.iter().zip(x).map(|(p, v)| p.fix(*v)).collect() };
    let evals: Vec<Vec<f64>> = pos.iter().map(|x| fixed(x)).collect();
    let fit = evaluate(&evals, &f, cfg.seed, 0);
    let mut evaluations = cfg.swarm as u64;
    let mut pbest = pos.clone();
    let mut pbest_fit = fit.clone();
    let g = (0..cfg.swarm).fold(0, |b, i| if fit[i] < fit[b] { i } else { b });
    let (mut gbest, mut gbest_fit) = (pos[g].clone(), fit[g]);
    let mut history = vec![gbest_fit];
    for it in 1..=cfg.iterations {
        for i in 0..cfg.swarm {
            for k in 0..d {
                let (r1, r2) = (rng.random::<f64>(), rng.random::<f64>());
                let v = cfg.inertia * vel[i][k]
                    + cfg.cognitive * r1 * (pbest[i][k] - pos[i][k])
                    + cfg.social * r2 * (gbest[k] - pos[i][k]);
                let v = v.clamp(-vmax[k], vmax[k]);
                let (l, h) = ranges[k];
                let x = pos[i][k] + v;
                // Stop at a wall: position clamped, velocity zeroed in that dimension.
                if x < l || x > h {
                    pos[i][k] = x.clamp(l, h);
                    vel[i][k] = 0.0;
                } else {
                    pos[i][k] = x;
                    vel[i][k] = v;
                }
            }
        }
        let evals: Vec<Vec<f64>> = pos.iter().map(|x| fixed(x)).collect();
        let fit = evaluate(&evals, &f, cfg.seed, it as u64);
        evaluations += cfg.swarm as u64;
        for i in 0..cfg.swarm {
            if fit[i] < pbest_fit[i] {
                pbest_fit[i] = fit[i];
                pbest[i] = pos[i].clone();
                if fit[i] < gbest_fit {
                    gbest_fit = fit[i];
                    gbest = pos[i].clone();
                }
            }
        }
        history.push(gbest_fit);
    }
    Ok(SearchResult { best: fixed(&gbest), best_fitness: gbest_fit, history, evaluations })
}
