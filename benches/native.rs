//! Criterion benches of the native core at the paper's scale, each beside a
//! plain-Rust baseline in the same group (prefix-sum scan, memcpy).
//! Python-side comparisons against numpy: `skoop bench native`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use skoop_native::analysis::{self, Matrix};
use skoop_native::replay::{ReplayConfig, SequenceReplay};
use skoop_native::representation::Representation;
use skoop_native::sumtree::SumTree;
use std::hint::black_box;

const CAPACITY: usize = 1_000_000;
const MINIBATCH: usize = 256;
const ENVS: usize = 8192;
const STEPS: usize = 24;
const STATE_DIM: usize = 47;
const ACTION_DIM: usize = 12;

fn sumtree(c: &mut Criterion) {
    let mut rng = Pcg64::seed_from_u64(0);
    let prios: Vec<f64> = (0..CAPACITY).map(|_| rng.random::<f64>() + 1e-3).collect();
    let mut tree = SumTree::new(CAPACITY).unwrap();
    tree.set_range(0, &prios).unwrap();
    let new: Vec<f64> = (0..MINIBATCH).map(|_| rng.random::<f64>() + 1e-3).collect();

    let mut g = c.benchmark_group("sumtree_1e6");
    g.throughput(Throughput::Elements(MINIBATCH as u64));
    g.bench_function("sample_and_update_256", |b| {
        b.iter(|| {
            let (leaves, _) = tree.sample(MINIBATCH, &mut rng).unwrap();
            let idx: Vec<i64> = leaves.iter().map(|&l| l as i64).collect();
            tree.update(&idx, &new).unwrap();
        })
    });
    // Baseline: without a tree, each minibatch needs a prefix sum over all leaves.
    let mut flat = prios.clone();
    g.bench_function("prefix_sum_scan_baseline_256", |b| {
        b.iter(|| {
            let mut cum = Vec::with_capacity(CAPACITY);
            let mut s = 0.0;
            for p in &flat {
                s += p;
                cum.push(s);
            }
            let seg = s / MINIBATCH as f64;
            for (j, p) in new.iter().enumerate() {
                let u = (j as f64 + rng.random::<f64>()) * seg;
                let i = cum.partition_point(|&c| c <= u).min(CAPACITY - 1);
                flat[i] = *p;
            }
        })
    });
    g.finish();
}

fn replay_insert(c: &mut Criterion) {
    let mut rng = Pcg64::seed_from_u64(1);
    let states: Vec<f32> = (0..STEPS * ENVS * STATE_DIM).map(|_| rng.random::<f32>()).collect();
    let actions: Vec<f32> = (0..STEPS * ENVS * ACTION_DIM).map(|_| rng.random::<f32>()).collect();
    let starts: Vec<bool> = (0..STEPS * ENVS).map(|_| rng.random::<f64>() < 1e-3).collect();
    let cfg = ReplayConfig {
        capacity: CAPACITY,
        num_envs: ENVS,
        state_dim: STATE_DIM,
        action_dim: ACTION_DIM,
        horizon: 5,
        alpha: 0.6,
        eps: 1e-6,
    };
    let mut buf = SequenceReplay::new(cfg).unwrap();
    let add_iteration = |buf: &mut SequenceReplay| {
        for t in 0..STEPS {
            buf.add(
                &states[t * ENVS * STATE_DIM..(t + 1) * ENVS * STATE_DIM],
                &actions[t * ENVS * ACTION_DIM..(t + 1) * ENVS * ACTION_DIM],
                &starts[t * ENVS..(t + 1) * ENVS],
            )
            .unwrap();
        }
    };
    for _ in 0..=buf.slots_per_env() / STEPS {
        add_iteration(&mut buf); // steady state: a full ring
    }
    let mut g = c.benchmark_group("replay_insert_8192x24");
    g.sample_size(20);
    g.bench_function("sequence_replay_add", |b| b.iter(|| add_iteration(&mut buf)));
    let mut ring = vec![1.0f32; states.len() + actions.len()];
    g.bench_function("memcpy_baseline", |b| {
        b.iter(|| {
            ring[..states.len()].copy_from_slice(&states);
            ring[states.len()..].copy_from_slice(&actions);
            black_box(&ring);
        })
    });
    g.finish();
}

fn mirror(c: &mut Criterion) {
    let rows = ENVS * STEPS;
    let d = 141;
    // the joint reflection on each 12-block (hip negated), identity on the last 9
    const JOINTS: [i64; 12] = [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8];
    let perm: Vec<i64> = (0..d as i64)
        .map(|i| if i < 132 { i / 12 * 12 + JOINTS[(i % 12) as usize] } else { i })
        .collect();
    let signs: Vec<f64> = (0..d).map(|i| if i < 132 && i % 3 == 0 { -1.0 } else { 1.0 }).collect();
    let rep = Representation::signed_perm(&perm, &signs).unwrap();
    let mut rng = Pcg64::seed_from_u64(2);
    let x: Vec<f32> = (0..rows * d).map(|_| rng.random::<f32>()).collect();
    let mut out = vec![1.0f32; x.len()];
    let mut g = c.benchmark_group("mirror_196608x141_f32");
    g.sample_size(20);
    g.throughput(Throughput::Bytes((x.len() * 4) as u64));
    g.bench_function("signed_perm_apply", |b| b.iter(|| rep.apply(&x, &mut out).unwrap()));
    g.bench_function("memcpy_baseline", |b| b.iter(|| out.copy_from_slice(black_box(&x))));
    g.finish();
}

fn koopman_analysis(c: &mut Criterion) {
    let (n, m) = (141, 12);
    let mut rng = Pcg64::seed_from_u64(3);
    // a contraction with some structure: 0.97 * a random row-stochastic mix
    let mut a: Vec<f64> = (0..n * n).map(|_| rng.random::<f64>()).collect();
    for row in a.chunks_mut(n) {
        let s: f64 = row.iter().sum();
        row.iter_mut().for_each(|v| *v *= 0.97 / s);
    }
    let b: Vec<f64> = (0..n * m).map(|_| rng.random::<f64>() - 0.5).collect();
    let am = Matrix::new(&a, n, n).unwrap();
    let bm = Matrix::new(&b, n, m).unwrap();
    let mut g = c.benchmark_group("analysis_n141_m12");
    g.sample_size(20);
    g.bench_function("eigvals", |bch| bch.iter(|| analysis::eigvals(&am).unwrap()));
    g.bench_function("controllability", |bch| bch.iter(|| analysis::controllability(&am, &bm, None).unwrap()));
    g.bench_function("invariant_mode", |bch| bch.iter(|| analysis::invariant_mode(&am).unwrap()));
    g.finish();
}

criterion_group!(benches, sumtree, replay_insert, mirror, koopman_analysis);
criterion_main!(benches);
