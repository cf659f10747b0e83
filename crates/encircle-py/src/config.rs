//! `EnvConfig`: the RL environment's one configuration schema as a frozen Python object.
//!
//! Keywords become the core's [`EnvConfig`] here, once: strings become enums, objects become
//! engine types, and every value is checked by the core's [`EnvConfig::resolve`]. The defaults
//! are the core's; `None` for any keyword means "the default".

use encircle_core::config::{
    group_fields, parse_safety_filter, CollisionPolicy, EnvConfig, Group, MetricsMode, FIELDS,
};
use encircle_core::control::{ControlMode, ResidualBase};
use encircle_core::guidance::{GuidanceParams, LawKind};
use encircle_core::scenario::Scenario;
use encircle_core::EncircleError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyType};
use pythonize::{depythonize, pythonize, Depythonizer};

use crate::convert::repr_of;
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

/// Checks that `value`, given for the keyword `name`, is a string that `parse` accepts (the
/// error of either names the keyword, the value and what is allowed).
fn check_name<T>(
    name: &str,
    value: &Bound<'_, PyAny>,
    not_a_string: &str,
    parse: impl FnOnce(&str) -> encircle_core::error::Result<T>,
) -> PyResult<()> {
    let text: String = value
        .extract()
        .map_err(|_| PyEncircleError(EncircleError::invalid(name, repr_of(value), not_a_string)))?;
    parse(&text).map_err(PyEncircleError)?;
    Ok(())
}

/// The keywords of a recorded run's perturbations (sensing and actuator, see
/// [`encircle_core::sensing`]): `changes` may hold only the fields of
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
        let name: String = key.extract()?;
        if !FIELDS.iter().any(|f| f.name == name) {
            return Err(PyEncircleError(EncircleError::UnknownField {
                owner: format!("{caller}()"),
                name,
                allowed: FIELDS.map(|f| f.name).join(", "),
            })
            .into());
        }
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
            ("residual_base", false) => {
                check_name(&name, &value, "must be a string", ResidualBase::parse)?;
                fields.set_item(&name, value)?;
            }
            ("on_collision", false) => {
                check_name(&name, &value, "must be a string", CollisionPolicy::parse)?;
                fields.set_item(&name, value)?;
            }
            ("law", false) => {
                check_name(&name, &value, "must be a string", LawKind::parse)?;
                fields.set_item(&name, value)?;
            }
            ("metrics", false) => {
                check_name(&name, &value, "must be a string", MetricsMode::parse)?;
                fields.set_item(&name, value)?;
            }
            ("safety_filter", false) => {
                check_name(
                    &name,
                    &value,
                    "must be None or a string",
                    parse_safety_filter,
                )?;
                fields.set_item(&name, value)?;
            }
            (_, true) => match defaults.get_item(&name)? {
                Some(default) => fields.set_item(&name, default)?,
                None => fields.del_item(&name)?,
            },
            (_, false) => fields.set_item(&name, value)?,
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
        base: Option<PyRef<'_, Self>>,
        caller: &str,
        changes: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let base = base.map_or_else(EnvConfig::default, |b| b.0.clone());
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
    fn from_dict(py: Python<'_>, data: &Bound<'_, PyDict>) -> PyResult<Self> {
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
    fn from_toml(text: &str) -> Result<Self, PyEncircleError> {
        Ok(Self(EnvConfig::from_toml(text)?))
    }

    /// The scenario as given (before `n_pursuers`, `params` and `dt` are applied).
    #[getter]
    fn scenario(&self) -> PyScenario {
        PyScenario(self.0.scenario.clone())
    }
    /// The scenario that runs: `n_pursuers`, `params` and `dt` applied.
    #[getter]
    fn resolved_scenario(&self) -> Result<PyScenario, PyEncircleError> {
        Ok(PyScenario(self.0.resolve()?.scenario))
    }
    /// Number of pursuers an episode can have: the resolved scenario's plus every joiner of
    /// the schedule (PettingZoo's `max_num_agents`).
    #[getter]
    fn max_num_agents(&self) -> Result<usize, PyEncircleError> {
        Ok(self.0.resolve()?.num_pursuers())
    }
    #[getter]
    fn n_pursuers(&self) -> Option<usize> {
        self.0.n_pursuers
    }
    /// One mode name for all pursuers, or a list with one per pursuer.
    #[getter]
    fn control(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.get(py, "control")
    }
    #[getter]
    fn params(&self) -> Option<PyGuidanceParams> {
        self.0.params.map(PyGuidanceParams)
    }
    /// The analytic law's name, one of `law_names()`.
    #[getter]
    fn law(&self) -> &'static str {
        self.0.law.name()
    }
    /// [m/s^2]
    #[getter]
    fn residual_scale(&self) -> f64 {
        self.0.residual_scale
    }
    /// "saturated" or "demand".
    #[getter]
    fn residual_base(&self) -> &'static str {
        ResidualBase::NAMES[self.0.residual_base as usize]
    }
    /// [s]
    #[getter]
    fn decision_dt(&self) -> f64 {
        self.0.decision_dt
    }
    /// [s]; None: the scenario's.
    #[getter]
    fn dt(&self) -> Option<f64> {
        self.0.dt
    }
    /// [s]
    #[getter]
    fn max_time(&self) -> f64 {
        self.0.max_time
    }
    /// [m]
    #[getter]
    fn collision_radius(&self) -> f64 {
        self.0.collision_radius
    }
    /// [m]
    #[getter]
    fn enclose_tolerance(&self) -> f64 {
        self.0.enclose_tolerance
    }
    #[getter]
    fn neighbours(&self) -> usize {
        self.0.neighbours
    }
    #[getter]
    fn range_weight(&self) -> f64 {
        self.0.range_weight
    }
    #[getter]
    fn collision_penalty(&self) -> f64 {
        self.0.collision_penalty
    }
    #[getter]
    fn effort_weight(&self) -> f64 {
        self.0.effort_weight
    }
    #[getter]
    fn proximity_weight(&self) -> f64 {
        self.0.proximity_weight
    }
    /// [m]
    #[getter]
    fn proximity_radius(&self) -> f64 {
        self.0.proximity_radius
    }
    #[getter]
    fn on_collision(&self) -> &'static str {
        self.0.on_collision.name()
    }
    /// None (off) or the filter kind's name (`EnvConfig.fields()` lists them).
    #[getter]
    fn safety_filter(&self) -> Option<&'static str> {
        self.0.safety_filter.map(|k| k.name())
    }
    /// [m]; None: the law's sensing range r_s.
    #[getter]
    fn filter_range(&self) -> Option<f64> {
        self.0.filter_range
    }
    /// [m]; None: `collision_radius`.
    #[getter]
    fn filter_margin(&self) -> Option<f64> {
        self.0.filter_margin
    }
    /// [1/s]
    #[getter]
    fn filter_gain(&self) -> f64 {
        self.0.filter_gain
    }
    /// "full" or "light".
    #[getter]
    fn metrics(&self) -> &'static str {
        self.0.metrics.name()
    }
    /// None (the scenario's), `{count, radius, speed, motion}` or `{list: [...]}` as a dict.
    #[getter]
    fn obstacles(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(pythonize(py, &self.0.obstacles)?.unbind())
    }

    /// How the target moves (a dict with its `kind`), or None: the scenario's.
    #[getter]
    fn target_motion<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pythonize(py, &self.0.target_motion)?)
    }

    /// Whether the law knows the target's velocity (feed-forward).
    #[getter]
    fn target_feedforward(&self) -> bool {
        self.0.target_feedforward
    }

    /// Whether observations end with the target's velocity.
    #[getter]
    fn observe_target_velocity(&self) -> bool {
        self.0.observe_target_velocity
    }

    /// Events {time [s], join | leave, ...} of pursuers joining and leaving; None: the
    /// scenario's.
    #[getter]
    fn schedule<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pythonize(py, &self.0.schedule)?)
    }

    /// [m]
    #[getter]
    fn sensing_range_std(&self) -> f64 {
        self.0.sensing_range_std
    }
    /// [rad]
    #[getter]
    fn sensing_bearing_std(&self) -> f64 {
        self.0.sensing_bearing_std
    }
    /// Probability per measurement and physics step.
    #[getter]
    fn sensing_dropout(&self) -> f64 {
        self.0.sensing_dropout
    }
    /// [physics steps]
    #[getter]
    fn sensing_delay(&self) -> usize {
        self.0.sensing_delay
    }
    /// [s]
    #[getter]
    fn actuator_tau(&self) -> f64 {
        self.0.actuator_tau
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
}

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

impl PyEnvConfig {
    /// The value of field `name` as Python sees it (engine objects for the scenario and the
    /// parameters, plain values for the rest).
    fn get(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
        Ok(match name {
            "scenario" => self.scenario().into_pyobject(py)?.into_any().unbind(),
            "params" => self.params().into_pyobject(py)?.into_any().unbind(),
            "safety_filter" => self.safety_filter().into_pyobject(py)?.into_any().unbind(),
            _ => pythonize(py, &self.0)?.get_item(name)?.unbind(),
        })
    }
}
