// Temporary: add a fitted lighting to a radiance checkpoint.
use selvedge_core::appearance::*;
use selvedge_core::checkpoint;
use selvedge_core::dataset::Dataset;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let ds = Dataset::load(std::path::Path::new(&a[1]), "train").unwrap();
    let mut m = checkpoint::load(std::path::Path::new(&a[2])).unwrap();
    let model = match a.get(4).map(String::as_str) {
        Some("linear") => LightingModel::Linear,
        Some("quadratic") => LightingModel::Quadratic,
        _ => LightingModel::Tangent,
    };
    let f = fit_dataset_lighting(&ds, &LightingFitOptions { model, ..Default::default() }).unwrap();
    println!("{}", serde_json::to_string(&f).unwrap());
    m.lighting = Some(f.lighting);
    if let Some(frac) = std::env::var("AMBIENT").ok().and_then(|v| v.parse::<f32>().ok()) {
        let mut l = f.lighting;
        let (k, y0) = (0.488_602_5f32, 0.282_094_8f32);
        for c in 0..3 {
            let e0 = l.coefficients[0][c] * y0; // E at +z (c_z = 0)
            l.coefficients[2][c] = (1.0 - frac) * e0 / k;
            l.coefficients[0][c] = frac * e0 / y0;
        }
        m.lighting = Some(l);
    }
    if a.get(4).map(String::as_str) == Some("truth") {
        let l = glam::DVec3::new(-0.55, 0.45, 0.70).normalize();
        let k = 0.488_602_511_902_919_9f64;
        let y0 = 0.282_094_791_773_878_1f64;
        let mut c = [[0f32; 3]; 9];
        c[0] = [(0.3 / y0) as f32; 3];
        c[1] = [(-0.75 * l.y / k) as f32; 3];
        c[2] = [(0.75 * l.z / k) as f32; 3];
        c[3] = [(-0.75 * l.x / k) as f32; 3];
        m.lighting = Some(SheetLighting { coefficients: c });
    }
    checkpoint::save(&m, std::path::Path::new(&a[3]), &[]).unwrap();
}
