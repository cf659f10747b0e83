//! `encircle._native`: the Python binding of encircle-core. It only converts types and
//! arranges calls; the physics is all in the core crate.

use pyo3::prelude::*;

mod config;
mod convert;
mod env;
mod error;
mod functions;
mod params;
mod scenario;
mod trajectory;

#[pymodule]
mod _native {
    #[pymodule_export]
    use crate::config::PyEnvConfig;
    #[pymodule_export]
    use crate::env::PyEnvBatch;
    #[pymodule_export]
    use crate::functions::{
        _panic, guidance_accel, law_names, memory_limit, nearest_colliding, set_memory_limit,
        simulate, unrecoverable_pair,
    };
    #[pymodule_export]
    use crate::params::PyGuidanceParams;
    #[pymodule_export]
    use crate::scenario::PyScenario;
    #[pymodule_export]
    use crate::trajectory::PyTrajectory;

    use pyo3::prelude::*;

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        m.add("FieldDoc", crate::config::field_doc_type(m.py())?)?;
        m.add("__version__", env!("CARGO_PKG_VERSION"))
    }
}
