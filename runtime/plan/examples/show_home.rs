//! Prints a generated home as text (one character per 4 × 4 cells) with a planned path drawn in, to see
//! what the benchmark plans on: `cargo run -p lookaround_plan --example show_home -- SEED`.

use lookaround_plan::synthetic::{HomeSpec, home};
use lookaround_plan::{Cell, Planner, PlannerConfig, Point2, Pose2};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(1);
    let home = home(&HomeSpec {
        seed,
        ..HomeSpec::default()
    })?;
    let planner = Planner::new(&home.grid, PlannerConfig::default())?;
    let (a, b) = (home.rooms[0], home.rooms[home.rooms.len() - 1]);
    let mid = |r: (Point2, Point2)| Point2::new((r.0.x_m + r.1.x_m) / 2.0, (r.0.y_m + r.1.y_m) / 2.0);
    let start = mid(a);
    let path = planner.plan(
        Pose2 {
            x_m: start.x_m,
            y_m: start.y_m,
            yaw_rad: 0.0,
        },
        mid(b),
    );
    let g = *home.grid.geometry();
    let mut rows: Vec<Vec<char>> = (0..g.height / 4)
        .map(|y| {
            (0..g.width / 4)
                .map(|x| match home.grid.get((x * 4 + 1, y * 4 + 1)) {
                    Some(Cell::Free) => ' ',
                    Some(Cell::Occupied) => '#',
                    _ => '?',
                })
                .collect()
        })
        .collect();
    match &path {
        Ok(p) => {
            for w in &p.waypoints {
                if let Some((x, y)) = g.cell_at(*w) {
                    let last_row = rows.len() - 1;
                    rows[(y / 4).min(last_row)][(x / 4).min(g.width / 4 - 1)] = '*';
                }
            }
            println!("{:?} {:?} length {:.2} m", p.raw.search, p.smoothing, p.length_m);
        }
        Err(e) => println!("no path: {e}"),
    }
    for r in rows.iter().rev() {
        println!("{}", r.iter().collect::<String>());
    }
    println!("{:?} rooms {}", planner.stats(), home.rooms.len());
    Ok(())
}
