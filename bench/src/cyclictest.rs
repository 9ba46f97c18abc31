//! The machine's floor: cyclictest's wake-up latency on the pipeline's period, under the
//! scheduling policy of the case it is set against (SCHED_FIFO at the loop's priority, or
//! SCHED_OTHER), so that the loop's jitter and misses can be compared with what any periodic
//! process with the same settings gets on this machine.

use std::fs::File;
use std::path::Path;
use std::process::{Command, Stdio};

use serde::Serialize;

use crate::error::BenchError;
use supervisor::Stop;
use supervisor::{Proc, Waited};

/// Histogram buckets (1 µs each); longer wake-ups are only counted, as overflows.
pub const HISTOGRAM_US: u64 = 10_000;
/// "Late" for the comparison with the pipeline's deadline misses (the plant's command budget).
pub const LATE_US: u64 = 1_000;

/// One cyclictest run. A percentile that falls among the overflows is reported as the
/// histogram's size ([`HISTOGRAM_US`]), a lower bound.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Wakeups {
    pub command: String,
    pub samples: u64,
    pub min_us: u64,
    pub avg_us: u64,
    pub p50_us: u64,
    pub p90_us: u64,
    pub p99_us: u64,
    pub p999_us: u64,
    pub max_us: u64,
    pub overflows: u64,
    /// Wake-ups more than [`LATE_US`] late.
    pub late: u64,
    pub late_share: f64,
}

/// Runs `cyclictest -m -i 2000 -D <seconds> -q -h 10000`, with `-p <priority>` for SCHED_FIFO,
/// its output kept in `out`.
pub fn run(
    seconds: u64,
    fifo_priority: Option<u8>,
    out: &Path,
    stop: &Stop,
) -> Result<Wakeups, BenchError> {
    let mut args = vec![
        "-m".to_string(),
        "-i".into(),
        "2000".into(),
        "-D".into(),
        seconds.to_string(),
        "-q".into(),
        "-h".into(),
        HISTOGRAM_US.to_string(),
    ];
    if let Some(p) = fifo_priority {
        args.extend(["-p".to_string(), p.to_string()]);
    }
    let command = format!("cyclictest {}", args.join(" "));
    // To a file, not a pipe: the histogram is 140 kB, more than a pipe holds, and cyclictest
    // writes it all at the end.
    let file = File::create(out).map_err(BenchError::io(format!("creating {}", out.display())))?;
    let mut proc = Proc::spawn(
        "cyclictest",
        Command::new("cyclictest")
            .args(&args)
            .stdin(Stdio::null())
            .stdout(file),
    )?;
    let limit_s = seconds + 10;
    match proc.wait(rt::now_ns() + limit_s * 1_000_000_000, Some(stop))? {
        Waited::Exited => {}
        Waited::Deadline => {
            return Err(BenchError::Timeout {
                name: "cyclictest".into(),
                seconds: limit_s,
            });
        }
        Waited::Stopped => return Err(BenchError::Interrupted),
    }
    let exit = proc.exit().expect("reaped by the wait");
    if !exit.success() {
        return Err(BenchError::Failed {
            name: "cyclictest".into(),
            status: exit.describe(),
            hint: Some(format!("see {}", out.display())),
        });
    }
    let text = std::fs::read_to_string(out)
        .map_err(BenchError::io(format!("reading {}", out.display())))?;
    parse(&text, command).map_err(|detail| BenchError::Parse {
        path: out.to_path_buf(),
        detail,
    })
}

/// Reads cyclictest's `-q -h` output: lines `<µs> <count>...` (one count per thread) and the
/// `# Min/Avg/Max Latencies` and `# Histogram Overflows` lines.
pub fn parse(text: &str, command: String) -> Result<Wakeups, String> {
    let mut counts = Vec::new();
    let (mut min, mut avg, mut max, mut overflows) = (None, None, None, None);
    for line in text.lines() {
        if let Some(comment) = line.strip_prefix('#') {
            let Some((key, values)) = comment.split_once(':') else {
                continue;
            };
            let parsed = values
                .split_whitespace()
                .map(str::parse::<u64>)
                .collect::<Result<Vec<_>, _>>();
            let slot = match key.trim() {
                "Min Latencies" => &mut min,
                "Avg Latencies" => &mut avg,
                "Max Latencies" => &mut max,
                "Histogram Overflows" => &mut overflows,
                _ => continue,
            };
            let values = parsed.map_err(|_| format!("unreadable line `{line}`"))?;
            *slot = Some(values);
            continue;
        }
        let mut fields = line.split_whitespace().map(str::parse::<u64>);
        let (Some(Ok(us)), rest) = (fields.next(), fields) else {
            continue;
        };
        let count: u64 = rest
            .sum::<Result<u64, _>>()
            .map_err(|_| format!("unreadable histogram line `{line}`"))?;
        if us as usize != counts.len() {
            return Err(format!("histogram line `{line}` out of order"));
        }
        counts.push(count);
    }
    let missing = |what| format!("no `{what}` line; was cyclictest run with -q -h?");
    let overflows: u64 = overflows
        .ok_or_else(|| missing("# Histogram Overflows"))?
        .iter()
        .sum();
    let max_us = max
        .ok_or_else(|| missing("# Max Latencies"))?
        .into_iter()
        .max()
        .unwrap_or(0);
    if counts.is_empty() {
        return Err(missing("<µs> <count>"));
    }
    let samples = counts.iter().sum::<u64>() + overflows;
    let quantile = |q: f64| {
        let rank = ((q * samples as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (us, &c) in counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return us as u64;
            }
        }
        counts.len() as u64
    };
    let late = counts.iter().skip(LATE_US as usize + 1).sum::<u64>() + overflows;
    Ok(Wakeups {
        command,
        samples,
        min_us: min.and_then(|v| v.into_iter().min()).unwrap_or(0),
        avg_us: avg.and_then(|v| v.into_iter().max()).unwrap_or(0),
        p50_us: quantile(0.5),
        p90_us: quantile(0.9),
        p99_us: quantile(0.99),
        p999_us: quantile(0.999),
        max_us,
        overflows,
        late,
        late_share: late as f64 / samples.max(1) as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_histogram_and_its_overflows() {
        let mut text = String::from("# /dev/cpu_dma_latency set to 0us\n# Histogram\n");
        // 1000 wake-ups: 900 at 50 µs, 90 at 80 µs, 8 at 1500 µs, 2 beyond the histogram.
        for us in 0..2000 {
            let c = match us {
                50 => 900,
                80 => 90,
                1500 => 8,
                _ => 0,
            };
            text.push_str(&format!("{us:06} {c:06}\n"));
        }
        text.push_str(
            "# Total: 000000998\n# Min Latencies: 00050\n# Avg Latencies: 00090\n\
             # Max Latencies: 31000\n# Histogram Overflows: 00002\n\
             # Histogram Overflow at cycle number:\n# Thread 0: 00017 00342\n",
        );
        let w = parse(&text, "cyclictest".into()).unwrap();
        assert_eq!(w.samples, 1000);
        assert_eq!((w.p50_us, w.p90_us, w.p99_us), (50, 50, 80));
        assert_eq!(w.p999_us, 2000, "among the overflows: the histogram's end");
        assert_eq!((w.min_us, w.avg_us, w.max_us), (50, 90, 31000));
        assert_eq!(w.late, 10);
        assert!((w.late_share - 0.01).abs() < 1e-12);
    }

    #[test]
    fn output_without_a_histogram_is_refused() {
        assert!(parse("# Max Latencies: 00100\n", "c".into()).is_err());
    }
}
