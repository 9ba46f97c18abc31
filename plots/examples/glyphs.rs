use plotters::prelude::*;
fn main() {
    let root = BitMapBackend::new("/tmp/fl-glyphs.png", (700, 400)).into_drawing_area();
    root.fill(&WHITE).unwrap();
    let mut y = 5;
    for family in ["sans-serif", "DejaVu Sans", "DejaVu Sans Mono", "serif"] {
        for size in [10.0, 12.0, 13.0, 14.0, 16.0, 20.0] {
            root.draw(&Text::new(format!("{family} {size}: period jitter jjj ij gjy"), (5, y), (family, size).into_font())).unwrap();
            y += size as i32 + 3;
        }
    }
    root.present().unwrap();
}
