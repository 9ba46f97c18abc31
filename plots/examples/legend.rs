//! Renders a legend with descenders (`j`, `p`, `y`, `g`) to look at: `cargo run -p plots --example legend -- OUT`.
use plots::{Figure, LineStyle, Panel, Series};

fn main() {
    let out = std::env::args().nth(1).unwrap_or_else(|| "legend".into());
    let series = [
        "round trip",
        "period jitter",
        "plant wake latency",
        "jjj ggg yyy",
    ]
    .iter()
    .enumerate()
    .map(|(i, l)| Series {
        label: l.to_string(),
        points: (0..50).map(|k| (k as f64, (k * (i + 1)) as f64)).collect(),
        style: LineStyle::solid(i + 1),
    })
    .collect();
    let mut figure = Figure::new(
        "legend",
        1,
        vec![Panel::over_time(
            "jitter by percentile",
            "latency [µs]",
            series,
        )],
    );
    figure.panel_size = (960, 540);
    plots::render(&figure, std::path::Path::new(&out)).unwrap();
}
