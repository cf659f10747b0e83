//! Flags the seeded starts of a random scenario that are proven unrecoverable
//! (`encircle_core::recoverable::unrecoverable_pair`) and prints them as one JSON line:
//! `{"n": N, "margin": D, "unrecoverable": {"SEED": [i, j], ...}}` (only flagged seeds).
//!
//! `cargo run --release --example recoverable_starts -- SCENARIO N FIRST_SEED COUNT MARGIN`
//! (the study `examples/swarm_study.py` calls it; MARGIN is the collision radius [m]).

use encircle_core::recoverable::unrecoverable_pair;
use encircle_core::scenario::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [name, n, first, count, margin] = args.as_slice() else {
        return Err("usage: recoverable_starts SCENARIO N FIRST_SEED COUNT MARGIN".into());
    };
    let n: usize = n.parse()?;
    let (first, count, margin): (u64, u64, f64) = (first.parse()?, count.parse()?, margin.parse()?);
    let scenario = Scenario::load(name)?.with_num_pursuers(n)?;
    let p = scenario.params;
    let flagged: Vec<String> = (first..first + count)
        .filter_map(|seed| {
            let start = scenario.initial_states(seed);
            unrecoverable_pair(&start, p.speed, p.accel_max, margin)
                .map(|(i, j)| format!("\"{seed}\": [{i}, {j}]"))
        })
        .collect();
    println!(
        "{{\"n\": {n}, \"margin\": {margin}, \"unrecoverable\": {{{}}}}}",
        flagged.join(", ")
    );
    Ok(())
}
