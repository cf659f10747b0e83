//! The outputs of a reset or a step, declared once: the table at the end of this file
//! (`outputs!`'s one invocation) gives each output's name, element type, [`OutputShape`],
//! initial value, [`OutputRole`], whether a reset clears it, unit and meaning. Everything that
//! lists the outputs follows from it: [`Outputs`] (the caller's slices), [`OutputBuffers`]
//! (owned, and serialized in field order inside snapshots), [`EnvOutputs`] (one environment's
//! share, with the sequential and rayon iterators over them), the shape check, [`OUTPUTS`]
//! (the list for documentation and the binding) and `for_each_output!`, which hands the table
//! to a callback macro (the binding's numpy buffers and getters).
//!
//! Adding an output: its row here, the code in `env.rs` that writes it, and its getter's type
//! in the Python stub; the fronts show it by its role.

use rayon::prelude::*;

use crate::error::{require_len, Result};

/// How many elements an output has: flat and environment-major, so E times its share per
/// environment ([`OutputShape::per_env`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputShape {
    /// (E, n): one value per pursuer.
    PerPursuer,
    /// (E,): one value per environment.
    PerEnv,
    /// (E, n, obs_dim): one observation per pursuer.
    PerObservation,
}

impl OutputShape {
    /// Elements per environment for `n` pursuers and observations of length `d`.
    pub const fn per_env(self, n: usize, d: usize) -> usize {
        match self {
            Self::PerPursuer => n,
            Self::PerEnv => 1,
            Self::PerObservation => n * d,
        }
    }

    /// The shape with `e` environments, as an error message shows it: "(e, n)".
    pub fn text(self, e: usize, n: usize, d: usize) -> String {
        match self {
            Self::PerPursuer => format!("({e}, {n})"),
            Self::PerEnv => format!("({e},)"),
            Self::PerObservation => format!("({e}, {n}, {d})"),
        }
    }
}

/// What an output is for, which says where the Python fronts show it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputRole {
    /// Returned by a step itself (observations, rewards, terminations, truncations).
    Step,
    /// A per-pursuer diagnostic of the last decision: in the infos of `BatchEnv` and of every
    /// PettingZoo agent.
    Info,
    /// The batch's episode bookkeeping: in the infos of `BatchEnv`.
    Episode,
}

impl OutputRole {
    /// Every role's name, as the binding takes them.
    pub const NAMES: [&'static str; 3] = ["step", "info", "episode"];

    /// The role's name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Step => Self::NAMES[0],
            Self::Info => Self::NAMES[1],
            Self::Episode => Self::NAMES[2],
        }
    }
}

/// One output of the table, for documentation and the binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputSpec {
    /// The field name in [`Outputs`] and the binding's attribute.
    pub name: &'static str,
    /// How many elements it has.
    pub shape: OutputShape,
    /// Bytes of one element.
    pub element_bytes: usize,
    /// Where the fronts show it.
    pub role: OutputRole,
    /// SI unit, "" for none.
    pub unit: &'static str,
    /// Its shape, meaning and unit in one line (the Rust docs and the Python docstring).
    pub doc: &'static str,
}

/// An output's doc line from its [`OutputShape`], meaning and unit: "(E, n) meaning [unit].".
/// Exported (hidden) so that `for_each_output!`'s callbacks in other crates compose the same
/// line.
#[doc(hidden)]
#[macro_export]
macro_rules! __output_doc {
    ($shape:ident, $doc:literal, $unit:tt) => {
        concat!(
            $crate::__output_doc!(@shape $shape),
            " ",
            $doc,
            $crate::__output_doc!(@unit $unit),
            "."
        )
    };
    (@shape PerPursuer) => {
        "(E, n)"
    };
    (@shape PerEnv) => {
        "(E,)"
    };
    (@shape PerObservation) => {
        "(E, n, obs_dim)"
    };
    (@unit "") => {
        ""
    };
    (@unit $unit:tt) => {
        concat!(" [", $unit, "]")
    };
}

/// The type of one environment's share of an output: a value for [`OutputShape::PerEnv`],
/// else a slice.
macro_rules! env_share {
    (PerEnv, $a:lifetime, $ty:ty) => {
        &$a mut $ty
    };
    ($shape:ident, $a:lifetime, $ty:ty) => {
        &$a mut [$ty]
    };
}

/// A buffer split into every environment's share (for `$n` pursuers and observations of
/// length `$d`) by the iterator methods `$iter` (one element each) or `$chunks`.
macro_rules! split_shares {
    (PerEnv, $buffer:expr, $n:expr, $d:expr, $iter:ident, $chunks:ident) => {
        $buffer.$iter()
    };
    ($shape:ident, $buffer:expr, $n:expr, $d:expr, $iter:ident, $chunks:ident) => {
        $buffer.$chunks(OutputShape::$shape.per_env($n, $d))
    };
}

/// Environment `$e`'s share of a buffer, for `$n` pursuers and observations of length `$d`.
macro_rules! one_share {
    (PerEnv, $buffer:expr, $e:expr, $n:expr, $d:expr) => {
        &mut $buffer[$e]
    };
    ($shape:ident, $buffer:expr, $e:expr, $n:expr, $d:expr) => {{
        let len = OutputShape::$shape.per_env($n, $d);
        &mut $buffer[$e * len..($e + 1) * len]
    }};
}

/// Sets a share to its initial value if a reset clears it (`Clear`); `Keep` leaves it.
macro_rules! clear_share {
    (Keep, $shape:ident, $share:expr, $init:expr) => {};
    (Clear, PerEnv, $share:expr, $init:expr) => {
        *$share = $init
    };
    (Clear, $shape:ident, $share:expr, $init:expr) => {
        $share.fill($init)
    };
}

/// `a.zip(b.zip(c.zip(...)))`: iterators zipped, right-nested, for any number of outputs
/// (rayon's `MultiZip` takes tuples of at most 12, the count the table has now).
macro_rules! zip_nested {
    ($last:expr) => {
        $last
    };
    ($first:expr, $($rest:expr),+) => {
        $first.zip(zip_nested!($($rest),+))
    };
}

/// The pattern of [`zip_nested!`]'s items: `(a, (b, (c, ...)))`.
macro_rules! nested_pattern {
    ($last:ident) => {
        $last
    };
    ($first:ident, $($rest:ident),+) => {
        ($first, nested_pattern!($($rest),+))
    };
}

/// Declares the outputs from one table (see the module documentation). A row: its doc line,
/// `name: element type, OutputShape = initial value, OutputRole, Clear or Keep, "unit";`
/// (`Clear`: a reset sets it to its initial value).
/// `$d` is a `$` token, so that `for_each_output!` can have its own metavariables.
macro_rules! outputs {
    ($d:tt $(
        $doc:literal
        $name:ident: $ty:ty, $shape:ident = $init:expr, $role:ident, $reset:ident, $unit:tt;
    )+) => {
        /// Where a reset or a step writes its results: flat, environment-major slices,
        /// overwritten by every call. Shapes are checked by every call
        /// ([`crate::env::EnvBatch::check_outputs`]).
        #[derive(Debug)]
        pub struct Outputs<'a> {
            $(
                #[doc = $crate::__output_doc!($shape, $doc, $unit)]
                pub $name: &'a mut [$ty],
            )+
        }

        /// An owned set of output buffers, for Rust callers. Snapshots serialize it field by
        /// field in the table's order.
        #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
        pub struct OutputBuffers {
            $(
                #[doc = concat!("See [`Outputs::", stringify!($name), "`].")]
                pub $name: Vec<$ty>,
            )+
        }

        /// One environment's share of [`Outputs`].
        #[derive(Debug)]
        pub struct EnvOutputs<'a> {
            $(
                #[doc = concat!("See [`Outputs::", stringify!($name), "`].")]
                pub $name: env_share!($shape, 'a, $ty),
            )+
        }

        /// Every output, in the table's order.
        pub const OUTPUTS: [OutputSpec; [$(stringify!($name)),+].len()] = [$(
            OutputSpec {
                name: stringify!($name),
                shape: OutputShape::$shape,
                element_bytes: std::mem::size_of::<$ty>(),
                role: OutputRole::$role,
                unit: $unit,
                doc: $crate::__output_doc!($shape, $doc, $unit),
            },
        )+];

        impl OutputBuffers {
            /// Buffers of `e` environments of `n` pursuers with observations of length `d`,
            /// at their initial values.
            pub fn new(e: usize, n: usize, d: usize) -> Self {
                Self { $( $name: vec![$init; e * OutputShape::$shape.per_env(n, d)], )+ }
            }

            /// A copy of `out`.
            pub fn copy_of(out: &Outputs<'_>) -> Self {
                Self { $( $name: out.$name.to_vec(), )+ }
            }

            /// Copies the buffers into `out`, which must have the same shapes.
            pub fn copy_into(&self, out: &mut Outputs<'_>) {
                $( out.$name.copy_from_slice(&self.$name); )+
            }

            /// The buffers as [`Outputs`].
            pub fn view(&mut self) -> Outputs<'_> {
                Outputs { $( $name: &mut self.$name, )+ }
            }
        }

        impl Outputs<'_> {
            /// Checks that every slice has the shape of `e` environments of `n` pursuers with
            /// observations of length `d` (the first that does not is the error).
            pub fn check_shapes(&self, e: usize, n: usize, d: usize) -> Result<()> {
                $(
                    let expected = e * OutputShape::$shape.per_env(n, d);
                    if self.$name.len() != expected {
                        let shape = OutputShape::$shape.text(e, n, d);
                        return require_len(stringify!($name), self.$name.len(), expected, &shape);
                    }
                )+
                Ok(())
            }

            /// Environment `e`'s share, for `n` pursuers and observations of length `d`.
            pub fn env(&mut self, e: usize, n: usize, d: usize) -> EnvOutputs<'_> {
                EnvOutputs {
                    $( $name: one_share!($shape, self.$name, e, n, d), )+
                }
            }

            /// Every environment's share in order, for `n` pursuers and observations of
            /// length `d`.
            pub fn per_env(&mut self, n: usize, d: usize) -> impl Iterator<Item = EnvOutputs<'_>> {
                zip_nested!($(
                    split_shares!($shape, self.$name, n, d, iter_mut, chunks_mut)
                ),+)
                .map(|nested_pattern!($($name),+)| EnvOutputs { $($name),+ })
            }

            /// [`Outputs::per_env`] as a rayon iterator, split like the slices' own.
            pub fn par_per_env(
                &mut self,
                n: usize,
                d: usize,
            ) -> impl IndexedParallelIterator<Item = EnvOutputs<'_>> {
                zip_nested!($(
                    split_shares!($shape, self.$name, n, d, par_iter_mut, par_chunks_mut)
                ),+)
                .map(|nested_pattern!($($name),+)| EnvOutputs { $($name),+ })
            }
        }

        impl EnvOutputs<'_> {
            /// Sets the outputs that a reset clears to their initial values (the rest the
            /// episode's start writes, or they stay).
            pub fn clear(&mut self) {
                $( clear_share!($reset, $shape, self.$name, $init); )+
            }
        }

        /// Calls `$callback! { name: element type, OutputShape, doc line; ... }` with every output,
        /// in the table's order (the doc line is an expression for `#[doc = ...]`).
        #[macro_export]
        macro_rules! for_each_output {
            ($d callback:ident) => {
                $d callback! {
                    $( $name: $ty, $shape, $d crate::__output_doc!($shape, $doc, $unit); )+
                }
            };
        }
    };
}

outputs! {
    $
    "observations"
    obs: f32, PerObservation = 0.0, Step, Keep, "";
    "rewards of the last decision"
    rewards: f32, PerPursuer = 0.0, Step, Clear, "";
    "terminated in the last decision"
    terminated: bool, PerPursuer = false, Step, Clear, "";
    "truncated in the last decision"
    truncated: bool, PerPursuer = false, Step, Clear, "";
    "still in the episode (after autoreset: in the new one)"
    alive: bool, PerPursuer = false, Episode, Keep, "";
    "collided in the last decision, with a pursuer or an obstacle"
    collided: bool, PerPursuer = false, Info, Clear, "";
    "closest approach to any other pursuer in the last decision, +inf when no pair came \
     within the neighbour-search cell (>= r_s)"
    min_distance: f64, PerPursuer = f64::INFINITY, Info, Clear, "m";
    "applied acceleration in the last physics step"
    accel: f64, PerPursuer = 0.0, Info, Clear, "m/s^2";
    "the law's acceleration at the state the next step starts from"
    law_accel: f64, PerPursuer = 0.0, Info, Keep, "m/s^2";
    "whether the actuator bound limited the controller in the last physics step"
    saturated: bool, PerPursuer = false, Info, Clear, "";
    "whether the environment was reset by the last call"
    reset_done: bool, PerEnv = false, Episode, Keep, "";
    "the last observation of the episode that just ended; written only for environments \
     with `reset_done` in same-step autoreset (stale elsewhere)"
    final_obs: f32, PerObservation = 0.0, Episode, Keep, "";
}

#[cfg(test)]
mod tests {
    use super::*;

    const E: usize = 3;
    const N: usize = 4;
    const D: usize = 13;

    /// Buffers whose shares tell their environment e apart: observation entry k holds
    /// e * 1000 + k, the closest approaches e, alive only in environment 1 and reset_done only
    /// in environment 2.
    fn numbered() -> OutputBuffers {
        let mut b = OutputBuffers::new(E, N, D);
        for (e, share) in b.view().per_env(N, D).enumerate() {
            share
                .obs
                .iter_mut()
                .enumerate()
                .for_each(|(k, v)| *v = (e * 1000 + k) as f32);
            share.min_distance.iter_mut().for_each(|v| *v = e as f64);
            share.alive.fill(e == 1);
            *share.reset_done = e == 2;
        }
        b
    }

    #[test]
    fn buffers_follow_the_table_in_order_lengths_and_types() {
        // Postcard writes a struct field by field, each Vec as its length (a varint) and its
        // elements at their fixed sizes: walking the bytes by the table checks order, lengths
        // and element types at once, which is what keeps snapshot bytes unchanged.
        let bytes = postcard::to_allocvec(&OutputBuffers::new(E, N, D)).unwrap();
        let mut at = 0;
        for spec in OUTPUTS {
            let (len, rest) = postcard::take_from_bytes::<u32>(&bytes[at..]).unwrap();
            assert_eq!(len as usize, E * spec.shape.per_env(N, D), "{}", spec.name);
            at = bytes.len() - rest.len() + len as usize * spec.element_bytes;
        }
        assert_eq!(at, bytes.len());
        // And the field names, through a self-describing format.
        let table = toml::Table::try_from(OutputBuffers::new(E, N, D)).unwrap();
        let mut names: Vec<&str> = table.keys().map(String::as_str).collect();
        let mut listed = OUTPUTS.map(|o| o.name).to_vec();
        names.sort_unstable();
        listed.sort_unstable();
        assert_eq!(names, listed);
    }

    #[test]
    fn docs_name_shape_and_unit() {
        let doc = |name: &str| OUTPUTS.iter().find(|o| o.name == name).unwrap().doc;
        assert_eq!(doc("obs"), "(E, n, obs_dim) observations.");
        assert_eq!(
            doc("reset_done"),
            "(E,) whether the environment was reset by the last call."
        );
        assert!(doc("min_distance").starts_with("(E, n) closest approach"));
        assert!(doc("min_distance").ends_with("(>= r_s) [m]."));
        // What a step returns itself is Gymnasium's tuple, which every front returns by meaning.
        let step = OUTPUTS.iter().filter(|o| o.role == OutputRole::Step);
        let names: Vec<&str> = step.map(|o| o.name).collect();
        assert_eq!(names, ["obs", "rewards", "terminated", "truncated"]);
    }

    #[test]
    fn shares_split_every_buffer_per_environment_in_order() {
        let mut b = numbered();
        let mut view = b.view();
        let sequential: Vec<String> = view.per_env(N, D).map(|s| format!("{s:?}")).collect();
        let parallel: Vec<String> = view.par_per_env(N, D).map(|s| format!("{s:?}")).collect();
        assert_eq!(sequential, parallel);
        for e in 0..E {
            let share = view.env(e, N, D);
            assert_eq!(format!("{share:?}"), sequential[e]);
            assert_eq!(share.obs.len(), N * D);
            assert_eq!(share.obs[0], (e * 1000) as f32);
            assert_eq!(share.rewards.len(), N);
            assert!(share.min_distance.iter().all(|&m| m == e as f64));
            assert!(share.alive.iter().all(|&a| a == (e == 1)));
            assert_eq!(*share.reset_done, e == 2);
            assert_eq!(share.final_obs.len(), N * D);
        }
    }

    #[test]
    fn clear_restores_the_cleared_outputs_only() {
        let mut b = numbered();
        b.rewards.fill(1.0);
        b.accel.fill(2.0);
        b.law_accel.fill(3.0);
        b.collided.fill(true);
        let before = b.clone();
        b.view().env(1, N, D).clear();
        let fresh = OutputBuffers::new(E, N, D);
        let one = N..2 * N;
        assert_eq!(b.rewards[one.clone()], fresh.rewards[one.clone()]);
        assert_eq!(b.accel[one.clone()], fresh.accel[one.clone()]);
        assert_eq!(b.collided[one.clone()], fresh.collided[one.clone()]);
        assert!(b.min_distance[one.clone()]
            .iter()
            .all(|m| *m == f64::INFINITY));
        // What the episode's start writes (or leaves stale) is kept.
        assert_eq!(b.law_accel, before.law_accel);
        assert_eq!(b.obs, before.obs);
        assert_eq!(b.alive, before.alive);
        assert_eq!(b.reset_done, before.reset_done);
        // Other environments are untouched.
        assert_eq!(b.rewards[..N], before.rewards[..N]);
        assert_eq!(b.min_distance[2 * N..], before.min_distance[2 * N..]);
    }

    #[test]
    fn shape_check_names_the_first_wrong_output() {
        let mut b = OutputBuffers::new(E, N, D);
        assert!(b.view().check_shapes(E, N, D).is_ok());
        b.saturated.pop();
        let err = b.view().check_shapes(E, N, D).unwrap_err().to_string();
        assert!(err.contains("saturated") && err.contains("(3, 4)"), "{err}");
        let err = b.view().check_shapes(E, N, D + 1).unwrap_err().to_string();
        assert!(err.contains("obs") && err.contains("(3, 4, 14)"), "{err}");
        let err = OutputBuffers::new(E, N, D).view().check_shapes(E + 1, N, D);
        assert!(err.unwrap_err().to_string().contains("obs"));
    }
}
