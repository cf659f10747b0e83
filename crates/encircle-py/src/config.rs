//! `EnvConfig`: the RL environment's one configuration schema as a frozen Python object.
//!
//! Keywords become the core's [`EnvConfig`] here, once: strings become enums, objects become
//! engine types, and every value is checked by the core's [`EnvConfig::resolve`]. The defaults
//! are the core's; `None` for any keyword means "the default".

use encircle_core::env::config::{group_fields, ControlSpec, EnvConfig, Field, Group, FIELDS};
use encircle_core::env::episode::CollisionPolicy;
use encircle_core::laws::control::{ControlMode, ResidualBase};
use encircle_core::laws::guidance::GuidanceParams;
use encircle_core::laws::LawKind;
use encircle_core::perturbations::obstacles::ObstacleSpec;
use encircle_core::perturbations::schedule::Event;
use encircle_core::perturbations::target_motion::TargetMotion;
use encircle_core::safety::FilterKind;
use encircle_core::scenario::Scenario;
use encircle_core::world::settings::MetricsMode;
use encircle_core::EncircleError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyType};
use pythonize::{depythonize, pythonize, Depythonizer};

use crate::convert::{arg, invalid, repr_of};
use crate::error::{PyEncircleError, PyEncircleResult};
use crate::params::PyGuidanceParams;
use crate::scenario::PyScenario;

/// Configuration of the encircle RL environment (keyword-only; SI units). Every keyword and
/// its default is listed by `EnvConfig.fields()`; `None` for a keyword means its default.
/// Immutable: `replace(**changes)` returns a modified copy. Equal configurations compare
/// equal; `to_dict`/`from_dict`, `to_toml`/`from_toml` and pickling round-trip exactly.
#[pyclass(name = "EnvConfig", module = "encircle._native", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyEnvConfig(pub EnvConfig);

/// Argument `config` (or `base`): an `EnvConfig` or None.
pub fn config_or_none(obj: &Bound<'_, PyAny>) -> PyResult<Option<EnvConfig>> {
    if obj.is_none() {
        return Ok(None);
    }
    obj.cast::<PyEnvConfig>()
        .map(|c| Some(c.get().0.clone()))
        .map_err(|_| invalid("config", obj, "must be an EnvConfig or None"))
}

fn parse_scenario(value: &Bound<'_, PyAny>) -> PyEncircleResult<Scenario> {
    if let Ok(s) = value.cast::<PyScenario>() {
        return Ok(s.get().0.clone());
    }
    if let Ok(name) = value.extract::<String>() {
        return Ok(Scenario::load(&name)?);
    }
    if let Ok(table) = depythonize::<toml::Table>(value) {
        let text = toml::to_string(&table)
            .map_err(|e| EncircleError::invalid("scenario", repr_of(value), &e.to_string()))?;
        return Ok(Scenario::from_toml(&text, "scenario")?);
    }
    Err(EncircleError::invalid(
        "scenario",
        repr_of(value),
        "must be a Scenario, a built-in name, a TOML path or a scenario table (dict)",
    )
    .into())
}

fn parse_params(value: &Bound<'_, PyAny>) -> PyEncircleResult<Option<GuidanceParams>> {
    if value.is_none() {
        return Ok(None);
    }
    if let Ok(p) = value.cast::<PyGuidanceParams>() {
        return Ok(Some(p.get().0));
    }
    let params: GuidanceParams = depythonize(value).map_err(|e| {
        EncircleError::invalid(
            "params",
            repr_of(value),
            &format!("must be a GuidanceParams or a dict of its fields ({e})"),
        )
    })?;
    params.validate()?;
    Ok(Some(params))
}

fn parse_control(value: &Bound<'_, PyAny>) -> PyEncircleResult<Vec<ControlMode>> {
    if let Ok(name) = value.extract::<String>() {
        return Ok(vec![ControlMode::parse(&name)?]);
    }
    let names: Vec<String> = value.extract().map_err(|_| {
        EncircleError::invalid(
            "control",
            repr_of(value),
            "must be a mode name or a list of them, one per pursuer",
        )
    })?;
    Ok(names
        .iter()
        .map(|s| ControlMode::parse(s))
        .collect::<Result<_, _>>()?)
}

/// Checks that `value`, given for the keyword of `field`, is one of the names the field's
/// table row lists (the error names the keyword, the value and what is allowed).
fn check_choice(field: &Field, value: &Bound<'_, PyAny>) -> PyResult<()> {
    let Some(names) = field.choices.names() else {
        return Ok(());
    };
    let text: String = value.extract().map_err(|_| {
        PyEncircleError(EncircleError::invalid(
            field.name,
            repr_of(value),
            "must be a string",
        ))
    })?;
    if names.contains(&text.as_str()) {
        return Ok(());
    }
    Err(PyEncircleError(EncircleError::UnknownOption {
        what: field.name.into(),
        value: text,
        allowed: names.join(", "),
    })
    .into())
}

/// The keywords of a recorded run's perturbations (sensing and actuator, see
/// [`encircle_core::perturbations::sensing`]): `changes` may hold only the fields of
/// [`Group::Perturbation`], applied to the defaults and checked; `caller` is named in errors.
pub fn perturbations(
    py: Python<'_>,
    caller: &str,
    changes: Option<&Bound<'_, PyDict>>,
) -> PyResult<EnvConfig> {
    if let Some(changes) = changes {
        for key in changes.keys() {
            let name: String = key.extract()?;
            if !group_fields(Group::Perturbation).any(|f| f == name) {
                return Err(PyEncircleError(EncircleError::UnknownField {
                    owner: format!("{caller}()"),
                    name,
                    allowed: group_fields(Group::Perturbation)
                        .collect::<Vec<_>>()
                        .join(", "),
                })
                .into());
            }
        }
    }
    build(py, caller, &EnvConfig::default(), changes)
}

/// `base` with the keywords of `changes` applied and the result validated; `caller` is the
/// public function the keywords were given to, named in errors.
pub fn build(
    py: Python<'_>,
    caller: &str,
    base: &EnvConfig,
    changes: Option<&Bound<'_, PyDict>>,
) -> PyResult<EnvConfig> {
    let Some(changes) = changes else {
        return Ok(base.clone());
    };
    let fields = pythonize(py, base)?.cast_into::<PyDict>()?;
    let defaults = pythonize(py, &EnvConfig::default())?.cast_into::<PyDict>()?;
    let (mut scenario, mut params, mut control) = (None, None, None);
    for (key, value) in changes.iter() {
        // A key that is not a str is an unknown keyword too (`from_dict({1: 2})`).
        let name: String = key.extract().unwrap_or_else(|_| repr_of(&key));
        let Some(field) = FIELDS.iter().find(|f| f.name == name) else {
            return Err(PyEncircleError(EncircleError::UnknownField {
                owner: format!("{caller}()"),
                name,
                allowed: FIELDS.map(|f| f.name).join(", "),
            })
            .into());
        };
        match (name.as_str(), value.is_none()) {
            ("scenario", true) => scenario = Some(EnvConfig::default().scenario),
            ("scenario", false) => scenario = Some(parse_scenario(&value)?),
            ("params", _) => params = Some(parse_params(&value)?),
            ("control", true) => control = Some(defaults.get_item("control")?.unwrap_or(value)),
            ("control", false) => {
                let modes = parse_control(&value)?;
                let names: Vec<_> = modes.iter().map(|m| m.name()).collect();
                control = Some(match names.as_slice() {
                    [one] if value.extract::<String>().is_ok() => one.into_pyobject(py)?.into_any(),
                    _ => PyList::new(py, names)?.into_any(),
                });
            }
            (_, true) => match defaults.get_item(&name)? {
                Some(default) => fields.set_item(&name, default)?,
                None => fields.del_item(&name)?,
            },
            (_, false) => {
                check_choice(field, &value)?;
                fields.set_item(&name, value)?;
            }
        }
    }
    if let Some(control) = control {
        fields.set_item("control", control)?;
    }
    // The scenario and parameters are set as engine objects below, not parsed again.
    fields.del_item("scenario")?;
    if fields.contains("params")? {
        fields.del_item("params")?;
    }
    let mut config: EnvConfig = serde_path_to_error::deserialize(&mut Depythonizer::from_object(
        fields.as_any(),
    ))
    .map_err(|e| {
        PyEncircleError(EncircleError::invalid(
            &e.path().to_string(),
            changes
                .get_item(e.path().to_string())
                .ok()
                .flatten()
                .map_or("?".into(), |v| repr_of(&v)),
            &e.into_inner().to_string(),
        ))
    })?;
    config.scenario = scenario.unwrap_or_else(|| base.scenario.clone());
    config.params = params.unwrap_or(base.params);
    config.resolve().map_err(PyEncircleError)?;
    Ok(config)
}

/// The class's methods with one getter per field of the core's table, and `get`, the value of
/// a field by name (`encircle_core::for_each_env_field!` hands the fields in).
macro_rules! env_config_methods {
    ($($name:ident, $doc:literal;)+) => {
        #[pymethods]
        impl PyEnvConfig {
            #[new]
            #[pyo3(signature = (**changes))]
            fn new(py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Ok(Self(build(
                    py,
                    "EnvConfig",
                    &EnvConfig::default(),
                    changes,
                )?))
            }

            /// A copy with the given keywords changed.
            #[pyo3(signature = (**changes))]
            fn replace(&self, py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Ok(Self(build(py, "EnvConfig.replace", &self.0, changes)?))
            }

            /// `base` (None: the defaults) with `changes` applied, errors naming `caller`: how the
            /// environment classes turn their keywords into a configuration.
            #[staticmethod]
            #[pyo3(signature = (base, caller, changes))]
            fn _apply(
                py: Python<'_>,
                #[pyo3(from_py_with = config_or_none)] base: Option<EnvConfig>,
                caller: &str,
                changes: Option<&Bound<'_, PyDict>>,
            ) -> PyResult<Self> {
                let base = base.unwrap_or_default();
                Ok(Self(build(py, caller, &base, changes)?))
            }

            /// Every keyword, in schema order, as a `FieldDoc` named tuple: `name`, `default`,
            /// `unit` (SI, "" for none), `doc` (its meaning), `group` (one of "scenario", "law",
            /// "control", "episode", "observation", "reward", "filter", "world", "perturbation"),
            /// `choices` (the names it accepts, or None) and `type` ("int", "float", "bool", "str",
            /// or "object" for a table or list).
            #[staticmethod]
            fn fields(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyAny>>> {
                let defaults = Self(EnvConfig::default());
                let field_doc = field_doc_type(py)?;
                FIELDS
                    .iter()
                    .map(|f| {
                        field_doc.call1((
                            f.name,
                            defaults.get(py, f.name)?,
                            f.unit,
                            f.doc,
                            f.group.name(),
                            f.choices.names(),
                            f.kind.name(),
                        ))
                    })
                    .collect()
            }

            /// The plain form: numbers, strings, lists and dicts (the scenario as its built-in name or
            /// its table, the parameters as a dict or None), as stored in policy sidecars.
            fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok(pythonize(py, &self.0)?)
            }

            /// The inverse of `to_dict`; unknown keys are errors, absent keys take their defaults.
            #[staticmethod]
            fn from_dict(py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<Self> {
                let data = data
                    .cast::<PyDict>()
                    .map_err(|_| invalid("data", data, "must be a dict (from EnvConfig.to_dict())"))?;
                Ok(Self(build(
                    py,
                    "EnvConfig.from_dict",
                    &EnvConfig::default(),
                    Some(data),
                )?))
            }

            /// The configuration as TOML text.
            fn to_toml(&self) -> Result<String, PyEncircleError> {
                Ok(self.0.to_toml()?)
            }

            /// Parses TOML text written by `to_toml` or by hand (unknown keys are errors).
            #[staticmethod]
            fn from_toml(
                #[pyo3(from_py_with = arg::text)] text: String,
            ) -> Result<Self, PyEncircleError> {
                Ok(Self(EnvConfig::from_toml(&text)?))
            }

            /// The scenario that runs: `n_pursuers`, `params` and `dt` applied.
            #[getter]
            fn resolved_scenario(&self) -> Result<PyScenario, PyEncircleError> {
                Ok(PyScenario(self.0.resolve_settings()?.scenario))
            }
            /// Number of pursuers an episode can have: the resolved scenario's plus every joiner of
            /// the schedule (PettingZoo's `max_num_agents`).
            #[getter]
            fn max_num_agents(&self) -> Result<usize, PyEncircleError> {
                Ok(self.0.resolve_settings()?.num_pursuers())
            }

            fn __reduce__(slf: &Bound<'_, Self>) -> PyResult<(Py<PyAny>, (String,))> {
                let from_toml = slf.get_type().getattr("from_toml")?.unbind();
                Ok((from_toml, (slf.get().to_toml()?,)))
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                let defaults = Self(EnvConfig::default());
                let mut parts = Vec::new();
                for name in FIELDS.map(|f| f.name) {
                    let value = self.get(py, name)?;
                    if !value.bind(py).eq(defaults.get(py, name)?)? {
                        parts.push(format!("{name}={}", repr_of(value.bind(py))));
                    }
                }
                Ok(format!("EnvConfig({})", parts.join(", ")))
            }

            $(
                #[doc = $doc]
                #[getter]
                fn $name(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
                    self.0.$name.to_python(py)
                }
            )+
        }

        impl PyEnvConfig {
            /// The value of field `name` as Python sees it (engine objects for the scenario and
            /// the parameters, plain values for the rest).
            fn get(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
                match name {
                    $(stringify!($name) => self.0.$name.to_python(py),)+
                    _ => Err(PyEncircleError(EncircleError::UnknownField {
                        owner: "EnvConfig".into(),
                        name: name.into(),
                        allowed: FIELDS.map(|f| f.name).join(", "),
                    })
                    .into()),
                }
            }
        }
    };
}

encircle_core::for_each_env_field!(env_config_methods);

/// The names of a `FieldDoc`, the row type of `EnvConfig.fields()`.
const FIELD_DOC: [&str; 7] = ["name", "default", "unit", "doc", "group", "choices", "type"];

/// `encircle._native.FieldDoc`, a named tuple made once.
pub fn field_doc_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    static TYPE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
    TYPE.get_or_try_init(py, || {
        let made = py
            .import("collections")?
            .getattr("namedtuple")?
            .call1(("FieldDoc", FIELD_DOC))?
            .cast_into::<PyType>()?;
        made.setattr("__module__", "encircle._native")?;
        made.setattr(
            "__doc__",
            "One keyword of EnvConfig: name, default, unit, doc, group, choices, type.",
        )?;
        Ok(made.unbind())
    })
    .map(|t| t.bind(py))
}

/// A field's value as Python sees it: engine objects for the scenario and the parameters,
/// plain values (through serde) for the rest.
trait ToPython {
    fn to_python(&self, py: Python<'_>) -> PyResult<Py<PyAny>>;
}

/// [`ToPython`] through serde: numbers, names, lists and dicts.
macro_rules! to_python_by_serde {
    ($($ty:ty),+) => {
        $(impl ToPython for $ty {
            fn to_python(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
                Ok(pythonize(py, self)?.unbind())
            }
        })+
    };
}

to_python_by_serde!(
    f64,
    usize,
    bool,
    Option<f64>,
    Option<usize>,
    ControlSpec,
    LawKind,
    ResidualBase,
    CollisionPolicy,
    MetricsMode,
    Option<FilterKind>,
    Option<TargetMotion>,
    Option<ObstacleSpec>,
    Option<Vec<Event>>
);

impl ToPython for Scenario {
    fn to_python(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(PyScenario(self.clone())
            .into_pyobject(py)?
            .into_any()
            .unbind())
    }
}

impl ToPython for Option<GuidanceParams> {
    fn to_python(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(self
            .map(PyGuidanceParams)
            .into_pyobject(py)?
            .into_any()
            .unbind())
    }
}
