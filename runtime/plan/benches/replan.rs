//! One replan on a procedurally generated, explored 25 m × 25 m home at 0.05 m cells (rooms, walls,
//! doorways, furniture, unseen patches): graph build (inflation, components, visibility graph), A* and the
//! QP, each alone and all together, with 8-connected grid A* on the same grid as the peer.
//!
//! First a percentile pass prints p50 / p99 per part over a fixed number of replans, then criterion
//! measures each part. Run: `cargo bench -p lookaround_plan --bench replan`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use lookaround_plan::synthetic::{HomeSpec, home};
use lookaround_plan::{Grid, Planner, PlannerConfig, Point2, Pose2, RawPath};

/// Replans timed in the percentile pass.
const PERCENTILE_RUNS: usize = 120;

/// The benchmark home and a fixed set of start/goal pairs across it (room centres, snapped into free
/// space by the planner like any policy goal).
fn scene() -> (Grid, Vec<(Pose2, Point2)>) {
    let home = home(&HomeSpec::default()).expect("the default home spec is valid");
    let planner = Planner::new(&home.grid, PlannerConfig::default()).expect("default config is valid");
    let centre = |r: (Point2, Point2)| Point2::new((r.0.x_m + r.1.x_m) / 2.0, (r.0.y_m + r.1.y_m) / 2.0);
    let n = home.rooms.len();
    let mut pairs = Vec::new();
    for i in 0..n {
        let (a, b) = (centre(home.rooms[i]), centre(home.rooms[(i * 7 + n / 2) % n]));
        // Start where the robot can stand: the planner's own snap of the room centre from any cell.
        let Some(anchor) = free_anchor(&planner, a) else {
            continue;
        };
        let start = Pose2 {
            x_m: anchor.x_m,
            y_m: anchor.y_m,
            yaw_rad: 0.0,
        };
        if a.distance_m(b) > 8.0 && planner.search(start, b).is_ok() {
            pairs.push((start, b));
        }
        if pairs.len() == 12 {
            break;
        }
    }
    assert!(!pairs.is_empty(), "no start/goal pair found");
    (home.grid, pairs)
}

/// A traversable point near `p` (searching outwards cell by cell).
fn free_anchor(planner: &Planner, p: Point2) -> Option<Point2> {
    let g = *planner.geometry();
    let (cx, cy) = g.cell_at(p)?;
    (0..40i64).find_map(|r| {
        (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .find_map(|(dx, dy)| {
                let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                (g.contains(x, y) && planner.is_traversable((x as usize, y as usize)))
                    .then(|| g.center_of((x as usize, y as usize)))
            })
    })
}

fn percentile(sorted: &[Duration], q: f64) -> Duration {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn report(name: &str, mut samples: Vec<Duration>) {
    samples.sort_unstable();
    println!(
        "{name:<28} p50 {:>8.3} ms   p99 {:>8.3} ms   (n = {})",
        percentile(&samples, 0.5).as_secs_f64() * 1e3,
        percentile(&samples, 0.99).as_secs_f64() * 1e3,
        samples.len()
    );
}

/// Times each part of `PERCENTILE_RUNS` full replans (fresh graph every time, as after a map update).
fn percentile_pass(grid: &Grid, pairs: &[(Pose2, Point2)]) {
    let config = PlannerConfig::default();
    let (mut inflate, mut components, mut graph, mut build) = (vec![], vec![], vec![], vec![]);
    let (mut search, mut smooth, mut total, mut grid_peer) = (vec![], vec![], vec![], vec![]);
    let (mut nodes, mut edges, mut qp_used, mut fallback) = (0, 0, 0, 0);
    for k in 0..PERCENTILE_RUNS {
        let (start, goal) = pairs[k % pairs.len()];
        let t0 = Instant::now();
        let planner = Planner::new(grid, config.clone()).expect("valid config");
        let t1 = Instant::now();
        let raw = planner.search(start, goal).expect("pair was reachable");
        let t2 = Instant::now();
        let path = planner.smooth(raw);
        let t3 = Instant::now();
        let stats = planner.stats();
        inflate.push(stats.inflate);
        components.push(stats.components);
        graph.push(stats.graph);
        build.push(t1 - t0);
        search.push(t2 - t1);
        smooth.push(t3 - t2);
        total.push(t3 - t0);
        nodes = stats.nodes;
        edges = stats.edges;
        qp_used += usize::from(matches!(path.smoothing, lookaround_plan::Smoothing::Qp { .. }));
        fallback += usize::from(path.raw.search == lookaround_plan::Search::GridFallback);
        let t4 = Instant::now();
        let peer: RawPath = planner.grid_search(start, goal).expect("pair was reachable");
        grid_peer.push(t4.elapsed());
        black_box((path, peer));
    }
    let g = grid.geometry();
    println!(
        "replan on {}×{} cells at {} m: {} graph nodes, {} edges; QP used {}/{}; grid fallback {}/{}",
        g.width, g.height, g.resolution_m, nodes, edges, qp_used, PERCENTILE_RUNS, fallback, PERCENTILE_RUNS
    );
    report("inflate", inflate);
    report("components", components);
    report("visibility graph", graph);
    report("build (all three)", build);
    report("A* (search)", search);
    report("QP (smooth)", smooth);
    report("replan total", total);
    report("peer: grid A* (search only)", grid_peer);
}

fn bench(c: &mut Criterion) {
    let (grid, pairs) = scene();
    // Under `cargo test --benches` (no `--bench` argument) only criterion's one-shot check runs.
    if std::env::args().any(|a| a == "--bench") {
        percentile_pass(&grid, &pairs);
    }
    let config = PlannerConfig::default();
    let planner = Planner::new(&grid, config.clone()).expect("valid config");
    let mut group = c.benchmark_group("replan_25m_home");
    group.sample_size(30);
    group.bench_function("build", |b| {
        b.iter(|| Planner::new(black_box(&grid), config.clone()))
    });
    let mut k = 0;
    group.bench_function("search", |b| {
        b.iter(|| {
            k += 1;
            let (s, g) = pairs[k % pairs.len()];
            planner.search(s, g)
        })
    });
    let raws: Vec<RawPath> = pairs
        .iter()
        .filter_map(|&(s, g)| planner.search(s, g).ok())
        .collect();
    group.bench_function("smooth", |b| {
        b.iter(|| {
            k += 1;
            planner.smooth(raws[k % raws.len()].clone())
        })
    });
    group.bench_function("replan", |b| {
        b.iter(|| {
            k += 1;
            let (s, g) = pairs[k % pairs.len()];
            Planner::new(&grid, config.clone()).map(|p| p.plan(s, g))
        })
    });
    group.bench_function("peer_grid_astar", |b| {
        b.iter(|| {
            k += 1;
            let (s, g) = pairs[k % pairs.len()];
            planner.grid_search(s, g)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
