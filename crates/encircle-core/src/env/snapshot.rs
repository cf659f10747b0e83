//! Env snapshots: an [`EnvBatch`] mid-episode as bytes, and back.
//!
//! A snapshot holds everything that determines the batch's future: every world (positions,
//! headings, target, the last sensing and law evaluation, the metrics accumulators, the
//! simulated time and step count, the positions of its random streams, its obstacles, its
//! progress through the schedule of joining and leaving pursuers, the actuator lag's state
//! and, with perturbed sensing, the past states, perceived targets and each pursuer's last
//! picture of the swarm, [`crate::perturbations::sensing::Perception`]), which pursuers are in
//! their episode, the decisions taken, the last outputs (observations, rewards, flags,
//! `final_obs`), the configuration (as TOML, which round-trips every float exactly) and the
//! autoreset mode. A batch restored from it steps to the same bits as the original.
//!
//! Format: a header (`MAGIC`, [`SNAPSHOT_VERSION`], the CRC-32 of the body's bytes) then the
//! body, both in postcard (floats as their IEEE bytes). Reading checks the header, the body's
//! checksum (CRC-32 detects every error of up to 32 consecutive bits, so any single flipped bit
//! or byte is refused, not loaded as a slightly different state), that the body decodes with
//! nothing left over, that every float is finite where the state must be (all but the
//! closest-approach distances, +inf while no pair came within reach) and non-negative where
//! it cannot be negative (distances, clocks, the metrics' integrals: `finite`), every length
//! and index against the configuration, and (when restoring into an
//! existing batch) that the configuration, batch size and autoreset mode are the batch's; any
//! failure is an [`EncircleError::Snapshot`] saying what is wrong, and nothing is changed.

use serde::{Deserialize, Serialize};

mod finite;

use super::{EnvBatch, OutputBuffers, Outputs};
use crate::env::config::{AutoReset, EnvConfig, RunOptions};
use crate::error::{EncircleError, Result};
use crate::world::World;

/// The first bytes of every snapshot.
const MAGIC: [u8; 8] = *b"encircle";

/// The format version this build writes and reads. 2: worlds carry the target's motion
/// state ([`crate::perturbations::target_motion`]), their obstacles and the per-pursuer obstacle-collision
/// flags and times ([`crate::perturbations::obstacles`]), their progress through the schedule of joining
/// and leaving pursuers ([`crate::perturbations::schedule`]), the actuator lag's state
/// ([`crate::perturbations::actuator`]) and the sensing state ([`crate::perturbations::sensing`]). 3: the header carries
/// the body's CRC-32.
pub const SNAPSHOT_VERSION: u32 = 3;

#[derive(Serialize, Deserialize)]
struct Header {
    magic: [u8; 8],
    version: u32,
    /// `crc32fast::hash` of the body's bytes.
    checksum: u32,
}

/// The body of [`SNAPSHOT_VERSION`].
#[derive(Serialize, Deserialize)]
struct Body {
    /// [`EnvConfig::to_toml`].
    config: String,
    /// [`AutoReset::name`].
    autoreset: String,
    /// [`RunOptions::threads`]: not state (results do not depend on it), kept so that a batch
    /// rebuilt from the snapshot runs as the original did.
    threads: usize,
    worlds: Vec<World>,
    alive: Vec<bool>,
    elapsed: Vec<u32>,
    outputs: OutputBuffers,
}

/// How to build a batch that a snapshot can be restored into: what
/// [`EnvBatch::snapshot_setup`] reads from one.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotSetup {
    /// Number of environments E.
    pub num_envs: usize,
    /// The configuration.
    pub config: EnvConfig,
    /// How the batch ran.
    pub options: RunOptions,
}

fn decode(bytes: &[u8]) -> Result<(Body, SnapshotSetup)> {
    let corrupt = |e: postcard::Error| EncircleError::snapshot(format!("corrupt bytes ({e})"));
    let (header, rest) = postcard::take_from_bytes::<Header>(bytes)
        .ok()
        .filter(|(h, _)| h.magic == MAGIC)
        .ok_or_else(|| {
            EncircleError::snapshot("not an encircle env snapshot (its first bytes are wrong)")
        })?;
    if header.version != SNAPSHOT_VERSION {
        return Err(EncircleError::snapshot(format!(
            "format version {}, but this encircle reads version {SNAPSHOT_VERSION}",
            header.version
        )));
    }
    let checksum = crc32fast::hash(rest);
    if checksum != header.checksum {
        return Err(EncircleError::snapshot(format!(
            "corrupt bytes (the body's CRC-32 is {checksum:#010x}, the header says {:#010x})",
            header.checksum
        )));
    }
    let (body, rest) = postcard::take_from_bytes::<Body>(rest).map_err(corrupt)?;
    if !rest.is_empty() {
        return Err(EncircleError::snapshot(format!(
            "corrupt bytes ({} bytes after the end)",
            rest.len()
        )));
    }
    // After the checksum: what a resealed (or hand-made) snapshot could still get wrong.
    if let Some(found) = finite::first_bad_float(&body) {
        return Err(EncircleError::snapshot(format!("corrupt: {found}")));
    }
    let config = EnvConfig::from_toml(&body.config).map_err(|e| {
        EncircleError::snapshot(format!("corrupt: its configuration is not valid ({e})"))
    })?;
    let autoreset = AutoReset::parse(&body.autoreset)
        .map_err(|e| EncircleError::snapshot(format!("corrupt: {e}")))?;
    let setup = SnapshotSetup {
        num_envs: body.worlds.len(),
        config,
        options: RunOptions {
            threads: body.threads,
            autoreset,
        },
    };
    Ok((body, setup))
}

/// The first field whose value differs between two configurations, as a message.
fn config_difference(snapshot: &EnvConfig, here: &EnvConfig) -> String {
    let table = |c: &EnvConfig| {
        c.to_toml()
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .unwrap_or_default()
    };
    let (a, b) = (table(snapshot), table(here));
    let show = |v: Option<&toml::Value>| {
        let text = v.map_or_else(|| "the default".to_owned(), ToString::to_string);
        match text.char_indices().nth(60) {
            Some((cut, _)) => format!("{}...", &text[..cut]),
            None => text,
        }
    };
    a.keys()
        .chain(b.keys())
        .find(|k| a.get(*k) != b.get(*k))
        .map_or_else(
            || "its configuration differs from this env's".to_owned(),
            |k| {
                format!(
                    "its configuration differs from this env's in `{k}`: {} in the snapshot, {} here",
                    show(a.get(k)),
                    show(b.get(k))
                )
            },
        )
}

impl EnvBatch {
    /// The batch's state with its last outputs `out` (see the module documentation) as bytes.
    pub fn snapshot(&self, out: &Outputs<'_>) -> Result<Vec<u8>> {
        self.check_finished()?;
        self.check_outputs(out)?;
        let body = Body {
            config: self.config.to_toml()?,
            autoreset: self.options.autoreset.name().to_owned(),
            threads: self.options.threads,
            worlds: self.sim.worlds().to_vec(),
            alive: self.alive.clone(),
            elapsed: self.elapsed.clone(),
            outputs: OutputBuffers::copy_of(out),
        };
        let fail = |e: postcard::Error| EncircleError::snapshot(format!("cannot encode ({e})"));
        let body = postcard::to_allocvec(&body).map_err(fail)?;
        let header = Header {
            magic: MAGIC,
            version: SNAPSHOT_VERSION,
            checksum: crc32fast::hash(&body),
        };
        let mut bytes = postcard::to_allocvec(&header).map_err(fail)?;
        bytes.extend(body);
        Ok(bytes)
    }

    /// What a batch needs to be built with for `bytes` to be restored into it; checks the
    /// whole snapshot.
    pub fn snapshot_setup(bytes: &[u8]) -> Result<SnapshotSetup> {
        decode(bytes).map(|(_, setup)| setup)
    }

    /// Puts the batch and its outputs `out` into the state `bytes` were taken in. The snapshot
    /// must come from a batch of the same configuration, size and autoreset mode; if anything
    /// does not fit, the error says what and nothing is changed.
    pub fn restore(&mut self, bytes: &[u8], out: &mut Outputs<'_>) -> Result<()> {
        self.check_outputs(out)?;
        let (mut body, setup) = decode(bytes)?;
        if setup.config != self.config {
            return Err(EncircleError::snapshot(config_difference(
                &setup.config,
                &self.config,
            )));
        }
        if setup.num_envs != self.num_envs() {
            return Err(EncircleError::snapshot(format!(
                "it holds {} environments, this env {}",
                setup.num_envs,
                self.num_envs()
            )));
        }
        if setup.options.autoreset != self.options.autoreset {
            return Err(EncircleError::snapshot(format!(
                "its autoreset_mode is \"{}\", this env's \"{}\"",
                setup.options.autoreset.name(),
                self.options.autoreset.name()
            )));
        }
        let (e, n) = (self.num_envs(), self.num_pursuers());
        if body.alive.len() != e * n || body.elapsed.len() != e {
            return Err(EncircleError::snapshot(
                "corrupt: the episode flags do not fit the batch",
            ));
        }
        self.check_outputs(&body.outputs.view())
            .map_err(|err| EncircleError::snapshot(format!("corrupt: {err}")))?;
        let worlds = self.sim.restored_worlds(std::mem::take(&mut body.worlds))?;
        // Everything is checked: from here on nothing fails.
        self.sim.replace_worlds(worlds);
        self.alive = body.alive;
        self.elapsed = body.elapsed;
        self.unfinished.fill(false);
        body.outputs.copy_into(out);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::config::ControlSpec;
    use crate::env::episode::CollisionPolicy;
    use crate::laws::control::ControlMode;
    use crate::scenario::env_rng;
    use rand::RngExt;

    fn config() -> EnvConfig {
        EnvConfig {
            control: ControlSpec::All(ControlMode::Residual),
            on_collision: CollisionPolicy::Terminate,
            // Short episodes and a wide collision radius: collisions and autoresets happen.
            max_time: 5.0,
            collision_radius: 40.0,
            ..EnvConfig::default()
        }
    }

    fn random_actions(rng: &mut rand_chacha::ChaCha8Rng, len: usize) -> Vec<f64> {
        (0..len).map(|_| rng.random_range(-1.0..=1.0)).collect()
    }

    #[test]
    fn a_restored_batch_steps_to_the_same_bits() {
        let options = RunOptions::default();
        let mut original = EnvBatch::new(3, config(), options).unwrap();
        let mut out = OutputBuffers::for_env(&original);
        original.reset(Some(7), &mut out.view()).unwrap();
        let mut rng = env_rng(1, 0);
        let len = original.num_envs() * original.num_pursuers();
        for _ in 0..30 {
            original
                .step(Some(&random_actions(&mut rng, len)), &mut out.view())
                .unwrap();
        }
        let bytes = original.snapshot(&out.view()).unwrap();
        let setup = EnvBatch::snapshot_setup(&bytes).unwrap();
        assert_eq!((setup.num_envs, &setup.config), (3, original.config()));
        let mut copy = EnvBatch::new(setup.num_envs, setup.config, setup.options).unwrap();
        let mut copy_out = OutputBuffers::for_env(&copy);
        copy.restore(&bytes, &mut copy_out.view()).unwrap();
        assert_eq!(copy_out, out);
        let (mut resets, mut collisions) = (0, 0);
        for _ in 0..200 {
            let actions = random_actions(&mut rng, len);
            original.step(Some(&actions), &mut out.view()).unwrap();
            copy.step(Some(&actions), &mut copy_out.view()).unwrap();
            // Bit for bit: compare the bytes of every float, not their values.
            let bits = |o: &OutputBuffers| {
                let obs: Vec<u32> = o.obs.iter().map(|v| v.to_bits()).collect();
                let min: Vec<u64> = o.min_distance.iter().map(|v| v.to_bits()).collect();
                (obs, min)
            };
            assert_eq!(bits(&copy_out), bits(&out));
            assert_eq!(copy_out, out);
            assert_eq!(copy.elapsed(), original.elapsed());
            resets += out.reset_done.iter().filter(|&&r| r).count();
            collisions += out.collided.iter().filter(|&&c| c).count();
        }
        assert!(
            resets > 0 && collisions > 0,
            "{resets} resets, {collisions} collisions"
        );
        for e in 0..3 {
            assert_eq!(copy.summary(e).unwrap(), original.summary(e).unwrap());
        }
    }

    #[test]
    fn a_decision_in_chunks_is_the_same_and_an_interrupted_one_must_be_reset() {
        // 2 x 400 pursuers, 100 physics steps per decision: chunks of 81 steps.
        let big = EnvConfig {
            n_pursuers: Some(400),
            decision_dt: 1.0,
            ..config()
        };
        let batch = || {
            let mut env = EnvBatch::new(2, big.clone(), RunOptions::default()).unwrap();
            let mut out = OutputBuffers::for_env(&env);
            env.reset(Some(1), &mut out.view()).unwrap();
            (env, out)
        };
        let ((mut plain, mut plain_out), (mut chunked, mut chunked_out)) = (batch(), batch());
        let mut calls = vec![];
        for _ in 0..3 {
            plain.step(None, &mut plain_out.view()).unwrap();
            let mut check = |done| {
                calls.push(done);
                Ok(())
            };
            chunked
                .step_with(None, &mut chunked_out.view(), &mut check)
                .unwrap();
            assert_eq!(chunked_out, plain_out);
        }
        assert_eq!(calls, [81; 3]);
        let mut stop = |done| Err(EncircleError::Interrupted { done });
        let err = chunked.step_with(None, &mut chunked_out.view(), &mut stop);
        assert_eq!(err, Err(EncircleError::Interrupted { done: 81 }));
        let unfinished = Err(EncircleError::Unfinished { env: 0 });
        assert_eq!(chunked.step(None, &mut chunked_out.view()), unfinished);
        assert!(chunked.snapshot(&chunked_out.view()).is_err());
        chunked.reset_env(0, None, &mut chunked_out.view()).unwrap();
        let unfinished = Err(EncircleError::Unfinished { env: 1 });
        assert_eq!(chunked.step(None, &mut chunked_out.view()), unfinished);
        chunked.reset(None, &mut chunked_out.view()).unwrap();
        chunked.step(None, &mut chunked_out.view()).unwrap();
    }

    /// `bytes` with the first occurrence of `old`'s bytes replaced by `new`'s and the header's
    /// checksum recomputed: what the checksum alone cannot refuse.
    fn resealed(bytes: &[u8], old: &[u8], new: &[u8]) -> Vec<u8> {
        let (header, body) = postcard::take_from_bytes::<Header>(bytes).unwrap();
        let mut body = body.to_vec();
        let at = body
            .windows(old.len())
            .position(|w| w == old)
            .expect("the value is in the snapshot");
        body[at..at + old.len()].copy_from_slice(new);
        let header = Header {
            checksum: crc32fast::hash(&body),
            ..header
        };
        let mut out = postcard::to_allocvec(&header).unwrap();
        out.extend(body);
        out
    }

    #[test]
    fn resealed_snapshots_with_unsound_floats_do_not_load() {
        let sensing = EnvConfig {
            sensing_range_std: 1.0,
            sensing_dropout: 0.2,
            ..config()
        };
        let mut env = EnvBatch::new(2, sensing, RunOptions::default()).unwrap();
        let mut out = OutputBuffers::for_env(&env);
        env.reset(Some(5), &mut out.view()).unwrap();
        // 5 decisions: a time (1.25 s) that no other float of the state equals.
        for _ in 0..5 {
            env.step(None, &mut out.view()).unwrap();
        }
        let bytes = env.snapshot(&out.view()).unwrap();
        // Sound state (closest approaches at +inf included) passes the check.
        assert!(out.min_distance.contains(&f64::INFINITY));
        env.restore(&bytes, &mut out.view()).unwrap();
        let world = env.sim().world(0);
        // Fields of the world, its perception and metrics, and the outputs: the walk reaches
        // every float the body holds.
        let seen = world.perception().unwrap().view(0).0[1].range;
        let cases = [
            (world.time(), "worlds[0].time"),
            (
                world.metrics()[1].effort_l2,
                "worlds[0].metrics[1][0].effort_l2",
            ),
            (world.relative()[2].range, "worlds[0].rel[2].range"),
            (seen, "worlds[0].perception.view[1].range"),
        ];
        for (old, path) in cases {
            // Each of these fields is a distance, a clock or an integral: never negative.
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0] {
                let bytes = resealed(&bytes, &old.to_le_bytes(), &bad.to_le_bytes());
                let err = env.restore(&bytes, &mut out.view()).unwrap_err();
                assert!(
                    err.to_string().contains(&format!("`{path} = {bad}`")),
                    "{err}"
                );
            }
        }
        let obs = resealed(&bytes, &out.obs[1].to_le_bytes(), &f32::NAN.to_le_bytes());
        let err = env.restore(&obs, &mut out.view()).unwrap_err();
        assert!(err.to_string().contains("`outputs.obs[1] = NaN`"), "{err}");
        // Where +inf is sound, a NaN is not.
        let inf = f64::INFINITY.to_le_bytes();
        let nan = resealed(&bytes, &inf, &f64::NAN.to_le_bytes());
        let err = env.restore(&nan, &mut out.view()).unwrap_err();
        assert!(
            err.to_string().contains("min_distance") && err.to_string().contains("= NaN`"),
            "{err}"
        );
        env.restore(&bytes, &mut out.view()).unwrap();
    }

    #[test]
    fn bad_snapshots_are_typed_errors_and_change_nothing() {
        let mut env = EnvBatch::new(2, config(), RunOptions::default()).unwrap();
        let mut out = OutputBuffers::for_env(&env);
        env.reset(Some(3), &mut out.view()).unwrap();
        let bytes = env.snapshot(&out.view()).unwrap();
        let before = out.clone();
        let message = |env: &mut EnvBatch, out: &mut OutputBuffers, bytes: &[u8]| match env
            .restore(bytes, &mut out.view())
        {
            Err(err @ EncircleError::Snapshot { .. }) => err.to_string(),
            other => panic!("expected a snapshot error, got {other:?}"),
        };
        assert!(message(&mut env, &mut out, b"pickle").contains("not an encircle env snapshot"));
        let mut future = bytes.clone();
        future[MAGIC.len()] = SNAPSHOT_VERSION as u8 + 1;
        let newer = format!("format version {}", SNAPSHOT_VERSION + 1);
        assert!(message(&mut env, &mut out, &future).contains(&newer));
        // Every truncation, every flipped bit and every flipped byte is an error.
        for cut in 0..bytes.len() {
            assert!(env.restore(&bytes[..cut], &mut out.view()).is_err());
        }
        for k in 0..bytes.len() {
            for mask in [0x01, 0x10, 0x80, 0x5a] {
                let mut flipped = bytes.clone();
                flipped[k] ^= mask;
                assert!(
                    env.restore(&flipped, &mut out.view()).is_err(),
                    "byte {k} ^ {mask:#x} loaded"
                );
            }
        }
        env.restore(&bytes, &mut out.view()).unwrap();
        assert_eq!(out, before);

        let mut other = EnvBatch::new(
            2,
            EnvConfig {
                max_time: 10.0,
                ..config()
            },
            RunOptions::default(),
        )
        .unwrap();
        let mut other_out = OutputBuffers::for_env(&other);
        let msg = message(&mut other, &mut other_out, &bytes);
        assert!(
            msg.contains("`max_time`: 5.0 in the snapshot, 10.0 here"),
            "{msg}"
        );
        let mut bigger = EnvBatch::new(3, config(), RunOptions::default()).unwrap();
        let mut bigger_out = OutputBuffers::for_env(&bigger);
        let msg = message(&mut bigger, &mut bigger_out, &bytes);
        assert!(msg.contains("2 environments, this env 3"), "{msg}");
        let disabled = RunOptions {
            autoreset: AutoReset::Disabled,
            ..RunOptions::default()
        };
        let mut manual = EnvBatch::new(2, config(), disabled).unwrap();
        let msg = message(&mut manual, &mut other_out, &bytes);
        assert!(msg.contains("autoreset_mode is \"same-step\""), "{msg}");
    }
}
