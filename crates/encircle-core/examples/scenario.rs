//! Runs a built-in or TOML scenario and prints its episode summary.
//!
//! `cargo run --release --example scenario -- paper-six [k] [boundary_layer]`

use encircle_core::env::config::{ControlSpec, EnvConfig};
use encircle_core::laws::control::ControlMode;
use encircle_core::scenario::Scenario;
use encircle_core::trajectory::simulate;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let mut s = Scenario::load(args.get(1).map_or("paper-six", String::as_str))?;
    if let Some(k) = args.get(2) {
        s.params.k = k.parse()?;
    }
    if let Some(phi) = args.get(3) {
        s.params.boundary_layer = phi.parse()?;
    }
    let steps = (s.duration / s.dt).round() as usize;
    let settings = EnvConfig {
        scenario: s.clone(),
        control: ControlSpec::All(ControlMode::Analytic),
        ..EnvConfig::default()
    }
    .resolve_settings()?;
    let traj = simulate(&settings, &s.initial_states(0), s.target, steps)?;
    println!("{}: {:#?}", s.name, traj.summary);
    Ok(())
}
