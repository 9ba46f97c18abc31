//! Global-best particle swarm optimisation with a linearly decreasing inertia weight
//! (Shi & Eberhart, "Empirical study of particle swarm optimization", CEC 1999).
//!
//! The optimiser knows nothing of quadrotors: `tuner` gives it a box of gains and a
//! [`BatchEvaluator`] that flies them.
//!
//! Determinism: every random number is drawn by this crate, on the calling thread, from one
//! ChaCha8 stream seeded with [`PsoConfig::seed`], in a fixed order (particle by particle,
//! dimension by dimension). Evaluations are pure functions of the position and come back in
//! particle order whoever computes them (threads, worker processes, the pipeline), and ties go
//! to the lowest particle index. So a seed gives the same result, bit for bit, on any evaluator.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The swarm's settings. [`PsoConfig::paper`] holds the paper's values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PsoConfig {
    pub particles: usize,
    /// Iterations including the first evaluation of the initial swarm: `particles *
    /// iterations` evaluations in all (the paper's "100 iterations" of 15 particles are 1500).
    pub iterations: usize,
    /// Inertia weight at the first and at the last update (the paper's `v_max`, `v_min`).
    pub w_max: f64,
    pub w_min: f64,
    /// Cognitive and social acceleration (the paper's `c_max = c_min = 2`).
    pub c1: f64,
    pub c2: f64,
    /// Velocity limit per dimension, as a fraction of its range.
    pub velocity_fraction: f64,
    pub seed: u64,
}

impl PsoConfig {
    /// `w` 1 to 0.1, `c1 = c2 = 2` (Sec. III-E), 15 particles, 100 iterations; velocities limited
    /// to 20 % of each range (the paper does not say).
    pub fn paper(seed: u64) -> PsoConfig {
        PsoConfig {
            particles: 15,
            iterations: 100,
            w_max: 1.0,
            w_min: 0.1,
            c1: 2.0,
            c2: 2.0,
            velocity_fraction: 0.2,
            seed,
        }
    }

    /// The inertia weight of update `k` of `updates` (linear from `w_max` to `w_min`).
    pub fn inertia(&self, k: usize, updates: usize) -> f64 {
        if updates <= 1 {
            return self.w_max;
        }
        self.w_max - (self.w_max - self.w_min) * k as f64 / (updates - 1) as f64
    }
}

/// The box the swarm searches.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bounds {
    pub low: Vec<f64>,
    pub high: Vec<f64>,
}

impl Bounds {
    pub fn uniform(dims: usize, low: f64, high: f64) -> Bounds {
        Bounds {
            low: vec![low; dims],
            high: vec![high; dims],
        }
    }

    pub fn dims(&self) -> usize {
        self.low.len()
    }
}

/// One iteration's figures (the convergence curve).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IterationStats {
    /// 1-based: iteration 1 is the evaluation of the initial swarm.
    pub iteration: usize,
    pub gbest: f64,
    /// Mean and worst fitness of the swarm's current positions.
    pub mean: f64,
    pub worst: f64,
    pub evaluations: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PsoResult {
    pub best_position: Vec<f64>,
    pub best_fitness: f64,
    pub history: Vec<IterationStats>,
    pub evaluations: u64,
}

/// Evaluates a whole swarm at once (so that evaluators can spread the work), returning one
/// fitness per position, in order. Lower is better.
pub trait BatchEvaluator {
    type Error;
    fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, Self::Error>;
}

/// A fitness that is not a number ranks below every number.
fn rank(f: f64) -> f64 {
    if f.is_nan() { f64::INFINITY } else { f }
}

/// Runs the swarm from random positions only; see [`optimise_from`].
pub fn optimise<E: BatchEvaluator>(
    config: &PsoConfig,
    bounds: &Bounds,
    evaluator: &mut E,
    on_iteration: impl FnMut(&IterationStats),
) -> Result<PsoResult, E::Error> {
    optimise_from(config, bounds, None, evaluator, on_iteration)
}

/// Runs the swarm; `on_iteration` sees each iteration's figures as they come.
///
/// **Start**: with `start`, particle 0 begins there (clamped into the box) instead of at its
/// random position, so the result is never worse than the start: its fitness is particle 0's
/// first personal best and the global best never rises. The random position of particle 0 is
/// still drawn and discarded, so every other particle, every velocity and every later random
/// number are those of the run without a start, and a seed still gives the same result bit for
/// bit. (Before this, every particle started at random and a tiny swarm could end worse than
/// the gains it was meant to improve; `tune::run` now starts from the base gains.)
///
/// Update of particle `i`, dimension `d`, with `r1, r2` uniform in `[0, 1)`:
/// `v = w v + c1 r1 (p_best - x) + c2 r2 (g_best - x)`, clamped to `±velocity_fraction * range`;
/// `x += v`. **Boundary rule**: a coordinate that leaves the box is put back on the wall it
/// crossed and its velocity in that dimension is set to zero (absorbing walls).
pub fn optimise_from<E: BatchEvaluator>(
    config: &PsoConfig,
    bounds: &Bounds,
    start: Option<&[f64]>,
    evaluator: &mut E,
    mut on_iteration: impl FnMut(&IterationStats),
) -> Result<PsoResult, E::Error> {
    let (n, dims) = (config.particles.max(1), bounds.dims());
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let range: Vec<f64> = (0..dims).map(|d| bounds.high[d] - bounds.low[d]).collect();
    let v_max: Vec<f64> = range.iter().map(|r| r * config.velocity_fraction).collect();

    let mut x: Vec<Vec<f64>> = (0..n)
        .map(|_| {
            (0..dims)
                .map(|d| bounds.low[d] + rng.random::<f64>() * range[d])
                .collect()
        })
        .collect();
    if let Some(start) = start {
        assert_eq!(start.len(), dims, "the start has the bounds' dimensions");
        x[0] = (0..dims)
            .map(|d| start[d].clamp(bounds.low[d], bounds.high[d]))
            .collect();
    }
    let mut v: Vec<Vec<f64>> = (0..n)
        .map(|_| {
            (0..dims)
                .map(|d| (2.0 * rng.random::<f64>() - 1.0) * v_max[d])
                .collect()
        })
        .collect();

    let mut fitness = evaluator.evaluate(&x)?;
    let mut evaluations = n as u64;
    let mut p_best = x.clone();
    let mut p_fit = fitness.clone();
    let mut g = best_index(&p_fit);
    let mut history = vec![stats(1, p_fit[g], &fitness, evaluations)];
    on_iteration(&history[0]);

    let updates = config.iterations.saturating_sub(1);
    for k in 0..updates {
        let w = config.inertia(k, updates);
        let g_pos = p_best[g].clone();
        for i in 0..n {
            for d in 0..dims {
                let (r1, r2) = (rng.random::<f64>(), rng.random::<f64>());
                let vel = w * v[i][d]
                    + config.c1 * r1 * (p_best[i][d] - x[i][d])
                    + config.c2 * r2 * (g_pos[d] - x[i][d]);
                v[i][d] = vel.clamp(-v_max[d], v_max[d]);
                x[i][d] += v[i][d];
                if x[i][d] < bounds.low[d] || x[i][d] > bounds.high[d] {
                    x[i][d] = x[i][d].clamp(bounds.low[d], bounds.high[d]);
                    v[i][d] = 0.0;
                }
            }
        }
        fitness = evaluator.evaluate(&x)?;
        evaluations += n as u64;
        for i in 0..n {
            if rank(fitness[i]) < rank(p_fit[i]) {
                p_fit[i] = fitness[i];
                p_best[i].clone_from(&x[i]);
            }
        }
        g = best_index(&p_fit);
        history.push(stats(k + 2, p_fit[g], &fitness, evaluations));
        on_iteration(history.last().expect("just pushed"));
    }
    Ok(PsoResult {
        best_position: p_best[g].clone(),
        best_fitness: p_fit[g],
        history,
        evaluations,
    })
}

/// The lowest fitness; the first one among equals.
fn best_index(fitness: &[f64]) -> usize {
    let mut best = 0;
    for (i, &f) in fitness.iter().enumerate() {
        if rank(f) < rank(fitness[best]) {
            best = i;
        }
    }
    best
}

fn stats(iteration: usize, gbest: f64, fitness: &[f64], evaluations: u64) -> IterationStats {
    let finite = fitness.iter().map(|&f| rank(f));
    IterationStats {
        iteration,
        gbest,
        mean: fitness.iter().sum::<f64>() / fitness.len() as f64,
        worst: finite.fold(f64::NEG_INFINITY, f64::max),
        evaluations,
    }
}

/// Evaluates positions one after the other with a plain function (tests, test functions).
pub struct Sequential<F>(pub F);

impl<F: FnMut(&[f64]) -> f64> BatchEvaluator for Sequential<F> {
    type Error = std::convert::Infallible;
    fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, Self::Error> {
        Ok(positions.iter().map(|p| (self.0)(p)).collect())
    }
}

/// Standard test functions with known minima (all 0 at their optimum).
pub mod test_functions {
    /// `Σ x²`, minimum at 0.
    pub fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    /// `Σ 100 (x_{i+1} - x_i²)² + (1 - x_i)²`, minimum at (1, ..., 1).
    pub fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    /// `10 n + Σ (x² - 10 cos 2πx)`, minimum at 0, a local minimum at every integer point.
    pub fn rastrigin(x: &[f64]) -> f64 {
        10.0 * x.len() as f64
            + x.iter()
                .map(|v| v * v - 10.0 * (std::f64::consts::TAU * v).cos())
                .sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::test_functions::*;
    use super::*;

    #[test]
    fn the_test_functions_have_their_textbook_values() {
        assert_eq!(sphere(&[1.0, -2.0, 3.0]), 14.0);
        assert_eq!(rosenbrock(&[1.0, 1.0, 1.0]), 0.0);
        // 100 (x₂ - x₁²)² + (1 - x₁)² at (0, 0), (2, 1) and (-1, 2).
        assert_eq!(rosenbrock(&[0.0, 0.0]), 1.0);
        assert_eq!(rosenbrock(&[2.0, 1.0]), 100.0 * 9.0 + 1.0);
        assert_eq!(
            rosenbrock(&[-1.0, 2.0, 0.0]),
            100.0 + 4.0 + 100.0 * 16.0 + 1.0
        );
        assert_eq!(rastrigin(&[0.0, 0.0]), 0.0);
        // At integers cos 2πx = 1: x² each; at halves cos = -1: x² + 20.
        assert!((rastrigin(&[1.0, -2.0]) - 5.0).abs() < 1e-12);
        assert!((rastrigin(&[0.5, 1.5]) - (0.25 + 2.25 + 40.0)).abs() < 1e-12);
    }

    fn run(
        f: fn(&[f64]) -> f64,
        low: f64,
        high: f64,
        particles: usize,
        iterations: usize,
        seed: u64,
    ) -> PsoResult {
        let config = PsoConfig {
            particles,
            iterations,
            ..PsoConfig::paper(seed)
        };
        optimise(
            &config,
            &Bounds::uniform(12, low, high),
            &mut Sequential(f),
            |_| {},
        )
        .unwrap()
    }

    #[test]
    fn same_seed_same_result_different_seed_different_path() {
        let a = run(rastrigin, -5.12, 5.12, 15, 50, 7);
        let b = run(rastrigin, -5.12, 5.12, 15, 50, 7);
        assert_eq!(a, b);
        let c = run(rastrigin, -5.12, 5.12, 15, 50, 8);
        assert_ne!(a.best_position, c.best_position);
    }

    #[test]
    fn gbest_never_increases_and_positions_stay_in_bounds() {
        let config = PsoConfig {
            particles: 20,
            iterations: 60,
            ..PsoConfig::paper(3)
        };
        let bounds = Bounds::uniform(12, -2.0, 3.0);
        let mut seen_outside = false;
        let mut check = |x: &[f64]| {
            seen_outside |= x.iter().any(|v| !(-2.0..=3.0).contains(v));
            sphere(x)
        };
        let mut last = f64::INFINITY;
        let r = optimise(&config, &bounds, &mut Sequential(&mut check), |s| {
            assert!(s.gbest <= last);
            assert!(s.gbest <= s.mean && s.mean <= s.worst);
            last = s.gbest;
        })
        .unwrap();
        assert!(
            !seen_outside,
            "the boundary rule keeps every evaluated position in the box"
        );
        assert_eq!(r.evaluations, 20 * 60);
        assert_eq!(r.history.len(), 60);
    }

    // The figures of these three are reported in docs/tuning.md.
    #[test]
    fn sphere_12d_converges_to_its_minimum() {
        let r = run(sphere, -100.0, 100.0, 30, 300, 1);
        eprintln!("sphere 12-D, 30 x 300: {:e}", r.best_fitness);
        assert!(r.best_fitness < 1e-6, "sphere: {}", r.best_fitness);
    }

    #[test]
    fn rosenbrock_12d_gets_into_its_valley() {
        let r = run(rosenbrock, -5.0, 10.0, 30, 1000, 1);
        eprintln!("rosenbrock 12-D, 30 x 1000: {}", r.best_fitness);
        assert!(r.best_fitness < 20.0, "rosenbrock: {}", r.best_fitness);
    }

    #[test]
    fn rastrigin_12d_escapes_most_local_minima() {
        let r = run(rastrigin, -5.12, 5.12, 40, 500, 1);
        assert!(r.best_fitness < 30.0, "rastrigin: {}", r.best_fitness);
        let start = run(rastrigin, -5.12, 5.12, 40, 1, 1).best_fitness;
        eprintln!(
            "rastrigin 12-D, 40 x 500: {} (initial swarm's best {start})",
            r.best_fitness
        );
        assert!(
            r.best_fitness < 0.25 * start,
            "from {start} to {}",
            r.best_fitness
        );
    }

    /// With a start, the result is never worse than the start, over many seeds and tiny swarms
    /// (2-6 particles, 1-5 iterations) on Rastrigin from a good point; without it, such swarms
    /// often end worse. The other particles start where they did without a start, and a seed
    /// still gives the same result bit for bit.
    #[test]
    fn a_swarm_started_at_a_point_never_ends_worse_than_it() {
        let bounds = Bounds::uniform(12, -5.12, 5.12);
        let start = vec![0.05; 12];
        let f_start = rastrigin(&start);
        let (mut runs, mut worse_without) = (0, 0);
        for seed in 0..40 {
            for particles in 2..=6 {
                for iterations in 1..=5 {
                    let config = PsoConfig {
                        particles,
                        iterations,
                        ..PsoConfig::paper(seed)
                    };
                    let mut first: Vec<Vec<Vec<f64>>> = Vec::new();
                    let mut record = |x: &[f64]| rastrigin(x);
                    let mut capture = Capture(&mut first, &mut record);
                    let with = optimise_from(&config, &bounds, Some(&start), &mut capture, |_| {})
                        .unwrap();
                    assert!(
                        with.best_fitness <= f_start,
                        "seed {seed}, {particles} x {iterations}: {} > {f_start}",
                        with.best_fitness
                    );
                    let again = optimise_from(
                        &config,
                        &bounds,
                        Some(&start),
                        &mut Sequential(rastrigin),
                        |_| {},
                    )
                    .unwrap();
                    assert_eq!(with, again, "deterministic");

                    let mut plain: Vec<Vec<Vec<f64>>> = Vec::new();
                    let mut capture = Capture(&mut plain, &mut record);
                    let without = optimise(&config, &bounds, &mut capture, |_| {}).unwrap();
                    assert_eq!(first[0][0], start, "particle 0 starts at the start");
                    assert_eq!(
                        first[0][1..],
                        plain[0][1..],
                        "the others as without a start"
                    );
                    worse_without += usize::from(without.best_fitness > f_start);
                    runs += 1;
                }
            }
        }
        eprintln!("without a start, {worse_without} of {runs} tiny swarms end worse than it");
        assert!(worse_without > runs / 2, "the test must be able to fail");
    }

    /// Records every batch it evaluates.
    struct Capture<'a, F>(&'a mut Vec<Vec<Vec<f64>>>, &'a mut F);

    impl<F: FnMut(&[f64]) -> f64> BatchEvaluator for Capture<'_, F> {
        type Error = std::convert::Infallible;
        fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, Self::Error> {
            self.0.push(positions.to_vec());
            Ok(positions.iter().map(|p| (self.1)(p)).collect())
        }
    }

    #[test]
    fn a_start_outside_the_box_is_clamped_into_it() {
        let config = PsoConfig {
            particles: 3,
            iterations: 1,
            ..PsoConfig::paper(1)
        };
        let mut seen = Vec::new();
        let mut f = |x: &[f64]| sphere(x);
        optimise_from(
            &config,
            &Bounds::uniform(2, 0.0, 1.0),
            Some(&[-3.0, 0.5]),
            &mut Capture(&mut seen, &mut f),
            |_| {},
        )
        .unwrap();
        assert_eq!(seen[0][0], vec![0.0, 0.5]);
    }

    /// A second implementation of the documented update, written from the doc comment of
    /// [`optimise_from`] on flat arrays: the same ChaCha8 stream drawn in the documented order
    /// (positions, then velocities, then `r1, r2` per particle and dimension), the velocity rule,
    /// its clamp, the absorbing walls, personal bests replaced only by a strictly lower fitness and
    /// the global best the first among equals. Returns every batch evaluated.
    fn replay(
        config: &PsoConfig,
        bounds: &Bounds,
        f: fn(&[f64]) -> f64,
    ) -> (Vec<Vec<Vec<f64>>>, Vec<f64>) {
        let (n, dims) = (config.particles, bounds.dims());
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let at = |i: usize, d: usize| i * dims + d;
        let range = |d: usize| bounds.high[d] - bounds.low[d];
        let mut x = vec![0.0; n * dims];
        let mut v = vec![0.0; n * dims];
        for i in 0..n {
            for d in 0..dims {
                x[at(i, d)] = bounds.low[d] + range(d) * rng.random::<f64>();
            }
        }
        for i in 0..n {
            for d in 0..dims {
                let v_max = config.velocity_fraction * range(d);
                v[at(i, d)] = v_max * (2.0 * rng.random::<f64>() - 1.0);
            }
        }
        let batch = |x: &[f64]| -> Vec<Vec<f64>> { x.chunks(dims).map(<[f64]>::to_vec).collect() };
        let mut batches = vec![batch(&x)];
        let mut best_x = x.clone();
        let mut best_f: Vec<f64> = batches[0].iter().map(|p| f(p)).collect();
        let mut gbests = Vec::new();
        let updates = config.iterations - 1;
        for k in 0..=updates {
            let mut g = 0;
            for i in 1..n {
                if best_f[i] < best_f[g] {
                    g = i;
                }
            }
            gbests.push(best_f[g]);
            if k == updates {
                break;
            }
            let w = config.w_max - (config.w_max - config.w_min) * k as f64 / (updates - 1) as f64;
            let g_x: Vec<f64> = (0..dims).map(|d| best_x[at(g, d)]).collect();
            for i in 0..n {
                for (d, g_d) in g_x.iter().enumerate() {
                    let (r1, r2) = (rng.random::<f64>(), rng.random::<f64>());
                    let v_max = config.velocity_fraction * range(d);
                    let j = at(i, d);
                    let pull = config.c1 * r1 * (best_x[j] - x[j]) + config.c2 * r2 * (g_d - x[j]);
                    v[j] = (w * v[j] + pull).clamp(-v_max, v_max);
                    x[j] += v[j];
                    if x[j] > bounds.high[d] {
                        (x[j], v[j]) = (bounds.high[d], 0.0);
                    } else if x[j] < bounds.low[d] {
                        (x[j], v[j]) = (bounds.low[d], 0.0);
                    }
                }
            }
            batches.push(batch(&x));
            for i in 0..n {
                let fit = f(&x[i * dims..(i + 1) * dims]);
                if fit < best_f[i] {
                    best_f[i] = fit;
                    best_x[i * dims..(i + 1) * dims].copy_from_slice(&x[i * dims..(i + 1) * dims]);
                }
            }
        }
        (batches, gbests)
    }

    /// Plateaus: most particles tie, so the tie rules (a personal best moves only on a strictly
    /// lower fitness, the global best is the first among equals) decide where the swarm goes.
    /// Lowest on the high wall of `x[0]` and the low wall of `x[1]`, so the swarm crosses both.
    fn terraces(x: &[f64]) -> f64 {
        (4.0 * (1.0 - x[0])).floor() + x[1].floor()
    }

    #[test]
    fn the_swarm_moves_exactly_as_a_second_implementation_of_its_rule() {
        let config = PsoConfig {
            particles: 6,
            iterations: 12,
            w_max: 0.9,
            w_min: 0.3,
            c1: 1.3,
            c2: 2.1,
            velocity_fraction: 0.35,
            seed: 11,
        };
        let bounds = Bounds {
            low: vec![-1.0, 0.0],
            high: vec![1.0, 10.0],
        };
        let mut seen = Vec::new();
        let mut f = terraces;
        let result = optimise(&config, &bounds, &mut Capture(&mut seen, &mut f), |_| {}).unwrap();
        let (expected, gbests) = replay(&config, &bounds, terraces);
        assert_eq!(seen.len(), expected.len());
        for (k, (got, want)) in seen.iter().zip(&expected).enumerate() {
            for (i, (p, q)) in got.iter().zip(want).enumerate() {
                for d in 0..2 {
                    assert!(
                        (p[d] - q[d]).abs() < 1e-12,
                        "batch {k}, particle {i}, dimension {d}: {} against {}",
                        p[d],
                        q[d]
                    );
                }
            }
        }
        let history: Vec<f64> = result.history.iter().map(|s| s.gbest).collect();
        assert_eq!(history, gbests);
        // The run must exercise what it pins: both kinds of wall hit, ties on the plateaus,
        // progress.
        let positions = || seen.iter().flatten();
        assert!(positions().filter(|p| p[0] == bounds.high[0]).count() > 3);
        assert!(positions().filter(|p| p[1] == bounds.low[1]).count() > 3);
        let first: Vec<f64> = seen[0].iter().map(|p| terraces(p)).collect();
        assert!(
            (1..first.len()).any(|i| first[..i].contains(&first[i])),
            "{first:?}"
        );
        assert!(gbests.last() < gbests.first(), "{gbests:?}");
    }

    #[test]
    fn the_history_counts_iterations_evaluations_and_the_swarms_spread() {
        let config = PsoConfig {
            particles: 4,
            iterations: 3,
            ..PsoConfig::paper(5)
        };
        let mut seen = Vec::new();
        let mut f = |x: &[f64]| sphere(x);
        let result = optimise(
            &config,
            &Bounds::uniform(3, -2.0, 2.0),
            &mut Capture(&mut seen, &mut f),
            |_| {},
        )
        .unwrap();
        assert_eq!(result.evaluations, 12);
        for (k, (stats, batch)) in result.history.iter().zip(&seen).enumerate() {
            let fit: Vec<f64> = batch.iter().map(|p| sphere(p)).collect();
            assert_eq!(stats.iteration, k + 1);
            assert_eq!(stats.evaluations, 4 * (k as u64 + 1));
            assert!((stats.mean - fit.iter().sum::<f64>() / 4.0).abs() < 1e-12);
            assert_eq!(stats.worst, fit.iter().cloned().fold(f64::MIN, f64::max));
        }
    }

    #[test]
    fn inertia_falls_linearly_from_w_max_to_w_min() {
        let c = PsoConfig::paper(0);
        assert_eq!(c.inertia(0, 99), 1.0);
        assert!((c.inertia(98, 99) - 0.1).abs() < 1e-15);
        assert!((c.inertia(49, 99) - 0.55).abs() < 1e-12);
    }
}
