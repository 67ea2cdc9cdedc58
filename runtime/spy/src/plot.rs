//! `lookaround spy --plot`: the daemon's STATUS over time as one picture — health, stage latencies, frame
//! rates, drops and errors, memory — for the person who opens a robot's log after a bad night.
//!
//! Bounded: at most [`StatusPlot::MAX_SAMPLES`] samples are kept (past that every other one is dropped, so a
//! week of STATUS keeps its shape at half the resolution), at most [`StatusPlot::MAX_NAMES`] stage and
//! counter names each.

use lcm_types::Message;
use lcm_types::lookaround::Status;
use lookaround_picture::Canvas;
use lookaround_picture::plot::{self, Axes, INK, PALETTE, TEXT};

/// One STATUS, as far as the plot needs it.
#[derive(Debug, Clone)]
struct Sample {
    /// The status's own stamp, seconds since the epoch.
    t_s: f64,
    health: i8,
    frames_fused: i64,
    frames_dropped: i64,
    /// (stage index, p50 ms, p99 ms) for stages with samples.
    stages: Vec<(usize, f64, f64)>,
    /// (counter index, value).
    counters: Vec<(usize, i64)>,
    map_used: f64,
    queue_used: f64,
}

/// STATUS messages collected for a picture.
#[derive(Debug, Default)]
pub struct StatusPlot {
    samples: Vec<Sample>,
    /// Keep one STATUS in this many (doubles each time the samples fill up).
    stride: u64,
    seen: u64,
    stage_names: Vec<String>,
    counter_names: Vec<String>,
    /// STATUS messages that did not decode.
    pub decode_errors: u64,
}

/// Counters drawn in the drops-and-errors panel: losses, refusals and failures, by name.
fn is_trouble(name: &str) -> bool {
    [
        "dropped",
        "drops",
        "errors",
        "failed",
        "blocked",
        "conflicts",
        "resets",
        "evicted",
        "rejected",
    ]
    .iter()
    .any(|w| name.contains(w))
}

impl StatusPlot {
    /// Samples kept.
    pub const MAX_SAMPLES: usize = 10_000;
    /// Stage names and counter names kept, each.
    pub const MAX_NAMES: usize = 128;

    pub fn new() -> Self {
        Self {
            stride: 1,
            ..Self::default()
        }
    }

    /// STATUS messages kept so far.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Takes one message if it is a STATUS (any channel); returns whether it was.
    pub fn observe(&mut self, payload: &[u8]) -> bool {
        if payload.get(..8) != Some(&Status::FINGERPRINT.to_be_bytes()[..]) {
            return false;
        }
        let Ok(s) = Status::decode(payload) else {
            self.decode_errors += 1;
            return true;
        };
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.stride.max(1)) {
            return true;
        }
        if self.samples.len() == Self::MAX_SAMPLES {
            let mut i = 0;
            self.samples.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            self.stride = self.stride.max(1) * 2;
        }
        let stages = s
            .stages
            .iter()
            .filter(|st| st.samples > 0)
            .filter_map(|st| {
                let i = intern(&mut self.stage_names, &st.name)?;
                Some((i, st.p50_ns as f64 / 1e6, st.p99_ns as f64 / 1e6))
            })
            .collect();
        let counters = s
            .counters
            .iter()
            .filter_map(|c| Some((intern(&mut self.counter_names, &c.name)?, c.value)))
            .collect();
        let share = |used: i64, budget: i64| {
            if budget > 0 {
                100.0 * used as f64 / budget as f64
            } else {
                f64::NAN
            }
        };
        self.samples.push(Sample {
            t_s: s.stamp_ns as f64 / 1e9,
            health: s.health,
            frames_fused: s.frames_fused,
            frames_dropped: s.frames_dropped,
            stages,
            counters,
            map_used: share(s.map_used_bytes, s.map_budget_bytes),
            queue_used: share(s.queue_used_bytes, s.queue_budget_bytes),
        });
        true
    }

    /// The picture: health, latencies, rates, drops and errors, memory; `title` on top (e.g. the log's name).
    pub fn draw(&self, title: &str) -> Canvas {
        let width = 1000;
        let mut c = Canvas::new(width as usize, 3000, [255, 255, 255]);
        c.text(20, 12, &title.to_uppercase(), TEXT, INK, None);
        let Some(t0) = self.samples.first().map(|s| s.t_s) else {
            c.text(20, 40, "NO STATUS MESSAGES", TEXT, INK, None);
            return c.cropped(80);
        };
        let t1 = self.samples.last().map_or(t0, |s| s.t_s).max(t0 + 1e-3);
        let time = (0.0, t1 - t0);
        let rel = |s: &Sample| s.t_s - t0;
        let mut y = 40;

        // Health as a band: green ok, amber degraded, red failed.
        c.text(90, y, "HEALTH", TEXT, INK, None);
        let band = Axes {
            left: 90,
            top: y + 14,
            width: 860,
            height: 14,
            x: time,
            y: (0.0, 1.0),
        };
        for w in self.samples.windows(2) {
            let colour = match w[0].health {
                Status::HEALTH_OK => [60, 170, 80],
                Status::HEALTH_DEGRADED => [240, 170, 40],
                _ => [210, 50, 40],
            };
            let (x0, _) = band.to_px(rel(&w[0]), 0.0);
            let (x1, _) = band.to_px(rel(&w[1]), 0.0);
            for x in x0.floor() as i64..=(x1.ceil() as i64).max(x0.floor() as i64) {
                for yy in band.top..band.top + band.height {
                    if band.contains(x, yy) {
                        c.put(x, yy, colour);
                    }
                }
            }
        }
        c.rect(
            band.left - 1,
            band.top - 1,
            band.left + band.width,
            band.top + band.height,
            INK,
        );
        y = band.top + band.height + 36;

        // Stage latencies, p99 and p50 beside each other.
        for (which, label) in [(2usize, "STAGE LATENCY P99 (MS)"), (1, "STAGE LATENCY P50 (MS)")] {
            let series: Vec<(String, Vec<(f64, f64)>)> = (0..self.stage_names.len())
                .map(|i| {
                    let points = self
                        .samples
                        .iter()
                        .map(|s| {
                            let v = s
                                .stages
                                .iter()
                                .find(|st| st.0 == i)
                                .map_or(f64::NAN, |st| if which == 2 { st.2 } else { st.1 });
                            (rel(s), v)
                        })
                        .collect();
                    (self.stage_names[i].to_uppercase(), points)
                })
                .collect();
            y = panel(&mut c, y, label, time, &series, "");
        }

        // Frame rates from the cumulative counts (a count that falls is a restart: the line breaks there).
        let rate = |value: &dyn Fn(&Sample) -> i64| -> Vec<(f64, f64)> {
            self.samples
                .windows(2)
                .map(|w| {
                    let (a, b) = (value(&w[0]) as f64, value(&w[1]) as f64);
                    let dt = w[1].t_s - w[0].t_s;
                    let r = if b >= a && dt > 0.0 {
                        (b - a) / dt
                    } else {
                        f64::NAN
                    };
                    (rel(&w[1]), r)
                })
                .collect()
        };
        let received = self.counter_names.iter().position(|n| n == "frames_received");
        let mut rates = vec![
            ("FUSED".to_owned(), rate(&|s: &Sample| s.frames_fused)),
            ("DROPPED".to_owned(), rate(&|s: &Sample| s.frames_dropped)),
        ];
        if let Some(i) = received {
            rates.insert(0, ("RECEIVED".to_owned(), rate(&|s: &Sample| counter(s, i))));
        }
        y = panel(&mut c, y, "FRAMES PER SECOND", time, &rates, "");

        // Drops and errors: every such counter that moved, cumulative.
        let trouble: Vec<(String, Vec<(f64, f64)>)> = self
            .trouble()
            .into_iter()
            .map(|i| {
                let points = self
                    .samples
                    .iter()
                    .map(|s| (rel(s), counter(s, i) as f64))
                    .collect();
                (self.counter_names[i].to_uppercase(), points)
            })
            .collect();
        let none = if trouble.is_empty() {
            "NO DROP OR ERROR COUNTER MOVED"
        } else {
            ""
        };
        y = panel(
            &mut c,
            y,
            "DROPS AND ERRORS (CUMULATIVE COUNT)",
            time,
            &trouble,
            none,
        );

        let memory = vec![
            (
                "MAP".to_owned(),
                self.samples.iter().map(|s| (rel(s), s.map_used)).collect(),
            ),
            (
                "FRAME QUEUE".to_owned(),
                self.samples.iter().map(|s| (rel(s), s.queue_used)).collect(),
            ),
        ];
        y = panel(&mut c, y, "MEMORY AND DISK (% OF BUDGET)", time, &memory, "");
        c.text(
            90,
            y,
            &format!(
                "{} STATUS MESSAGES OVER {:.0} S (ONE IN {} KEPT)",
                self.seen,
                time.1,
                self.stride.max(1)
            ),
            TEXT,
            INK,
            None,
        );
        c.cropped(usize::try_from(y + 24).unwrap_or(0))
    }
}

impl StatusPlot {
    /// Drop and error counters that moved during the run (the drops-and-errors panel), by name.
    pub fn trouble_names(&self) -> Vec<&str> {
        self.trouble()
            .into_iter()
            .map(|i| self.counter_names[i].as_str())
            .collect()
    }

    fn trouble(&self) -> Vec<usize> {
        (0..self.counter_names.len())
            .filter(|&i| is_trouble(&self.counter_names[i]))
            .filter(|&i| {
                let first = self.samples.first().map_or(0, |s| counter(s, i));
                self.samples.iter().any(|s| counter(s, i) != first)
            })
            .collect()
    }
}

fn counter(s: &Sample, i: usize) -> i64 {
    s.counters.iter().find(|c| c.0 == i).map_or(0, |c| c.1)
}

/// The index of `name`, added if new and there is room.
fn intern(names: &mut Vec<String>, name: &str) -> Option<usize> {
    if let Some(i) = names.iter().position(|n| n == name) {
        return Some(i);
    }
    if names.len() >= StatusPlot::MAX_NAMES {
        return None;
    }
    names.push(name.chars().take(64).collect());
    Some(names.len() - 1)
}

/// One panel of lines over time with its legend under it; returns the y where the next one starts.
fn panel(
    c: &mut Canvas,
    y: i64,
    title: &str,
    time: (f64, f64),
    series: &[(String, Vec<(f64, f64)>)],
    empty_note: &str,
) -> i64 {
    // A series with no value at all (a frame queue with no budget) is left out, legend too.
    let series: Vec<&(String, Vec<(f64, f64)>)> = series
        .iter()
        .filter(|(_, p)| p.iter().any(|q| q.1.is_finite()))
        .collect();
    let finite = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .filter(|v| v.is_finite());
    let top = finite.fold(0.0f64, f64::max);
    let axes = Axes {
        left: 90,
        top: y + 20,
        width: 860,
        height: 150,
        x: time,
        y: (0.0, if top > 0.0 { top * 1.08 } else { 1.0 }),
    };
    axes.grid(c);
    for (k, (_, points)) in series.iter().enumerate() {
        plot::polyline(c, &axes, points, PALETTE[k % PALETTE.len()]);
    }
    axes.frame(c, "TIME (S)", title);
    if !empty_note.is_empty() {
        c.text(axes.left + 20, axes.top + 20, empty_note, TEXT, INK, None);
    }
    let entries: Vec<(String, [u8; 3])> = series
        .iter()
        .enumerate()
        .map(|(k, (name, _))| (name.clone(), PALETTE[k % PALETTE.len()]))
        .collect();
    let below = axes.top + axes.height + 44;
    plot::legend(c, axes.left, below, axes.left + axes.width, &entries) + 28
}

#[cfg(test)]
mod tests {
    use lcm_types::lookaround::{Counter, StageLatency};

    use super::*;

    fn status(t_s: i64, fused: i64, dropped_gap: i64) -> Vec<u8> {
        let counters = vec![
            Counter {
                name: "frames_received".into(),
                value: fused + dropped_gap,
            },
            Counter {
                name: "dropped_odometry_gap".into(),
                value: dropped_gap,
            },
        ];
        let stages = vec![StageLatency {
            name: "fuse".into(),
            p50_ns: 1_000_000,
            p99_ns: 3_000_000,
            samples: 10,
        }];
        Status {
            stamp_ns: t_s * 1_000_000_000,
            frames_fused: fused,
            num_counters: counters.len() as i16,
            counters,
            num_stages: stages.len() as i16,
            stages,
            map_budget_bytes: 100,
            map_used_bytes: 50,
            ..Status::default()
        }
        .encode_to_vec()
    }

    #[test]
    fn only_status_is_taken_and_past_the_limit_every_other_sample_goes() {
        let mut p = StatusPlot::new();
        assert!(!p.observe(&lcm_types::lookaround::Goal::default().encode_to_vec()));
        let mut broken = status(0, 0, 0);
        broken.truncate(20);
        assert!(p.observe(&broken));
        assert_eq!((p.decode_errors, p.len()), (1, 0));
        for t in 0..(StatusPlot::MAX_SAMPLES as i64 + 10) {
            assert!(p.observe(&status(t, 10 * t, 0)));
        }
        assert!(p.len() <= StatusPlot::MAX_SAMPLES);
        assert!(p.len() >= StatusPlot::MAX_SAMPLES / 2);
        assert_eq!(p.stride, 2);
        // The kept samples still span the whole run.
        assert_eq!(p.samples[0].t_s, 0.0);
        assert!(p.samples.last().expect("kept").t_s >= StatusPlot::MAX_SAMPLES as f64);
    }

    #[test]
    fn the_picture_draws_the_rates_and_the_drops_that_moved() {
        let mut p = StatusPlot::new();
        for t in 0..60 {
            p.observe(&status(t, 10 * t, t / 10));
        }
        let c = p.draw("robot.lcmlog");
        assert_eq!(c.width, 1000);
        assert!(c.height > 600, "{}", c.height);
        // Each series colour appears: fuse latency, received/fused/dropped rates, the drop counter, memory.
        let has = |colour: [u8; 3]| c.rgb.chunks(3).any(|px| px == colour);
        for (k, colour) in PALETTE.iter().take(3).enumerate() {
            assert!(has(*colour), "series {k} not drawn");
        }
        // A run where nothing was dropped says so instead of drawing an empty panel.
        let mut quiet = StatusPlot::new();
        for t in 0..10 {
            quiet.observe(&status(t, 10 * t, 0));
        }
        assert!(quiet.trouble_names().is_empty());
        assert_eq!(p.trouble_names(), ["dropped_odometry_gap"]);
    }
}
