//! The pipeline benchmark's report: each case beside the machine's floor (cyclictest, the
//! transport's round trip, the lockstep episode's compute).

use std::fmt::Write as _;
use std::path::Path;

use bus::WaitStrategy;
use serde_json::json;

use super::format::{floor_us, percent, times, us};
use super::{RESOLUTION, Report, Target, targets_md, write_json};
use crate::cyclictest;
use crate::error::BenchError;
use crate::machine::Machine;
use crate::matrix::Settings;
use crate::output;
use crate::pipeline::{CaseResult, PipelineRun};
use crate::plot;

/// Writes `pipeline.json`, `pipeline.md`, the default case's jitter plot and the chart of the
/// wait strategies' round trips.
pub fn pipeline(
    dir: &Path,
    machine: &Machine,
    command: &str,
    run: &PipelineRun,
) -> Result<Report, BenchError> {
    let default_dir = dir.join(Settings::DEFAULT.name());
    for ext in ["png", "svg"] {
        let from = default_dir.join(format!("jitter.{ext}"));
        if from.is_file() {
            let to = dir.join(format!("pipeline-jitter.{ext}"));
            std::fs::copy(&from, &to)
                .map_err(BenchError::io(format!("copying {}", from.display())))?;
        }
    }
    let mut curves = Vec::new();
    for wait in [
        WaitStrategy::Predictive,
        WaitStrategy::Event,
        WaitStrategy::Spin,
    ] {
        let settings = Settings {
            wait,
            ..Settings::DEFAULT
        };
        if run.case(&settings).is_some_and(|c| c.summary.is_some()) {
            let path = dir.join(settings.name()).join("latency.hgrm");
            curves.push((settings.name(), plot::hgrm_curve(&path)?));
        }
    }
    if !curves.is_empty() {
        plot::percentiles(
            "quadloop pipeline: plant-measured round trip by wait strategy (pinned, idle)",
            curves,
            &dir.join("pipeline-wait-strategies"),
        )?;
    }
    let targets = pipeline_targets(run);

    let mut md = String::new();
    let c = &run.config;
    let _ = writeln!(md, "## The pipeline under each setting\n");
    let _ = writeln!(
        md,
        "`{command}` on {}.\n\nEach case flies the nominal scenario for {} s ({} periods of 2 ms) \
         with plant, controller and monitor started as `scripts/launch.sh` starts them, on a \
         domain of its own. Round trip: state publish to command in hand, as the plant measures \
         it; jitter: `|period - 2 ms|` between consecutive states; misses: commands that missed \
         the 1 ms budget, per served period; missed ticks: periods the plant overran. CPU: each \
         process's CPU time (`wait4`) over its lifetime, as a share of one core (the monitor's \
         includes drawing its plots at the end). Loaded: {}. The last two columns set each case \
         against cyclictest on the same machine state.\n",
        machine.summary(),
        c.seconds,
        c.seconds * 500,
        run.load
    );
    let _ = writeln!(
        md,
        "| case | RT p50 | RT p99 | RT p99.9 | RT max | jitter p50 | jitter p99 | jitter p99.9 | \
         misses | missed ticks | CPU plant | CPU controller | CPU monitor | jitter p99.9 ÷ \
         cyclictest p99.9 | miss rate ÷ cyclictest > 1 ms |"
    );
    let _ = writeln!(
        md,
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for case in &run.cases {
        let _ = writeln!(md, "{}", case_row(case, run));
    }
    // The floor beside the loop's jitter and misses: cyclictest's wake-up latency in the jitter
    // columns, its share of wake-ups late by more than 1 ms in the misses column.
    for f in &run.cyclictest {
        let w = &f.wakeups;
        let _ = writeln!(
            md,
            "| *cyclictest wake-up latency, {}, {} machine* | | | | | {} | {} | {} | {} late > 1 ms | | | | | | |",
            f.policy(),
            f.machine,
            floor_us(w.p50_us),
            floor_us(w.p99_us),
            floor_us(w.p999_us),
            percent(w.late_share)
        );
    }
    let t = &run.transport;
    let _ = writeln!(
        md,
        "\nThe iceoryx2 round trip between two processes in this run (the transport benchmark's \
         code, 20 000 polling and 5 000 event round trips): polling p50 {}, p99 {}; event \
         wake-ups p50 {}, p99 {}, so one event hop (a kernel wake-up) costs about {} at p50.\n\n{RESOLUTION}",
        us(t.polling_ns.p50),
        us(t.polling_ns.p99),
        us(t.event_ns.p50),
        us(t.event_ns.p99),
        us(t.event_ns.p50 / 2)
    );
    let _ = writeln!(
        md,
        "\ncyclictest (`{} [-p N]`, one thread, under each case's policy: `-p {}` where the \
         default resolves to SCHED_FIFO; it holds `/dev/cpu_dma_latency` at 0 like \
         `--no-idle-states`), wake-up latency:\n\n\
         | policy | machine | p50 | p90 | p99 | p99.9 | max | late > 1 ms |\n\
         |---|---|---:|---:|---:|---:|---:|---:|",
        run.cyclictest.first().map_or("cyclictest", |f| f
            .wakeups
            .command
            .split(" -p")
            .next()
            .unwrap_or("")),
        rt::LOOP_PRIORITY
    );
    for f in &run.cyclictest {
        let w = &f.wakeups;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} ({} of {}) |",
            f.policy(),
            f.machine,
            floor_us(w.p50_us),
            floor_us(w.p90_us),
            floor_us(w.p99_us),
            floor_us(w.p999_us),
            floor_us(w.max_us),
            percent(w.late_share),
            w.late,
            w.samples
        );
    }
    md.push('\n');
    if let Some(l) = &run.lockstep {
        lockstep_md(&mut md, l, &run.transport);
    }
    for (file, alt) in [
        (
            "pipeline-jitter.png",
            "period jitter over time, default case",
        ),
        (
            "pipeline-wait-strategies.png",
            "round trip by wait strategy",
        ),
    ] {
        if dir.join(file).is_file() {
            let _ = writeln!(md, "![{alt}]({file})\n");
        }
    }
    targets_md(&mut md, &targets);

    let cases: Vec<_> = run
        .cases
        .iter()
        .map(|case| {
            let (jitter, misses) = against_floor(case, run);
            let mut v = serde_json::to_value(case).expect("a case serialises");
            v["jitter_p999_vs_cyclictest_p999"] = json!(jitter);
            v["miss_rate_vs_cyclictest_late_share"] = json!(misses);
            v
        })
        .collect();
    let value = json!({
        "schema": "quadloop.bench.pipeline.v2",
        "machine": machine,
        "command": command,
        "config": run.config,
        "load": run.load,
        "cyclictest_late_us": cyclictest::LATE_US,
        "cyclictest": run.cyclictest,
        "transport": run.transport,
        "lockstep": run.lockstep,
        "cases": cases,
        "targets": targets,
    });
    write_json(dir, "pipeline.json", &value)?;
    output::write(dir, "pipeline.md", &md)?;
    Ok(Report {
        markdown: md,
        json: value,
        targets,
    })
}

fn case_row(case: &CaseResult, run: &PipelineRun) -> String {
    let (Some(s), Some(cpu)) = (&case.summary, &case.cpu) else {
        let error = case.error.as_deref().unwrap_or("no figures");
        return format!("| {} | failed: {} |", case.name, error.replace('|', "/"));
    };
    let (jitter, misses) = against_floor(case, run);
    let (l, j) = (&s.latency_ns, &s.period_jitter_ns);
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} ({}) | {} | {} | {} | {} | {} | {} |",
        case.name,
        us(l.p50),
        us(l.p99),
        us(l.p999),
        us(l.max),
        us(j.p50),
        us(j.p99),
        us(j.p999),
        percent(s.deadline_miss_rate),
        s.deadline_misses,
        s.missed_ticks,
        percent(cpu.plant.share),
        percent(cpu.controller.share),
        percent(cpu.monitor.share),
        times(jitter),
        times(misses)
    )
}

fn lockstep_md(
    md: &mut String,
    l: &crate::pipeline::Lockstep,
    t: &crate::pipeline::TransportFloor,
) {
    let ms = |s: f64| format!("{:.1} ms", s * 1e3);
    let list = |v: &[f64]| v.iter().map(|&s| ms(s)).collect::<Vec<_>>().join(", ");
    let _ = writeln!(
        md,
        "### Lockstep\n\nThe nominal 10 s episode ({} periods) in lockstep with the default \
         settings, {} flights on the idle machine. Wall time from the first state to the last \
         (the monitor's `wall_time_s`): {}; median **{}**. Floor: {} periods x the polling round \
         trip's p50 ({}) + the same episode computed in process by `runner::fly` ({}) = {}; the \
         median is **{}** of it. CPU time over each process's whole life ({}, start-up and \
         readiness wait included): plant {}, controller {}.\n",
        l.periods,
        l.wall_s.len(),
        list(&l.wall_s),
        ms(l.median_wall_s),
        l.periods,
        us(t.polling_ns.p50),
        ms(l.compute_s),
        ms(l.floor_s),
        times(Some(l.ratio)),
        list(&l.life_s),
        list(&l.cpu_plant_s),
        list(&l.cpu_controller_s),
    );
    for e in &l.errors {
        let _ = writeln!(md, "- a lockstep flight failed: {e}");
    }
}

/// A case's jitter p99.9 over cyclictest's p99.9, and its miss rate over cyclictest's share of
/// wake-ups late by more than 1 ms, on the same machine state under the same policy.
fn against_floor(case: &CaseResult, run: &PipelineRun) -> (Option<f64>, Option<f64>) {
    let (Some(s), Some(w)) = (&case.summary, run.floor(&case.settings)) else {
        return (None, None);
    };
    let jitter = (w.p999_us > 0).then(|| s.period_jitter_ns.p999 as f64 / (w.p999_us as f64 * 1e3));
    let misses = (w.late_share > 0.0).then(|| s.deadline_miss_rate / w.late_share);
    (jitter, misses)
}

fn pipeline_targets(run: &PipelineRun) -> Vec<Target> {
    let mut targets = Vec::new();
    let poll = run.transport.polling_ns.p50;
    for loaded in [false, true] {
        let settings = Settings::default_on(loaded);
        let Some(case) = run.case(&settings) else {
            continue;
        };
        let on = format!("default case, {} machine", settings.machine());
        let (Some(s), Some(cpu), Some(w)) = (&case.summary, &case.cpu, run.floor(&settings)) else {
            targets.push(Target {
                target: format!("pipeline targets ({on})"),
                measured: format!(
                    "no figures: {}",
                    case.error.as_deref().unwrap_or("the case failed")
                ),
                met: false,
            });
            continue;
        };
        let (jitter999, misses) = against_floor(case, run);
        let jitter99 =
            (w.p99_us > 0).then(|| s.period_jitter_ns.p99 as f64 / (w.p99_us as f64 * 1e3));
        let busiest = cpu.plant.share.max(cpu.controller.share);
        let rt50 = s.latency_ns.p50 as f64 / poll.max(1) as f64;
        let per_sample = s.plant_heap_allocations as f64 / s.state.published.max(1) as f64;
        targets.extend([
            Target {
                target: format!("round-trip p50 ≤ 2× the polling round trip's p50 ({on})"),
                measured: format!(
                    "{} vs {}: {}",
                    us(s.latency_ns.p50),
                    us(poll),
                    times(Some(rt50))
                ),
                met: rt50 <= 2.0,
            },
            Target {
                target: format!("round-trip p99 ≤ 50 µs ({on})"),
                measured: us(s.latency_ns.p99),
                met: s.latency_ns.p99 <= 50_000,
            },
            Target {
                target: format!("≤ 10 % of a core per loop process ({on})"),
                measured: format!(
                    "plant {}, controller {}",
                    percent(cpu.plant.share),
                    percent(cpu.controller.share)
                ),
                met: busiest <= 0.10,
            },
            Target {
                target: format!("period jitter p99 within 1.5× cyclictest's p99 ({on})"),
                measured: format!(
                    "{} vs {}: {}",
                    us(s.period_jitter_ns.p99),
                    floor_us(w.p99_us),
                    times(jitter99)
                ),
                met: jitter99.map_or(s.period_jitter_ns.p99 < 1_000, |r| r <= 1.5),
            },
            Target {
                target: format!("period jitter p99.9 within 1.5× cyclictest's p99.9 ({on})"),
                measured: format!(
                    "{} vs {}: {}",
                    us(s.period_jitter_ns.p999),
                    floor_us(w.p999_us),
                    times(jitter999)
                ),
                met: jitter999.is_some_and(|r| r <= 1.5),
            },
            Target {
                target: format!(
                    "deadline-miss rate no worse than cyclictest's share late by > 1 ms ({on})"
                ),
                measured: format!(
                    "{} vs {}",
                    percent(s.deadline_miss_rate),
                    percent(w.late_share)
                ),
                met: misses.map_or(s.deadline_miss_rate == 0.0, |r| r <= 1.0),
            },
            Target {
                target: format!("0 heap allocations per published sample ({on})"),
                measured: format!(
                    "plant {per_sample:.3} per state ({} for {}), controller {} in the loop{}",
                    s.plant_heap_allocations,
                    s.state.published,
                    s.controller_heap_allocations,
                    if per_sample > 0.0 {
                        "; iceoryx2 0.10 allocates one Rc per loaned sample (each state, and \
                         each warm-up ping the plant sends before it) and offers no publish \
                         path without it (docs/pipeline.md, Heap allocations)"
                    } else {
                        ""
                    }
                ),
                met: s.plant_heap_allocations == 0,
            },
        ]);
    }
    if let Some(l) = &run.lockstep {
        targets.push(Target {
            target: "lockstep 10 s episode within 2× of (5000 × polling round trip + compute)"
                .into(),
            measured: format!(
                "{:.1} ms vs {:.1} ms: {}",
                l.median_wall_s * 1e3,
                l.floor_s * 1e3,
                times(Some(l.ratio))
            ),
            met: l.ratio <= 2.0,
        });
    }
    targets
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_floor_gives_no_ratio() {
        let run = PipelineRun {
            config: crate::pipeline::PipelineConfig {
                seconds: 1,
                quick: true,
            },
            load: "",
            transport: crate::pipeline::TransportFloor {
                polling_ns: Default::default(),
                event_ns: Default::default(),
            },
            cyclictest: Vec::new(),
            cases: Vec::new(),
            lockstep: None,
        };
        let case = CaseResult {
            name: "x".into(),
            settings: Settings::DEFAULT,
            domain: "d".into(),
            cpu: None,
            summary: None,
            error: Some("a | b".into()),
        };
        assert_eq!(against_floor(&case, &run), (None, None));
        assert_eq!(case_row(&case, &run), "| x | failed: a / b |");
    }
}
