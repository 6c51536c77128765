//! `Engine`, `Density` and `CellResult`: one integration of agent positions, numpy in and out.

use crate::arrays::{self, owned};
use crate::errors::{value_error, IntoPy};
use glam::DVec2;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyString;
use swarmcover::density::{ImageField, Shape, Term};
use swarmcover::{Backend, CellStats, Density, Engine, EngineConfig, Grid, LabelMethod, World};

/// Parses `"auto" | "cpu" | "gpu"`.
pub fn parse_backend(s: &str) -> PyResult<Backend> {
    match s.trim() {
        "auto" => Ok(Backend::Auto),
        "cpu" => Ok(Backend::Cpu),
        "gpu" => Ok(Backend::Gpu),
        other => Err(value_error(format!(
            "backend must be \"auto\", \"cpu\" or \"gpu\", got {other:?}"
        ))),
    }
}

/// A world rectangle from `(x0, y0, x1, y1)` (m).
pub fn parse_world(obj: &Bound<'_, PyAny>) -> PyResult<World> {
    let (_, v) = arrays::f64_values(obj, "world", "(4,): (x0, y0, x1, y1)", &[Some(4)])?;
    World::new(v[0], v[1], v[2], v[3]).py_err()
}

/// A grid from `N` (N x N) or `(W, H)`.
pub fn parse_grid(obj: &Bound<'_, PyAny>) -> PyResult<Grid> {
    let (w, h) = if let Ok(n) = obj.extract::<i64>() {
        (n, n)
    } else if let Ok((w, h)) = obj.extract::<(i64, i64)>() {
        (w, h)
    } else {
        return Err(value_error(format!(
            "grid must be N or (W, H) with integer sizes, got {}",
            obj.repr()?
        )));
    };
    let side = |v: i64| {
        u32::try_from(v).map_err(|_| value_error(format!("invalid grid: size {v} is out of range")))
    };
    Grid::new(side(w)?, side(h)?).py_err()
}

/// A density field Psi: parsed once from a SPEC string or built from an image array, then
/// reused by any number of `Engine.integrate` calls.
///
/// `Density(spec, world=None)`: terms joined with `+` (`uniform`, `ring:...`, `gauss:...`,
/// `image:PATH`, each with optional `from=,until=`); `world` (default 10 x 10 m) is what
/// image terms are stretched over. `Density.from_image(array, world=None, scale=1.0)`.
#[pyclass(name = "Density", module = "swarmcover", frozen)]
pub struct PyDensity {
    pub density: Density,
    spec: Option<String>,
}

impl PyDensity {
    /// A density built in Rust (e.g. an environment's episode density).
    pub fn wrap(density: Density) -> PyDensity {
        PyDensity {
            density,
            spec: None,
        }
    }

    fn describe(&self) -> String {
        match &self.spec {
            Some(s) => format!("Density({s:?})"),
            None => format!("Density(<{} term(s)>)", self.density.terms().len()),
        }
    }
}

/// The world for image terms when none is given.
const DEFAULT_WORLD: (f64, f64, f64, f64) = (0.0, 0.0, 10.0, 10.0);

#[pymethods]
impl PyDensity {
    /// Parses a density SPEC (terms joined with `+`: `uniform`, `ring:...`, `gauss:...`,
    /// `image:PATH`, each with optional `from=,until=`). `world` is the rectangle image
    /// terms are stretched over.
    #[new]
    #[pyo3(signature = (spec, world = None))]
    fn new(spec: &str, world: Option<&Bound<'_, PyAny>>) -> PyResult<PyDensity> {
        let world = match world {
            Some(w) => parse_world(w)?,
            None => World::new(
                DEFAULT_WORLD.0,
                DEFAULT_WORLD.1,
                DEFAULT_WORLD.2,
                DEFAULT_WORLD.3,
            )
            .py_err()?,
        };
        Ok(PyDensity {
            density: Density::parse(spec, &world).py_err()?,
            spec: Some(spec.to_string()),
        })
    }

    /// A density from an image array stretched over `world`: a 2-D array of non-negative
    /// values (float, or uint8 scaled to [0, 1]) or an (H, W, 3|4) uint8 RGB(A) picture
    /// (Rec. 709 luminance), top row along y1 as an image is shown, bilinear between pixel
    /// centres, times `scale`.
    #[staticmethod]
    #[pyo3(signature = (image, world = None, scale = 1.0))]
    fn from_image(
        image: &Bound<'_, PyAny>,
        world: Option<&Bound<'_, PyAny>>,
        scale: f64,
    ) -> PyResult<PyDensity> {
        let world = match world {
            Some(w) => parse_world(w)?,
            None => World::new(
                DEFAULT_WORLD.0,
                DEFAULT_WORLD.1,
                DEFAULT_WORLD.2,
                DEFAULT_WORLD.3,
            )
            .py_err()?,
        };
        let is_u8 = image
            .getattr("dtype")
            .and_then(|d| d.str())
            .map(|s| s == "uint8")
            .unwrap_or(false);
        let (shape, v) = arrays::f64_values(image, "image", "(H, W) or (H, W, 3|4)", &[None, None])
            .or_else(|_| {
                arrays::f64_values(image, "image", "(H, W) or (H, W, 3|4)", &[None, None, None])
            })?;
        let (h, w) = (shape[0], shape[1]);
        let unit = if is_u8 { 1.0 / 255.0 } else { 1.0 };
        let luminance: Vec<f32> = match shape.get(2) {
            None => v.iter().map(|&x| (x * unit) as f32).collect(),
            Some(3) | Some(4) => v
                .chunks_exact(shape[2])
                .map(|c| ((0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]) * unit) as f32)
                .collect(),
            Some(c) => {
                return Err(value_error(format!(
                    "image must have shape (H, W) or (H, W, 3|4), got ({h}, {w}, {c})"
                )))
            }
        };
        let size = |n: usize| {
            u32::try_from(n).map_err(|_| value_error(format!("image side {n} is too large")))
        };
        let field =
            ImageField::from_luminance(size(w)?, size(h)?, luminance, scale, world).py_err()?;
        Ok(PyDensity {
            density: Density::new(vec![Term::always(Shape::Image(field))]).py_err()?,
            spec: None,
        })
    }

    /// Psi at `points` ((M, 2) m) at time `t` (s), in f64: the CPU reference's values.
    #[pyo3(signature = (points, t = 0.0))]
    fn values<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (_, v) = arrays::f64_values(points, "points", "(M, 2)", &[None, Some(2)])?;
        if !t.is_finite() {
            return Err(crate::errors::to_py(swarmcover::Error::NonFiniteTime(t)));
        }
        let density = &self.density;
        let out: Vec<f64> = py.detach(|| {
            let resolved = density.at(t);
            v.chunks_exact(2)
                .map(|c| resolved.value(DVec2::new(c[0], c[1])))
                .collect()
        });
        let n = out.len();
        owned(py, out, &[n])
    }

    fn __repr__(&self) -> String {
        self.describe()
    }
}

/// The result of one `Engine.integrate` call: per-agent arrays in input order (read-only).
#[pyclass(name = "CellResult", module = "swarmcover", frozen)]
pub struct PyCellResult {
    /// (N,) float64: mass of each agent's Voronoi cell, sum Psi dA.
    #[pyo3(get)]
    mass: Py<PyArrayDyn<f64>>,
    /// (N, 2) float64: centroid of each cell (m); an empty cell's is the agent's position.
    #[pyo3(get)]
    centroid: Py<PyArrayDyn<f64>>,
    /// (N,) float64: cost sum |c - p|^2 Psi dA of each cell.
    #[pyo3(get)]
    cost: Py<PyArrayDyn<f64>>,
    /// (N,) int64: grid cells each agent owns.
    #[pyo3(get)]
    cells: Py<PyArrayDyn<i64>>,
    /// (N,) bool: cells with no grid cells or (numerically) zero mass.
    #[pyo3(get)]
    empty: Py<PyArrayDyn<bool>>,
    /// (M, 2) int64: pairs k < l whose cells share a side, sorted.
    #[pyo3(get)]
    neighbours: Py<PyArrayDyn<i64>>,
    /// Sum of the masses.
    #[pyo3(get)]
    total_mass: f64,
    /// Sum of the costs (the locational cost, eq. 5).
    #[pyo3(get)]
    total_cost: f64,
}

impl PyCellResult {
    /// Arrays from the engine's statistics (labels are kept by the engine, not here).
    pub fn from_stats(py: Python<'_>, s: &CellStats) -> PyResult<PyCellResult> {
        let n = s.agents.len();
        let m = s.neighbours.len();
        Ok(PyCellResult {
            mass: owned(py, s.agents.iter().map(|a| a.mass).collect(), &[n])?.unbind(),
            centroid: arrays::points(py, &s.centroids())?.unbind(),
            cost: owned(py, s.agents.iter().map(|a| a.cost).collect(), &[n])?.unbind(),
            cells: owned(py, s.agents.iter().map(|a| a.cells as i64).collect(), &[n])?.unbind(),
            empty: owned(py, s.agents.iter().map(|a| a.empty).collect(), &[n])?.unbind(),
            neighbours: owned(
                py,
                s.neighbours
                    .iter()
                    .flat_map(|&(k, l)| [k as i64, l as i64])
                    .collect(),
                &[m, 2],
            )?
            .unbind(),
            total_mass: s.total_mass,
            total_cost: s.total_cost,
        })
    }
}

#[pymethods]
impl PyCellResult {
    fn __len__(&self) -> usize {
        Python::attach(|py| self.mass.bind(py).len().unwrap_or(0))
    }

    fn __repr__(&self) -> String {
        format!(
            "CellResult(agents={}, total_mass={}, total_cost={})",
            self.__len__(),
            self.total_mass,
            self.total_cost
        )
    }
}

/// Density -> Voronoi labels -> per-cell mass, centroid and cost, on a GPU or the CPU.
///
/// `Engine(world=(x0, y0, x1, y1), grid=(W, H) or N, backend="auto"|"cpu"|"gpu",
/// labels="auto"|"exact"|"jfa", neighbours=True, keep_labels=True)`: `"auto"` takes a
/// hardware GPU, else the CPU; `"gpu"` any wgpu adapter (software ones included) or
/// `NoAdapterError`; `"cpu"` the exact f64 reference. Defaults: a 10 x 10 m world, 256^2.
#[pyclass(name = "Engine", module = "swarmcover")]
pub struct PyEngine {
    engine: Engine,
    keep_labels: bool,
    /// The last string density parsed, so a repeated SPEC is parsed once.
    last_spec: Option<(String, Density)>,
    /// The label grid of the last call, as int32 (row 0 at y0).
    labels: Option<Py<PyArrayDyn<i32>>>,
}

/// Runs `f` on `engine` without the GIL, with the density argument `obj` resolved: a
/// `Density`, or a SPEC string (parsed once while the same string repeats, in `cache`).
fn with_density<R: Send>(
    py: Python<'_>,
    engine: &mut Engine,
    cache: &mut Option<(String, Density)>,
    obj: &Bound<'_, PyAny>,
    f: impl FnOnce(&mut Engine, &Density) -> swarmcover::Result<R> + Send,
) -> PyResult<R> {
    if let Ok(d) = obj.cast::<PyDensity>() {
        let d = &d.get().density;
        return py.detach(|| f(engine, d)).py_err();
    }
    if let Ok(s) = obj.cast::<PyString>() {
        let spec = s.to_str()?;
        if cache.as_ref().is_none_or(|(k, _)| k != spec) {
            let world = engine.frame().world;
            *cache = Some((spec.to_string(), Density::parse(spec, &world).py_err()?));
        }
        let d = &cache.as_ref().expect("just set").1;
        return py.detach(|| f(engine, d)).py_err();
    }
    Err(value_error(format!(
        "density must be a SPEC string or a swarmcover.Density, got {}",
        obj.get_type().name()?
    )))
}

#[pymethods]
impl PyEngine {
    /// Opens the backend: `"auto"` (a hardware GPU, else the CPU), `"gpu"` (any wgpu
    /// adapter, software ones included, else `NoAdapterError`) or `"cpu"` (the exact f64
    /// reference). `labels` picks the GPU labelling (`"auto"`, `"exact"`, `"jfa"`);
    /// `keep_labels=False` skips keeping the label grid (then `labels()` raises).
    #[new]
    #[pyo3(signature = (world = None, grid = None, backend = "auto", labels = "auto", neighbours = true, keep_labels = true))]
    fn new(
        py: Python<'_>,
        world: Option<&Bound<'_, PyAny>>,
        grid: Option<&Bound<'_, PyAny>>,
        backend: &str,
        labels: &str,
        neighbours: bool,
        keep_labels: bool,
    ) -> PyResult<PyEngine> {
        let world = match world {
            Some(w) => parse_world(w)?,
            None => World::new(0.0, 0.0, 10.0, 10.0).py_err()?,
        };
        let grid = match grid {
            Some(g) => parse_grid(g)?,
            None => Grid::new(256, 256).py_err()?,
        };
        let method = match labels {
            "auto" => LabelMethod::Auto,
            "exact" => LabelMethod::Exact,
            "jfa" => LabelMethod::Jfa(Default::default()),
            other => {
                return Err(value_error(format!(
                    "labels must be \"auto\", \"exact\" or \"jfa\", got {other:?}"
                )))
            }
        };
        let config = EngineConfig::new(world, grid)
            .backend(parse_backend(backend)?)
            .labels(method)
            .neighbours(neighbours)
            .read_labels(keep_labels);
        let engine = py.detach(|| Engine::new(config)).py_err()?;
        Ok(PyEngine {
            engine,
            keep_labels,
            last_spec: None,
            labels: None,
        })
    }

    /// Mass, centroid, cost and cell count of every agent's Voronoi cell for `density` (a
    /// SPEC string or a `Density`) at time `t` (s); `positions` is (N, 2) in metres.
    #[pyo3(signature = (density, positions, t = 0.0))]
    fn integrate(
        &mut self,
        py: Python<'_>,
        density: &Bound<'_, PyAny>,
        positions: &Bound<'_, PyAny>,
        t: f64,
    ) -> PyResult<PyCellResult> {
        let positions = arrays::positions(positions)?;
        let mut stats = with_density(
            py,
            &mut self.engine,
            &mut self.last_spec,
            density,
            |engine, d| engine.integrate(d, t, &positions),
        )?;
        let result = PyCellResult::from_stats(py, &stats)?;
        if self.keep_labels {
            let grid = self.engine.frame().grid;
            let labels = stats.labels.take().unwrap_or_default();
            // u32 -> i32 in place (same size and alignment): no new allocation.
            let labels: Vec<i32> = labels.into_iter().map(|v| v as i32).collect();
            self.labels =
                Some(owned(py, labels, &[grid.height as usize, grid.width as usize])?.unbind());
        }
        Ok(result)
    }

    /// (H, W) int32: the owner of every grid cell in the last `integrate` call, row 0 at y0.
    fn labels<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<i32>>> {
        if !self.keep_labels {
            return Err(value_error(
                "labels are not kept: open the Engine with keep_labels=True",
            ));
        }
        match &self.labels {
            Some(l) => Ok(l.bind(py).clone()),
            None => Err(value_error("no labels yet: call integrate first")),
        }
    }

    /// (H, W) float32: Psi at every cell centre at time `t` as this backend evaluates it
    /// (row 0 at y0).
    #[pyo3(signature = (density, t = 0.0))]
    fn sample_density<'py>(
        &mut self,
        py: Python<'py>,
        density: &Bound<'py, PyAny>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let values = with_density(
            py,
            &mut self.engine,
            &mut self.last_spec,
            density,
            |engine, d| engine.sample_density(d, t),
        )?;
        let grid = self.engine.frame().grid;
        owned(py, values, &[grid.height as usize, grid.width as usize])
    }

    /// `"cpu"` or `"gpu"`: where the numerics run.
    #[getter]
    fn backend(&self) -> &'static str {
        if self.engine.adapter().is_some() {
            "gpu"
        } else {
            "cpu"
        }
    }

    /// A one-line description, e.g. `gpu: llvmpipe (Vulkan, Cpu)`.
    #[getter]
    fn adapter(&self) -> String {
        self.engine.backend_name()
    }

    /// `(x0, y0, x1, y1)` (m).
    #[getter]
    fn world(&self) -> (f64, f64, f64, f64) {
        let w = self.engine.frame().world;
        (w.x0, w.y0, w.x1, w.y1)
    }

    /// `(W, H)` cells.
    #[getter]
    fn grid(&self) -> (u32, u32) {
        let g = self.engine.frame().grid;
        (g.width, g.height)
    }

    fn __repr__(&self) -> String {
        let (w, h) = self.grid();
        format!(
            "Engine(world={:?}, grid=({w}, {h}), {})",
            self.world(),
            self.adapter()
        )
    }
}

/// The names of the embedded scenario presets.
#[pyfunction]
pub fn presets() -> Vec<&'static str> {
    swarmcover::scenario::presets::NAMES.to_vec()
}
