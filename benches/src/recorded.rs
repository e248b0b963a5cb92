//! The frames every bench streams: a simulated sequence recorded into memory up front, so
//! that rendering never sits inside a measurement.

use dfinenet_sim::{Camera, SensorModel, SequenceConfig, Simulation};

/// A sensor frame kept in memory: RGB8 and TUM-style u16 depth (5000 units per metre).
pub struct Recorded {
    /// RGB8, packed.
    pub rgb: Vec<u8>,
    /// Depth, u16, 5000 units per metre, packed.
    pub depth: Vec<u16>,
}

/// `n` frames of the simulated room sequence (seed 77, paper sensor) at `width`×`height`,
/// with TUM fr1 intrinsics scaled to that size.
///
/// # Errors
/// The simulator refused the config.
pub fn record(width: u32, height: u32, n: usize) -> Result<Vec<Recorded>, Box<dyn std::error::Error>> {
    record_with(width, height, n, SensorModel::PAPER)
}

/// [`record`] with another sensor model.
///
/// # Errors
/// The simulator refused the config.
pub fn record_with(
    width: u32,
    height: u32,
    n: usize,
    sensor: SensorModel,
) -> Result<Vec<Recorded>, Box<dyn std::error::Error>> {
    let camera = Camera {
        width,
        height,
        fx: 517.3 * f64::from(width) / 640.0,
        fy: 516.5 * f64::from(height) / 480.0,
        cx: 318.6 * f64::from(width) / 640.0,
        cy: 255.3 * f64::from(height) / 480.0,
    };
    let sim = Simulation::new(SequenceConfig {
        frames: n,
        seed: 77,
        camera,
        sensors: vec![sensor],
        ..SequenceConfig::default()
    })?;
    Ok((0..n)
        .map(|k| {
            let f = sim.frame(k);
            let depth = dfinenet_sim::sequence::encode_depth(&f.sensors[0], 5000.0);
            Recorded { rgb: f.rendered.rgb, depth }
        })
        .collect())
}
