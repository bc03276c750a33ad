//! # odoins-py
//!
//! The native half of the Python package `odoins` (`odoins._native`); the public
//! Python API, which turns DataFrames into columns and back, is
//! `python/odoins/__init__.py`. See the crate README for its use.
//!
//! Everything computed here goes through [`odoins::api`], which writes the columns
//! as the CSV the CLI reads and runs the CLI's reader and pipeline, so the Python
//! results equal `odoins align`'s on the same values. Columns cross the boundary
//! as `bytes` of native-endian `f64` (a NumPy `float64` array's buffer), so no
//! NumPy headers are needed to build. The computation runs detached from the
//! interpreter ([`Python::detach`]): other Python threads (a dask worker's, a
//! thread pool's) run meanwhile.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use odoins::api::{self, AlignOptions, ApiError, InputOptions, Sensors, Table};

pyo3::create_exception!(
    _native,
    InputError,
    PyValueError,
    "Bad input: a table, the sensors, an option or a scenario (the CLI's exit code 2)."
);
pyo3::create_exception!(
    _native,
    AlignmentError,
    PyRuntimeError,
    "The pipeline failed on valid input, e.g. a drive without a TYPE1 stretch (the CLI's exit code 1)."
);

/// Columns as they cross the boundary: `(name, bytes of native-endian f64)`.
type PyColumns<'py> = Vec<(String, Bound<'py, PyBytes>)>;

fn to_py(e: ApiError) -> PyErr {
    if e.is_bad_input() {
        InputError::new_err(e.to_string())
    } else {
        AlignmentError::new_err(e.to_string())
    }
}

/// A table from its columns' buffers.
fn table(name: &str, cols: &PyColumns<'_>) -> PyResult<Table> {
    let mut t = Table::new(name);
    for (column, bytes) in cols {
        let b = bytes.as_bytes();
        if b.len() % 8 != 0 {
            return Err(InputError::new_err(format!(
                "{name}: column `{column}`: {} bytes is not a whole number of float64 values",
                b.len()
            )));
        }
        let values = b
            .chunks_exact(8)
            .map(|c| f64::from_ne_bytes(c.try_into().expect("chunks of 8")))
            .collect();
        t = t.with(column.clone(), values);
    }
    Ok(t)
}

/// Columns as name and native-endian bytes, for the Python side.
type Out = Vec<(String, Vec<u8>)>;

fn columns_out(t: Table) -> Out {
    t.columns
        .into_iter()
        .map(|(n, v)| (n, v.iter().flat_map(|x| x.to_ne_bytes()).collect()))
        .collect()
}

fn bytes_out<'py>(py: Python<'py>, cols: Out) -> PyColumns<'py> {
    cols.into_iter()
        .map(|(n, b)| (n, PyBytes::new(py, &b)))
        .collect()
}

/// `kind` is `none`, `path` or `json` (a dict, serialised by the Python side).
fn sensors(kind: &str, value: Option<String>) -> PyResult<Sensors> {
    match (kind, value) {
        ("none", _) => Ok(Sensors::None),
        ("path", Some(p)) => Ok(Sensors::File(p.into())),
        ("json", Some(j)) => {
            let name = "sensors (dict)";
            Ok(Sensors::Toml {
                text: api::sensors_toml_from_json(&j, name).map_err(to_py)?,
                name: name.to_owned(),
            })
        }
        _ => Err(PyValueError::new_err(format!(
            "sensors kind {kind:?}: expected none, path or json with a value"
        ))),
    }
}

#[allow(clippy::too_many_arguments)]
fn input_options(
    imu_axes: Option<String>,
    time_column: Option<String>,
    odo_speed_column: Option<String>,
    wheels: Option<Vec<String>>,
    max_imu_gap_s: Option<f64>,
    max_odo_gap_s: Option<f64>,
) -> InputOptions {
    InputOptions {
        imu_axes,
        time_column,
        odo_speed_column,
        wheels: wheels.unwrap_or_default(),
        max_imu_gap_s,
        max_odo_gap_s,
    }
}

/// `odoins align` on two tables: `(report JSON, history columns)`.
#[pyfunction]
#[pyo3(signature = (
    imu, odo, sensors_kind, sensors_value=None, *, imu_axes=None, time_column=None,
    odo_speed_column=None, wheels=None, max_imu_gap_s=None, max_odo_gap_s=None,
    initial_heading_deg=None, initial_heading_sigma_deg=api::DEFAULT_INITIAL_HEADING_SIGMA_DEG
))]
#[allow(clippy::too_many_arguments)]
fn align<'py>(
    py: Python<'py>,
    imu: PyColumns<'py>,
    odo: PyColumns<'py>,
    sensors_kind: &str,
    sensors_value: Option<String>,
    imu_axes: Option<String>,
    time_column: Option<String>,
    odo_speed_column: Option<String>,
    wheels: Option<Vec<String>>,
    max_imu_gap_s: Option<f64>,
    max_odo_gap_s: Option<f64>,
    initial_heading_deg: Option<f64>,
    initial_heading_sigma_deg: f64,
) -> PyResult<(String, PyColumns<'py>)> {
    let (imu, odo) = (table("imu", &imu)?, table("odo", &odo)?);
    let sensors = sensors(sensors_kind, sensors_value)?;
    let opts = AlignOptions {
        input: input_options(
            imu_axes,
            time_column,
            odo_speed_column,
            wheels,
            max_imu_gap_s,
            max_odo_gap_s,
        ),
        initial_heading_deg,
        initial_heading_sigma_deg,
    };
    let (report, history) = py
        .detach(move || {
            api::align(&imu, &odo, &sensors, &opts).map(|a| {
                let h = api::history_table(&a.history, a.t0_s);
                (a.report.to_json(), columns_out(h))
            })
        })
        .map_err(to_py)?;
    Ok((report, bytes_out(py, history)))
}

/// `odoins observe --report` on two tables: the report's JSON (`odoins-observe/1`).
#[pyfunction]
#[pyo3(signature = (
    imu, odo, sensors_kind, sensors_value=None, *, imu_axes=None, time_column=None,
    odo_speed_column=None, wheels=None, max_imu_gap_s=None, max_odo_gap_s=None
))]
#[allow(clippy::too_many_arguments)]
fn observe<'py>(
    py: Python<'py>,
    imu: PyColumns<'py>,
    odo: PyColumns<'py>,
    sensors_kind: &str,
    sensors_value: Option<String>,
    imu_axes: Option<String>,
    time_column: Option<String>,
    odo_speed_column: Option<String>,
    wheels: Option<Vec<String>>,
    max_imu_gap_s: Option<f64>,
    max_odo_gap_s: Option<f64>,
) -> PyResult<String> {
    let (imu, odo) = (table("imu", &imu)?, table("odo", &odo)?);
    let sensors = sensors(sensors_kind, sensors_value)?;
    let opts = input_options(
        imu_axes,
        time_column,
        odo_speed_column,
        wheels,
        max_imu_gap_s,
        max_odo_gap_s,
    );
    py.detach(move || api::observe(&imu, &odo, &sensors, &opts))
        .map_err(to_py)
}

/// The tables and files `odoins simulate` writes, for a scenario TOML text
/// (`None`: the embedded default): `(imu, odo, truth, truth JSON, sensors JSON,
/// scenario TOML)`.
#[pyfunction]
#[pyo3(signature = (config=None, config_name="config", seed=1))]
#[allow(clippy::type_complexity)]
fn simulate<'py>(
    py: Python<'py>,
    config: Option<String>,
    config_name: &str,
    seed: u64,
) -> PyResult<(
    PyColumns<'py>,
    PyColumns<'py>,
    PyColumns<'py>,
    String,
    String,
    String,
)> {
    let name = config_name.to_owned();
    let sim = py
        .detach(move || {
            api::simulate(config.as_deref().map(|c| (c, name.as_str())), seed).map(|s| {
                (
                    columns_out(s.imu),
                    columns_out(s.odo),
                    columns_out(s.truth),
                    s.truth_params_json,
                    s.sensors_json,
                    s.scenario_toml,
                )
            })
        })
        .map_err(to_py)?;
    Ok((
        bytes_out(py, sim.0),
        bytes_out(py, sim.1),
        bytes_out(py, sim.2),
        sim.3,
        sim.4,
        sim.5,
    ))
}

/// The sensors data sheet of a scenario (what `odoins simulate` writes as
/// `sensors.toml`), as JSON.
#[pyfunction]
#[pyo3(signature = (config=None, config_name="config"))]
fn scenario_sensors(config: Option<String>, config_name: &str) -> PyResult<String> {
    let sc = api::scenario(config.as_deref().map(|c| (c, config_name))).map_err(to_py)?;
    Ok(odoins::api::sensors_json(&sc))
}

/// The names of the history's columns, in order ([`api::history_columns`]).
#[pyfunction]
fn history_columns() -> Vec<String> {
    api::history_columns()
}

/// The extension module `odoins._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(align, m)?)?;
    m.add_function(wrap_pyfunction!(observe, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_sensors, m)?)?;
    m.add_function(wrap_pyfunction!(history_columns, m)?)?;
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add("AlignmentError", m.py().get_type::<AlignmentError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
